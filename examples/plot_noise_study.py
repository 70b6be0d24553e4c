"""
Does PFC overtake EOF as the sensor noise grows?
================================================

The reference study [Fowler2022]_ compared predictive Fourier control (PFC) and
empirical orthogonal functions (EOF) on noiseless simulations and left open how they
compare with wavefront-sensor noise, where PFC's Kalman filter has a model of the noise
and EOF has none. This example plots the answer from a sweep of the noise level.

The sweep is ``examples/sweeps/noise_study.toml``: the study's 14 m/s single-layer
atmosphere on its 48x48 grid (8 m, r0 = 15 cm at 500 nm, 0.5 ms frames), lag 2, residual
over the inner 7 m, white Gaussian noise of ``noise_nm`` nm RMS per pupil pixel per frame
added to every measurement (training and test) but not to the truth. Every predictor is
fitted on 6000 noisy frames (shorter than the study's training sets) and replayed on
2000. The sweep took 13 minutes on two cores shared with other jobs, too long for the
documentation build, so this example reads its saved CSV,
``examples/data/noise_study.csv``, made on 2026-12-13 (lqgfourier 0.1.0, the PFC and
EOF of that day) with::

    lqgfourier sweep examples/sweeps/noise_study.toml --workers 2 --out runs/noise_study
    cp runs/noise_study/sweep.csv examples/data/noise_study.csv

Rerunning it gives the same numbers up to BLAS rounding, unless the predictors change.

For scale: the frame-to-frame change of this atmosphere is 8.5 nm RMS per pupil pixel
(:func:`lqgfourier.evaluation.signal_rms <lqgfourier.evaluation.noise.signal_rms>`), so 1, 5
and 20 nm of noise are signal-to-noise ratios of 8.5, 1.7 and 0.43 in the sense of
:func:`lqgfourier.add_wfs_noise`.

.. [Fowler2022] J. Fowler, M. van Kooten, R. Jensen-Clem, "Battle of the predictive
   wavefront controls", Proc. SPIE 12185 (2022).
"""

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from lqgfourier.experiments import read_sweep_csv, sweep_curves
from lqgfourier.plotting import plot_sweep

try:
    here = Path(__file__).parent
except NameError:  # sphinx-gallery runs examples from their folder, without __file__
    here = Path.cwd()
rows = read_sweep_csv(here / "data" / "noise_study.csv")

# %%
# The table: mean over the 2000 test frames of the residual RMS (nm), per noise level.
# ``pfc`` knows the noise variance (``noise_var = "matched"``), ``pfc_r0`` is PFC with
# the study's ``noise_var = 0``, ``eof_local`` the study's local EOF (history 3,
# alpha 1, 5x5 patches).

names = ["integrator", "pfc", "pfc_r0", "eof_local"]
print("| noise (nm) | " + " | ".join(names) + " |")
print("|---|" + "---|" * len(names))
for row in sorted(rows, key=lambda r: r["noise_nm"]):
    cells = [f"{row[f'{name}.wfe_mean_nm']:.2f}" for name in names]
    print(f"| {row['noise_nm']:g} | " + " | ".join(cells) + " |")

# %%
# Residual and ratio to the quasi-integrator versus noise. Without noise the local EOF
# is far ahead (0.14 nm against PFC's 2.6 nm), but its filter, fitted on noisy frames,
# passes the noise on; PFC's Kalman filter weighs the noise it is told about and
# crosses below EOF between 2 and 5 nm per pixel (an SNR near 2). PFC with the study's
# ``noise_var = 0`` never does: the gain comes from the noise model.

fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
plot_sweep(rows, "noise_nm", predictors=names, ax=left, logy=True)
left.set_title("residual WFE over the inner 7 m")
plot_sweep(rows, "noise_nm", metric="ratio", predictors=names, ax=right, logy=True)
right.set_title("ratio to the quasi-integrator")
for ax in (left, right):
    ax.set_xlabel("WFS noise (nm RMS per pixel per frame)")

pfc, eof = (sweep_curves(rows, x="noise_nm", predictors=[n])[0] for n in ("pfc", "eof_local"))
better = pfc.mean < eof.mean
print("noise levels (nm) where PFC beats the local EOF:", pfc.x[better].tolist())
print("... and where it does not:", pfc.x[~better].tolist())
if better.any() and not better.all():
    # The crossing, interpolated on the log of the PFC/EOF ratio between the last level
    # EOF wins and the first PFC wins.
    i = int(np.argmax(better))
    r0, r1 = np.log(pfc.mean[i - 1] / eof.mean[i - 1]), np.log(pfc.mean[i] / eof.mean[i])
    crossing = pfc.x[i - 1] + (pfc.x[i] - pfc.x[i - 1]) * r0 / (r0 - r1)
    print(f"crossing near {crossing:.1f} nm per pixel")
    left.axvline(crossing, color="0.6", ls=":", lw=1)
print(f"largest PFC gain over EOF: {np.max(eof.mean / pfc.mean):.2f}x")
plt.show()
