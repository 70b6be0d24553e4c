"""
Simulate atmospheres and replay the quasi-integrator
====================================================

Simulate the reference study's 14 m/s single-layer atmosphere with hcipy (48x48 pixels
over 8 m, r0 = 15 cm at 500 nm, 0.5 ms frames), show one frame, and show the residual of
the quasi-integrator at a lag of two frames, which is what predictive control tries to
beat. Then the study's three atmospheres side by side: the two single layers and the
seven-layer Maunakea profile.

Screens are cached on disk (``~/.cache/lqgfourier`` or ``$LQGFOURIER_CACHE``): a second
request with the same parameters and seed, or a shorter one, reads the cache.
"""

import matplotlib.pyplot as plt
import numpy as np

import lqgfourier as lf

screens = lf.atmosphere.simulate("single-14", n_frames=3000, seed=1, progress=False)
train, test = screens.split(1000)
integrator = lf.Integrator(lag=2).fit(train)
result = lf.replay(
    {"integrator": integrator}, test, eval_mask=test.inner_mask(7.0), keep_residuals=True
)
print(result.table())

# %%
# One frame of turbulence and the integrator's residual on the same frame, inside the
# pupil. The residual is the change of the wavefront over two frames (1 ms): at 14 m/s the
# screen moves 14 mm, a tenth of a pixel, so the residual looks like a derivative of the
# turbulence along the wind.

t = 500
pupil = np.where(test.pupil, 1.0, np.nan)
fig, axes = plt.subplots(1, 2, figsize=(9, 4), constrained_layout=True)
for ax, image, title in [
    (axes[0], test.phase[t] * pupil, "turbulence (nm)"),
    (axes[1], result.residuals["integrator"][t] * pupil, "integrator residual (nm)"),
]:
    shown = ax.imshow(image, origin="lower", cmap="RdBu_r")
    ax.set_title(title)
    ax.set_xlabel("x (pixels)")
    ax.set_ylabel("y (pixels)")
    fig.colorbar(shown, ax=ax, shrink=0.8)

# %%
# Residual RMS over the inner 7 m, frame by frame.

fig, ax = plt.subplots(figsize=(7, 3), constrained_layout=True)
time_s = np.arange(test.n_frames) * test.dt
ax.plot(time_s, result.rms_nm["integrator"], lw=0.8)
ax.set_xlabel("time (s)")
ax.set_ylabel("residual RMS (nm)")
ax.set_title(f"quasi-integrator, mean {result['integrator'].mean_nm:.2f} nm")

# %%
# The study's three atmospheres
# -----------------------------
# ``"single-7"`` and ``"single-14"`` are one layer each; ``"maunakea"`` is the seven-layer
# profile of Neyman (2004), its Cn2 values used as relative weights scaled to the same r0,
# its wind directions drawn from the seed.
# :func:`lqgfourier.atmosphere.profile <lqgfourier.atmosphere.profiles.profile>` returns
# the layers a preset simulates. The two single layers start from the same screen (the
# same seed); only their winds differ.

presets = ("single-7", "single-14", "maunakea")
atmospheres = {}
for name in presets:
    atmospheres[name] = lf.atmosphere.simulate(name, n_frames=3000, seed=1, progress=False)
    layers = lf.atmosphere.profile(name, seed=1)
    winds = ", ".join(f"({la.vx:.1f}, {la.vy:.1f})" for la in layers)
    print(f"{name}: {len(layers)} layer(s), (vx, vy) m/s = {winds}")

fig, axes = plt.subplots(1, 3, figsize=(13, 4), constrained_layout=True)
for ax, name in zip(axes, presets, strict=True):
    frame = atmospheres[name].phase[0] * pupil
    shown = ax.imshow(frame, origin="lower", cmap="RdBu_r")
    ax.set_title(f"{name}: frame 0 (nm)")
    ax.set_xlabel("x (pixels)")
    fig.colorbar(shown, ax=ax, shrink=0.8)
axes[0].set_ylabel("y (pixels)")

# %%
# The quasi-integrator's residual on each, lag 2 over the inner 7 m: the faster the wind,
# the more the wavefront changes in two frames. The study quotes 6.45, 12.84 and 36.84 nm
# (over 10 000 frames); the report of ``lqgfourier battle`` explains the differences (the
# integrator's residual of a bilinearly interpolated hcipy screen follows from the screen
# statistics, and the study's Cn2 table sums to r0 = 8 cm, not 15 cm).

for name in presets:
    train_, test_ = atmospheres[name].split(1000)
    res = lf.replay(
        {"integrator": lf.Integrator(lag=2).fit(train_)}, test_, eval_mask=test_.inner_mask(7.0)
    )
    summary = res["integrator"]
    print(f"{name:10s} {summary.mean_nm:6.2f} +/- {summary.std_nm:.2f} nm")
plt.show()
