"""
A safety supervisor
===================

A predictive controller must not make things worse than the integrator it replaces.
``lf.Supervised(predictor)`` runs the predictor and a fallback (the quasi-integrator by
default) side by side; once a frame is measured it knows the error of both estimates of
it, and it compares their mean squared errors over the last ``window`` frames. It hands
control to the fallback when the predictor's RMS exceeds the fallback's (``worse=1.0``)
and gives it back when the predictor is 10 % better again (``better=0.9``), each
controller keeping control for at least ``min_dwell`` frames after a switch.
"""

import matplotlib.pyplot as plt
import numpy as np

import lqgfourier as lf

# %%
# A predictor that is right, then wrong, then right again
# -------------------------------------------------------
# The study's 14 m/s layer on 24 x 24 screens; its wind turns by 150 degrees at 4 s and
# turns back at 5 s. A static PFC fitted before the first turn is excellent, then worse
# than the integrator for a second, then excellent again.

layers = lf.atmosphere.profile("single-14")
schedule = lf.atmosphere.Schedule(
    wind=[
        lf.atmosphere.WindChange(4.0, turn_deg=150.0),
        lf.atmosphere.WindChange(5.0, turn_deg=-150.0),
    ]
)
screens = lf.atmosphere.simulate_boiling(
    lf.atmosphere.with_schedule(layers, schedule), n_frames=12_000, n=24, seed=4
)
train, test = screens.split(6000)
away, back = 8000 - 6000, 10_000 - 6000  # the turns, in test frames

pfc = lf.PFC(progress=False).fit(train)
supervised = lf.Supervised(pfc, refit=False).fit(train)
predictors = {"integrator": lf.Integrator().fit(train), "PFC": pfc, "supervised PFC": supervised}
result = lf.replay(predictors, test, eval_mask=test.inner_mask(7.0))
print(result.table())

# %%
# The decisions
# -------------
# ``decisions_`` records who controlled the estimate of every frame of the last
# ``predict``, the running ratio the supervisor saw, and the switches. The first switch
# hands control to PFC once a window of errors is known; the next two follow the turns,
# each within a window of frames (100) of the change that causes it.

d = supervised.decisions_
for frame, to_fallback in zip(d.switch_frames, d.to_fallback, strict=True):
    print(f"frame {frame}: control to the {'fallback' if to_fallback else 'predictor'}")
print(f"the fallback controlled {100 * d.fallback_fraction:.1f} % of the frames")

# %%
# Residual and control over time
# ------------------------------
# Top: each predictor's residual RMS. Bottom: the running RMS ratio PFC / integrator
# (over 100 frames) with the two thresholds, and who was in control.

t = np.arange(test.n_frames) * test.dt
fig, axes = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True, constrained_layout=True)
for name, rms in result.rms_nm.items():
    axes[0].plot(t, rms, lw=0.7, label=name)
axes[0].set_yscale("log")
axes[0].set_ylabel("residual RMS (nm)")
axes[0].legend(fontsize="small")
axes[1].plot(t, d.ratio, color="k", lw=0.8, label="running ratio")
axes[1].axhline(supervised.worse, color="C3", ls="--", lw=0.8, label="worse")
axes[1].axhline(supervised.better, color="C2", ls="--", lw=0.8, label="better")
axes[1].fill_between(
    t,
    0,
    3,
    where=d.in_control == lf.predictors.FALLBACK,
    color="C3",
    alpha=0.15,
    label="fallback in control",
)
axes[1].set_ylim(0, 3)
axes[1].set_xlabel("test time (s)")
axes[1].set_ylabel("PFC / integrator")
axes[1].legend(fontsize="small", ncol=2)
for ax in axes:
    for frame in (away, back):
        ax.axvline(frame * test.dt, color="grey", lw=0.8)
plt.show()
