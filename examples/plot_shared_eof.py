"""
One filter per kind of pixel: the local EOF under sensor noise
==============================================================

With wavefront-sensor noise, each pixel's own local EOF is fitted on that pixel's noisy
samples alone. ``lf.EOF(local_shared=True)`` fits one filter per kind of pixel (the
same neighbours present): in stationary turbulence those pixels see the same statistics,
and pooled they give the filter many times the samples, so that a larger patch and a
longer history pay off.

This example measures both on small periodic boiling screens (16 x 16 pixels of 1/6 m,
the ``single-14-boiling`` preset, lag 2) against two references computed from the
generator's own model: the exact Kalman optimum
(:func:`lqgfourier.evaluation.exact_optimum`), which no predictor can beat, and the floor
of a local filter of the same patch and history
(:func:`lqgfourier.evaluation.local_filter_optimum`), which no local EOF of that size can
beat, however many frames it is fitted on.
"""

import matplotlib.pyplot as plt
import numpy as np

import lqgfourier as lf

N, N_TRAIN, N_TEST, LAG, SEED = 16, 3000, 3000, 2, 4
NOISE_LEVELS = (2.0, 10.0, 30.0)
# (label, radius, history, shared)
FILTERS = (
    ("own, 5 x 5 patch, 8 frames", 2, 8, False),
    ("shared, 5 x 5 patch, 8 frames", 2, 8, True),
    ("shared, 7 x 7 patch, 12 frames", 3, 12, True),
)

model, truth = lf.evaluation.optimum_screens(
    "single-14-boiling", n=N, n_frames=N_TRAIN + N_TEST, seed=SEED
)
square = np.ones((N, N), dtype=bool)

# %%
# Fit each filter on the noisy training frames, replay it on the noisy test frames and
# score it against the noiseless truth over the whole square.

ratios = {label: [] for label, *_ in FILTERS}
floors = {label: [] for label, *_ in FILTERS}
for noise in NOISE_LEVELS:
    measured = lf.add_wfs_noise(truth, noise_nm=noise, seed=SEED + 1)
    train, _ = measured.split(N_TRAIN)
    _, test = truth.split(N_TRAIN)
    _, test_measured = measured.split(N_TRAIN)
    optimum = lf.evaluation.exact_optimum(model, noise_nm=noise, lag=LAG).rms_nm
    for label, radius, history, shared in FILTERS:
        eof = lf.EOF(lag=LAG, n_history=history, local_radius=radius, local_shared=shared)
        result = lf.replay(
            {"eof": eof.fit(train)}, test, eval_mask=square, measurements=test_measured
        )
        rms = float(np.sqrt(np.nanmean(result.rms_nm["eof"] ** 2)))
        ratios[label].append(rms / optimum)
        floor = lf.evaluation.local_filter_optimum(
            model, noise_nm=noise, lag=LAG, radius=radius, n_history=history
        )
        floors[label].append(floor / optimum)
    print(
        f"{noise:4.0f} nm: "
        + ", ".join(
            f"{label} {ratios[label][-1]:.3f} (floor {floors[label][-1]:.3f})"
            for label, *_ in FILTERS
        )
    )

# %%
# The ratio to the exact optimum versus noise: solid, measured; dashed, the floor of the
# same patch and history (the two 5 x 5 filters share theirs). With 3000 training frames
# the pixels' own 5 x 5 filters over 8 frames (200 coefficients each) stay above the
# shared filter of the same size, which each kind of pixel fits on all its samples;
# the larger shared patch and history gain most as the noise grows, where the Kalman
# filter averages furthest. On a square this small the edge rows are a large share of
# the pixels, and their cut patches predict less well than the floor, which assumes a
# whole patch.

fig, ax = plt.subplots(figsize=(7, 4.2), constrained_layout=True)
for (label, *_), color in zip(FILTERS, ("C0", "C1", "C2"), strict=True):
    ax.plot(NOISE_LEVELS, ratios[label], "o-", color=color, label=label)
    ax.plot(NOISE_LEVELS, floors[label], "--", color=color)
ax.axhline(1.0, color="k", lw=0.8)
ax.set_xscale("log")
ax.set_xticks(NOISE_LEVELS, labels=[f"{x:g}" for x in NOISE_LEVELS])
ax.minorticks_off()
ax.set_xlabel("WFS noise (nm RMS per pixel per frame)")
ax.set_ylabel("residual RMS / exact optimum")
ax.set_title("local EOF under noise (dashed: floor of that patch and history)")
ax.legend()
plt.show()
