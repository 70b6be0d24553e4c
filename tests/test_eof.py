"""The EOF predictor: exact cases, consistency between its forms, bad inputs.

Expected values come from closed forms (the AR(2) recursion and its two-step predictor,
an integer-pixel frozen-flow shift, the Fourier phase of a shift), from independent numpy
computations (the filter applied by an explicit loop), or from seeded simulations with
tolerances sized to their sample.
"""

from __future__ import annotations

import numpy as np
import pytest

import lqgfourier as lf

# -- data ----------------------------------------------------------------------------------


def oscillators(n_frames: int, omegas=(0.3, 0.71), phases=(0.2, 1.0)) -> np.ndarray:
    """Undamped noiseless AR(2) series ``x(t) = 2 cos(w) x(t-1) - x(t-2)``, one per column."""
    t = np.arange(n_frames)[:, None]
    return np.cos(np.asarray(omegas) * t + np.asarray(phases))


def shifted_screens(n: int, n_frames: int, seed: int, pupil=None) -> lf.Screens:
    """Frozen flow moving +1 pixel along x per frame: ``phi[t, y, x] = phi[t-1, y, x-1]``."""
    rng = np.random.default_rng(seed)
    strip = rng.normal(size=(n, n + n_frames))
    frames = np.stack([strip[:, n_frames - t : n_frames - t + n] for t in range(n_frames)])
    return lf.Screens(100.0 * frames, dt=5e-4, diameter=float(n), pupil=pupil)


def ar2_noisy(n_frames: int, seed: int, a1: float = 1.8, a2: float = -0.9) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = np.zeros(n_frames + 200)
    e = rng.normal(size=n_frames + 200)
    for t in range(2, len(x)):
        x[t] = a1 * x[t - 1] + a2 * x[t - 2] + e[t]
    return x[200:, None]


# -- exact cases ---------------------------------------------------------------------------


@pytest.mark.parametrize("lag", [1, 2])
def test_noiseless_ar2_modes_are_predicted_exactly(lag):
    x = oscillators(600)
    data = lf.Modes(x, dt=1e-3)
    eof = lf.EOF(lag=lag, n_history=2, alpha=0.0).fit(data[:300])
    a1 = 2 * np.cos([0.3, 0.71])
    # x(t+1) = a1 x(t) - x(t-1);  x(t+2) = (a1^2 - 1) x(t) - a1 x(t-1)
    taps = np.stack([a1, -np.ones(2)]) if lag == 1 else np.stack([a1**2 - 1, -a1])
    blocks = eof.fir_coefficients()  # (j, out, in)
    for j in range(2):
        np.testing.assert_allclose(blocks[j], np.diag(taps[j]), atol=1e-8)
    pred = eof.predict(data[300:])
    assert np.isnan(pred[: lag + 1]).all()
    np.testing.assert_allclose(pred[lag + 1 :], x[300 + lag + 1 :], atol=1e-8)


def test_integer_shift_is_learnt_exactly_by_a_local_eof_away_from_the_edge():
    n = 16
    pupil = lf.circular_mask(n, 16.0, grid_diameter_m=16.0)
    data = shifted_screens(n, 1400, seed=0, pupil=pupil)
    train, test = data.split(1000)
    eof = lf.EOF(lag=2, n_history=1, alpha=1e-10, alpha_scale="relative", local_radius=2)
    pred = eof.fit(train).predict(test)
    # Pixels whose source two columns to the left lies in the pupil: exactly predictable.
    y, x = np.nonzero(pupil)
    ok = np.zeros_like(pupil)
    ok[y, x] = (x >= 2) & pupil[y, np.maximum(x - 2, 0)]
    err = np.abs(pred[2:] - test.phase[2:])[:, ok]
    assert err.max() < 1e-6 * np.abs(test.phase).max()
    # The learnt filter of such a pixel is a single unit tap on its neighbour (0, -2).
    q = int(np.flatnonzero(ok[pupil])[0])
    taps = eof.coef_[q, 0]
    np.testing.assert_allclose(taps, np.eye(25)[10], atol=1e-6)  # offset (dy, dx) = (0, -2)


def test_float32_screens_fit_like_float64_screens():
    # The normal equations are accumulated in float64 whatever the storage dtype.
    data = shifted_screens(8, 300, seed=1)
    f32 = lf.EOF(lag=1, n_history=2, alpha=1e-3).fit(
        data.with_array(data.phase.astype(np.float32))
    )
    f64 = lf.EOF(lag=1, n_history=2, alpha=1e-3).fit(
        data.with_array(data.phase.astype(np.float32).astype(np.float64))
    )
    np.testing.assert_allclose(f32.coef_, f64.coef_, rtol=1e-9, atol=1e-12)


def test_noisy_ar2_prediction_error_matches_theory():
    # Optimal two-step predictor of a unit-innovation AR(2): error variance 1 + a1^2.
    # 20 000 test samples: the MSE estimate has a relative std of ~1.4 %.
    x = ar2_noisy(40_000, seed=3)
    data = lf.Modes(x, dt=1e-3)
    train, test = data.split(20_000)
    eof = lf.EOF(lag=2, n_history=2).fit(train)
    err = (test.values - eof.predict(test))[3:, 0]
    assert np.mean(err**2) == pytest.approx(1 + 1.8**2, rel=0.05)


# -- consistency between forms ------------------------------------------------------------


def test_local_eof_covering_the_pupil_equals_the_global_eof():
    data = shifted_screens(4, 300, seed=2)
    data = data.with_array(data.phase + np.random.default_rng(5).normal(size=data.phase.shape))
    glob = lf.EOF(lag=2, n_history=2, alpha=10.0).fit(data)
    local = lf.EOF(lag=2, n_history=2, alpha=10.0, local_radius=3).fit(data)
    np.testing.assert_allclose(local.fir_coefficients(), glob.fir_coefficients(), atol=1e-9)
    test = data[:120]
    np.testing.assert_allclose(local.predict(test), glob.predict(test), atol=1e-7, equal_nan=True)


@pytest.mark.parametrize("local_radius", [None, 1])
def test_predict_equals_the_filter_applied_by_an_explicit_loop(local_radius):
    n = 8
    pupil = lf.circular_mask(n, 7.0, grid_diameter_m=8.0)
    rng = np.random.default_rng(4)
    data = lf.Screens(rng.normal(size=(300, n, n)), dt=1e-3, diameter=8.0, pupil=pupil)
    eof = lf.EOF(lag=2, n_history=3, alpha=5.0, local_radius=local_radius, chunk=17)
    eof.fit(data)
    test = data[:80]
    pred = eof.predict(test)
    blocks = eof.fir_coefficients()
    x = test.phase[:, pupil]
    for t in range(80):
        if t < 4:
            assert np.isnan(pred[t]).all()
            continue
        expected = sum(blocks[j] @ x[t - 2 - j] for j in range(3))
        np.testing.assert_allclose(pred[t][pupil], expected, rtol=1e-10, atol=1e-10)
        assert (pred[t][~pupil] == 0).all()


@pytest.mark.parametrize("local_radius", [None, 2])
def test_step_reproduces_predict_and_reset_restarts(local_radius):
    n = 8
    data = shifted_screens(n, 200, seed=6, pupil=lf.circular_mask(n, 8.0, grid_diameter_m=8.0))
    eof = lf.EOF(lag=2, n_history=3, alpha=1.0, local_radius=local_radius).fit(data)
    test = data[100:160]
    pred = eof.predict(test)
    for _ in range(2):  # a second pass after reset() must repeat the first
        eof.reset()
        outs = [eof.step(frame) for frame in test.phase[:-2]]
        assert np.isnan(outs[0]).all() and np.isnan(outs[1]).all()
        for t in range(2, len(outs)):
            np.testing.assert_allclose(outs[t], pred[t + 2], rtol=1e-10, atol=1e-9)


@pytest.mark.filterwarnings("error")  # 6 x 25 diagonals: scipy's COO conversion warns
@pytest.mark.parametrize("n_history", [1, 3, 6])
def test_grid_filter_applies_the_local_filter_to_whole_frames(n_history):
    # step() applies the local filter as diagonals on the full grid: on an annulus (rows
    # of unequal length, an inner edge) it must equal the pupil-pixel CSR filter.
    from lqgfourier.eof import grid_filter, neighbor_indices
    from lqgfourier.eof.filter import compile_filter

    n = 13
    pupil = lf.circular_mask(n, 8.0, grid_diameter_m=8.0) & ~lf.circular_mask(
        n, 3.0, grid_diameter_m=8.0
    )
    neighbors = neighbor_indices(pupil, 2)
    rng = np.random.default_rng(21)
    coef = rng.normal(size=(int(pupil.sum()), n_history, neighbors.shape[1]))
    frames = rng.normal(size=(n_history, n, n))
    expected = compile_filter(coef, neighbors, n_history, np.float64) @ np.concatenate(
        [f[pupil] for f in frames]
    )
    got = grid_filter(coef, neighbors, n_history, pupil, np.float64) @ frames.reshape(-1)
    np.testing.assert_allclose(got.reshape(n, n)[pupil], expected, rtol=1e-12, atol=1e-12)
    assert (got.reshape(n, n)[~pupil] == 0).all()


def test_memmap_screens_fit_like_in_memory_screens(tmp_path):
    data = shifted_screens(8, 500, seed=7)
    path = tmp_path / "phase.npy"
    np.save(path, data.phase.astype(np.float32))
    disk = lf.Screens(np.load(path, mmap_mode="r"), dt=5e-4, diameter=8.0)
    memory = lf.Screens(np.load(path), dt=5e-4, diameter=8.0)
    # Same chunks, same arithmetic: the memmap is only read differently.
    a = lf.EOF(lag=2, n_history=2, alpha=1.0, chunk=64).fit(disk)
    b = lf.EOF(lag=2, n_history=2, alpha=1.0, chunk=64).fit(memory)
    np.testing.assert_allclose(a.coef_, b.coef_, rtol=1e-12, atol=1e-15)


def test_float32_predict_is_close_to_float64():
    data = shifted_screens(8, 300, seed=8)
    f64 = lf.EOF(lag=2, alpha=1.0).fit(data)
    f32 = lf.EOF(lag=2, alpha=1.0, dtype=np.float32).fit(data)
    scale = np.abs(data.phase).max()
    np.testing.assert_allclose(
        f32.predict(data[:50]), f64.predict(data[:50]), atol=1e-4 * scale, equal_nan=True
    )


def test_relative_alpha_is_a_fraction_of_the_mean_eigenvalue():
    x = ar2_noisy(2000, seed=9)
    eof = lf.EOF(lag=2, n_history=4, alpha=0.01, alpha_scale="relative").fit(lf.Modes(x, dt=1))
    ts = range(3, 2000 - 2)
    d = np.stack([x[t - np.arange(4), 0] for t in ts], axis=1)
    assert eof.alpha_ == pytest.approx(0.01 * np.trace(d @ d.T) / 4, rel=1e-10)


# -- cvxpy ---------------------------------------------------------------------------------


def test_cvxpy_solver_matches_cholesky_and_refits_reuse_the_problem():
    data = lf.Modes(np.hstack([ar2_noisy(3000, seed=10), ar2_noisy(3000, seed=11)]), dt=1e-3)
    eof = lf.EOF(lag=2, n_history=6, alpha=50.0, solver="cvxpy").fit(data)
    closed = lf.EOF(lag=2, n_history=6, alpha=50.0).fit(data)
    assert np.linalg.norm(eof.coef_ - closed.coef_) <= 1e-6 * np.linalg.norm(closed.coef_)
    problem = eof._cvxpy
    eof.alpha = 5000.0
    eof.fit(data)
    closed = lf.EOF(lag=2, n_history=6, alpha=5000.0).fit(data)
    assert np.linalg.norm(eof.coef_ - closed.coef_) <= 1e-6 * np.linalg.norm(closed.coef_)
    assert eof._cvxpy is problem and problem.n_compiles == 1


def test_local_cvxpy_matches_local_cholesky():
    data = shifted_screens(5, 200, seed=12)
    noisy = data.with_array(data.phase + np.random.default_rng(1).normal(size=data.phase.shape))
    a = lf.EOF(lag=1, n_history=2, alpha=100.0, local_radius=1, solver="cvxpy").fit(noisy)
    b = lf.EOF(lag=1, n_history=2, alpha=100.0, local_radius=1).fit(noisy)
    assert np.linalg.norm(a.coef_ - b.coef_) <= 1e-6 * np.linalg.norm(b.coef_)


def test_cvxpy_l1_gives_a_sparser_filter():
    data = lf.Modes(np.hstack([ar2_noisy(3000, seed=13), ar2_noisy(3000, seed=14)]), dt=1e-3)
    dense = lf.EOF(lag=2, n_history=6, alpha=1.0, solver="cvxpy").fit(data)
    sparse = lf.EOF(
        lag=2, n_history=6, solver="cvxpy", alpha=1e-6, l1=0.05, alpha_scale="relative"
    )
    sparse.fit(data)
    assert (np.abs(sparse.coef_) < 1e-6).sum() > (np.abs(dense.coef_) < 1e-6).sum()


# -- frequency domain ----------------------------------------------------------------------


def test_modes_transfer_function_is_the_exact_fir():
    eof = lf.EOF(lag=1, n_history=2, alpha=0.0).fit(lf.Modes(oscillators(400), dt=1e-3))
    tf = eof.transfer_function(1)
    a1 = 2 * np.cos(0.71)
    z = np.exp(2j * np.pi * 50.0 * 1e-3)
    assert complex(tf(z)) == pytest.approx(a1 - 1 / z, abs=1e-7)  # H = a1 - z^-1
    f = np.array([0.0, 50.0, 200.0])
    expected = a1 - np.exp(-2j * np.pi * f * 1e-3)
    np.testing.assert_allclose(eof.frequency_response(f, mode=1), expected, atol=1e-7)
    matrix = eof.frequency_response_matrix(f)
    np.testing.assert_allclose(matrix[:, 1, 1], expected, atol=1e-7)
    np.testing.assert_allclose(matrix[:, 0, 1], 0.0, atol=1e-7)
    mimo = eof.transfer_function_matrix()
    np.testing.assert_allclose(mimo(z)[1, 1], a1 - 1 / z, atol=1e-7)


def test_screens_transfer_function_is_the_fourier_phase_of_the_shift():
    # A two-pixel shift along +x multiplies mode (k, l) by exp(-2 pi i 2 k / n) (numpy's
    # FFT sign). The two edge columns cannot be predicted, so the projection differs from
    # it by at most ~2/n times their filter gain.
    n = 32
    data = shifted_screens(n, 900, seed=15)
    eof = lf.EOF(lag=2, n_history=1, alpha=1e-10, alpha_scale="relative", local_radius=2)
    eof.fit(data)
    for k, l in [(1, 0), (3, 2), (-5, 1)]:
        expected = np.exp(-2j * np.pi * 2 * k / n)
        h = eof.frequency_response(np.array([0.0]), mode=(k, l))[0]
        edge_gain = np.abs(eof.coef_.reshape(n, n, -1)[:, :2]).sum(axis=-1).max()
        assert abs(h - expected) <= 2.0 * (1 + edge_gain) / n
        assert abs(np.angle(h / expected)) < 0.1
        # The 2x2 real form carries the same complex response.
        m = eof.transfer_function((k, l))(1.0)
        assert m[0, 0] + 1j * m[1, 0] == pytest.approx(h, abs=1e-12)
        assert m[0, 1] == pytest.approx(-m[1, 0]) and m[1, 1] == pytest.approx(m[0, 0])
    tf0 = eof.transfer_function((0, 0))
    assert tf0.ninputs == 1 and tf0.noutputs == 1  # self-conjugate mode: real, SISO


@pytest.mark.parametrize("local_radius", [None, 1])
def test_fourier_projection_matches_dense_formula(local_radius):
    n = 8
    pupil = lf.circular_mask(n, 7.0, grid_diameter_m=8.0)
    data = lf.Screens(
        np.random.default_rng(16).normal(size=(200, n, n)), dt=1e-3, diameter=8.0, pupil=pupil
    )
    eof = lf.EOF(lag=1, n_history=2, alpha=1.0, local_radius=local_radius).fit(data)
    y, x = np.nonzero(pupil)
    e = np.exp(2j * np.pi * (2 * x + 3 * y) / n)
    blocks = eof.fir_coefficients()
    expected = [np.vdot(e, blocks[j] @ e) / np.vdot(e, e) for j in range(2)]
    np.testing.assert_allclose(eof.mode_coefficients((2, 3)), expected, rtol=1e-12)


# -- bad inputs ------------------------------------------------------------------------------


def test_bad_hyperparameters_raise_clear_errors():
    data = lf.Modes(oscillators(100), dt=1e-3)
    cases = [
        ({"lag": 0}, "lag must be >= 1"),
        ({"n_history": 0}, "n_history must be >= 1"),
        ({"alpha": -1.0}, "alpha must be >= 0"),
        ({"alpha_scale": "mean"}, "alpha_scale must be"),
        ({"solver": "lstsq"}, "solver must be"),
        ({"l1": 0.1}, "need solver='cvxpy'"),
        ({"dtype": np.int32}, "dtype must be"),
        ({"local_radius": 2}, "local_radius=2 needs Screens"),
        ({"local_radius": -1}, "local_radius must be >= 0"),
    ]
    for kwargs, message in cases:
        with pytest.raises(ValueError, match=message):
            lf.EOF(**kwargs).fit(data)


def test_too_few_frames_raise():
    with pytest.raises(ValueError, match="alpha=0 needs at least as many training samples"):
        lf.EOF(lag=2, n_history=10, alpha=0.0).fit(lf.Modes(oscillators(25), dt=1e-3))
    with pytest.raises(ValueError, match="need at least 5 frames"):
        lf.EOF(lag=2, n_history=3, alpha=1.0).fit(lf.Modes(oscillators(4), dt=1e-3))
    # The hold-out needs a sample on each side of its split.
    with pytest.raises(ValueError, match=r"needs at least 2 \(lag \+ n_history\) = 10"):
        lf.EOF(lag=2, n_history=3).fit(lf.Modes(oscillators(9), dt=1e-3))
    lf.EOF(lag=2, n_history=3).fit(lf.Modes(oscillators(10), dt=1e-3))
    # With alpha > 0 fewer samples than features is a valid ridge regression.
    lf.EOF(lag=2, n_history=10, alpha=1.0).fit(lf.Modes(oscillators(25), dt=1e-3))


def test_singular_system_names_alpha_and_leaves_the_predictor_unfitted():
    x = oscillators(200)[:, :1]
    duplicated = lf.Modes(np.hstack([x, x]), dt=1e-3)  # collinear features
    eof = lf.EOF(lag=1, n_history=2, alpha=0.0)
    with pytest.raises(ValueError, match=r"singular or not positive definite.*increase alpha"):
        eof.fit(duplicated)
    with pytest.raises(lf.NotFittedError):
        eof.predict(duplicated)


def test_nan_frames_raise():
    values = oscillators(50)
    values[10, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        lf.Modes(values, dt=1e-3)
    eof = lf.EOF(lag=1, n_history=2).fit(lf.Modes(oscillators(50), dt=1e-3))
    with pytest.raises(ValueError, match="NaN"):
        eof.step(np.array([np.nan, 0.0]))


def test_unfitted_and_mismatched_use_raise():
    with pytest.raises(lf.NotFittedError):
        lf.EOF().predict(lf.Modes(oscillators(10), dt=1e-3))
    eof = lf.EOF(lag=1, n_history=2).fit(lf.Modes(oscillators(50), dt=1e-3))
    with pytest.raises(ValueError, match="fitted on"):
        eof.predict(lf.Modes(oscillators(50)[:, :1], dt=1e-3))


def test_cvxpy_refuses_the_full_size_problem():
    n = 48
    data = lf.Screens(np.zeros((10, n, n)), dt=5e-4, diameter=8.0)
    with pytest.raises(ValueError, match="unknowns"):
        lf.EOF(alpha=1.0, solver="cvxpy").fit(data)


# -- causality of the local form (the shared test covers global and radius 0) ------------


def test_local_eof_is_causal():
    data = shifted_screens(10, 400, seed=17)
    eof = lf.EOF(lag=2, n_history=3, local_radius=2).fit(data)
    test = data[:120]
    before = eof.predict(test)
    perturbed = test.phase.copy()
    perturbed[60:] += 50.0
    after = eof.predict(test.with_array(perturbed))
    np.testing.assert_array_equal(after[:62], before[:62])
    assert not np.allclose(after[62:], before[62:])


# -- training-size study -------------------------------------------------------------------


def test_training_curve_reaches_the_ar2_optimum_and_reports_failures():
    x = ar2_noisy(30_000, seed=18)
    data = lf.Modes(x, dt=1e-3)
    train, test = data.split(10_000)
    curve = lf.eof_training_curve(
        train,
        test,
        n_train=[12, 10_000],
        predictors={"eof": lf.EOF(lag=2, n_history=2), "exact": lf.EOF(n_history=12, alpha=0)},
    )
    # The replay averages |residual| over frames (one mode): sqrt(2/pi) sigma for Gaussian
    # errors. Optimal two-step error variance 1 + a1^2; the quasi-integrator's from the
    # AR(2) autocovariance, E|x(t+2) - x(t)|^2 = 2 (g0 - g2). 20 000 test frames: ~1 %
    # sampling error for the EOF, ~2.5 % for the slowly decorrelating integrator error.
    a1, a2 = 1.8, -0.9
    g0 = (1 - a2) / ((1 + a2) * ((1 - a2) ** 2 - a1**2))
    g1 = a1 * g0 / (1 - a2)
    g2 = a1 * g1 + a2 * g0
    mean_abs = np.sqrt(2 / np.pi)
    assert curve.rms_nm["eof"][1] == pytest.approx(mean_abs * np.sqrt(1 + a1**2), rel=0.03)
    assert curve.baseline_nm["eof"][1] == pytest.approx(
        mean_abs * np.sqrt(2 * (g0 - g2)), rel=0.08
    )
    assert np.isnan(curve.rms_nm["exact"][0]) and "exact@12" in curve.errors
    table = curve.table()
    assert table.count("\n") == 3 and "failed" in table
