"""
Boiling turbulence
==================

Frozen flow carries one fixed screen with the wind; boiling turbulence also forgets
itself, a little more every frame. Simulate the study's 14 m/s layer both ways with the
autoregressive Fourier generator (every spatial frequency is one AR(1) process,
Srinath et al. 2015), see what boiling does to the screens, to each mode's correlation
and to its temporal spectrum, and check both against the generator's exact model.
"""

import matplotlib.pyplot as plt
import numpy as np

import lqgfourier as lf

kw = {"n_frames": 6000, "seed": 1, "pad_factor": 1}  # periodic: the exact model's modes
frozen = lf.atmosphere.simulate_boiling("single-14", **kw)
boiling = lf.atmosphere.simulate_boiling("single-14-boiling", **kw)
model = lf.atmosphere.boiling_model("single-14-boiling", pad_factor=1)
print(lf.atmosphere.boiling_profile("single-14-boiling")[0])

# %%
# Half a second of each
# ---------------------
# Both start from the same screen (the same seed). Frozen flow only moves it, 7 m in
# 0.5 s towards ``+y`` (these periodic screens wrap around); the boiling layer moves the
# same way and renews itself. The bottom row is the difference, what boiling has renewed
# (on a 3 times finer colour scale): a larger fraction of the small scales, which live
# shortest, but the large scales hold most of the power.

fig, axes = plt.subplots(3, 3, figsize=(10, 10), constrained_layout=True)
rows = (("frozen", frozen.phase, 3000), ("boiling", boiling.phase, 3000))
rows += (("boiling - frozen", boiling.phase - frozen.phase, 1000),)
for row, (name, phase, scale) in enumerate(rows):
    for col, t in enumerate((0, 500, 1000)):
        ax = axes[row, col]
        ax.imshow(phase[t], origin="lower", cmap="RdBu_r", vmin=-scale, vmax=scale)
        ax.set_title(f"{name}, t = {t * frozen.dt:.2f} s")
        ax.set_xticks([])
        ax.set_yticks([])

# %%
# How fast each mode forgets
# --------------------------
# The preset's boiling time is Kolmogorov's eddy lifetime,
# ``tau(f) = L0^(1/3) f^(-2/3) / u_rms`` (``EddyTurnover``): per frame a mode keeps
# ``a = exp(-dt / tau(f))`` of itself. Over ``m`` frames it keeps ``a^m`` and renews
# the rest: ``E|c(t + m) - e^{i m theta} c(t)|^2 = 2 P (1 - a^m)``, with ``theta`` the
# frozen-flow phase per frame and ``P`` the mode's von Karman power. Measured on every
# mode of the simulated screens over 0.1 s (``m = 200``), against the model. (The plain
# lag-``m`` correlation would be biased here: a mode's coefficient lives for seconds and
# the run is 3 s long.)

m = 200
coeffs = np.fft.fft2(boiling.phase)
k, l = lf.transforms.mode_grid(48)
f = np.hypot(k, l) / 8.0  # cycles per metre
live = model.variance[0] > 0
turn = np.where(live, model.alpha[0] / np.abs(model.alpha[0]), 0) ** m
renewed = np.mean(np.abs(coeffs[m:] - coeffs[:-m] * turn) ** 2, axis=0)
renewed = renewed[live] / (2 * model.variance[0][live])
f_line = np.geomspace(f[live].min(), f[live].max(), 200)

fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
ax.plot(f[live], renewed, ".", ms=3, alpha=0.3, label="each mode, 6000 frames")
edges = np.geomspace(f[live].min(), f[live].max() * 1.001, 9)
which = np.digitize(f[live], edges)
centres = [f[live][which == i].mean() for i in range(1, len(edges))]
means = [renewed[which == i].mean() for i in range(1, len(edges))]
ax.plot(centres, means, "o", color="C1", label="mean over modes")
tau = lf.atmosphere.PRESET_BOILING(f_line)
ax.plot(f_line, 1 - np.exp(-m * boiling.dt / tau), "k", label="model: 1 - exp(-0.1 s / tau(f))")
ax.set_xscale("log")
ax.set_yscale("log")
ax.set_xlabel("spatial frequency |f| (cycles/m)")
ax.set_ylabel("fraction renewed in 0.1 s")
ax.legend()

# %%
# One mode's temporal spectrum
# ----------------------------
# Frozen flow puts mode ``(10, -20)`` at one frequency, ``nu = -(k vx + l vy) / D``
# (docs/conventions.rst). Boiling widens it into the Lorentzian of the AR(1) model, of
# half width ``1 / (2 pi tau)``: 0.1 Hz here, far narrower than the 2 Hz bins of the
# Welch estimate, so the core looks the same; what shows is the Lorentzian's wings,
# where frozen flow has only the window's sidelobes. The dashed line is the exact model
# seen through the same Welch window (``lf.pfc.ar1_welch_psd``).

mode = (10, -20)
row, col = lf.transforms.fft_position(*mode, 48)
alpha, sigma2 = model.mode(*mode)
fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
for name, screens in (("frozen", frozen), ("boiling", boiling)):
    c = np.fft.fft2(screens.phase)[:, row, col][:, None]
    psd = lf.pfc.mode_psd(c, dt=screens.dt, nperseg=1024)
    ax.semilogy(psd.freqs_hz, psd.psd[0], label=f"{name}, Welch")
expected = lf.pfc.ar1_welch_psd(psd.freqs_hz, alpha[0], sigma2[0], dt=boiling.dt, nperseg=1024)
ax.semilogy(psd.freqs_hz, expected, "k--", label="boiling, exact model through the window")
nu = -(mode[0] * 2.0 + mode[1] * 13.5) / 8.0
ax.set_xlim(nu - 100, nu + 100)
ax.set_xlabel("temporal frequency (Hz)")
ax.set_ylabel("PSD (nm$^2$/Hz)")
ax.set_title(f"mode {mode}: frozen-flow frequency {nu:.2f} Hz")
ax.legend()

# %%
# What it costs the predictors
# ----------------------------
# The quasi-integrator at lag 2 over the full square, and the exact steady-state Kalman
# predictor of the generator's own model (noise-free): with one layer the state of each
# mode is observed exactly, so its lag-2 error is the two innovations to come,
# ``P (1 - |alpha|^4)`` per mode. Frozen flow can be predicted perfectly; boiling
# cannot.

square = np.ones((48, 48), dtype=bool)
for name, screens in (("frozen", frozen), ("boiling", boiling)):
    train, test = screens.split(100)
    res = lf.replay({"integrator": lf.Integrator(lag=2).fit(train)}, test, eval_mask=square)
    rms = np.sqrt(np.nanmean(res.rms_nm["integrator"] ** 2))
    print(f"{name:8s} integrator {rms:6.2f} nm")
floor = np.sqrt(np.sum(model.variance * (1 - np.abs(model.alpha) ** 4)) / 48**4)
print(f"boiling  exact Kalman optimum {floor:6.2f} nm (frozen: 0)")
plt.show()
