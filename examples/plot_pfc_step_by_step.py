"""
PFC step by step: AR(1) layers, state-space model, DARE gain, replay
====================================================================

Predictive Fourier control treats every spatial Fourier mode on its own. This example
follows one mode through the pipeline of :class:`lqgfourier.PFC`: the AR(1) model of its
wind layers, the state-space formulations (the reduced open-loop one and the reference
study's closed-loop one), the steady-state Kalman gain from the discrete algebraic Riccati
equation (DARE), the filter's transfer function, and a short replay against the
quasi-integrator. Finally :class:`lqgfourier.PFC` does all of it for every mode of
simulated frozen-flow screens, with the pupil-edge handling of :mod:`lqgfourier.transforms.edge`.
"""

import matplotlib.pyplot as plt
import numpy as np
import scipy.signal

import lqgfourier as lf
from lqgfourier import kalman

dt = 5e-4  # 2 kHz frames, as in the study

# %%
# One mode, two AR(1) terms
# -------------------------
# A quasi-static DC term (``a0 = 0.999``) and one frozen-flow layer whose peak sits at
# 40 Hz: ``alpha = |a| exp(2 pi i nu dt)``. The mode's coefficient is their sum, measured
# with white noise.

layers = lf.kalman.layer_model(
    [0.999, 0.995 * np.exp(2j * np.pi * 40.0 * dt)], [0.02, 1.0], noise_var=0.05, dt=dt
)
rng = np.random.default_rng(0)
n = 8000
terms = [
    scipy.signal.lfilter(
        [1.0], [1.0, -a], np.sqrt(s2 / 2) * (rng.normal(size=n) + 1j * rng.normal(size=n))
    )
    for a, s2 in zip(layers.alpha, layers.sigma2, strict=True)
]
truth = terms[0] + terms[1]
measured = truth + np.sqrt(layers.noise_var / 2) * (rng.normal(size=n) + 1j * rng.normal(size=n))

# %%
# Two formulations of the same model
# ----------------------------------
# The reduced model keeps the AR(1) terms as the state (``A = diag(alpha)``,
# ``C = (1, 1)``) and predicts ``C A^lag x(t|t)``. The study's formulation adds the
# phases ``phi(t+1), phi(t), phi(t-1)`` and the DM commands ``d(t-1), d(t-2)`` to the
# state (``L + 5`` states) and reads the closed-loop residual. python-control sees both
# in real form (it drops imaginary parts): each complex entry becomes a 2 x 2 block.

reduced = lf.kalman.reduced_model(layers, lag=2)
study = lf.kalman.study_model(layers)
print("reduced states:", reduced.n_states, " study states:", study.n_states)
sys_real = reduced.to_control()
print(
    f"real-form StateSpace: {sys_real.nstates} states, {sys_real.ninputs} inputs, "
    f"{sys_real.noutputs} outputs, dt = {sys_real.dt} s"
)

# %%
# Steady-state Kalman gain from the DARE
# --------------------------------------
# ``scipy.linalg.solve_discrete_are`` works on the complex matrices; ``control.dlqe``
# solves the same equation in real form. They agree, and the theoretical lag-2 error
# follows from the Riccati solution.

gain = lf.kalman.steady_state_gain(reduced.A, reduced.C, reduced.Q, reduced.R)
gain_control = lf.kalman.steady_state_gain(
    reduced.A, reduced.C, reduced.Q, reduced.R, method="control"
)
print("K (scipy)  :", np.round(gain.gain.ravel(), 4))
print("K (control):", np.round(gain_control.gain.ravel(), 4))
expected = lf.kalman.prediction_error_var(reduced, gain)
print(f"theoretical lag-2 error variance: {expected:.4f}")

# %%
# Replay: the batched filter against the quasi-integrator
# -------------------------------------------------------
# :class:`lqgfourier.kalman.FilterBank <lqgfourier.kalman.bank.FilterBank>` runs the
# steady-state filter of many modes at once (here one); its prediction after frame ``t`` is
# the estimate of frame ``t + 2``.

bank = kalman.filter_bank([layers], lag=2)
prediction = bank.run(measured[:, None])[:, 0]
error_pfc = truth[1002:] - prediction[1000:-2]
error_int = truth[1002:] - measured[1000:-2]
print(f"empirical lag-2 error variance: {np.mean(np.abs(error_pfc) ** 2):.4f}")
print(f"quasi-integrator error variance: {np.mean(np.abs(error_int) ** 2):.4f}")

freqs = np.linspace(-1 / (2 * dt), 1 / (2 * dt), 2001)
w = 2 * np.pi * freqs * dt
f = (np.eye(2) - gain.gain @ np.ones((1, 2))) @ reduced.A
h = np.array(
    [(reduced.H @ np.linalg.solve(np.eye(2) - f * np.exp(-1j * ww), gain.gain))[0, 0] for ww in w]
)
rejection = 1 - np.exp(-2j * w) * h

fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
axes[0].semilogy(freqs, layers.psd(freqs), label="model PSD")
axes[0].semilogy(freqs, np.abs(rejection) ** 2 * layers.psd(freqs), label="PFC residual")
axes[0].semilogy(
    freqs, np.abs(1 - np.exp(-2j * w)) ** 2 * layers.psd(freqs), label="integrator residual"
)
axes[0].set_xlim(-200, 200)
axes[0].set_xlabel("frequency (Hz)")
axes[0].set_ylabel("density per Hz")
axes[0].legend()
t = np.arange(300) * dt * 1e3
axes[1].plot(t, truth[1002:1302].real, label="truth", lw=1)
axes[1].plot(t, prediction[1000:1300].real, label="PFC, lag 2", lw=1)
axes[1].set_xlabel("time (ms)")
axes[1].set_ylabel("Re c")
axes[1].legend()

# %%
# All modes of simulated screens
# ------------------------------
# :class:`lqgfourier.PFC` repeats this for every Fourier mode of the screens (one per
# conjugate pair), after embedding the pupil in a 2x padded grid with a harmonic
# extension outside it (``edge="harmonic"``), identifies the wind layer from all modes'
# peaks and replays causally.

screens = lf.atmosphere.simulate("single-14", n_frames=4000, seed=1, progress=False)
train, test = screens.split(3000)
pfc = lf.PFC(lag=2, nperseg=512, progress=False).fit(train)
print(pfc.fit_summary_)
print("layer:", pfc.layers_[0])
result = lf.replay(
    {"integrator": lf.Integrator(lag=2).fit(train), "pfc": pfc},
    test,
    eval_mask=test.inner_mask(7.0),
)
print(result.table())

fig, ax = plt.subplots(figsize=(7, 3), constrained_layout=True)
for name in ("integrator", "pfc"):
    ax.plot(np.arange(test.n_frames) * dt, result.rms_nm[name], lw=0.8, label=name)
ax.set_xlabel("time (s)")
ax.set_ylabel("residual RMS, inner 7 m (nm)")
ax.legend()
plt.show()
