"""
Changing winds
==============

Winds change during a night. Turn the study's 14 m/s layer by 150 degrees at mid-run
(the ``"single-14-wind-change"`` preset), then build a layer whose wind turns gradually
while it strengthens, measure the velocity on the screens by cross-correlation, and
check that it follows the schedule: the turbulence moves continuously, its position the
integral of its velocity. Last, what a predictor fitted before the turn does after it.
"""

import matplotlib.pyplot as plt
import numpy as np

import lqgfourier as lf


def measured_velocity(screens, starts, window):
    """Velocity (m/s) over ``window`` frames from each start, by cross-correlation."""
    scale = screens.pixel_scale_m / (window * screens.dt)
    shifts = [
        lf.atmosphere.frame_shift(screens.phase[t], screens.phase[t + window], max_shift=4)
        for t in starts
    ]
    return np.array(shifts)[:, ::-1] * scale  # (sy, sx) -> (vx, vy)


# %%
# A 150 degree turn at mid-run
# ----------------------------
# 4 s of frozen flow at 0.5 ms per frame; at 2 s the wind turns from (2, 13.5) m/s by 150
# degrees, at the same speed. The velocity measured over windows of 40 frames (20 ms,
# about 1.6 pixels) follows the jump.

screens = lf.atmosphere.simulate_boiling("single-14-wind-change", n_frames=8000, seed=1)
(layer,) = lf.atmosphere.boiling_profile("single-14-wind-change", change_time_s=2.0)
window = 40
starts = np.arange(0, 8000 - window, 200)
v = measured_velocity(screens, starts, window)
times = np.linspace(0, 4.0, 801)
vx, vy = layer.schedule.velocity(layer.vx, layer.vy, times)

fig, ax = plt.subplots(figsize=(7, 3.5), constrained_layout=True)
ax.plot(times, vx, "C0", label="vx, schedule")
ax.plot(times, vy, "C1", label="vy, schedule")
mid = (starts + window / 2) * screens.dt
ax.plot(mid, v[:, 0], "o", color="C0", ms=4, label="vx, cross-correlation")
ax.plot(mid, v[:, 1], "o", color="C1", ms=4, label="vy, cross-correlation")
ax.axvline(2.0, color="grey", lw=0.8)
ax.set_xlabel("time (s)")
ax.set_ylabel("wind (m/s)")
ax.legend(ncol=2, fontsize="small")

# %%
# The screen does not jump: the frame after the turn is the frame before it, moved by
# one step. Only where the turbulence goes next changes.

t0 = 4000
fig, axes = plt.subplots(1, 3, figsize=(11, 3.8), constrained_layout=True)
for ax, t in zip(axes, (t0 - 400, t0, t0 + 400), strict=True):
    ax.imshow(screens.phase[t], origin="lower", cmap="RdBu_r", vmin=-3000, vmax=3000)
    ax.set_title(f"t = {t * screens.dt:.1f} s")
    ax.set_xticks([])
    ax.set_yticks([])
step = np.sqrt(np.mean(np.diff(screens.phase[t0 - 3 : t0 + 3], axis=0) ** 2, axis=(1, 2)))
print("RMS change per frame around the turn (nm):", np.round(step, 1))

# %%
# A gradual turn while the layer strengthens
# ------------------------------------------
# A custom layer: 10 m/s along ``+x``; from 0.5 s to 1.5 s the direction turns by 120
# degrees at a constant rate while the speed drops to 6 m/s; from 1 s to 3 s its Cn2
# doubles. It also boils (Kolmogorov eddy lifetimes, the presets' ``tau_s``).

schedule = lf.atmosphere.Schedule(
    wind=[lf.atmosphere.WindChange(0.5, turn_deg=120.0, speed=6.0, duration_s=1.0)],
    strength=[lf.atmosphere.StrengthChange(1.0, factor=2.0, duration_s=2.0)],
)
ramp = lf.atmosphere.BoilingLayer(10.0, 0.0, tau_s=lf.atmosphere.PRESET_BOILING, schedule=schedule)
turning = lf.atmosphere.simulate_boiling([ramp], n_frames=7000, seed=2)
starts = np.arange(0, 7000 - window, 150)
v = measured_velocity(turning, starts, window)
times = np.linspace(0, 3.5, 701)
vx, vy = schedule.velocity(ramp.vx, ramp.vy, times)
mid = (starts + window / 2) * turning.dt
# The structure function at 2 pixels scales with Cn2. It is a steadier gauge than the
# screen's variance (set by the few largest scales in view), yet one frame's value still
# wanders by 10-20 % as other turbulence passes.
d2 = np.mean((turning.phase[:, :, 2:] - turning.phase[:, :, :-2]) ** 2, axis=(1, 2))

fig, axes = plt.subplots(1, 2, figsize=(11, 3.5), constrained_layout=True)
axes[0].plot(times, vx, "C0", label="vx, schedule")
axes[0].plot(times, vy, "C1", label="vy, schedule")
axes[0].plot(mid, v[:, 0], "o", color="C0", ms=3, label="vx, cross-correlation")
axes[0].plot(mid, v[:, 1], "o", color="C1", ms=3, label="vy, cross-correlation")
axes[0].set_xlabel("time (s)")
axes[0].set_ylabel("wind (m/s)")
axes[0].legend(fontsize="small")
frame_s = np.arange(turning.n_frames) * turning.dt
axes[1].plot(frame_s, d2 / d2[:2000].mean(), lw=0.8, label="D(2 px) / its mean over 0-1 s")
axes[1].plot(times, schedule.strength_factor(times), "k", label="Cn2 factor, schedule")
axes[1].set_xlabel("time (s)")
axes[1].legend(fontsize="small")

# %%
# What a predictor fitted before the turn does after it
# -----------------------------------------------------
# PFC fitted on the first 1.25 s (all before the turn) finds the layer and predicts it
# nearly perfectly, until the wind turns: then its per-mode filters rotate every mode by
# the old wind's phase, and it does worse than the quasi-integrator, which does not care
# where the wind blows. Adapting to the new wind is the job of the adaptive predictors.

train, test = screens.split(2500)
predictors = {
    "integrator": lf.Integrator(lag=2).fit(train),
    "PFC": lf.PFC(lag=2, progress=False).fit(train),
}
result = lf.replay(predictors, test, eval_mask=test.inner_mask(7.0))
turn = 4000 - 2500
for name, rms in result.rms_nm.items():
    before, after = np.nanmean(rms[:turn]), np.nanmean(rms[turn + 10 :])
    print(f"{name:10s} {before:6.2f} nm before the turn, {after:6.2f} nm after")

fig, ax = plt.subplots(figsize=(7, 3.5), constrained_layout=True)
test_s = (np.arange(test.n_frames) + 2500) * test.dt
for name, rms in result.rms_nm.items():
    ax.plot(test_s, rms, lw=0.8, label=name)
ax.axvline(2.0, color="grey", lw=0.8)
ax.set_yscale("log")
ax.set_xlabel("time (s)")
ax.set_ylabel("residual RMS, inner 7 m (nm)")
ax.legend()
plt.show()
