"""A mode's PSD with its fitted AR(1) peaks."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes

from .axes import _axes

__all__ = ["plot_psd_peaks"]


def plot_psd_peaks(
    psd: Any,
    fit: Any,
    mode: tuple[int, int] | int,
    *,
    wind_hz: Sequence[float] = (),
    show_dc: bool = False,
    xlim_hz: tuple[float, float] | None = None,
    ax: Axes | None = None,
) -> Axes:
    """A mode's Welch PSD with its fitted AR(1) peaks and the expected wind frequencies.

    The reference study's Figure 1 [Fowler2022]_. Each fitted peak is drawn as the AR(1)
    density seen through the Welch window (:func:`lqgfourier.pfc.ar1_welch_psd`),
    which is what the data should show on average; the dotted lines mark ``wind_hz``.

    Parameters
    ----------
    psd : lqgfourier.pfc.ModePSD
        From :func:`lqgfourier.pfc.mode_psd`, one row per mode of ``fit``.
    fit : lqgfourier.pfc.PeakFit
        From :func:`lqgfourier.pfc.fit_peaks` on ``psd``.
    mode : (int, int) or int
        The Fourier mode ``(k, l)`` (one of ``fit.modes``), or a row index.
    wind_hz : sequence of float, optional
        Frequencies to mark, Hz, e.g. ``[layer.frequency_hz(k, l, D) for layer in
        layers]`` or :func:`lqgfourier.transforms.wind_frequency_hz` of the true layers.
    show_dc : bool, optional
        Also draw the DC layer (off by default: the study's rule ``sigma2 = max P`` puts
        it far above the data).
    xlim_hz : (float, float), optional
        Frequency range; default the fitted peaks and wind lines with a margin.
    ax : matplotlib Axes, optional
        Where to draw.

    Returns
    -------
    matplotlib Axes

    References
    ----------
    .. [Fowler2022] J. Fowler, M. van Kooten, R. Jensen-Clem, "Battle of the predictive
       wavefront controls", Proc. SPIE 12185 (2022).
    """
    from ..pfc.peak_model import ar1_welch_psd
    from ..pfc.peaks import PeakFit
    from ..pfc.psd import ModePSD

    if not isinstance(psd, ModePSD) or not isinstance(fit, PeakFit):
        raise ValueError("psd must be a ModePSD and fit a PeakFit (lqgfourier.pfc)")
    if psd.n_modes != fit.n_modes:
        raise ValueError(
            f"psd has {psd.n_modes} modes but fit has {fit.n_modes}; pass the fit of this PSD"
        )
    if isinstance(mode, tuple):
        if tuple(mode) not in fit.modes:
            raise ValueError(f"mode {mode} is not among the fitted modes")
        row = fit.modes.index(tuple(mode))
    else:
        row = int(mode)
        if not 0 <= row < fit.n_modes:
            raise ValueError(f"mode index {row} out of range [0, {fit.n_modes})")
    ax = _axes(ax)
    freqs = psd.freqs_hz
    k, l = fit.modes[row]
    ax.semilogy(freqs, psd.psd[row], color="0.3", lw=1.0, label="Welch PSD")
    peaks = [p for p in fit.peaks[row] if show_dc or p.kind != "dc"]
    total = np.zeros_like(freqs)
    for i, p in enumerate(peaks):
        model = ar1_welch_psd(
            freqs, p.alpha, p.sigma2, dt=psd.dt, nperseg=psd.nperseg, window=psd.window
        )
        total += model
        ax.semilogy(
            freqs,
            model,
            ls="--",
            lw=1.0,
            color=f"C{i % 10}",
            label=f"{p.kind} {p.freq_hz:+.2f} Hz, |a| = {p.alpha_abs:.4f}",
        )
    if len(peaks) > 1:
        ax.semilogy(freqs, total, color="C3", lw=1.2, alpha=0.7, label="sum of fits")
    for j, nu in enumerate(wind_hz):
        ax.axvline(nu, color="k", ls=":", lw=1.0, label="expected wind" if j == 0 else None)
    marks = [p.freq_hz for p in peaks] + list(wind_hz)
    if xlim_hz is None:
        span = max([abs(v) for v in marks] + [5 * psd.resolution_hz])
        xlim_hz = (-1.3 * span - 5 * psd.resolution_hz, 1.3 * span + 5 * psd.resolution_hz)
    ax.set_xlim(*xlim_hz)
    visible = (freqs >= xlim_hz[0]) & (freqs <= xlim_hz[1])
    floor = psd.psd[row][visible]
    ax.set_ylim(max(floor.min(), floor.max() * 1e-8) / 3, floor.max() * 5)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("PSD (unit$^2$ / Hz)")
    ax.set_title(f"mode ({k}, {l})")
    ax.legend(fontsize="small")
    return ax
