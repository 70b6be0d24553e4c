"""alpha="auto", the increment form and the low-rank filter (issue 12).

References are independent of the code under test: the explicit history matrix ``D``
built with numpy, brute-force refits with ``numpy.linalg.solve`` at each ``alpha``, the
hat matrix formed explicitly, and closed forms.
"""

from __future__ import annotations

import numpy as np
import pytest

import lqgfourier as lf
from lqgfourier.eof import (
    gcv_curves,
    history_normal_equations,
    history_normal_equations_split,
    holdout_curves,
    increment_form,
    local_normal_equations,
    local_normal_equations_split,
    neighbor_indices,
    ridge_spectrum,
    ridge_systems,
)


def explicit_history(x: np.ndarray, lag: int, n_history: int) -> tuple[np.ndarray, np.ndarray]:
    """``D`` (features x samples) and ``P`` (targets x samples), built naively."""
    ts = range(n_history - 1, len(x) - lag)
    d = np.stack([np.concatenate([x[t - j] for j in range(n_history)]) for t in ts], axis=1)
    p = np.stack([x[t + lag] for t in ts], axis=1)
    return d, p


def random_walks(n_frames: int, n_features: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(size=(n_frames, n_features)), axis=0) + rng.normal(
        size=(n_frames, n_features)
    )


def ridge(d: np.ndarray, target: np.ndarray, alpha: float) -> np.ndarray:
    g = d @ d.T
    return np.linalg.solve(g + alpha * np.eye(len(g)), (target @ d.T).T).T


LAG, HIST = 2, 3
ALPHAS = [1e-6, 1e-3, 1e-1, 3.0]


# -- normal equations of a split ---------------------------------------------------------
def test_split_normal_equations_match_the_explicit_blocks():
    x = random_walks(130, 3, seed=0)
    parts = history_normal_equations_split(x, lag=LAG, n_history=HIST, split=90, chunk=7)
    for ne, frames in ((parts.fit, x[:90]), (parts.validation, x[90:]), (parts.full, x)):
        d, p = explicit_history(frames, LAG, HIST)
        assert ne.n_samples == d.shape[1]
        np.testing.assert_allclose(ne.gram, d @ d.T, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(ne.cross, p @ d.T, rtol=1e-12, atol=1e-9)
        assert ne.target_energy == pytest.approx(np.sum(p**2), rel=1e-12)


def test_local_split_normal_equations_match_the_unsplit_ones_on_each_block():
    frames = random_walks(120, 16, seed=1).reshape(120, 4, 4)
    mask = np.ones((4, 4), bool)
    mask[0, 0] = False
    nb = neighbor_indices(mask, 1)
    kwargs = {"lag": LAG, "n_history": 2, "mask": mask, "chunk": 11}
    parts = local_normal_equations_split(frames, nb, split=70, **kwargs)
    for ne, block in ((parts.fit, frames[:70]), (parts.validation, frames[70:])):
        direct = local_normal_equations(block, nb, **kwargs)
        np.testing.assert_allclose(ne.gram, direct.gram, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(ne.cross, direct.cross, rtol=1e-12, atol=1e-9)
        expected = np.sum(block[LAG + 1 :, mask] ** 2, axis=0)
        np.testing.assert_allclose(ne.target_energy, expected, rtol=1e-12)


# -- the criteria against brute-force refits ---------------------------------------------
@pytest.mark.parametrize("form", ["absolute", "increment"])
def test_gcv_equals_brute_force_refits(form):
    x = random_walks(160, 4, seed=2)
    d, p = explicit_history(x, LAG, HIST)
    target = p if form == "absolute" else p - d[:4]
    systems = ridge_systems(history_normal_equations(x, lag=LAG, n_history=HIST))
    if form == "increment":
        systems = increment_form(systems)
    spectrum = ridge_spectrum(systems.gram)
    got = gcv_curves(spectrum, systems, ALPHAS)[0]
    n = d.shape[1]
    scale = np.trace(d @ d.T) / d.shape[0]
    for value, alpha in zip(got, ALPHAS, strict=True):
        g = d @ d.T + alpha * scale * np.eye(d.shape[0])
        hat = d.T @ np.linalg.solve(g, d)  # the smoother matrix, formed explicitly
        rss = np.sum((target - ridge(d, target, alpha * scale) @ d) ** 2)
        assert value == pytest.approx(rss / n / (1 - np.trace(hat) / n) ** 2, rel=1e-9)


def test_holdout_equals_brute_force_refits_and_ranks_truncate_the_eigenbasis():
    x = random_walks(200, 4, seed=3)
    parts = history_normal_equations_split(x, lag=LAG, n_history=HIST, split=140)
    d1, p1 = explicit_history(x[:140], LAG, HIST)
    dv, pv = explicit_history(x[140:], LAG, HIST)
    fit, val = ridge_systems(parts.fit), ridge_systems(parts.validation)
    fits, vals = [fit, increment_form(fit)], [val, increment_form(val)]
    lam, vec = np.linalg.eigh(d1 @ d1.T)  # independent eigenbasis for the truncation
    spectrum = ridge_spectrum(fit.gram.copy())
    curves = holdout_curves(spectrum, fits, vals, ALPHAS)
    ranked = holdout_curves(spectrum, fits, vals, ALPHAS, ranks=[2, 7, 12])
    scale = np.trace(d1 @ d1.T) / 12
    for k, (t_fit, t_val) in enumerate(((p1, pv), (p1 - d1[:4], pv - dv[:4]))):
        for i, alpha in enumerate(ALPHAS):
            f = ridge(d1, t_fit, alpha * scale)
            expected = np.sum((t_val - f @ dv) ** 2) / dv.shape[1]
            assert curves[k][0, i] == pytest.approx(expected, rel=1e-9)
            assert ranked[k][0, i, 2] == pytest.approx(expected, rel=1e-9)  # full rank
            top = vec[:, -7:]  # principal-component regression on the leading 7
            f7 = (t_fit @ d1.T @ top) @ np.diag(1 / (lam[-7:] + alpha * scale)) @ top.T
            expected7 = np.sum((t_val - f7 @ dv) ** 2) / dv.shape[1]
            assert ranked[k][0, i, 1] == pytest.approx(expected7, rel=1e-9)


def test_local_holdout_equals_per_pixel_refits():
    frames = random_walks(150, 9, seed=4).reshape(150, 3, 3)
    mask = np.ones((3, 3), bool)
    mask[2, 2] = False
    nb = neighbor_indices(mask, 1)
    parts = local_normal_equations_split(frames, nb, lag=1, n_history=2, split=100, mask=mask)
    fit, val = ridge_systems(parts.fit), ridge_systems(parts.validation)
    spectrum = ridge_spectrum(fit.gram, valid=fit.valid)
    got = holdout_curves(spectrum, [increment_form(fit)], [increment_form(val)], ALPHAS)[0]
    x = frames[:, mask]
    for q in (0, 4, 7):
        keep = np.tile(nb[q] >= 0, 2)
        feats = x[:, np.maximum(nb[q], 0)]
        d1, _ = explicit_history(feats[:100], 1, 2)
        dv, _ = explicit_history(feats[100:], 1, 2)
        d1, dv = d1[keep], dv[keep]
        centre = int(np.sum(keep[: nb.shape[1] // 2]))  # x_q(t) among the kept features
        y1, yv = x[2:100, q] - d1[centre], x[102:, q] - dv[centre]
        scale = np.trace(d1 @ d1.T) / keep.sum()
        for i, alpha in enumerate(ALPHAS):
            f = ridge(d1, y1[None], alpha * scale)
            expected = np.sum((yv - f @ dv) ** 2) / dv.shape[1]
            assert got[q, i] == pytest.approx(expected, rel=1e-8)


# -- the increment form ------------------------------------------------------------------
def test_increment_form_is_the_absolute_ridge_centred_on_the_integrator():
    # ||(Y - X) - G D||^2 + a ||G||^2 with F = G + E is ||Y - F D||^2 + a ||F - E||^2,
    # minimised by F = (Y D^T + a E) (D D^T + a I)^-1; with a = 0 both forms coincide.
    x = random_walks(120, 3, seed=5)
    data = lf.Modes(x, dt=1e-3)
    d, p = explicit_history(x, LAG, HIST)
    e = np.zeros((3, 9))
    e[:, :3] = np.eye(3)
    for alpha in (0.0, 40.0):
        inc = lf.EOF(lag=LAG, n_history=HIST, alpha=alpha, target="increment").fit(data)
        expected = np.linalg.solve(d @ d.T + alpha * np.eye(9), (p @ d.T + alpha * e).T).T
        np.testing.assert_allclose(inc.coef_, expected, rtol=1e-9, atol=1e-12)
        assert inc.target_ == "increment"
    absolute = lf.EOF(lag=LAG, n_history=HIST, alpha=0.0, target="absolute").fit(data)
    inc0 = lf.EOF(lag=LAG, n_history=HIST, alpha=0.0, target="increment").fit(data)
    np.testing.assert_allclose(inc0.coef_, absolute.coef_, rtol=1e-9, atol=1e-11)


def test_heavy_regularisation_degrades_the_increment_form_to_the_integrator():
    x = random_walks(300, 2, seed=6)
    data = lf.Modes(x, dt=1e-3)
    eof = lf.EOF(alpha=1e12, alpha_scale="relative", target="increment").fit(data)
    pred = eof.predict(data)
    np.testing.assert_allclose(pred[4:], x[2:-2], atol=1e-8)


# -- alpha="auto" end to end -------------------------------------------------------------
def _frozen_flow(n: int, n_frames: int, seed: int) -> lf.Screens:
    """One periodic layer moving 0.3 px/frame along x and 0.1 along y, 100 nm RMS."""
    rng = np.random.default_rng(seed)
    k = np.fft.fftfreq(n)
    kx, ky = np.meshgrid(k, k)
    amp = (1e-3 + kx**2 + ky**2) ** (-11 / 12)
    amp[0, 0] = 0.0
    c = np.fft.fft2(rng.normal(size=(n, n))) * amp
    t = np.arange(n_frames)[:, None, None]
    phase = np.fft.ifft2(c[None] * np.exp(-2j * np.pi * (kx * 0.3 + ky * 0.1) * t)).real
    phase *= 100.0 / phase.std()
    return lf.Screens(phase.astype(np.float32), dt=5e-4, diameter=8.0, pupil=np.ones((n, n), bool))


def test_auto_with_50_frames_and_2000_features_does_not_lose_to_the_integrator():
    # 26 x 26 pixels x 3 frames = 2028 features from 45 training samples: the absolute
    # regression has no alpha that beats the integrator's copy of x(t); the increment form
    # falls back on it.
    screens = _frozen_flow(26, 650, seed=7)
    train, test = screens[:50], screens[50:]
    eof = lf.EOF(lag=2, n_history=3, alpha="auto").fit(train)
    assert eof.n_features_ * eof.n_history_ == 2028
    result = lf.replay({"integrator": lf.Integrator(lag=2).fit(train), "eof": eof}, test)
    assert result["eof"].ratio <= 1.05
    assert eof.selection_ is not None and eof.selection_.criterion == "holdout"


def test_auto_records_its_curves_and_chooses_their_minimum():
    screens = _frozen_flow(12, 900, seed=8)
    eof = lf.EOF(lag=2, alpha="auto", rank=None).fit(screens[:600])
    sel = eof.selection_
    assert set(sel.curves) == {"absolute", "increment"}
    best = min(sel.curves, key=lambda f: sel.curves[f].min())
    assert sel.target == eof.target_ == best
    assert sel.alpha == sel.alphas[np.argmin(sel.curves[best])]
    # The filter is refitted on all 600 frames at that relative alpha.
    ne = history_normal_equations(screens[:600].phase, lag=2, n_history=3, mask=screens.pupil)
    assert eof.alpha_ == pytest.approx(sel.alpha * np.trace(ne.gram) / ne.gram.shape[0])
    assert "holdout: alpha" in sel.summary() and eof.rank_ is None


def test_gcv_criterion_is_available():
    x = random_walks(400, 2, seed=9)
    eof = lf.EOF(criterion="gcv", rank=None).fit(lf.Modes(x, dt=1e-3))
    assert eof.selection_.criterion == "gcv" and eof.selection_.n_fit == 400 - 4


def test_auto_chooses_the_history_length_of_modes():
    # An AR(2) series: one frame of history cannot reach the two-term predictor.
    rng = np.random.default_rng(10)
    x = np.zeros(6000)
    for t in range(2, 6000):
        x[t] = 1.8 * x[t - 1] - 0.9 * x[t - 2] + rng.normal()
    eof = lf.EOF(lag=1, n_history=(1, 2, 6)).fit(lf.Modes(x[:, None], dt=1e-3))
    scores = eof.selection_.history_scores
    assert set(scores) == {1, 2, 6} and eof.n_history_ == min(scores, key=scores.get)
    assert eof.n_history_ >= 2 and scores[1] > 1.2 * scores[2]


def test_local_auto_shares_one_relative_alpha():
    screens = _frozen_flow(10, 500, seed=11)
    eof = lf.EOF(lag=2, local_radius=1).fit(screens[:400])
    local = local_normal_equations(
        screens[:400].phase, eof.neighbors_, lag=2, n_history=3, mask=screens.pupil
    )
    diag = np.einsum("pkk->pk", local.gram)
    scale = (diag * local.valid).sum(1) / local.valid.sum(1)
    np.testing.assert_allclose(eof.alpha_, eof.selection_.alpha * scale, rtol=1e-12)


# -- the low-rank filter -----------------------------------------------------------------
def test_low_rank_at_full_rank_equals_the_dense_filter():
    # Measurement noise of 1 nm keeps the Gram well conditioned, so that the eigenbasis
    # and the Cholesky routes agree to rounding.
    screens = _frozen_flow(8, 400, seed=12)
    noisy = screens.phase + np.random.default_rng(12).normal(size=screens.phase.shape)
    screens = screens.with_array(noisy)
    train, test = screens[:300], screens[300:]
    for target in ("absolute", "increment"):
        options = {"alpha": 1e-3, "alpha_scale": "relative", "target": target}
        dense = lf.EOF(rank=None, **options).fit(train)
        full = lf.EOF(rank=64, **options).fit(train)  # the filter's output rank: 64 pixels
        assert full.rank_ == 64 and dense.rank_ is None
        scale = np.abs(dense.coef_).max()
        np.testing.assert_allclose(full.coef_, dense.coef_, rtol=0, atol=1e-10 * scale)
        pred, ref = full.predict(test), dense.predict(test)
        np.testing.assert_allclose(pred, ref, rtol=0, atol=1e-10 * np.nanmax(np.abs(ref)))


@pytest.mark.parametrize("target", ["absolute", "increment"])
def test_low_rank_step_reproduces_predict(target):
    screens = _frozen_flow(8, 300, seed=13)
    eof = lf.EOF(alpha=1e-3, alpha_scale="relative", target=target, rank=20).fit(screens[:200])
    assert eof.rank_ == 20 and eof.factors_[0].shape == (64, 20)
    test = screens[200:260]
    batch = eof.predict(test)
    eof.reset()
    stepped = np.stack([eof.step(frame) for frame in test.phase])
    # step(frame t) predicts frame t + lag.
    np.testing.assert_allclose(stepped[3:-2], batch[5:], rtol=1e-10, atol=1e-9)
    # The dense equivalent in coef_ gives the same predictions.
    u, w = eof.factors_
    lowrank = u @ w + (np.eye(64, 192) if target == "increment" else 0.0)
    np.testing.assert_allclose(eof.coef_, lowrank, atol=1e-12)


def test_auto_rank_is_the_smallest_within_tolerance_of_the_dense_filter():
    screens = _frozen_flow(16, 1200, seed=14)
    eof = lf.EOF(lag=2).fit(screens[:1000])
    sel = eof.selection_
    assert sel.ranks is not None and sel.rank_curve.shape == sel.ranks.shape
    # The dense filter's criterion: each edge ring at its own best alpha (alpha_groups).
    dense = float(np.nanmin(sel.group_curves[sel.target], axis=0).sum())
    ok = sel.ranks[sel.rank_curve <= dense * (1 + lf.eof.RANK_TOLERANCE) ** 2]
    near = sel.rank_curve[-1] <= dense * (1 + lf.eof.records.RANK_LIMIT) ** 2
    assert eof.rank_ == (ok[0] if ok.size else sel.ranks[-1] if near else None)
    assert sel.ranks.max() <= lf.eof.records.RANK_MAX


def test_auto_rank_without_a_rank_within_tolerance_takes_the_cap_within_the_limit():
    from lqgfourier.eof.choice import _smallest_rank

    ranks = np.array([64, 128, 256])  # the grid ends at RANK_MAX
    # None within 0.5 %; 256 within the 2 % limit: it is taken.
    assert _smallest_rank(np.array([1.10, 1.05, 1.015]) ** 2, ranks, 1.0) == 256
    # 256 is 5 % off: dense.
    assert _smallest_rank(np.array([1.10, 1.08, 1.05]) ** 2, ranks, 1.0) is None
    # Within tolerance: the smallest such rank.
    assert _smallest_rank(np.array([1.004, 1.001, 1.0]) ** 2, ranks, 1.0) == 64


def test_reduced_rank_curve_equals_brute_force_projections():
    x = random_walks(260, 5, seed=16)
    parts = history_normal_equations_split(x, lag=LAG, n_history=HIST, split=180)
    d1, p1 = explicit_history(x[:180], LAG, HIST)
    dv, pv = explicit_history(x[180:], LAG, HIST)
    f = ridge(d1, p1, 50.0)
    # The rank-r filter nearest f on the fit histories: project f d1 on its leading
    # left singular vectors (the Eckart-Young theorem).
    u = np.linalg.svd(f @ d1, full_matrices=False)[0]
    basis = lf.eof.output_basis(f, d1 @ d1.T)[1]
    got = lf.eof.reduced_rank_curve(f, basis, ridge_systems(parts.validation), [1, 3, 5])
    for value, r in zip(got, (1, 3, 5), strict=True):
        proj = u[:, :r] @ u[:, :r].T
        expected = np.sum((pv - proj @ f @ dv) ** 2) / dv.shape[1]
        assert value == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("target", ["absolute", "increment"])
def test_gcv_fit_is_the_ridge_solution_at_its_alpha_and_projects_to_its_rank(target):
    # GCV takes its filter from the same eigendecomposition (no Cholesky refit) and its
    # low-rank factors from the spectrum; the references are numpy.linalg.solve on the
    # explicit history matrix and the SVD of the dense filter's training predictions.
    x = random_walks(300, 6, seed=21)
    d, p = explicit_history(x, LAG, HIST)
    y = p - d[:6] if target == "increment" else p
    options = {"lag": LAG, "n_history": HIST, "alpha": "auto", "target": target, "chunk": 64}
    dense = lf.eof.fit_global_ridge(x, criterion="gcv", rank=None, **options)
    low = lf.eof.fit_global_ridge(x, criterion="gcv", rank=3, **options)
    alpha = dense.selection.alpha * np.trace(d @ d.T) / d.shape[0]
    ref = ridge(d, y, alpha)
    shift = np.eye(6, 18) if target == "increment" else 0.0
    np.testing.assert_allclose(dense.coef[0], ref + shift, rtol=0, atol=1e-9 * np.abs(ref).max())
    u = np.linalg.svd(ref @ d, full_matrices=False)[0][:, :3]
    np.testing.assert_allclose(
        low.coef[0], u @ u.T @ ref + shift, rtol=0, atol=1e-9 * np.abs(ref).max()
    )
    assert low.factors is not None and low.factors[0].shape == (6, 3)


def test_gcv_rank_curve_is_the_training_error_of_each_rank():
    x = random_walks(300, 6, seed=22)
    d, p = explicit_history(x, LAG, HIST)
    fit = lf.eof.fit_global_ridge(
        x, lag=LAG, n_history=HIST, alpha="auto", target="absolute", criterion="gcv", chunk=64
    )
    sel = fit.selection
    f = ridge(d, p, sel.alpha * np.trace(d @ d.T) / d.shape[0])
    spectrum = ridge_spectrum((d @ d.T)[None])
    c = (p @ d.T)[None] @ spectrum.eigenvectors
    from lqgfourier.eof.eigen import _spectral_rank_curve

    got, _ = _spectral_rank_curve(spectrum, c, float(np.sum(p**2)), d.shape[1], sel.alpha, [1, 4])
    u = np.linalg.svd(f @ d, full_matrices=False)[0]
    for value, r in zip(got, (1, 4), strict=True):
        expected = np.sum((p - u[:, :r] @ u[:, :r].T @ f @ d) ** 2) / d.shape[1]
        assert value == pytest.approx(expected, rel=1e-8)


@pytest.mark.parametrize("per_feature", [1, 5, 50])
def test_auto_criterion_is_the_holdout_at_any_size_and_gcv_only_on_request(per_feature):
    k = 3 * HIST  # 3 features x 3 history frames
    x = random_walks(per_feature * k + LAG + HIST, 3, seed=23)
    options = {"lag": LAG, "n_history": HIST, "alpha": "auto", "chunk": 64}
    assert lf.eof.fit_global_ridge(x, **options).selection.criterion == "holdout"
    local = lf.eof.fit_local_ridge(x, np.arange(3)[:, None], **options)
    assert local.selection.criterion == "holdout"
    gcv = lf.eof.fit_global_ridge(x, **options, criterion="gcv")
    assert gcv.selection.criterion == "gcv"


def test_partial_spectrum_curves_match_the_complete_ones_above_the_margin():
    # Independent features whose variances fall by 10^20: 60 leading pairs (the top 30 of
    # each history frame) leave a residual ~1e-5 of the mean eigenvalue, and alpha above
    # 100 residuals is scored to ~1 %.
    rng = np.random.default_rng(17)
    x = rng.normal(size=(3000, 100)) * 10.0 ** np.linspace(0, -10, 100)
    parts = history_normal_equations_split(x, lag=1, n_history=2, split=2400)
    fit, val = ridge_systems(parts.fit), ridge_systems(parts.validation)
    fits, vals = [fit, increment_form(fit)], [val, increment_form(val)]
    complete = holdout_curves(ridge_spectrum(fit.gram.copy()), fits, vals, ALPHAS)
    partial = lf.eof.partial_spectrum(fit.gram, 60)
    assert not partial.is_complete
    approx = holdout_curves(partial, fits, vals, ALPHAS)
    scored = ~np.isnan(approx[1][0])
    assert scored.any() and np.all(
        np.asarray(ALPHAS)[scored] * partial.scale[0] >= 100 * partial.residual[0]
    )
    for a, c in zip(approx, complete, strict=True):
        np.testing.assert_allclose(a[0][scored], c[0][scored], rtol=0.01)


def test_bad_selection_options_raise():
    data = lf.Modes(random_walks(100, 2, seed=15), dt=1e-3)
    for kwargs, message in (
        ({"target": "delta"}, "target must be one of"),
        ({"criterion": "loo"}, "criterion must be one of"),
        ({"holdout": 1.5}, r"holdout must be a fraction in \(0, 1\)"),
        ({"alphas": [1.0, -1.0]}, "alphas must be a non-empty sequence"),
        ({"rank": 0}, "rank must be >= 1"),
        ({"n_history": (2, 3), "alpha": 1.0}, "several n_history candidates need alpha='auto'"),
        ({"solver": "cvxpy"}, "solver='cvxpy' takes a numeric alpha"),
        ({"rank": 5, "local_radius": 0}, "rank applies to the global EOF"),
    ):
        with pytest.raises(ValueError, match=message):
            lf.EOF(**kwargs).fit(data)


# -- n_history="auto" (issue 13) ---------------------------------------------------------
def test_auto_history_candidates_stop_at_the_cost_cap():
    from lqgfourier.eof.histories import HISTORY_MAX_ENTRIES, history_candidates

    # A radius-2 local EOF (25 neighbours) on 48 x 48 pixels: 2304 (25 n)^2 Gram entries,
    # 92 160 000 at n = 8 and 207 360 000 at n = 12, against the cap of 1.2e8.
    assert HISTORY_MAX_ENTRIES == 120_000_000
    big = history_candidates("auto", n_systems=2304, frame_features=25, n_frames=6000, lag=2)
    assert big == ([3, 5, 8], True)
    # 32 x 32: 1024 (25 n)^2 is 92 160 000 at n = 12, 163 840 000 at n = 16.
    mid = history_candidates("auto", n_systems=1024, frame_features=25, n_frames=6000, lag=2)
    assert mid[0] == [3, 5, 8, 12]
    # The hold-out needs lag + n frames on each side: 40 frames allow n <= 18.
    few = history_candidates("auto", n_systems=4, frame_features=1, n_frames=40, lag=2)
    assert few[0] == [3, 5, 8, 12, 16]
    # The first candidate is tried whatever its cost; explicit candidates all, not greedily.
    huge = history_candidates("auto", n_systems=1, frame_features=10**5, n_frames=6000, lag=2)
    assert huge[0] == [3]
    assert history_candidates((8, 3), n_systems=1, frame_features=1, n_frames=99, lag=1) == (
        [3, 8],
        False,
    )


def test_greedy_history_search_stops_at_the_first_candidate_that_does_not_help():
    from lqgfourier.eof.histories import search_histories

    calls = []
    curve = {3: 5.0, 5: 4.0, 8: 4.5, 12: 1.0}

    def evaluate(n: int) -> float:
        calls.append(n)
        return curve[n]

    best, scores = search_histories(evaluate, float, [3, 5, 8, 12], greedy=True)
    assert best == 4.0 and scores == {3: 5.0, 5: 4.0, 8: 4.5} and calls == [3, 5, 8]
    best, scores = search_histories(evaluate, float, [3, 5, 8, 12], greedy=False)
    assert best == 1.0 and list(scores) == [3, 5, 8, 12]


def _noisy_ar1(n_frames: int, n_modes: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """AR(1) modes (coefficient 0.995, stationary RMS 10) and their measurements with
    white noise of RMS 10: the optimal (Kalman) predictor averages tens of frames."""
    rng = np.random.default_rng(seed)
    x = np.zeros((n_frames, n_modes))
    x[0] = rng.normal(size=n_modes) * 10.0
    for t in range(1, n_frames):
        x[t] = 0.995 * x[t - 1] + rng.normal(size=n_modes) * 10.0 * np.sqrt(1 - 0.995**2)
    return x, x + rng.normal(size=x.shape) * 10.0


def test_auto_history_on_noisy_data_takes_a_longer_history_that_predicts_better():
    truth, measured = _noisy_ar1(9000, 6, seed=21)
    train = lf.Modes(measured[:6000], dt=1e-3)
    test = lf.Modes(measured[6000:], dt=1e-3)
    auto = lf.EOF(lag=2, n_history="auto", local_radius=0).fit(train)
    three = lf.EOF(lag=2, n_history=3, local_radius=0).fit(train)
    scores = auto.selection_.history_scores
    assert list(scores) == [3, 5, 8, 12, 16, 24][: len(scores)]  # tried in order
    assert auto.n_history_ == min(scores, key=scores.get) and auto.n_history_ >= 8

    def test_mse(model: lf.EOF) -> float:
        # Scored against the noiseless truth over the same frames (both warm after 30).
        err = model.predict(test)[30:] - truth[6030:]
        return float(np.mean(err**2))

    # Seeded: 6 modes x 3000 frames; the longer history's gain is far above the spread.
    assert test_mse(auto) < 0.9 * test_mse(three)


def test_auto_history_on_screens_fits_the_local_and_the_global_eof():
    screens = _frozen_flow(8, 400, seed=22)
    local = lf.EOF(lag=2, n_history="auto", local_radius=1).fit(screens)
    glob = lf.EOF(lag=2, n_history="auto", rank=None).fit(screens)
    for model in (local, glob):
        scores = model.selection_.history_scores
        assert model.n_history_ == min(scores, key=scores.get) and 3 in scores
        assert np.isfinite(model.predict(screens)[model.n_history_ + 1 :]).all()


def test_auto_history_needs_the_criterion():
    data = lf.Modes(random_walks(100, 2, seed=23), dt=1e-3)
    with pytest.raises(ValueError, match="n_history='auto' needs alpha='auto'"):
        lf.EOF(n_history="auto", alpha=1.0).fit(data)
    with pytest.raises(ValueError, match="n_history must be an int, candidates or 'auto'"):
        lf.EOF(n_history="long").fit(data)
