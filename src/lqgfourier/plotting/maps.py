"""Margin and rejection maps over the Fourier modes."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..analysis.maps import MarginMap, RejectionMap
from .responses import _DB_FLOOR, _db

if TYPE_CHECKING:
    from matplotlib.axes import Axes

from .axes import _axes

__all__ = ["plot_margin_map", "plot_rejection_map"]


def _shifted(values: np.ndarray) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """FFT-layout map -> centred image and its imshow extent in mode indices."""
    n = values.shape[0]
    lo = -(n // 2)
    hi = lo + n - 1
    return np.fft.fftshift(values), (lo - 0.5, hi + 0.5, lo - 0.5, hi + 0.5)


def _map_image(ax: Axes, values: np.ndarray, *, label: str, title: str, **imshow: Any) -> Any:
    image, extent = _shifted(values)
    shown = ax.imshow(image, origin="lower", extent=extent, **imshow)
    ax.figure.colorbar(shown, ax=ax, label=label)
    ax.set_xlabel("k (x frequency index)")
    ax.set_ylabel("l (y frequency index)")
    ax.set_title(title)
    return shown


_MARGIN_LABELS = {
    "gain_margin": "gain margin",
    "gain_margin_upper": "upper gain margin",
    "gain_margin_lower": "lower gain margin",
    "phase_margin_deg": "phase margin (deg)",
    "modulus_margin": "modulus margin",
    "gain_crossover_hz": "gain crossover (Hz)",
    "phase_crossover_hz": "phase crossover (Hz)",
    "modulus_crossover_hz": "modulus crossover (Hz)",
    "spectral_radius": "closed-loop spectral radius",
    "delay_margin_frames": "delay margin (frames)",
}


def plot_margin_map(
    margins: MarginMap,
    *,
    quantity: str = "gain_margin",
    ax: Axes | None = None,
    **imshow: Any,
) -> Axes:
    """Map of one stability margin over the Fourier modes; unstable modes crossed out.

    Parameters
    ----------
    margins : MarginMap
        From :func:`lqgfourier.margin_map`.
    quantity : str, optional
        Field of :class:`~lqgfourier.MarginMap` to show (default ``"gain_margin"``).
    ax : matplotlib Axes, optional
        Where to draw.
    **imshow
        Passed to :meth:`~matplotlib.axes.Axes.imshow` (``vmin``, ``cmap``, ...); for
        Modes the values are drawn as bars instead.

    Returns
    -------
    matplotlib Axes
    """
    if quantity not in _MARGIN_LABELS:
        raise ValueError(f"quantity must be one of {sorted(_MARGIN_LABELS)}, got {quantity!r}")
    ax = _axes(ax)
    values = np.asarray(getattr(margins, quantity), dtype=float)
    label = _MARGIN_LABELS[quantity]
    title = f"{margins.name}: {label}, DM gain {margins.dm_gain:g} ({margins.n_unstable} unstable)"
    shown = np.where(np.isfinite(values), values, np.nan)
    if margins.kind == "modes":
        ax.bar(np.arange(values.size), shown, color="C0")
        bad = np.flatnonzero(~margins.stable)
        ax.plot(bad, np.zeros(bad.size), "rx", label="unstable")
        ax.set_xlabel("mode")
        ax.set_ylabel(label)
        ax.set_title(title)
        return ax
    imshow.setdefault("cmap", "viridis")
    _map_image(ax, shown, label=label, title=title, **imshow)
    unstable, _ = _shifted(~margins.stable)
    rows, cols = np.nonzero(unstable)
    lo = -(values.shape[0] // 2)
    if rows.size:
        ax.plot(cols + lo, rows + lo, "rx", ms=4, label="unstable")
        ax.legend(fontsize="small", loc="upper right")
    return ax


def plot_rejection_map(
    rejection: RejectionMap, *, db: bool = True, ax: Axes | None = None, **imshow: Any
) -> Axes:
    """Map of ``|R|`` over the Fourier modes (in dB by default).

    Parameters
    ----------
    rejection : RejectionMap
        From :func:`lqgfourier.rejection_map` or :func:`lqgfourier.wind_rejection_map`.
    db : bool, optional
        Show ``20 log10 |R|`` (default; floored at -120 dB) rather than ``|R|``.
    ax : matplotlib Axes, optional
        Where to draw.
    **imshow
        Passed to :meth:`~matplotlib.axes.Axes.imshow`.

    Returns
    -------
    matplotlib Axes
    """
    ax = _axes(ax)
    # Exact rejection (|R| = 0, e.g. of DC by an integrator) would be -inf dB, which imshow
    # leaves blank: draw it at the floor instead.
    values = np.maximum(_db(rejection.rejection), _DB_FLOOR) if db else rejection.magnitude
    label = "|R| (dB)" if db else "|R|"
    if rejection.wind is not None:
        what = f"frozen flow ({rejection.wind[0]:g}, {rejection.wind[1]:g}) m/s"
    else:
        freqs = np.unique(rejection.freq_hz)
        what = f"{freqs[0]:g} Hz" if freqs.size == 1 else "per-mode frequency"
    title = f"{rejection.name}: rejection, {what}"
    if rejection.kind == "modes":
        ax.bar(np.arange(values.size), values, color="C0")
        ax.set_xlabel("mode")
        ax.set_ylabel(label)
        ax.set_title(title)
        return ax
    imshow.setdefault("cmap", "magma")
    _map_image(ax, values, label=label, title=title, **imshow)
    return ax
