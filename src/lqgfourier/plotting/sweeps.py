"""A sweep's curves."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ..experiments.curves import _METRIC_LABELS, sweep_curves
from ..experiments.sweep import SweepResult

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["plot_sweep", "save_sweep_plot"]


def plot_sweep(
    result_or_csv: SweepResult | str | os.PathLike[str] | Sequence[Mapping[str, Any]],
    x: str,
    *,
    metric: str = "wfe_mean_nm",
    predictors: Sequence[str] | None = None,
    by: str | None = None,
    ax: Axes | None = None,
    logx: bool = False,
    logy: bool = False,
    errorbars: bool = True,
) -> Axes:
    """Plot a metric of each predictor versus a swept parameter.

    Parameters
    ----------
    result_or_csv : SweepResult, path of a sweep CSV, or rows
        The sweep.
    x, metric, predictors, by
        As in :func:`sweep_curves`.
    ax : matplotlib Axes, optional
        Where to draw (default: a new figure).
    logx, logy : bool, optional
        Logarithmic axes.
    errorbars : bool, optional
        Error bars of one standard deviation over the averaged runs (e.g. seeds).

    Returns
    -------
    matplotlib Axes
    """
    curves = sweep_curves(result_or_csv, x=x, metric=metric, predictors=predictors, by=by)
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(6.4, 4.0), constrained_layout=True)
    categorical = any(not np.issubdtype(c.x.dtype, np.number) for c in curves)
    categories: list[str] = []
    if categorical:
        for c in curves:
            for v in c.x:
                if str(v) not in categories:
                    categories.append(str(v))
    for curve in curves:
        xs = (
            np.asarray([categories.index(str(v)) for v in curve.x], dtype=float)
            if categorical
            else curve.x.astype(float)
        )
        show_err = errorbars and bool(np.any(curve.n > 1))
        ax.errorbar(
            xs,
            curve.mean,
            yerr=curve.std if show_err else None,
            marker="o",
            ms=4,
            capsize=3 if show_err else 0,
            label=curve.label,
        )
    if categorical:
        ax.set_xticks(range(len(categories)), categories)
    if logx and not categorical:
        ax.set_xscale("log")
    if logy:
        from matplotlib.ticker import ScalarFormatter

        ax.set_yscale("log")
        # Plain numbers (12, 20) read better than 1.2 x 10^1; minor ticks are labelled
        # only over a short range, where they are the only labels.
        ax.yaxis.set_major_formatter(ScalarFormatter())
        low, high = ax.get_ylim()
        if high < 30 * low:
            ax.yaxis.set_minor_formatter(ScalarFormatter())
    ax.set_xlabel(x)
    ax.set_ylabel(_METRIC_LABELS.get(metric, metric))
    ax.grid(True, alpha=0.3)
    if curves:
        ax.legend(fontsize="small")
    return ax


def save_sweep_plot(
    result: SweepResult,
    x: str,
    path: str | os.PathLike[str],
    *,
    metric: str = "wfe_mean_nm",
    logx: bool = False,
    logy: bool = False,
    title: str | None = None,
    dpi: int = 120,
) -> None:
    """Draw :func:`plot_sweep` on a new figure (no pyplot, so any backend) and save it.

    Parameters
    ----------
    result : SweepResult
        The sweep.
    x, metric, logx, logy
        As for :func:`plot_sweep`.
    path : str or path-like
        The image file to write (its suffix picks the format).
    title : str, optional
        Axes title.
    dpi : int, optional
        Resolution.
    """
    from matplotlib.figure import Figure

    figure = Figure(figsize=(6.4, 4.0), layout="constrained")
    ax = figure.add_subplot()
    plot_sweep(result, x, metric=metric, ax=ax, logx=logx, logy=logy)
    if title:
        ax.set_title(title)
    figure.savefig(path, dpi=dpi)
