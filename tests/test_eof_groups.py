"""An alpha per group of targets (``alpha_groups="edge"``, issue 12).

References are independent of the code under test: the explicit history matrix built
with numpy, brute-force ridge solves with ``numpy.linalg.solve`` per group and alpha, and
the closed-form depth of a square pupil's pixels.
"""

from __future__ import annotations

import numpy as np
import pytest

import lqgfourier as lf
from lqgfourier.eof import (
    edge_rings,
    fit_global_ridge,
    history_normal_equations_split,
    holdout_curves,
    increment_form,
    ridge_spectrum,
    ridge_systems,
)

LAG, HIST = 2, 2
ALPHAS = [1e-6, 1e-3, 1e-1, 3.0, 100.0]
GROUPS = np.array([0, 0, 1, 2, 2])


def explicit_history(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``D`` (features x samples) and ``P`` (targets x samples), built naively."""
    ts = range(HIST - 1, len(x) - LAG)
    d = np.stack([np.concatenate([x[t - j] for j in range(HIST)]) for t in ts], axis=1)
    return d, np.stack([x[t + LAG] for t in ts], axis=1)


def mixed_frames(n_frames: int, seed: int) -> np.ndarray:
    """Five series, from smooth (predictable) to white (not): their best alphas differ."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames)
    smooth = np.stack([np.sin(0.05 * t + k) for k in range(3)], axis=1)
    x = np.concatenate([smooth, rng.normal(size=(n_frames, 2))], axis=1)
    return x + 0.05 * rng.normal(size=x.shape)


def ridge(d: np.ndarray, target: np.ndarray, alpha: float) -> np.ndarray:
    g = d @ d.T
    return np.linalg.solve(g + alpha * np.eye(len(g)), (target @ d.T).T).T


def test_grouped_holdout_curves_equal_brute_force_refits_per_group():
    x = mixed_frames(300, seed=1)
    parts = history_normal_equations_split(x, lag=LAG, n_history=HIST, split=200)
    d1, p1 = explicit_history(x[:200])
    dv, pv = explicit_history(x[200:])
    fit, val = ridge_systems(parts.fit), ridge_systems(parts.validation)
    fits, vals = [fit, increment_form(fit)], [val, increment_form(val)]
    spectrum = ridge_spectrum(fit.gram.copy())
    grouped = holdout_curves(spectrum, fits, vals, ALPHAS, groups=GROUPS)
    single = holdout_curves(spectrum, fits, vals, ALPHAS)
    scale = np.trace(d1 @ d1.T) / d1.shape[0]
    n_x = x.shape[1]
    for k, (t_fit, t_val) in enumerate(((p1, pv), (p1 - d1[:n_x], pv - dv[:n_x]))):
        assert grouped[k].shape == (1, len(ALPHAS), 3)
        np.testing.assert_allclose(grouped[k].sum(axis=-1), single[k], rtol=1e-9)
        for i, alpha in enumerate(ALPHAS):
            residual = t_val - ridge(d1, t_fit, alpha * scale) @ dv
            for g in range(3):
                expected = np.sum(residual[g == GROUPS] ** 2) / dv.shape[1]
                assert grouped[k][0, i, g] == pytest.approx(expected, rel=1e-8)


def test_grouped_fit_takes_each_groups_best_alpha_and_refits_each_row_with_it():
    x = mixed_frames(400, seed=2)
    fit = fit_global_ridge(
        x, lag=LAG, n_history=HIST, alpha="auto", alphas=ALPHAS, target="absolute",
        rank=None, groups=GROUPS, chunk=64,
    )  # fmt: skip
    sel = fit.selection
    split = sel.split
    d1, p1 = explicit_history(x[:split])
    dv, pv = explicit_history(x[split:])
    scale = np.trace(d1 @ d1.T) / d1.shape[0]
    errors = np.array(
        [np.sum((pv - ridge(d1, p1, a * scale) @ dv) ** 2, axis=1) for a in ALPHAS]
    )  # (A, m): brute-force hold-out error of every target at every alpha
    best = [ALPHAS[int(np.argmin(errors[:, g == GROUPS].sum(axis=1)))] for g in range(3)]
    np.testing.assert_array_equal(sel.group_alphas, best)
    assert len(set(best)) > 1  # the smooth and the white series want different alphas
    d, p = explicit_history(x)
    scale_full = np.trace(d @ d.T) / d.shape[0]
    for g in range(3):
        rows = ridge(d, p, best[g] * scale_full)[g == GROUPS]
        np.testing.assert_allclose(fit.coef[0][g == GROUPS], rows, rtol=1e-8, atol=1e-10)
    # Each group at its own minimum: no single alpha scores better on the hold-out.
    assert sel.score <= np.nanmin(sel.curves["absolute"]) * (1 + 1e-12)


def test_grouped_score_is_the_sum_of_the_groups_minima():
    x = mixed_frames(400, seed=3)
    fit = fit_global_ridge(
        x, lag=LAG, n_history=HIST, alpha="auto", alphas=ALPHAS, rank=None, groups=GROUPS,
        chunk=64,
    )  # fmt: skip
    sel = fit.selection
    per_group = sel.group_curves[sel.target]
    assert sel.score == pytest.approx(float(np.nanmin(per_group, axis=0).sum()), rel=1e-12)
    np.testing.assert_allclose(per_group.sum(axis=1), sel.curves[sel.target], rtol=1e-12)


@pytest.mark.parametrize("n", [5, 8])
def test_edge_rings_of_a_square_pupil_follow_the_distance_to_its_border(n):
    # For a full square the nearest outside pixel is straight across the nearest border.
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    depth = np.minimum(np.minimum(i + 1, n - i), np.minimum(j + 1, n - j))
    rings = edge_rings(np.ones((n, n), bool), n_rings=3)
    np.testing.assert_array_equal(rings, (np.minimum(depth, 3) - 1).ravel())


def test_edge_rings_number_an_annulus_consecutively_from_both_edges():
    yy, xx = np.mgrid[-10:11, -10:11]
    r = np.hypot(yy, xx)
    annulus = (r <= 10) & (r >= 4)
    rings = edge_rings(annulus, n_rings=9)
    assert rings.shape == (int(annulus.sum()),)
    assert set(rings.tolist()) == set(range(int(rings.max()) + 1))  # no empty label
    outer = np.flatnonzero(r[annulus] > 9.5)
    assert np.all(rings[outer] == 0)  # the outer rim is the first ring
    inner = np.flatnonzero(r[annulus] < 4.5)
    assert np.all(rings[inner] == 0)  # and so is the rim of the obstruction


def test_edge_groups_on_screens_beat_or_match_one_alpha_on_the_holdout():
    screens = lf.atmosphere.simulate("single-14", n_frames=1500, n=16, seed=7, progress=False)
    grouped = lf.EOF(rank=None).fit(screens)
    single = lf.EOF(rank=None, alpha_groups=None).fit(screens)
    assert grouped.selection_.groups is not None and single.selection_.groups is None
    np.testing.assert_array_equal(grouped.selection_.groups, edge_rings(screens.pupil))
    assert grouped.selection_.score <= single.selection_.score * (1 + 1e-9)
    assert np.shape(grouped.alpha_) == (int(screens.pupil.sum()),)
    assert "per group" in grouped.selection_.summary()


def test_bad_groups_raise():
    x = mixed_frames(200, seed=4)
    with pytest.raises(ValueError, match="groups must hold"):
        fit_global_ridge(x, lag=LAG, n_history=HIST, alpha="auto", groups=np.zeros(3, int),
                         chunk=64)  # fmt: skip
    with pytest.raises(ValueError, match="alpha_groups must be one of"):
        lf.EOF(alpha_groups="ring").fit(lf.Modes(x, dt=1e-3))
    with pytest.raises(ValueError, match="n_rings"):
        edge_rings(np.ones((4, 4), bool), n_rings=0)
