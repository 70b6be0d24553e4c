"""The EOF regression core: streamed normal equations, Cholesky and cvxpy solvers.

References are computed independently: the explicit history matrix ``D`` built with
numpy (never built by the code under test), ``numpy.linalg.solve``/``lstsq``, and closed
forms (soft thresholding for the L1 penalty, clipping for the gain bound).
"""

from __future__ import annotations

import numpy as np
import pytest

import lqgfourier as lf


def explicit_history(x: np.ndarray, lag: int, n_history: int) -> tuple[np.ndarray, np.ndarray]:
    """``D`` (features x samples) and ``P`` (targets x samples), built naively."""
    ts = range(n_history - 1, len(x) - lag)
    d = np.stack([np.concatenate([x[t - j] for j in range(n_history)]) for t in ts], axis=1)
    p = np.stack([x[t + lag] for t in ts], axis=1)
    return d, p


@pytest.mark.parametrize(("lag", "n_history", "chunk"), [(1, 1, 5), (2, 3, 7), (3, 2, 1000)])
def test_normal_equations_match_explicit_history_matrix(lag, n_history, chunk):
    x = np.random.default_rng(0).normal(size=(83, 4))
    ne = lf.eof.history_normal_equations(x, lag=lag, n_history=n_history, chunk=chunk)
    d, p = explicit_history(x, lag, n_history)
    assert ne.n_samples == d.shape[1] == 83 - lag - n_history + 1
    np.testing.assert_allclose(ne.gram, d @ d.T, rtol=1e-12, atol=1e-11)
    np.testing.assert_allclose(ne.cross, p @ d.T, rtol=1e-12, atol=1e-11)


def test_normal_equations_complex_use_conjugate_transpose():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(60, 3)) + 1j * rng.normal(size=(60, 3))
    ne = lf.eof.history_normal_equations(x, lag=2, n_history=2, chunk=9)
    d, p = explicit_history(x, 2, 2)
    np.testing.assert_allclose(ne.gram, d @ d.conj().T, rtol=1e-12, atol=1e-11)
    np.testing.assert_allclose(ne.cross, p @ d.conj().T, rtol=1e-12, atol=1e-11)


def test_mask_selects_pixels_and_memmap_gives_the_same_result(tmp_path):
    rng = np.random.default_rng(2)
    frames = rng.normal(size=(70, 5, 5)).astype(np.float32)
    mask = np.zeros((5, 5), bool)
    mask[1:4, 0:3] = True
    path = tmp_path / "frames.npy"
    np.save(path, frames)
    on_disk = np.load(path, mmap_mode="r")
    ne = lf.eof.history_normal_equations(on_disk, lag=2, n_history=3, mask=mask, chunk=16)
    d, p = explicit_history(frames[:, mask].astype(np.float64), 2, 3)
    np.testing.assert_allclose(ne.gram, d @ d.T, rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(ne.cross, p @ d.T, rtol=1e-12, atol=1e-10)


def test_lagged_products_match_direct_sums():
    x = np.random.default_rng(3).normal(size=(40, 3))
    out = lf.eof.lagged_products(x, [0, 2, 5], chunk=6)
    for i, d in enumerate([0, 2, 5]):
        expected = sum(np.outer(x[s], x[s - d]) for s in range(d, 40))
        np.testing.assert_allclose(out[i], expected, rtol=1e-12, atol=1e-12)


def test_neighbor_indices_square_patch_and_pupil_edge():
    mask = np.ones((4, 4), bool)
    mask[0, 0] = False
    nb = lf.eof.neighbor_indices(mask, 1)
    assert nb.shape == (15, 9)
    index = -np.ones((4, 4), int)
    index[mask] = np.arange(15)
    q = index[2, 1]  # pixel (y=2, x=1): all 9 neighbours inside
    assert nb[q].tolist() == index[1:4, 0:3].ravel().tolist()
    q = index[1, 1]  # its (-1, -1) neighbour is the removed pixel (0, 0)
    assert nb[q, 0] == -1 and nb[q, 4] == q


def test_local_normal_equations_match_explicit_per_pixel_regression():
    rng = np.random.default_rng(4)
    frames = rng.normal(size=(50, 4, 4))
    mask = np.ones((4, 4), bool)
    mask[3, 3] = False
    nb = lf.eof.neighbor_indices(mask, 1)
    ne = lf.eof.local_normal_equations(frames, nb, lag=2, n_history=2, mask=mask, chunk=8)
    x = frames[:, mask]
    for q in (0, 5, 14):
        idx = nb[q]
        feats = np.where(idx >= 0, x[:, np.maximum(idx, 0)], 0.0)  # (T, a), zero if missing
        d, _ = explicit_history(feats, 2, 2)
        target = x[3:, q]  # t + lag for t = n_history - 1 .. T - 1 - lag
        np.testing.assert_allclose(ne.gram[q], d @ d.T, rtol=1e-12, atol=1e-11)
        np.testing.assert_allclose(ne.cross[q], d @ target, rtol=1e-12, atol=1e-11)


def test_tiled_local_normal_equations_equal_the_untiled_ones():
    # Tiles only restrict which products are formed; the per-pixel systems are the same.
    rng = np.random.default_rng(11)
    mask = np.ones((20, 20), bool)
    mask[:3, :4] = False
    frames = rng.normal(size=(90, 20, 20))
    nb = lf.eof.neighbor_indices(mask, 2)
    rows, cols = np.nonzero(mask)
    tiles = (rows // 7) * 3 + cols // 7  # nine 7x7 tiles (some partial)
    kwargs = {"lag": 2, "n_history": 3, "mask": mask, "chunk": 32}
    tiled = lf.eof.local_normal_equations(frames, nb, tiles=tiles, **kwargs)
    full = lf.eof.local_normal_equations(frames, nb, **kwargs)
    np.testing.assert_allclose(tiled.gram, full.gram, rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(tiled.cross, full.cross, rtol=1e-12, atol=1e-10)


def test_grouped_lagged_products_are_blocks_of_the_full_ones():
    x = np.random.default_rng(12).normal(size=(50, 6))
    groups = [np.array([0, 3, 5]), np.array([1, 2])]
    out = lf.eof.grouped_lagged_products(x, [0, 3], groups, chunk=7)
    for i, d in enumerate([0, 3]):
        full = sum(np.outer(x[s], x[s - d]) for s in range(d, 50))
        for k, g in enumerate(groups):
            np.testing.assert_allclose(out[i, k, : len(g), : len(g)], full[np.ix_(g, g)])


def test_solve_ridge_matches_numpy_and_relative_alpha_uses_mean_eigenvalue():
    rng = np.random.default_rng(5)
    d = rng.normal(size=(6, 100))
    p = rng.normal(size=(2, 100))
    g, b = d @ d.T, p @ d.T
    coef, alpha_abs = lf.eof.solve_ridge(g, b, alpha=3.0)
    np.testing.assert_allclose(coef, np.linalg.solve(g + 3.0 * np.eye(6), b.T).T, rtol=1e-12)
    assert alpha_abs == 3.0
    coef, alpha_abs = lf.eof.solve_ridge(g, b, alpha=0.1, alpha_scale="relative")
    mean_eig = np.linalg.eigvalsh(g).mean()
    assert alpha_abs == pytest.approx(0.1 * mean_eig, rel=1e-12)
    expected = np.linalg.solve(g + alpha_abs * np.eye(6), b.T).T
    np.testing.assert_allclose(coef, expected, rtol=1e-12)


def test_ridge_equals_augmented_least_squares():
    # Ridge regression is least squares on [D^T; sqrt(alpha) I]: an independent route.
    rng = np.random.default_rng(6)
    d = rng.normal(size=(5, 80))
    p = rng.normal(size=(3, 80))
    alpha = 7.0
    a = np.vstack([d.T, np.sqrt(alpha) * np.eye(5)])
    rhs = np.vstack([p.T, np.zeros((5, 3))])
    expected = np.linalg.lstsq(a, rhs, rcond=None)[0].T
    coef, _ = lf.eof.solve_ridge(d @ d.T, p @ d.T, alpha=alpha)
    np.testing.assert_allclose(coef, expected, rtol=1e-10)


def test_batched_solve_matches_per_system_solves_and_zeroes_missing_features():
    rng = np.random.default_rng(7)
    d = rng.normal(size=(4, 5, 30))
    valid = np.ones((4, 5), bool)
    valid[1, 3] = False
    d[1, 3] = 0.0  # a missing neighbour contributes nothing
    g = np.einsum("pkt,plt->pkl", d, d)
    b = rng.normal(size=(4, 5)) * valid
    coef, _ = lf.eof.solve_ridge_batched(g, b, alpha=0.5, valid=valid)
    for q in range(4):
        keep = valid[q]
        expected = np.linalg.solve(g[q][np.ix_(keep, keep)] + 0.5 * np.eye(keep.sum()), b[q, keep])
        np.testing.assert_allclose(coef[q, keep], expected, rtol=1e-12)
    assert coef[1, 3] == 0.0


def test_singular_and_non_finite_systems_raise_naming_alpha():
    g = np.ones((2, 2))  # rank 1
    with pytest.raises(ValueError, match="alpha=0"):
        lf.eof.solve_ridge(g, np.ones((1, 2)), alpha=0.0)
    bad = np.eye(2)
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match=r"NaN or infinity.*alpha"):
        lf.eof.solve_ridge(bad, np.ones((1, 2)), alpha=1.0)
    with pytest.raises(ValueError, match="alpha=0 needs at least as many"):
        lf.eof.solve_ridge(np.eye(3), np.ones((1, 3)), alpha=0.0, n_samples=2)
    with pytest.raises(ValueError, match=r"pixel 1.*alpha"):
        lf.eof.solve_ridge_batched(np.stack([np.eye(2), g]), np.ones((2, 2)), alpha=0.0)


def test_nan_frames_and_short_series_raise():
    x = np.ones((20, 2))
    x[7, 1] = np.nan
    with pytest.raises(ValueError, match="NaN or infinite values \\(first at frame 7\\)"):
        lf.eof.history_normal_equations(x, lag=1, n_history=2)
    with pytest.raises(ValueError, match="at least 5 frames"):
        lf.eof.history_normal_equations(np.ones((4, 2)), lag=2, n_history=3)
    with pytest.raises(ValueError, match="lag must be >= 1"):
        lf.eof.history_normal_equations(np.ones((10, 2)), lag=0, n_history=1)


def _two_layer_frozen_flow(n: int, n_frames: int, seed: int) -> np.ndarray:
    """Two periodic frozen-flow layers moving by sub-pixel steps, stored as float32 (nm)."""
    rng = np.random.default_rng(seed)
    k = np.fft.fftfreq(n)
    kx, ky = np.meshgrid(k, k)
    amp = (1e-3 + kx**2 + ky**2) ** (-11 / 12) * np.exp(-(kx**2 + ky**2) / 0.12**2)
    amp[0, 0] = 0.0
    t = np.arange(n_frames)[:, None, None]
    out = np.zeros((n_frames, n, n))
    for vx, vy in ((0.3, 0.1), (-0.15, 0.25)):  # pixels per frame
        c = np.fft.fft2(rng.normal(size=(n, n))) * amp
        out += np.fft.ifft2(c[None] * np.exp(-2j * np.pi * (kx * vx + ky * vy) * t)).real
    return (out * 100.0 / out.std()).astype(np.float32)


def test_precision_trap_float32_products_fail_where_float64_succeeds():
    # The trap: nearly collinear frames. From float32 frames, normal equations
    # accumulated in float64 give a ~1e-3 nm local EOF (measured 0.0012 nm over the
    # interior, signal 100 nm); formed in float32 they are not even positive definite
    # at this regularisation (float32 rounding, ~1e-7 relative, dwarfs alpha = 1e-10).
    n = 24
    frames = _two_layer_frozen_flow(n, 4000, seed=1)
    mask = np.ones((n, n), bool)
    nb = lf.eof.neighbor_indices(mask, 2)
    kwargs = {"lag": 2, "n_history": 3, "mask": mask}
    ne = lf.eof.local_normal_equations(frames[:3000], nb, **kwargs)
    coef, _ = lf.eof.solve_ridge_batched(
        ne.gram, ne.cross, alpha=1e-10, alpha_scale="relative", valid=ne.valid
    )
    x = frames[3000:].reshape(1000, -1).astype(np.float64)
    idx = np.maximum(nb, 0)
    c = coef.reshape(-1, 3, nb.shape[1]) * (nb >= 0)[:, None, :]
    pred = sum(np.einsum("tqa,qa->tq", x[2 - j : 998 - j][:, idx], c[:, j]) for j in range(3))
    interior = np.zeros((n, n), bool)
    interior[3:-3, 3:-3] = True
    rms = np.sqrt(np.mean((x[4:] - pred)[:, interior.ravel()] ** 2))
    assert rms < 0.01  # nm; the integrator's error here is ~25 nm

    ne32 = lf.eof.local_normal_equations(frames[:3000], nb, dtype=np.float32, **kwargs)
    with pytest.raises(ValueError, match=r"not positive definite.*alpha"):
        lf.eof.solve_ridge_batched(
            ne32.gram, ne32.cross, alpha=1e-10, alpha_scale="relative", valid=ne32.valid
        )


# -- cvxpy -------------------------------------------------------------------------------
def _small_problem(seed: int = 8) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = np.zeros((3000, 2))
    for t in range(2, 3000):
        x[t] = [1.7, 1.5] * x[t - 1] - [0.8, 0.7] * x[t - 2] + rng.normal(size=2)
    ne = lf.eof.history_normal_equations(x, lag=2, n_history=5)
    return ne.gram, ne.cross


def test_cvxpy_matches_closed_form_and_reuses_the_compiled_problem():
    g, b = _small_problem()
    problem = lf.eof.CvxpyRidge(2, 10, n_history=5)
    for alpha in (1.0, 300.0):
        closed, _ = lf.eof.solve_ridge(g, b, alpha=alpha)
        got = problem.solve(g, b, alpha=alpha)
        assert np.linalg.norm(got - closed) <= 1e-6 * np.linalg.norm(closed)
    assert problem.n_compiles == 1  # the second alpha only updated the Parameter
    assert problem.problem.is_dpp()


def test_cvxpy_l1_matches_soft_thresholding_on_an_orthogonal_design():
    # Diagonal Gram: the lasso decouples, f_k = sign(b_k) max(|b_k| - l1/2, 0) / (g_k + a).
    g = np.diag([4.0, 9.0, 1.0])
    b = np.array([[3.0, -0.5, 2.0]])
    alpha, l1 = 1.0, 2.0
    problem = lf.eof.CvxpyRidge(1, 3, l1=True)
    got = problem.solve(g, b, alpha=alpha, l1=l1)
    expected = np.sign(b) * np.maximum(np.abs(b) - l1 / 2, 0.0) / (np.diag(g) + alpha)
    np.testing.assert_allclose(got, expected, atol=1e-7)
    assert expected[0, 1] == 0.0


def test_cvxpy_gain_bound_clips_a_one_tap_filter():
    # One feature, one tap: |H| = |f| everywhere, so the bound is a clip of b / (g + a).
    g, b = np.array([[2.0]]), np.array([[3.0]])
    problem = lf.eof.CvxpyRidge(1, 1, max_gain=0.5)
    np.testing.assert_allclose(problem.solve(g, b, alpha=0.0), [[0.5]], rtol=1e-6)
    loose = lf.eof.CvxpyRidge(1, 1, max_gain=10.0)
    np.testing.assert_allclose(loose.solve(g, b, alpha=0.0), [[1.5]], rtol=1e-6)


def test_cvxpy_gain_bound_holds_on_the_frequency_grid():
    g, b = _small_problem()
    free, _ = lf.eof.solve_ridge(g, b, alpha=1.0)
    omega = np.linspace(0, np.pi, 64)
    phase = np.exp(-1j * np.outer(omega, np.arange(5)))

    def max_gain(coef):
        blocks = coef.reshape(2, 5, 2)  # [out, j, in]
        return np.abs(np.einsum("fj,ajb->fab", phase, blocks)).max()

    bound = 0.5 * max_gain(free)
    got = lf.eof.CvxpyRidge(2, 10, n_history=5, max_gain=bound).solve(g, b, alpha=1.0)
    assert max_gain(got) <= bound * (1 + 1e-6)
    assert max_gain(got) >= bound * (1 - 1e-3)  # the bound is active


@pytest.mark.filterwarnings("ignore:Solution may be inaccurate")
def test_cvxpy_status_other_than_optimal_raises():
    # SCS stopped after two iterations reports "optimal_inaccurate": refused, not used.
    g, b = _small_problem()
    problem = lf.eof.CvxpyRidge(2, 10, n_history=5, solver="SCS", solver_options={"max_iters": 2})
    with pytest.raises(ValueError, match="status 'optimal_inaccurate', not optimal"):
        problem.solve(g, b, alpha=1.0)


def test_cvxpy_refuses_complex_data():
    with pytest.raises(ValueError, match="real data only"):
        lf.eof.CvxpyRidge(1, 1).solve(np.eye(1) * (1 + 0j), np.ones((1, 1)) * 1j, alpha=1.0)
