"""
Rejection transfer functions of three predictors
================================================

Per Fourier mode, every predictor is a linear filter ``H(z)`` from the measurement to the
estimate ``lag`` frames ahead; in open loop the residual is ``R(z) phi - H(z) v`` with
the **rejection** ``R = 1 - z^-lag H`` and the **noise transfer** ``H``. This example
draws ``|R|`` and ``|H|`` of the quasi-integrator, PFC and a local EOF on the reference
study's mode (-19, -15) of the 14 m/s single-layer atmosphere, over the mode's temporal
PSD: the wind puts its peak at ``nu = -(k vx + l vy) / D = 30.06`` Hz, where a good
predictor rejects much more than the integrator. It ends with the rejection every mode
gets at its own wind frequency (a frozen-flow plane wave), for the integrator and EOF.
"""

import matplotlib.pyplot as plt
import numpy as np

import lqgfourier as lf
from lqgfourier import plotting

screens = lf.atmosphere.simulate("single-14", n_frames=12_000, seed=1, progress=False)
train, test = screens[:6_000], screens[10_000:]
mode = (-19, -15)
nu = float(lf.transforms.wind_frequency_hz(*mode, 2.0, 13.5, screens.diameter))

integrator = lf.Integrator(lag=2).fit(train)
pfc = lf.PFC(lag=2, progress=False).fit(train)
eof = lf.EOF(lag=2, n_history=3, local_radius=2).fit(train[:3_000])

# %%
# Every predictor names the screen's own mode ``(k, l)``; PFC's padded model grid (its
# pupil-edge handling) stays behind ``grid="model"``.

modes = {
    "integrator": (integrator, mode),
    "PFC": (pfc, mode),
    "EOF (local, r = 2)": (eof, mode),
}
freqs = np.linspace(-1000.0, 1000.0, 4001)
responses = [lf.frequency_response(p, freqs, mode=m, name=name) for name, (p, m) in modes.items()]
for name, (p, m) in modes.items():
    print(f"{name:20s} |R| at the wind peak ({nu:.2f} Hz): {abs(lf.rejection(p, nu, mode=m)):.4f}")

coefficients = lf.transforms.fourier_modes(test, [mode]).values
psd = lf.pfc.mode_psd(coefficients, dt=test.dt, nperseg=1024)

ax = plotting.plot_bode(responses, psd=(psd.freqs_hz, psd.psd[0]))
ax.axvline(nu, color="k", ls=":", lw=1)
ax.set_ylim(-80, 12)

# %%
# The rejection of a travelling plane wave on every mode: ``R`` of mode ``(k, l)`` at its
# own wind frequency. The integrator's rejection grows with ``|nu|``, i.e. with the spatial
# frequency along the wind; EOF's stays low over the whole grid.

fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), constrained_layout=True)
for ax, p, name in [(axes[0], integrator, "integrator"), (axes[1], eof, "EOF")]:
    wave = lf.wind_rejection_map(p, 2.0, 13.5, name=name)
    plotting.plot_rejection_map(wave, ax=ax, vmin=-80, vmax=10)
plt.show()
