"""
Keck tip/tilt telemetry
=======================

Real data: tip/tilt telemetry of the Keck II adaptive optics system (night n0088, about
1 kHz, arcsec), from the MIT-licensed repository aditya-sengupta/tip-tilt-control. The
pseudo-open-loop signal (the disturbance the loop would have seen uncorrected) is
``OpenLoop = Centroid[1:] + Commands[:-1]``, where ``Centroid`` is the on-sky residual
under Keck's integrator and ``Commands`` the tip/tilt commands.

:func:`lqgfourier.experiments.run_telemetry_battle
<lqgfourier.experiments.telemetry_battle.run_telemetry_battle>` fits the quasi-integrator,
a leaky integrator, PFC and EOF on the first half and replays them at a lag of two frames
on the second half, next to the residual Keck's own loop left. On tip/tilt, the peaks PFC fits
in the spectrum are telescope vibrations, not wind layers.

The data ship with the package (with their MIT licence and provenance):
:func:`lqgfourier.telemetry.load_keck <lqgfourier.telemetry.keck.load_keck>` reads them
with no path (``$LQGFOURIER_KECK_DIR`` points it at another copy).
"""

import matplotlib.pyplot as plt
import numpy as np

import lqgfourier as lf
from lqgfourier.experiments import run_telemetry_battle, telemetry_predictors
from lqgfourier.telemetry import load_keck

data = load_keck()  # pseudo-open loop, Modes (tip, tilt) in arcsec
on_sky = load_keck(signal="residual")[1:]  # frame-aligned with the open loop
print(f"{data.n_frames} frames of {data.names} at {1 / data.dt:.0f} Hz, in {data.unit}")

# %%
# The comparison
# --------------
# Besides the default predictors (PFC with its noise variance estimated from the PSD
# floor, EOF with a 30-frame history), a PFC that assumes noise-free measurements, as the
# study did in simulation.


def predictors():
    chosen = telemetry_predictors(lag=2, progress=False)
    chosen["pfc (noise_var=0)"] = lf.PFC(lag=2, noise_var=0.0, progress=False)
    return chosen


outcome = run_telemetry_battle(
    data, on_sky=on_sky, name="Keck n0088", predictors=predictors, progress=False, log=print
)
print(outcome.result.table())

# %%
# Spectra
# -------
# The tip spectrum of the test half: the pseudo-open loop, the residual of Keck's own
# loop, and what the quasi-integrator, PFC and EOF leave, with the frequencies of the AR(1)
# peaks PFC fitted on tip (dotted). The quasi-integrator's residual is the difference of
# two measured frames: it cancels the slow drift best but doubles the measurement-noise
# floor at high frequencies. PFC (with its noise variance from the PSD floor) and EOF do
# not amplify the floor and give up some low-frequency rejection instead, which wins
# overall.

COLORS = {
    "open loop": "0.6",
    "on-sky": "C0",
    "integrator": "C1",
    "pfc": "C2",
    "eof": "C3",
}

test = outcome.test
curves = {
    "open loop": test.values[:, 0],
    "on-sky": on_sky[-test.n_frames :].values[:, 0],
}
for name in ("integrator", "pfc", "eof"):
    prediction = outcome.predictors[name].predict(test)
    valid = np.all(np.isfinite(prediction), axis=1)
    curves[name] = (test.values - prediction)[valid, 0]
fig, ax = plt.subplots(figsize=(8, 4.4), constrained_layout=True)
for name, series in curves.items():
    psd = lf.pfc.mode_psd(series[:, None], dt=test.dt, nperseg=2048)
    keep = psd.freqs_hz > 0
    label = {"open loop": "pseudo-open loop", "on-sky": "on-sky (Keck's loop)"}.get(
        name, f"{name} residual"
    )
    ax.loglog(psd.freqs_hz[keep], psd.psd[0, keep], lw=0.9, color=COLORS[name], label=label)
for peak in outcome.predictors["pfc"].peaks_:
    if peak.k == 0 and peak.kind == "fit" and peak.freq_hz > 0:
        ax.axvline(peak.freq_hz, color="0.4", ls=":", lw=0.8)
ax.set_xlabel("frequency (Hz)")
ax.set_ylabel("tip PSD (arcsec^2 / Hz)")
ax.set_title("Keck n0088 tip, test half (dotted: PFC's fitted peaks)")
ax.legend(fontsize=8)

# %%
# Residual versus time
# --------------------
# The per-frame residual (tip and tilt together) of the test half, smoothed over 100
# frames.

fig, ax = plt.subplots(figsize=(8, 3.4), constrained_layout=True)
kernel = np.ones(100) / 100
for name in ("on-sky", "integrator", "pfc", "eof"):
    rms = outcome.result.rms_nm[name]
    rms = np.where(np.isfinite(rms), rms, np.nanmean(rms))
    time_s = np.arange(rms.size) * test.dt
    smooth = np.convolve(rms, kernel, mode="valid")
    ax.plot(
        time_s[: smooth.size],
        smooth,
        lw=0.9,
        color=COLORS[name],
        label=f"{name}: {outcome.result[name].mean_nm:.4f}",
    )
ax.set_xlabel("time in the test half (s)")
ax.set_ylabel(f"residual ({data.unit})")
ax.legend(fontsize=8, title="mean over the test half")
plt.show()
