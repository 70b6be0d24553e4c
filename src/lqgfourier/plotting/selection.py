"""The EOF's criterion curves: what ``alpha="auto"`` measured and chose."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..eof.records import RidgeSelection
from .axes import _axes

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["plot_eof_ranks", "plot_eof_selection"]


def plot_eof_selection(
    selection: RidgeSelection,
    *,
    ax: Axes | None = None,
    title: str | None = None,
    unit: str = "nm",
) -> Axes:
    """Criterion RMS versus the relative ``alpha``, per target form, with the choice.

    The dashed line is the quasi-integrator's value of the same criterion, which the
    increment form reaches as ``alpha`` grows.

    Parameters
    ----------
    selection : RidgeSelection
        ``EOF.selection_`` of a predictor fitted with ``alpha="auto"``.
    ax : matplotlib Axes, optional
        Where to draw (default: a new figure).
    title : str, optional
        Axes title.
    unit : str, optional
        Unit of the data (the criterion is shown as an RMS per target).

    Returns
    -------
    matplotlib Axes

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> x = np.cumsum(np.random.default_rng(0).normal(size=(500, 2)), axis=0)
    >>> eof = lf.EOF(lag=1).fit(lf.Modes(x, dt=1e-3))
    >>> ax = lf.plot_eof_selection(eof.selection_)
    >>> len(ax.lines)
    4
    """
    ax = _axes(ax)
    styles = {"absolute": "o-", "increment": "s-"}
    for form, curve in selection.curves.items():
        ax.loglog(selection.alphas, np.sqrt(curve), styles.get(form, "-"), ms=3, label=form)
    ax.axhline(np.sqrt(selection.baseline), color="k", ls="--", lw=1, label="quasi-integrator")
    chosen = np.sqrt(float(np.interp(
        np.log(selection.alpha), np.log(selection.alphas), selection.curves[selection.target]
    )))  # fmt: skip
    ax.plot([selection.alpha], [chosen], "r*", ms=12, label=f"chosen ({selection.target})")
    if selection.group_curves is not None and selection.group_alphas is not None:
        _draw_groups(ax, selection)
    ax.set_xlabel("alpha / mean eigenvalue of the Gram")
    name = "hold-out" if selection.criterion == "holdout" else "GCV"
    ax.set_ylabel(f"{name} RMS per target ({unit})")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    if title:
        ax.set_title(title)
    return ax


def _draw_groups(ax: Axes, selection: RidgeSelection) -> None:
    """Each group's curve (RMS per target of the group) and its own choice."""
    assert selection.group_curves is not None and selection.groups is not None
    assert selection.group_alphas is not None
    curves = selection.group_curves[selection.target]
    sizes = np.bincount(selection.groups, minlength=curves.shape[1])
    scale = selection.groups.size / np.maximum(sizes, 1)  # shares of the mean -> group means
    colours = _colours(curves.shape[1])
    for g, (alpha, colour) in enumerate(zip(selection.group_alphas, colours, strict=True)):
        rms = np.sqrt(curves[:, g] * scale[g])
        label = "per edge ring (outer to inner)" if g == 0 else None
        ax.loglog(selection.alphas, rms, "-", lw=0.8, color=colour, label=label)
        ax.plot([alpha], [np.interp(np.log(alpha), np.log(selection.alphas), rms)], "o",
                color=colour, ms=4)  # fmt: skip
    ax.axhline(np.sqrt(selection.dense_score), color="r", ls=":", lw=1,
               label="each ring at its alpha")  # fmt: skip


def _colours(n: int) -> list:
    """``n`` colours from outer (dark) to inner (light) rings."""
    import matplotlib

    return [matplotlib.colormaps["viridis"](x) for x in np.linspace(0.0, 0.9, n)]


def plot_eof_ranks(
    selection: RidgeSelection,
    *,
    ax: Axes | None = None,
    title: str | None = None,
    unit: str = "nm",
) -> Axes:
    """Criterion RMS of the low-rank filters versus their rank, with the choice.

    Parameters
    ----------
    selection : RidgeSelection
        With ranks scored (global EOF, ``rank="auto"``).
    ax : matplotlib Axes, optional
        Where to draw (default: a new figure).
    title : str, optional
        Axes title.
    unit : str, optional
        Unit of the data.

    Returns
    -------
    matplotlib Axes

    Raises
    ------
    ValueError
        If no rank was scored.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> x = np.cumsum(np.random.default_rng(0).normal(size=(800, 30)), axis=0)
    >>> eof = lf.EOF(lag=1).fit(lf.Modes(x, dt=1e-3))
    >>> ax = lf.plot_eof_ranks(eof.selection_)
    """
    if selection.ranks is None or selection.rank_curve is None or not selection.ranks.size:
        raise ValueError("the selection scored no rank; fit a global EOF with rank='auto'")
    ax = _axes(ax)
    ax.semilogx(selection.ranks, np.sqrt(selection.rank_curve), "o-", ms=3, label="low rank")
    ax.axhline(np.sqrt(selection.dense_score), color="C1", ls=":", label="dense")
    ax.axhline(np.sqrt(selection.baseline), color="k", ls="--", lw=1, label="quasi-integrator")
    if selection.rank is not None:
        i = list(selection.ranks).index(selection.rank)
        value = np.sqrt(selection.rank_curve[i])
        ax.plot([selection.rank], [value], "r*", ms=12, label=f"chosen ({selection.rank})")
    ax.set_xlabel("rank (leading directions of the predictions)")
    ax.set_ylabel(f"criterion RMS per target ({unit})")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    if title:
        ax.set_title(title)
    return ax
