"""Per-mode state-space models and their steady-state Kalman gains (lqgfourier.statespace).

Expected values come from closed forms (the scalar Riccati equation, the noise-free
prediction error), from an independent solver (python-control's ``dlqe`` in real form
against ``scipy.linalg.solve_discrete_are`` on the complex matrices), or from the model
definitions themselves evaluated independently (transfer functions at a point).
"""

from __future__ import annotations

import control
import numpy as np
import pytest

import lqgfourier as lf


def _random_layers(
    rng: np.random.Generator, n_layers: int, noise_var: float
) -> lf.kalman.LayerModel:
    radius = np.concatenate([[0.999], rng.uniform(0.9, 0.999, n_layers - 1)])
    phase = np.concatenate([[0.0], rng.uniform(-0.3, 0.3, n_layers - 1)])
    return lf.kalman.layer_model(
        radius * np.exp(1j * phase),
        rng.uniform(0.2, 3.0, n_layers),
        noise_var=noise_var,
        dt=5e-4,
    )


# -- real form ------------------------------------------------------------------------------
def test_real_form_of_a_rotation() -> None:
    r, w = 0.9, 0.3
    expected = [[r * np.cos(w), -r * np.sin(w)], [r * np.sin(w), r * np.cos(w)]]
    np.testing.assert_allclose(lf.core.real_form(r * np.exp(1j * w)), expected, rtol=0, atol=1e-15)


def test_real_form_is_a_homomorphism() -> None:
    rng = np.random.default_rng(0)
    a = rng.normal(size=(3, 4)) + 1j * rng.normal(size=(3, 4))
    x = rng.normal(size=4) + 1j * rng.normal(size=4)
    np.testing.assert_allclose(
        lf.core.real_form(a) @ lf.core.real_vector(x),
        lf.core.real_vector(a @ x),
        rtol=0,
        atol=1e-12,
    )
    np.testing.assert_array_equal(lf.core.complex_form(lf.core.real_form(a)), a)


def test_complex_form_rejects_odd_shapes() -> None:
    with pytest.raises(ValueError, match="even sides"):
        lf.core.complex_form(np.zeros((3, 2)))


# -- layer models ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("alpha", "sigma2", "match"),
    [
        ([], [], "empty"),
        ([0.9, 0.8], [1.0], "one entry per alpha"),
        ([1.0], [1.0], r"\|alpha\| must be < 1"),
        ([0.9], [-1.0], "sigma2 must be"),
        ([0.9], [0.0], "not all zero"),
    ],
)
def test_layer_model_rejects_bad_input(alpha: list, sigma2: list, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        lf.kalman.layer_model(alpha, sigma2, dt=1e-3)


def test_layer_model_rejects_negative_noise() -> None:
    with pytest.raises(ValueError, match="noise_var"):
        lf.kalman.layer_model([0.9], [1.0], noise_var=-1.0, dt=1e-3)


def test_layer_model_psd_integrates_to_the_variance() -> None:
    # Closed form: an AR(1) term has variance s2 / (1 - |a|^2); the density is per Hz.
    model = lf.kalman.layer_model([0.95 * np.exp(0.4j)], [2.0], dt=1e-3)
    freqs = np.fft.fftfreq(200_000, d=1e-3)
    variance = model.psd(freqs).mean() / model.dt
    assert variance == pytest.approx(2.0 / (1 - 0.95**2), rel=1e-9)


def test_reduced_model_matrices() -> None:
    alpha = np.array([0.999, 0.99 * np.exp(0.2j)])
    m = lf.kalman.reduced_model(lf.kalman.layer_model(alpha, [1.0, 2.0], dt=1e-3), lag=3)
    np.testing.assert_array_equal(m.A, np.diag(alpha))
    np.testing.assert_array_equal(m.C, [[1.0, 1.0]])
    np.testing.assert_array_equal(m.H, [alpha**3])
    np.testing.assert_array_equal(m.Q, np.diag([1.0, 2.0]))


def test_reduced_model_rejects_bad_lag() -> None:
    with pytest.raises(ValueError, match="lag"):
        lf.kalman.reduced_model(lf.kalman.layer_model([0.9], [1.0], dt=1e-3), lag=0)


def test_study_model_has_l_plus_five_states() -> None:
    # The study's (L + 6) counts L wind layers plus the DC layer: 2 AR terms -> 7 states.
    m = lf.kalman.study_model(lf.kalman.layer_model([0.999, 0.9j], [1.0, 1.0], dt=5e-4))
    assert m.n_states == 7
    assert m.lag == 2
    np.testing.assert_array_equal(m.C, [[0, 0, 0, 0, 1, -1, 0]])
    np.testing.assert_array_equal(m.H, [[0, 0, 1, 0, 0, 0, 0]])


@pytest.mark.parametrize("formulation", ["reduced", "study"])
def test_to_control_matches_the_complex_model(formulation: str) -> None:
    # The real-form StateSpace evaluated at a point equals C (zI - A)^-1 [B G] of the
    # complex matrices: python-control keeps the imaginary parts through the real form.
    layers = _random_layers(np.random.default_rng(1), 3, 0.1)
    m = (
        lf.kalman.reduced_model(layers)
        if formulation == "reduced"
        else lf.kalman.study_model(layers)
    )
    sys = m.to_control()
    assert isinstance(sys, control.StateSpace)
    assert sys.dt == pytest.approx(5e-4)
    z = np.exp(0.7j)
    inputs = np.hstack([m.noise_input.astype(complex), m.G])
    outputs = np.vstack([m.C, m.H])
    complex_tf = outputs @ np.linalg.solve(z * np.eye(m.n_states) - m.A, inputs)
    real_tf = np.asarray(sys(z))
    # Re-input (even columns) and Re-output (even rows) give the complex entry.
    np.testing.assert_allclose(
        real_tf[0::2, 0::2] + 1j * real_tf[1::2, 0::2], complex_tf, rtol=1e-10, atol=1e-12
    )


# -- DARE gains -----------------------------------------------------------------------------
def _riccati(a: np.ndarray, c: np.ndarray, q: np.ndarray, r: float, p: np.ndarray) -> np.ndarray:
    s = (c @ p @ c.conj().T).real.item() + r
    return a @ p @ a.conj().T - a @ p @ c.conj().T @ c @ p @ a.conj().T / s + q


@pytest.mark.parametrize("noise_var", [0.0, 0.5])
@pytest.mark.parametrize("n_layers", [1, 2, 4])
def test_scipy_and_control_solvers_agree(n_layers: int, noise_var: float) -> None:
    m = lf.kalman.reduced_model(
        _random_layers(np.random.default_rng(n_layers), n_layers, noise_var)
    )
    g_scipy = lf.kalman.steady_state_gain(m.A, m.C, m.Q, m.R, method="scipy")
    g_control = lf.kalman.steady_state_gain(m.A, m.C, m.Q, m.R, method="control")
    scale = np.abs(g_scipy.prior_cov).max()
    np.testing.assert_allclose(g_control.prior_cov, g_scipy.prior_cov, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(g_control.gain, g_scipy.gain, rtol=0, atol=1e-9)
    residual = _riccati(m.A, m.C, m.Q, m.R, g_scipy.prior_cov) - g_scipy.prior_cov
    assert np.abs(residual).max() < 1e-10 * scale


def test_dlqe_predictor_gain_is_a_times_filter_gain() -> None:
    # python-control returns the predictor gain L = A K of its real-form model.
    m = lf.kalman.reduced_model(_random_layers(np.random.default_rng(5), 3, 0.2))
    gain = lf.kalman.steady_state_gain(m.A, m.C, m.Q, m.R)
    l_real, _, _ = control.dlqe(
        lf.core.real_form(m.A),
        np.eye(2 * m.n_states),
        lf.core.real_form(m.C),
        lf.core.real_form(m.Q) / 2,
        lf.core.real_form(np.array([[m.R]])) / 2,
    )
    np.testing.assert_allclose(l_real, lf.core.real_form(m.A @ gain.gain), rtol=0, atol=1e-10)


@pytest.mark.parametrize("noise_var", [0.0, 0.3, 4.0])
def test_scalar_dare_closed_form(noise_var: float) -> None:
    # L = 1: P^2 + P (R (1 - |a|^2) - q) - q R = 0, the positive root.
    a, q, r = 0.97 * np.exp(0.5j), 1.7, noise_var
    b = r * (1 - abs(a) ** 2) - q
    p_expected = (-b + np.sqrt(b**2 + 4 * q * r)) / 2
    g = lf.kalman.steady_state_gain(np.array([[a]]), np.array([[1.0]]), np.array([[q]]), r)
    assert g.prior_cov[0, 0].real == pytest.approx(p_expected, rel=1e-12)
    assert g.gain[0, 0] == pytest.approx(p_expected / (p_expected + r), rel=1e-12)


def test_prediction_error_closed_form_without_noise() -> None:
    # R = 0, one AR(1) term: x(t|t) = x(t), so the lag-2 error is w(t+1) + a w(t).
    a, q = 0.95 * np.exp(0.3j), 2.0
    m = lf.kalman.reduced_model(lf.kalman.layer_model([a], [q], dt=1e-3), lag=2)
    gain = lf.kalman.model_gain(m)
    assert lf.kalman.prediction_error_var(m, gain) == pytest.approx(
        q * (1 + abs(a) ** 2), rel=1e-12
    )


def test_study_and_reduced_prediction_errors_agree() -> None:
    layers = _random_layers(np.random.default_rng(7), 3, 0.4)
    reduced = lf.kalman.reduced_model(layers, lag=2)
    study = lf.kalman.study_model(layers)
    e_reduced = lf.kalman.prediction_error_var(reduced, lf.kalman.model_gain(reduced))
    e_study = lf.kalman.prediction_error_var(study, lf.kalman.model_gain(study))
    assert e_study == pytest.approx(e_reduced, rel=1e-8)


def test_steady_state_gain_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="A must be"):
        lf.kalman.steady_state_gain(np.eye(2), np.ones((1, 3)), np.eye(2), 0.0)
    with pytest.raises(ValueError, match="R must be"):
        lf.kalman.steady_state_gain(np.eye(1) * 0.5, np.ones((1, 1)), np.eye(1), -1.0)
    with pytest.raises(ValueError, match="method"):
        lf.kalman.steady_state_gain(np.eye(1) * 0.5, np.ones((1, 1)), np.eye(1), 0.0, method="x")
    with pytest.raises(ValueError, match="no noise"):
        lf.kalman.steady_state_gain(np.eye(1) * 0.5, np.ones((1, 1)), np.zeros((1, 1)), 0.0)


# -- batched gains --------------------------------------------------------------------------
@pytest.mark.parametrize("noise_var", [0.0, 0.7])
def test_batched_gains_match_scipy_per_mode(noise_var: float) -> None:
    rng = np.random.default_rng(11)
    n_modes, width = 60, 5
    alpha = np.zeros((n_modes, width), dtype=complex)
    sigma2 = np.zeros((n_modes, width))
    counts = rng.integers(1, width + 1, n_modes)
    for m, count in enumerate(counts):
        layers = _random_layers(rng, int(count), noise_var)
        alpha[m, :count] = layers.alpha
        # Modes of very different power (as low and high spatial frequencies are).
        sigma2[m, :count] = layers.sigma2 * 10.0 ** rng.uniform(-2, 6)
    batch = lf.kalman.steady_state_gains(alpha, sigma2, noise_var)
    assert batch.n_fallback == 0
    for m, count in enumerate(counts):
        one = lf.kalman.steady_state_gain(
            np.diag(alpha[m, :count]), np.ones((1, count)), np.diag(sigma2[m, :count]), noise_var
        )
        np.testing.assert_allclose(batch.gain[m, :count], one.gain.ravel(), rtol=0, atol=1e-10)
        np.testing.assert_array_equal(batch.gain[m, count:], 0.0)
        scale = np.abs(one.prior_cov).max()
        np.testing.assert_allclose(
            batch.prior_cov[m, :count, :count], one.prior_cov, rtol=0, atol=1e-9 * scale
        )
    assert batch.residual.max() < 1e-10


def test_batched_gains_with_poles_next_to_the_unit_circle() -> None:
    # PFC's layer-only terms: |alpha| = 1 - 1e-5, no measurement noise, P ~ 1e5 sigma2.
    # Modes stop one by one, on their step or their Riccati residual; the gains must
    # still be scipy's (solve_discrete_are, per mode).
    rng = np.random.default_rng(12)
    n_modes, width = 12, 4
    freqs = rng.uniform(-0.05, 0.05, (n_modes, width))  # cycles per frame, near DC
    alpha = (1 - 1e-5) * np.exp(2j * np.pi * freqs)
    sigma2 = rng.uniform(0.1, 1.0, (n_modes, width)) * 1e-3
    alpha[::2, 2:] = 0.0  # half the modes: two terms only, far from the circle
    sigma2[::2, 2:] = 0.0
    alpha[::2, :2] *= 0.9
    batch = lf.kalman.steady_state_gains(alpha, sigma2, 0.0)
    assert batch.n_fallback == 0 and batch.residual.max() < 1e-10
    # Measured: 10 steps.
    assert batch.n_iter < 20
    for m in range(n_modes):
        count = 2 if m % 2 == 0 else width
        one = lf.kalman.steady_state_gain(
            np.diag(alpha[m, :count]), np.ones((1, count)), np.diag(sigma2[m, :count]), 0.0
        )
        np.testing.assert_allclose(batch.gain[m, :count], one.gain.ravel(), rtol=0, atol=1e-8)


def test_batched_gains_reject_bad_input() -> None:
    with pytest.raises(ValueError, match="one shape"):
        lf.kalman.steady_state_gains(np.zeros((2, 2)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"\|alpha\| must be < 1"):
        lf.kalman.steady_state_gains(np.ones((1, 1)), np.ones((1, 1)))
    with pytest.raises(ValueError, match="at least one layer"):
        lf.kalman.steady_state_gains(np.zeros((1, 2)), np.zeros((1, 2)))
    with pytest.raises(ValueError, match="noise_var"):
        lf.kalman.steady_state_gains(np.full((1, 1), 0.5), np.ones((1, 1)), -1.0)
