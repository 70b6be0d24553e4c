"""Residual RMS over time and contrast curves."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..core.validation import check_positive
from ..evaluation.contrast import ContrastCurve
from ..evaluation.open_loop import ReplayResult
from .axes import _axes

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["plot_contrast_curves", "plot_rms_time"]


def plot_rms_time(
    rms: ReplayResult | Mapping[str, np.ndarray],
    *,
    dt: float | None = None,
    names: Sequence[str] | None = None,
    logy: bool = True,
    title: str | None = None,
    ax: Axes | None = None,
) -> Axes:
    """Residual RMS versus time, one line per predictor (the study's Figures 3-4).

    Parameters
    ----------
    rms : ReplayResult, or mapping of str to ndarray of shape (n_frames,)
        Per-frame residual RMS in nm by predictor (``ReplayResult.rms_nm``); NaN
        (warm-up) frames are left out of the lines and of the means.
    dt : float, optional
        Frame time in seconds: the x axis is then time in s. Default: the result's
        ``dt``, or frame numbers for a plain mapping.
    names : sequence of str, optional
        Which predictors to draw, in order (default all).
    logy : bool, optional
        Logarithmic RMS axis (default True: predictors differ by factors of 10).
    title : str, optional
        Axes title.
    ax : matplotlib Axes, optional
        Where to draw (default: a new figure).

    Returns
    -------
    matplotlib Axes
        Each line is labelled ``"name: mean +/- std nm"``.
    """
    unit = "nm"
    if isinstance(rms, ReplayResult):
        series: Mapping[str, np.ndarray] = rms.rms_nm
        unit = rms.unit
        if dt is None:
            dt = rms.dt
    elif isinstance(rms, Mapping):
        series = rms
    else:
        raise ValueError(
            f"rms must be a ReplayResult or a mapping of name to RMS series, got "
            f"{type(rms).__name__}"
        )
    chosen = list(series) if names is None else list(names)
    missing = [n for n in chosen if n not in series]
    if missing:
        raise ValueError(f"names {missing} are not among the series {list(series)}")
    if not chosen:
        raise ValueError("nothing to draw: pass at least one RMS series")
    if dt is not None:
        dt = check_positive(dt, "dt")
    ax = _axes(ax, (7.5, 3.6))
    for i, name in enumerate(chosen):
        values = np.asarray(series[name], dtype=float)
        if values.ndim != 1:
            raise ValueError(f"series {name!r} must be 1-D (n_frames,), got {values.shape}")
        x = np.arange(values.size) * (dt if dt is not None else 1.0)
        finite = np.isfinite(values)
        label = name
        if finite.any():
            label = f"{name}: {values[finite].mean():.3g} ± {values[finite].std():.2g} {unit}"
        ax.plot(x, np.where(finite, values, np.nan), lw=0.8, color=f"C{i % 10}", label=label)
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel("time (s)" if dt is not None else "frame")
    ax.set_ylabel(f"residual RMS ({unit})")
    if title:
        ax.set_title(title)
    ax.legend(fontsize="small")
    return ax


def plot_contrast_curves(
    curves: Mapping[str, ContrastCurve] | Sequence[ContrastCurve],
    *,
    show_psf: bool = False,
    title: str | None = None,
    ax: Axes | None = None,
) -> Axes:
    """Raw contrast versus separation behind an ideal coronagraph, one line per curve.

    Parameters
    ----------
    curves : mapping of str to ContrastCurve, or sequence of ContrastCurve
        From :func:`lqgfourier.contrast_curves`; a sequence is labelled by each
        curve's ``name``.
    show_psf : bool, optional
        Also draw the curves' non-coronagraphic profiles (dotted), where computed.
    title : str, optional
        Axes title (default: the wavelength and the number of frames averaged).
    ax : matplotlib Axes, optional
        Where to draw.

    Returns
    -------
    matplotlib Axes
        Logarithmic contrast axis; legend labels carry the Strehl ratio.
    """
    if isinstance(curves, Mapping):
        items = list(curves.items())
    else:
        items = [(c.name or f"curve {i}", c) for i, c in enumerate(curves)]
    if not items:
        raise ValueError("curves is empty; pass at least one ContrastCurve")
    for label, curve in items:
        if not isinstance(curve, ContrastCurve):
            raise ValueError(
                f"curves[{label!r}] must be a ContrastCurve, got {type(curve).__name__}"
            )
    ax = _axes(ax)
    for i, (label, curve) in enumerate(items):
        colour = f"C{i % 10}"
        ax.plot(
            curve.separation_lod,
            curve.contrast,
            "-",
            color=colour,
            label=f"{label} (Strehl {100 * curve.strehl:.1f} %)",
        )
        if show_psf and curve.psf is not None:
            ax.plot(curve.separation_lod, curve.psf, ":", color=colour, label=f"{label}: PSF")
    ax.set_yscale("log")
    ax.set_xlabel("separation (λ/D)")
    ax.set_ylabel("raw contrast")
    first = items[0][1]
    if title is None:
        title = (
            f"ideal coronagraph at {first.wavelength_nm:g} nm, "
            f"{first.n_frames_used} frames (every {first.frame_step})"
        )
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    return ax
