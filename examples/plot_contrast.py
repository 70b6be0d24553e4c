"""
Raw contrast behind an ideal coronagraph
========================================

The wavefront a predictor leaves uncorrected becomes speckles around a star, and a
coronagraph cannot remove them: the raw contrast at small separations is what predictive
control is for. Here the quasi-integrator and a local EOF predictor are replayed at a lag
of two frames on the reference study's 14 m/s single-layer atmosphere (48x48 pixels over
8 m, 0.5 ms frames, from the on-disk screen cache), and their residual screens go through
an ideal coronagraph (the pupil-average field removed, then a zero-padded FFT) at 500 nm
and at the 1633 nm of the study's Keck telemetry.
"""

import matplotlib.pyplot as plt
import numpy as np

import lqgfourier as lf
from lqgfourier.plotting import plot_contrast_curves

screens = lf.atmosphere.simulate("single-14", n_frames=6000, seed=1, progress=False)
train, test = screens.split(4000)
predictors = {
    "integrator": lf.Integrator(lag=2).fit(train),
    "local EOF": lf.EOF(lag=2, n_history=3, alpha=1.0, local_radius=2).fit(train),
}
inner = test.inner_mask(7.0)
result = lf.replay(predictors, test, eval_mask=inner, keep_residuals=True)
print(result.table())

# %%
# Long-exposure contrast over the 2000 test frames through the full 8 m pupil. By
# default at most 1000 frames are averaged (here every second one): consecutive frames
# are 0.5 ms apart and nearly identical, so the subsampled mean changes little.

full = lf.contrast_curves(result.residuals, test.pupil, wavelength_nm=500.0, direct=True)
for name, curve in full.items():
    print(
        f"{name:>10}: Strehl {100 * curve.strehl:.2f} %, contrast at 2 / 5 / 10 lambda/D: "
        f"{curve.at(2):.2e} / {curve.at(5):.2e} / {curve.at(10):.2e}"
    )
fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
plot_contrast_curves(full, show_psf=True, ax=ax, title="8 m pupil, 500 nm")

# %%
# The EOF's gain is far below the square of its WFE ratio (the table scores the inner
# 7 m): turbulence blown in across the upwind edge of the pupil has no history to predict
# it from, and the coronagraph sees the whole pupil. Imaging through the inner 7 m only
# (``lambda/D`` is then ``lambda / 7 m``) recovers the gain the table promises, at both
# wavelengths.

curves = {
    "500 nm": lf.contrast_curves(result.residuals, inner, wavelength_nm=500.0),
    "1633 nm": lf.contrast_curves(result.residuals, inner, wavelength_nm=1633.0),
}
fig, axes = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True, sharey=True)
for ax, (label, family) in zip(axes, curves.items(), strict=True):
    plot_contrast_curves(family, ax=ax, title=f"inner 7 m, {label}")

# %%
# Contrast gain of the EOF over the integrator, separation by separation. In the
# small-phase regime the speckle intensity scales with the residual's variance, so the
# gain is close to the squared WFE ratio (dashed) and does not depend on the wavelength.

wfe_ratio = result["integrator"].mean_nm / result["local EOF"].mean_nm
fig, ax = plt.subplots(figsize=(6.4, 3.8), constrained_layout=True)
gains = {"8 m pupil, 500 nm": full, **{f"inner 7 m, {k}": v for k, v in curves.items()}}
for label, family in gains.items():
    gain = family["integrator"].contrast / family["local EOF"].contrast
    ax.plot(family["integrator"].separation_lod, gain, label=label)
    print(f"{label}: median contrast gain {np.median(gain):.3g}")
ax.axhline(wfe_ratio**2, color="0.5", ls="--", label="(WFE ratio over 7 m)$^2$")
ax.set_yscale("log")
ax.set_xlabel("separation (λ/D)")
ax.set_ylabel("contrast gain over the integrator")
ax.legend(fontsize="small")
print(f"(WFE ratio)^2 = {wfe_ratio**2:.3g}")
plt.show()
