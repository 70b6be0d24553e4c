"""
PSD peaks of Fourier modes and the wind layers behind them
==========================================================

Predictive Fourier control models every temporal peak of a Fourier mode's power spectrum
as an AR(1) process; each frozen-flow layer of velocity ``(vx, vy)`` puts the peak of
mode ``(k, l)`` at ``nu = -(k vx + l vy) / D``. This example reproduces the reference
study's Figure 1: the Welch PSD of mode (-19, -15) in the 14 m/s single-layer atmosphere
and of mode (-22, -21) in the seven-layer Maunakea atmosphere, with the fitted AR(1) peaks
and the expected wind frequencies. It then identifies the wind layer jointly from the
peaks of all modes and counts the modes whose peak lies within 2 Hz of the expected one
(the study's table "Successful peak identifications").

The screens come from
:func:`lqgfourier.atmosphere.simulate <lqgfourier.atmosphere.frozen_flow.simulate>` (48 x 48
pixels over 8 m, 0.5 ms frames, 10 000 frames as in the study) and are cached on disk, so a
second run is fast. The Fourier coefficients are the plain masked FFT of the pupil.
"""

import matplotlib.pyplot as plt
import numpy as np

import lqgfourier as lf
from lqgfourier import plotting

N_FRAMES = 10_000
SEED = 1


def mode_fit(screens, mode):
    """Welch PSD and AR(1) fits of one masked Fourier mode."""
    coeffs = lf.transforms.fourier_modes(screens, [mode]).values
    psd = lf.pfc.mode_psd(coeffs, dt=screens.dt, nperseg=1024)
    return psd, lf.pfc.fit_peaks(psd, modes=[mode])


single = lf.atmosphere.simulate("single-14", n_frames=N_FRAMES, seed=SEED, progress=False)
multi = lf.atmosphere.simulate("maunakea", n_frames=N_FRAMES, seed=SEED, progress=False)
single_layers = lf.atmosphere.profile("single-14")
multi_layers = lf.atmosphere.profile("maunakea", seed=SEED)

# %%
# The study's Figure 1. Dotted lines: the wind frequencies of the true layers. The dashed
# curves are the fitted AR(1) densities as the Welch window sees them. Every mode also has
# a strong peak at 0 Hz: the masked FFT leaks the large low-order turbulence into every
# mode, and PFC models it with a DC layer (not drawn).

fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
for ax, screens, layers, mode in [
    (axes[0], single, single_layers, (-19, -15)),
    (axes[1], multi, multi_layers, (-22, -21)),
]:
    psd, fit = mode_fit(screens, mode)
    expected = [
        float(lf.transforms.wind_frequency_hz(*mode, layer.vx, layer.vy, screens.diameter))
        for layer in layers
    ]
    plotting.plot_psd_peaks(psd, fit, mode, wind_hz=expected, ax=ax)
    print(
        f"mode {mode}: expected",
        np.round(sorted(expected), 2),
        "Hz; fitted",
        np.round(sorted(p.freq_hz for p in fit.peaks[0] if p.kind == "fit"), 2),
        "Hz",
    )
axes[0].set_title("14 m/s, mode (-19, -15)")
axes[1].set_title("Maunakea (7 layers), mode (-22, -21)")

# %%
# Wind identification from all modes. One mode of each conjugate pair is fitted (the
# Hermitian half: real screens give ``c[-k, -l] = conj(c[k, l])``) and the fits mirrored to
# the full grid; every fitted peak votes for the velocities that would put it where it is.

n = single.n
half = lf.transforms.hermitian_half(n).ravel()
kk, ll = lf.transforms.mode_grid(n)
modes = list(zip(kk.ravel()[half].tolist(), ll.ravel()[half].tolist(), strict=True))
coeffs = np.concatenate(
    [
        lf.transforms.decompose(single.phase[t : t + 2000], single.pupil).reshape(-1, n * n)[
            :, half
        ]
        for t in range(0, N_FRAMES, 2000)
    ]
)
psd = lf.pfc.mode_psd(coeffs, dt=single.dt)
fit = lf.pfc.fit_peaks(psd, modes=modes)
print(fit.summary)
layers = lf.pfc.identify_layers(fit, diameter=single.diameter, n=n)
for layer in layers:
    print(
        f"layer: vx = {layer.vx:.2f} m/s, vy = {layer.vy:.2f} m/s "
        f"(true {single_layers[0].vx}, {single_layers[0].vy}), {layer.n_modes} modes"
    )
table = lf.pfc.peak_identification(
    lf.pfc.mirror_peaks(fit, n), single_layers, diameter=single.diameter
)
print(table.table())

# %%
# Where the identification fails: the modes whose expected peak lies within about two
# frequency bins (3.9 Hz) of 0 Hz, where it merges with the DC peak.

expected = lf.transforms.wind_frequency_hz(
    kk, ll, single_layers[0].vx, single_layers[0].vy, single.diameter
)
full = lf.pfc.mirror_peaks(fit, n)
error = np.full(n * n, np.nan)
for i, peaks in enumerate(full.peaks):
    fitted = [p.freq_hz for p in peaks if p.kind == "fit"]
    if fitted:
        error[i] = np.min(np.abs(np.array(fitted) - expected.ravel()[i]))
fig, ax = plt.subplots(figsize=(5.5, 4.5), constrained_layout=True)
shown = ax.imshow(
    np.fft.fftshift(error.reshape(n, n)),
    origin="lower",
    extent=(-24.5, 23.5, -24.5, 23.5),
    vmin=0,
    vmax=4,
    cmap="viridis",
)
ax.set_xlabel("k")
ax.set_ylabel("l")
ax.set_title("|fitted - expected| peak frequency (Hz); white: no peak")
fig.colorbar(shown, ax=ax, shrink=0.85)
plt.show()
