"""The battle reports' figures: PSD panels with fitted peaks, and per-mode rejection."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..analysis.responses import FrequencyResponse
from ..pfc.peaks import PeakFit
from ..pfc.psd import ModePSD

__all__ = ["bode_figure", "psd_panels"]


def psd_panels(
    psd: ModePSD,
    fit: PeakFit,
    modes: Sequence[Any],
    *,
    titles: Sequence[str],
    wind_hz: Sequence[Sequence[float]] | None = None,
) -> Any:
    """One panel per mode: its Welch PSD with the fitted AR(1) peaks.

    Parameters
    ----------
    psd : ModePSD
        The PSDs (one row per mode of ``fit``).
    fit : PeakFit
        The peaks fitted to ``psd``.
    modes : sequence of (k, l) or int
        The modes to draw, as :func:`~lqgfourier.plotting.plot_psd_peaks` names them.
    titles : sequence of str
        One title per panel.
    wind_hz : sequence of sequence of float, optional
        Per panel, frequencies (Hz) to mark with dotted lines (the true layers).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    from .spectra import plot_psd_peaks

    fig, axes = plt.subplots(1, len(modes), figsize=(5.5 * len(modes), 3.6), squeeze=False)
    for i, (ax, mode) in enumerate(zip(axes[0], modes, strict=True)):
        plot_psd_peaks(psd, fit, mode, wind_hz=() if wind_hz is None else wind_hz[i], ax=ax)
        ax.set_title(titles[i])
    fig.tight_layout()
    return fig


def bode_figure(
    responses: Mapping[str, FrequencyResponse],
    psd: tuple[np.ndarray, np.ndarray],
    title: str,
) -> Any:
    """Rejection and noise transfer of several predictors on one mode, its PSD behind.

    Parameters
    ----------
    responses : mapping of str to FrequencyResponse
        By label, from :func:`lqgfourier.frequency_response`.
    psd : (ndarray, ndarray)
        Frequencies (Hz) and the mode's PSD, drawn in grey.
    title : str
        Axes title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    from .responses import plot_bode

    fig, ax = plt.subplots(figsize=(8, 4))
    plot_bode(responses, psd=psd, ax=ax)
    # |R| of the quasi-integrator vanishes at 0 Hz and at Nyquist; a floor keeps the
    # interesting -60..+10 dB range readable.
    ax.set_ylim(-60.0, 15.0)
    ax.set_title(title)
    fig.tight_layout()
    return fig
