"""
Adaptive EOF after a wind change
================================

A local EOF fitted while the wind blows one way learns, for every pixel, how the frames
upwind of it move into it; after the wind turns that filter predicts the old flow.
``lf.EOF(adapt=True)`` keeps the regression's normal equations with a forgetting factor
(0.999 per frame: a memory of about 1000 frames) and refits the filter every 500 frames
from the frames measured so far; its guard keeps the static filter for the pixels where
the refits have not predicted better.
"""

import matplotlib.pyplot as plt
import numpy as np

import lqgfourier as lf

# %%
# Exact frozen flow whose wind turns by 150 degrees
# -------------------------------------------------
# The study's 14 m/s layer on 24 x 24 screens of 8 m; at 2.5 s the wind turns by 150
# degrees at the same speed. 1.5 s of training frames, then 2.5 s of test frames with
# the turn 1 s into them.

layers = lf.atmosphere.profile("single-14")
turn = lf.atmosphere.Schedule(wind=[lf.atmosphere.WindChange(2.5, turn_deg=150.0)])
screens = lf.atmosphere.simulate_boiling(
    lf.atmosphere.with_schedule(layers, turn), n_frames=8000, n=24, diameter=8.0, seed=3
)
train, test = screens.split(3000)
t0 = 5000 - 3000  # the turn, in test frames

adaptive = lf.EOF(local_radius=2, adapt=True).fit(train)
static = lf.EOF(local_radius=2).fit(train)  # the same fit, never refitted
predictors = {
    "integrator": lf.Integrator().fit(train),
    "static EOF": static,
    "adaptive EOF": adaptive,
}
result = lf.replay(predictors, test, eval_mask=test.inner_mask(7.0))
print(result.table())

# %%
# What the refits did
# -------------------
# ``adaptation_`` logs every refit of the last ``predict``: its frame (the targets of its
# samples are at most that frame, so the filter that predicts frame ``f + lag`` has seen
# only measured frames), the effective number of samples, the share of the pixels the
# refits predict (the guard's choice) and the CPU time.

log = adaptive.adaptation_
for frame, weight, share, cpu in zip(
    log.refit_frames, log.weight, log.adopted, log.cpu_seconds, strict=True
):
    print(
        f"refit after frame {frame}: {weight:.0f} samples, {share:.0%} of the pixels, {cpu:.2f} s"
    )

# %%
# The running ratio to the integrator
# -----------------------------------
# Mean residual RMS over the integrator's in windows of 250 frames. The adaptive EOF is
# the static one until its first refit; after the turn it needs a few refits for the new
# wind's samples to outweigh the old ones, then it is back well below the integrator,
# while the static EOF stays near or above it.

size = 250
base = result.rms_nm["integrator"]
starts = np.arange(4, test.n_frames - size, size // 2)
fig, ax = plt.subplots(figsize=(7, 3.5), constrained_layout=True)
for name in ("static EOF", "adaptive EOF"):
    rms = result.rms_nm[name]
    ratio = [np.mean(rms[s : s + size]) / np.mean(base[s : s + size]) for s in starts]
    ax.plot((starts + size / 2) * test.dt, ratio, marker="o", ms=3, label=name)
ax.axvline(t0 * test.dt, color="grey", lw=0.8, label="wind turns")
for frame in log.refit_frames:
    ax.axvline(frame * test.dt, color="C1", ls=":", lw=0.6)
ax.axhline(1.0, color="k", lw=0.6)
ax.set_yscale("log")
ax.set_xlabel("test time (s)")
ax.set_ylabel("residual RMS / integrator's")
ax.legend()
plt.show()
