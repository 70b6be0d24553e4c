"""
Adaptive PFC after a wind change
================================

PFC fitted while the wind blows one way predicts that wind nearly perfectly, and keeps
predicting it after the wind has turned: its filters rotate every Fourier mode by the
old wind's phase, and it does worse than the quasi-integrator. ``lf.PFC(adapt=True)``
re-identifies the wind layers from the last 1024 frames every 1000 frames, rebuilds its
filters when the layers have changed, and hands over to them once they predict the end
of the window better than the filters in use.
"""

import matplotlib.pyplot as plt
import numpy as np

import lqgfourier as lf

# %%
# Exact frozen flow whose wind turns by 150 degrees
# -------------------------------------------------
# The study's 14 m/s layer on 24 x 24 screens of 8 m (half the study's sampling, to keep
# this example fast); at 4 s the wind turns by 150 degrees at the same speed. The layer's
# position is the integral of its velocity: the screen does not jump. 3 s of training
# frames, then 2.5 s of test frames with the turn 1 s into them.

layers = lf.atmosphere.profile("single-14")
turn = lf.atmosphere.Schedule(wind=[lf.atmosphere.WindChange(4.0, turn_deg=150.0)])
screens = lf.atmosphere.simulate_boiling(
    lf.atmosphere.with_schedule(layers, turn), n_frames=11_000, n=24, seed=3
)
train, test = screens.split(6000)
t0 = 8000 - 6000  # the turn, in test frames

static = lf.PFC(progress=False).fit(train)
adaptive = lf.PFC(progress=False, adapt=True).fit(train)
predictors = {
    "integrator": lf.Integrator().fit(train),
    "static PFC": static,
    "adaptive PFC": adaptive,
}
result = lf.replay(predictors, test, eval_mask=test.inner_mask(7.0))
print(result.table())

# %%
# What the refits did
# -------------------
# ``adaptation_`` logs every refit of the last ``predict``: the last frame of its window,
# whether the filters were rebuilt (the new layers explain the window's lagged
# covariances better than those in use), whether they were adopted (they predicted the
# window's last 256 frames better by 10 %), and the layers found. Before the turn the
# fitted layer explains the window: nothing is rebuilt.

log = adaptive.adaptation_
for i, frame in enumerate(log.refit_frames):
    layers_found = log.layers[i]
    main = "" if layers_found is None else layers_found.velocities[0].round(1).tolist()
    print(
        f"refit after frame {frame}: rebuilt {log.rebuilt[i]}, adopted {log.adopted[i]}, "
        f"explained {log.explained_current[i]:.2f} (in use) / {log.explained_new[i]:.2f} "
        f"(new), strongest layer {main} m/s"
    )
print("handovers at test frames", log.handover_frames.tolist())
(layer,) = lf.atmosphere.with_schedule(layers, turn)
print("wind after the turn", np.round(layer.schedule.velocity(layer.vx, layer.vy, [5.0]), 1))

# %%
# The running ratio to the integrator
# -----------------------------------
# Mean residual RMS over the integrator's in windows of 250 frames. The adaptive PFC is
# the static one until its first handover, then it is back well below the integrator;
# the static PFC stays above it.

size = 250
base = result.rms_nm["integrator"]
starts = np.arange(2, test.n_frames - size, size // 2)
fig, ax = plt.subplots(figsize=(7, 3.5), constrained_layout=True)
for name in ("static PFC", "adaptive PFC"):
    rms = result.rms_nm[name]
    ratio = [np.mean(rms[s : s + size]) / np.mean(base[s : s + size]) for s in starts]
    ax.plot((starts + size / 2) * test.dt, ratio, marker="o", ms=3, label=name)
ax.axvline(t0 * test.dt, color="grey", lw=0.8, label="wind turns")
for frame in log.handover_frames:
    ax.axvline(frame * test.dt, color="C1", ls="--", lw=0.8)
ax.axhline(1.0, color="k", lw=0.6)
ax.set_yscale("log")
ax.set_xlabel("test time (s)")
ax.set_ylabel("residual RMS / integrator's")
ax.legend()
plt.show()
