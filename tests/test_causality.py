"""Causality of every predictor: predictions for frames < t0 + lag ignore frames >= t0.

docs/conventions.rst: ``predict(data)[t]`` uses frames ``<= t - lag`` only. Perturbing the
frames from ``t0`` on must leave every prediction for frames ``< t0 + lag`` unchanged (bit
for bit), and must change some later prediction (otherwise the test could not fail for a
predictor that ignores its input).

Every predictor joins by adding a factory to ``PREDICTOR_FACTORIES``: a callable
``(lag) -> unfitted predictor``. Each is checked on Screens and on Modes.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

import lqgfourier as lf

# Refits every 64 frames of a 128-frame window, each rebuilt and adopted (detect=0,
# margin=None), so that handovers happen both before and after the perturbed frame.
_EVERY_REFIT = lf.pfc.Adaptation(
    window=128,
    period=64,
    warmup=32,
    score_frames=32,
    tau_max=16,
    n_modes=100,
    detect=0.0,
    margin=None,
)

PREDICTOR_FACTORIES: dict[str, Callable[[int], lf.Predictor]] = {
    "integrator": lambda lag: lf.Integrator(lag=lag),
    "leaky": lambda lag: lf.LeakyIntegrator(gain=0.3, leak=0.01, lag=lag),
    "pfc": lambda lag: lf.PFC(lag=lag, nperseg=1024, progress=False),
    "pfc-adaptive": lambda lag: lf.PFC(lag=lag, nperseg=1024, progress=False, adapt=_EVERY_REFIT),
    # A short window and dwell, so that the supervisor switches within the test frames.
    "supervised": lambda lag: lf.Supervised(
        lf.PFC(lag=lag, nperseg=1024, progress=False), lag=lag, window=20, min_dwell=10
    ),
    "supervised-adaptive": lambda lag: lf.Supervised(
        "pfc",
        lag=lag,
        window=20,
        min_dwell=10,
        start="predictor",
        predictor_options={"nperseg": 1024, "progress": False, "adapt": _EVERY_REFIT},
    ),
    "eof": lambda lag: lf.EOF(lag=lag, n_history=3),
    # radius 0 (each pixel / mode from its own history) is the local form valid on both
    # Screens and Modes; tests/test_eof.py checks the causality of radius 2 on screens.
    "eof-local": lambda lag: lf.EOF(lag=lag, n_history=3, local_radius=0),
    "eof-local-shared": lambda lag: lf.EOF(
        lag=lag, n_history=3, local_radius=0, local_shared=True
    ),
    # Refits every 128 (global) or 64 frames, before and after the perturbed frame: the
    # global one re-selects alpha at each (the default), the local one keeps the static
    # alpha. A fixed static alpha spares the static selection, which "eof" covers.
    "eof-adaptive": lambda lag: lf.EOF(
        lag=lag, n_history=3, alpha=1e-3, alpha_scale="relative", adapt={"period": 128}
    ),
    "eof-local-adaptive": lambda lag: lf.EOF(
        lag=lag, n_history=3, local_radius=0, adapt={"period": 64}
    ),
    # Every third sample, each refit's filter used 16 frames after it (as in background).
    "eof-local-adaptive-strided": lambda lag: lf.EOF(
        lag=lag,
        n_history=3,
        local_radius=0,
        adapt={"period": 64, "stride": 3, "delay": 16, "background": True},
    ),
}

N_FRAMES = 2200  # long enough for PFC's Welch windows (nperseg 1024) in training


def _screens(seed: int) -> lf.Screens:
    rng = np.random.default_rng(seed)
    n = 16
    # A frozen-flow screen (one pixel per frame along x) plus white noise: predictable but
    # not trivial, and every predictor can be fitted on it.
    base = rng.normal(size=(n, n + N_FRAMES))
    base = np.fft.ifft2(np.fft.fft2(base) * np.exp(-0.05 * np.arange(n + N_FRAMES) ** 0.5)).real
    frames = np.stack([base[:, t : t + n] for t in range(N_FRAMES)])[:, :, ::-1]
    frames = frames + 0.01 * rng.normal(size=frames.shape)
    pupil = lf.circular_mask(n, 2.0, grid_diameter_m=2.0)
    return lf.Screens(frames * 100.0, dt=5e-4, diameter=2.0, pupil=pupil)


def _modes(seed: int) -> lf.Modes:
    rng = np.random.default_rng(seed)
    t = np.arange(N_FRAMES)
    signal = np.stack([np.sin(2 * np.pi * 0.013 * t), np.cos(2 * np.pi * 0.031 * t + 0.3)], axis=1)
    return lf.Modes(signal + 0.05 * rng.normal(size=(N_FRAMES, 2)), dt=1e-3)


@pytest.mark.parametrize("kind", ["screens", "modes"])
@pytest.mark.parametrize("lag", [1, 2, 3])
@pytest.mark.parametrize("name", sorted(PREDICTOR_FACTORIES))
def test_predictions_ignore_future_frames(name: str, lag: int, kind: str) -> None:
    data = _screens(1) if kind == "screens" else _modes(1)
    test = (_screens(2) if kind == "screens" else _modes(2))[:400]
    predictor = PREDICTOR_FACTORIES[name](lag).fit(data)
    before = predictor.predict(test)

    t0 = 250
    rng = np.random.default_rng(3)
    perturbed = np.array(test.array, dtype=float, copy=True)
    perturbed[t0:] += 50.0 * rng.normal(size=perturbed[t0:].shape)
    after = predictor.predict(test.with_array(perturbed))

    np.testing.assert_array_equal(after[: t0 + lag], before[: t0 + lag])
    changed = ~np.isclose(after[t0 + lag :], before[t0 + lag :], equal_nan=True)
    assert changed.any(), "predictions never depend on the perturbed frames"
