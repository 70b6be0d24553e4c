"""Batched steady-state Kalman prediction (lqgfourier.kalman) against its references.

References: :class:`filterpy.kalman.KalmanFilter` run mode by mode in real form, the
study's (L + 5)-state closed-loop formulation with DM commands, and the theoretical
steady-state prediction error from the Riccati solution (a seeded Monte Carlo check).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

import lqgfourier as lf
from lqgfourier import kalman


def _models(seed: int) -> list[lf.kalman.LayerModel]:
    rng = np.random.default_rng(seed)
    out = []
    for i, n_layers in enumerate([1, 2, 3, 4, 2, 3]):
        radius = np.concatenate([[0.999], rng.uniform(0.95, 0.999, n_layers - 1)])
        freq = np.concatenate([[0.0], rng.uniform(-0.1, 0.1, n_layers - 1)])
        out.append(
            lf.kalman.layer_model(
                radius * np.exp(2j * np.pi * freq),
                rng.uniform(0.5, 2.0, n_layers),
                noise_var=[0.0, 0.3][i % 2],
                dt=5e-4,
            )
        )
    return out


def _series(seed: int, n_frames: int, n_modes: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n_frames, n_modes)) + 1j * rng.normal(size=(n_frames, n_modes))


@pytest.mark.parametrize("lag", [1, 2, 3])
def test_fast_path_matches_filterpy(lag: int) -> None:
    models = _models(0)
    y = np.cumsum(_series(1, 1200, len(models)), axis=0) * 0.05  # slow, DC-like drift
    bank = kalman.filter_bank(models, lag=lag)
    fast = bank.run(y)
    for m, model in enumerate(models):
        reference = kalman.filterpy_predict(lf.kalman.reduced_model(model, lag=lag), y[:, m])
        scale = np.abs(reference).max()
        np.testing.assert_allclose(fast[:, m], reference, rtol=0, atol=1e-8 * scale)


def test_step_equals_run() -> None:
    models = _models(2)
    y = _series(3, 300, len(models))
    bank = kalman.filter_bank(models, lag=2)
    state = bank.initial_state()
    stepped = np.array([bank.step(state, y[t]) for t in range(y.shape[0])])
    np.testing.assert_allclose(stepped, bank.run(y), rtol=0, atol=1e-10)


def test_run_continues_across_calls() -> None:
    models = _models(4)
    y = _series(5, 500, len(models))
    bank = kalman.filter_bank(models, lag=2)
    whole = bank.run(y)
    state = bank.initial_state()
    parts = [bank.run(y[:123], state), bank.run(y[123:400], state), bank.run(y[400:], state)]
    np.testing.assert_allclose(np.vstack(parts), whole, rtol=0, atol=1e-10)
    run = bank.start()
    chunks = [run.advance(y[i : i + 37]) for i in range(0, 500, 37)]
    np.testing.assert_allclose(np.vstack(chunks), whole, rtol=0, atol=1e-10)


@pytest.mark.parametrize("dtype", [np.complex64, np.complex128])
def test_single_frames_equal_blocks_exactly(dtype: type) -> None:
    # advance() has a separate path for one frame (step's hot loop); it must take the
    # block path's operations in the same order, so the two agree to the last bit, and
    # leave the same state behind.
    models = _models(10)
    y = _series(11, 200, len(models))
    scale = np.linspace(0.5, 2.0, len(models))
    bank = kalman.filter_bank(models, lag=2)
    one, block = bank.start(scale=scale, dtype=dtype), bank.start(scale=scale, dtype=dtype)
    stepped = np.vstack([one.advance(y[t : t + 1]) for t in range(y.shape[0])])
    np.testing.assert_array_equal(stepped, block.advance(y))
    np.testing.assert_array_equal(one.state(), block.state())


def test_scale_is_folded_into_the_filter() -> None:
    models = _models(6)
    y = _series(7, 200, len(models))
    scale = np.linspace(0.5, 3.0, len(models))
    bank = kalman.filter_bank(models, lag=2)
    np.testing.assert_allclose(bank.run(y, scale=scale), bank.run(y * scale), rtol=1e-12)


def test_single_precision_is_close() -> None:
    models = _models(8)
    y = _series(9, 2000, len(models))
    bank = kalman.filter_bank(models, lag=2)
    double = bank.run(y)
    single = bank.run(y, dtype=np.complex64)
    assert single.dtype == np.complex64
    np.testing.assert_allclose(single, double, rtol=0, atol=1e-4 * np.abs(double).max())


def test_repeated_layers_match_filterpy() -> None:
    # Two layers with one alpha: their difference is unobservable (a zero output weight in
    # the modal form); the predictions are still exact.
    model = lf.kalman.layer_model([0.99, 0.99, 0.9], [1.0, 1.0, 0.5], noise_var=0.1, dt=1e-3)
    y = _series(10, 400, 1)
    reference = kalman.filterpy_predict(lf.kalman.reduced_model(model, lag=2), y[:, 0])
    bank = kalman.filter_bank([model], lag=2)
    np.testing.assert_allclose(bank.run(y)[:, 0], reference, rtol=0, atol=1e-8)
    state = bank.initial_state()
    parts = [bank.run(y[:150], state), bank.run(y[150:], state)]
    np.testing.assert_allclose(np.vstack(parts)[:, 0], reference, rtol=0, atol=1e-8)


def test_direct_update_path_matches_filterpy(monkeypatch: pytest.MonkeyPatch) -> None:
    # Modes whose eigenvectors are ill-conditioned run the direct update; force every mode
    # onto that path by lowering the condition threshold.
    monkeypatch.setattr(lf.kalman.bank, "_MAX_CONDITION", 0.0)
    models = _models(16)
    bank = kalman.filter_bank(models, lag=2)
    assert bank.n_direct == len(models)
    y = _series(17, 400, len(models))
    state = bank.initial_state()
    fast = np.vstack([bank.run(y[:150], state), bank.run(y[150:], state)])
    for m, model in enumerate(models):
        reference = kalman.filterpy_predict(lf.kalman.reduced_model(model, lag=2), y[:, m])
        np.testing.assert_allclose(fast[:, m], reference, rtol=0, atol=1e-8)


@pytest.mark.parametrize("method", ["scipy", "control"])
def test_study_formulation_matches_reduced(method: str) -> None:
    # The study's closed-loop state with known DM commands d: the sensor reads
    # y(t) = phi(t-1) - d(t-1); feeding d back in gives the open-loop lag-2 predictions.
    rng = np.random.default_rng(12)
    for model in _models(13)[1:4]:
        phi = np.cumsum(rng.normal(size=600) + 1j * rng.normal(size=600)) * 0.1
        commands = rng.normal(size=600) + 1j * rng.normal(size=600)
        measured = np.zeros(600, dtype=complex)
        measured[1:] = phi[:-1] - commands[:-1]
        study = kalman.run_model(
            lf.kalman.study_model(model), measured, commands=commands, method=method
        )
        reduced = kalman.run_model(lf.kalman.reduced_model(model, lag=2), phi, method=method)
        # Step t of the study model has measured phi(t-1): it is step t-1 of the reduced.
        np.testing.assert_allclose(study[1:], reduced[:-1], rtol=0, atol=1e-8)


def test_run_model_matches_the_bank() -> None:
    models = _models(14)
    y = _series(15, 300, len(models))
    fast = kalman.filter_bank(models, lag=2).run(y)
    for m, model in enumerate(models):
        slow = kalman.run_model(lf.kalman.reduced_model(model, lag=2), y[:, m])
        np.testing.assert_allclose(fast[:, m], slow, rtol=0, atol=1e-10)


def test_empirical_prediction_error_matches_riccati() -> None:
    # One complex AR(1) mode, a = 0.98 exp(2 pi i 0.02), s2 = 1, white measurement noise
    # r = 0.5: the lag-2 prediction error of the steady-state filter has the variance
    # H P_post H^H + C Q C^H (1 + |a|^2) from the Riccati solution. The squared error of a
    # complex Gaussian has relative standard deviation 1 per sample; its correlation over
    # ~2 frames makes the effective sample ~N/3, so N = 300 000 gives a standard error of
    # ~0.3 %, and the 3 % tolerance is ~10 standard errors.
    a, s2, r, lag = 0.98 * np.exp(2j * np.pi * 0.02), 1.0, 0.5, 2
    n = 300_000
    rng = np.random.default_rng(2024)
    w = np.sqrt(s2 / 2) * (rng.normal(size=n) + 1j * rng.normal(size=n))
    x = scipy.signal.lfilter([1.0], [1.0, -a], w)
    y = x + np.sqrt(r / 2) * (rng.normal(size=n) + 1j * rng.normal(size=n))
    model = lf.kalman.layer_model([a], [s2], noise_var=r, dt=1e-3)
    reduced = lf.kalman.reduced_model(model, lag=lag)
    expected = lf.kalman.prediction_error_var(reduced, lf.kalman.model_gain(reduced))
    pred = kalman.filter_bank([model], lag=lag).run(y[:, None])[:, 0]
    error = x[1000 + lag :] - pred[1000:-lag]  # past the filter's start-up transient
    assert np.mean(np.abs(error) ** 2) == pytest.approx(expected, rel=0.03)


def test_bank_rejects_bad_input() -> None:
    bank = kalman.filter_bank(_models(0)[:2], lag=2)
    with pytest.raises(ValueError, match=r"y must be \(T, 2\)"):
        bank.run(np.zeros((5, 3)))
    with pytest.raises(ValueError, match="dtype"):
        bank.run(np.zeros((5, 2)), dtype=np.float64)
    with pytest.raises(ValueError, match="scale"):
        bank.run(np.zeros((5, 2)), scale=np.ones(3))
    with pytest.raises(ValueError, match="models is empty"):
        kalman.filter_bank([], lag=2)
    with pytest.raises(ValueError, match="one shape"):
        kalman.bank_from_gains(np.zeros((2, 2)), np.zeros((2, 1)), lag=2)
    with pytest.raises(ValueError, match="reduced model"):
        kalman.filterpy_predict(lf.kalman.study_model(_models(0)[1]), np.zeros(3))
