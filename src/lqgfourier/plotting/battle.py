"""The battle report's figures: PSD peaks of chosen modes and per-mode rejection."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..experiments.battle import AtmosphereOutcome
from ..pfc.peak_fitting import fit_peaks
from ..pfc.psd import mode_psd
from ..transforms.fourier import fourier_modes, wind_frequency_hz

__all__ = []


def _psd_figure(outcome: AtmosphereOutcome, modes: Sequence[tuple[int, int]]) -> Any:
    import matplotlib.pyplot as plt

    from .spectra import plot_psd_peaks

    train = outcome.train
    nperseg = 1024 if train.n_frames >= 2048 else max(64, train.n_frames // 2)
    coeffs = fourier_modes(train, modes).values
    psd = mode_psd(coeffs, dt=train.dt, nperseg=nperseg)
    fit = fit_peaks(psd, modes=list(modes), progress=False)
    fig, axes = plt.subplots(1, len(modes), figsize=(5.5 * len(modes), 3.6), squeeze=False)
    for ax, (k, l) in zip(axes[0], modes, strict=True):
        wind = [
            float(wind_frequency_hz(k, l, layer.vx, layer.vy, train.diameter))
            for layer in outcome.layers
        ]
        plot_psd_peaks(psd, fit, (k, l), wind_hz=wind, ax=ax)
        ax.set_title(f"{outcome.name}: mode ({k}, {l})")
    fig.tight_layout()
    return fig


def _rejection_figure(outcome: AtmosphereOutcome, mode: tuple[int, int]) -> Any:
    import matplotlib.pyplot as plt

    from ..analysis.responses import frequency_response
    from .responses import plot_bode

    test = outcome.test
    freqs = np.linspace(-0.5 / test.dt, 0.5 / test.dt, 2001)
    responses = {}
    for label, p in outcome.predictors.items():
        if label == "leaky":
            continue
        # PFC's modes live on its padded grid: mode (k, l) of the screen is (s k, s l).
        transform = getattr(p, "transform_", None)
        scale = transform.size // test.n if transform is not None else 1
        try:
            responses[label] = frequency_response(
                p, freqs, mode=(scale * mode[0], scale * mode[1]), name=label
            )
        except ValueError:
            continue
    coeffs = fourier_modes(test, [mode]).values[:, 0]

    psd = mode_psd(coeffs[:, None], dt=test.dt, nperseg=min(1024, test.n_frames // 2))
    fig, ax = plt.subplots(figsize=(8, 4))
    plot_bode(responses, psd=(psd.freqs_hz, psd.psd[0]), ax=ax)
    # |R| of the quasi-integrator vanishes at 0 Hz and at Nyquist; a floor keeps the
    # interesting -60..+10 dB range readable.
    ax.set_ylim(-60.0, 15.0)
    ax.set_title(f"{outcome.name}: rejection R (solid) and noise transfer H (dashed), mode {mode}")
    fig.tight_layout()
    return fig
