"""
How much DM gain error can each predictor take
==============================================

A predictor computes its command from the pseudo-open-loop signal, which it reconstructs
assuming a perfect deformable mirror (DM gain 1). If the real DM responds with a gain
``g``, the loop is ``L(z) = g z^-lag K(z)`` with ``K = H / (1 - z^-lag H)`` and its gain
margins say how far ``g`` may stray before the loop goes unstable. This example computes
those margins for the quasi-integrator, a classic AO integrator (gain 0.4), PFC and EOF on
one Fourier mode of the 14 m/s single-layer atmosphere, and checks them against closed-loop
replays over a range of DM gains.

One mode keeps every predictor exactly single-input single-output, so the margins are
exact: the mode's masked Fourier coefficient (the study's mode (-19, -15), whose wind peak
sits at 30 Hz) is extracted as :class:`~lqgfourier.Modes` and each predictor is fitted
on it.
"""

import matplotlib.pyplot as plt
import numpy as np

import lqgfourier as lf
from lqgfourier import plotting

screens = lf.atmosphere.simulate("single-14", n_frames=12_000, seed=1, progress=False)
coefficient = lf.transforms.fourier_modes(screens, [(-19, -15)])
train, test = coefficient[:10_000], coefficient[10_000:]

predictors = {
    "integrator": lf.Integrator(lag=2),
    "leaky (g=0.4)": lf.LeakyIntegrator(gain=0.4, lag=2),
    "PFC": lf.PFC(lag=2, progress=False),
    "EOF": lf.EOF(lag=2, n_history=3, alpha=1.0, alpha_scale="relative"),
}
for p in predictors.values():
    p.fit(train)

# %%
# Margins from the frequency domain. ``gain_margin_upper`` is the factor by which the DM
# gain may grow, ``gain_margin_lower`` the factor below which the loop fails (0: never);
# the delay margin is the extra latency, in frames, that brings the loop to the stability
# limit.

margins = {name: lf.stability_margins(p, mode=0) for name, p in predictors.items()}
for name, m in margins.items():
    print(
        f"{name:14s} DM gain in ({m.gain_margin_lower:.3f}, {m.gain_margin_upper:.3f}), "
        f"phase margin {m.phase_margin_deg:5.1f} deg, modulus margin {m.modulus_margin:.3f}, "
        f"delay margin {m.delay_margin_frames:.2f} frames"
    )

# %%
# Nyquist plots of the nominal loops: the gain margin is where the curve crosses the
# negative real axis (the square), ``-1 / gain margin``.

fig, axes = plt.subplots(1, 4, figsize=(15, 4), constrained_layout=True)
for ax, (name, p) in zip(axes, predictors.items(), strict=True):
    plotting.plot_nyquist(lf.closed_loop(p, mode=0), margins=margins[name], limit=2.5, ax=ax)
    ax.set_title(name)

# %%
# Closed-loop replays: the residual RMS against the DM gain. A replay whose residual grows
# beyond a thousand times the input is stopped and counted as diverged (its RMS is
# infinite; crosses at the top). The dotted lines are the predicted stability limits.

gains = np.linspace(0.1, 3.0, 30)
rms = {
    name: np.array(
        [
            lf.replay_closed_loop(p, test, dm_gain=g, name=name, progress=False)[name].mean_nm
            for g in gains
        ]
    )
    for name, p in predictors.items()
}
top = 2 * max(np.max(r[np.isfinite(r)]) for r in rms.values())
fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
for i, (name, r) in enumerate(rms.items()):
    finite = np.isfinite(r)
    ax.semilogy(gains[finite], r[finite], "o-", color=f"C{i}", label=name)
    ax.plot(gains[~finite], np.full((~finite).sum(), top * 1.2**i), "x", color=f"C{i}")
    ax.axvline(margins[name].gain_margin_upper, color=f"C{i}", ls=":")
    first = gains[~finite].min() if (~finite).any() else float("nan")
    print(
        f"{name:14s} predicted limit {margins[name].gain_margin_upper:.3f}; "
        f"first diverged replay at g = {first:.2f}"
    )
ax.set_xlabel("DM gain g")
ax.set_ylabel("residual RMS of the mode's coefficient (nm)")
ax.legend()
plt.show()
