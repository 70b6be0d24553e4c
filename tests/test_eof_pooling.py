"""The local EOF with one filter per kind of pixel (``local_shared=True``).

Expected values come from independent constructions: each kind's filter equals a ridge
regression of the stacked samples of its pixels (numpy's lstsq on a design matrix built
here pixel by pixel), and the pooled normal equations equal sums of the per-pixel ones.
"""

from __future__ import annotations

import numpy as np
import pytest

import lqgfourier as lf
from lqgfourier.eof import (
    PixelGroups,
    local_normal_equations,
    local_normal_equations_split,
    neighbor_indices,
    pixel_groups,
)

LAG, N_HISTORY, RADIUS = 2, 2, 1


def _screens(seed: int, n_frames: int = 300, n: int = 7) -> lf.Screens:
    rng = np.random.default_rng(seed)
    base = rng.normal(size=(n, n + n_frames))
    base = np.fft.ifft(np.fft.fft(base, axis=1) * np.exp(-0.2 * np.arange(n + n_frames)), axis=1)
    frames = np.stack([base.real[:, t : t + n] for t in range(n_frames)])
    frames = frames + 0.3 * rng.normal(size=frames.shape)
    return lf.Screens(frames, dt=5e-4, diameter=1.0, pupil=np.ones((n, n), dtype=bool))


def test_pixel_groups_are_the_distinct_neighbourhood_shapes() -> None:
    pupil = lf.circular_mask(12, 1.0, grid_diameter_m=1.0)
    nb = neighbor_indices(pupil, 2)
    groups = pixel_groups(nb)
    present = nb >= 0
    # Two pixels share a label exactly when the same neighbours are present.
    same_label = groups.labels[:, None] == groups.labels[None, :]
    same_shape = np.all(present[:, None, :] == present[None, :, :], axis=2)
    np.testing.assert_array_equal(same_label, same_shape)
    assert groups.sizes.sum() == pupil.sum()
    # On a square with radius 1: 3 x 3 kinds (edge, interior per axis), 4 x 4 interior.
    square = pixel_groups(neighbor_indices(np.ones((6, 6), dtype=bool), 1))
    assert square.n_groups == 9
    assert sorted(square.sizes.tolist()) == [1, 1, 1, 1, 4, 4, 4, 4, 16]


def test_pixel_groups_sum_and_errors() -> None:
    groups = PixelGroups(np.array([2, 0, 2, 1, 0]))
    values = np.arange(10.0).reshape(5, 2)
    np.testing.assert_array_equal(groups.sum(values), [[10.0, 12.0], [6.0, 7.0], [4.0, 6.0]])
    assert groups.first.tolist() == [1, 3, 0]
    with pytest.raises(ValueError, match="every value"):
        PixelGroups(np.array([0, 2]))
    with pytest.raises(ValueError, match="non-negative integer"):
        PixelGroups(np.array([0.5, 1.0]))


def test_pooled_equations_are_the_sums_of_the_per_pixel_ones() -> None:
    x = np.random.default_rng(0).normal(size=(90, 25))
    nb = neighbor_indices(np.ones((5, 5), dtype=bool), 1)
    groups = pixel_groups(nb)
    own = local_normal_equations_split(x, nb, lag=1, n_history=2, split=60)
    pooled = local_normal_equations_split(x, nb, lag=1, n_history=2, split=60, pool=groups)
    for block in ("fit", "validation", "full"):
        a, b = getattr(own, block), getattr(pooled, block)
        for g in range(groups.n_groups):
            members = groups.labels == g
            scale = 1e-12 * np.abs(a.gram).max()  # summation order: rounding only
            np.testing.assert_allclose(b.gram[g], a.gram[members].sum(axis=0), atol=scale)
            np.testing.assert_allclose(b.cross[g], a.cross[members].sum(axis=0), atol=scale)
            assert b.target_energy[g] == pytest.approx(a.target_energy[members].sum(), rel=1e-12)
        np.testing.assert_array_equal(b.neighbors, nb[groups.first])
    plain = local_normal_equations(x, nb, lag=1, n_history=2, pool=groups)
    np.testing.assert_allclose(plain.gram, pooled.full.gram, atol=1e-12 * np.abs(plain.gram).max())


def _design(frames: np.ndarray, nb: np.ndarray, q: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows [x_nb(t), x_nb(t - 1)] (0 for a missing neighbour) and targets x_q(t + lag)."""
    padded = np.concatenate([frames, np.zeros((frames.shape[0], 1))], axis=1)
    rows, targets = [], []
    for t in range(N_HISTORY - 1, frames.shape[0] - LAG):
        rows.append(np.concatenate([padded[t - j][nb[q]] for j in range(N_HISTORY)]))
        targets.append(frames[t + LAG][q])
    return np.array(rows), np.array(targets)


def test_each_kind_is_the_ridge_fit_of_its_stacked_samples() -> None:
    data = _screens(2)
    alpha = 3.0  # absolute, per pixel's share: a kind of n pixels takes n * alpha
    shared = lf.EOF(
        lag=LAG,
        n_history=N_HISTORY,
        local_radius=RADIUS,
        alpha=alpha,
        target="absolute",
        local_shared=True,
    ).fit(data)
    frames = data.array.reshape(data.n_frames, -1)
    nb = shared.neighbors_
    groups = pixel_groups(nb)
    for g in range(groups.n_groups):
        members = np.flatnonzero(groups.labels == g)
        designs = [_design(frames, nb, q) for q in members]
        d = np.concatenate([a for a, _ in designs])
        y = np.concatenate([b for _, b in designs])
        present = np.tile(nb[members[0]] >= 0, N_HISTORY)
        d = d[:, present]
        k = d.shape[1]
        lam = alpha * members.size
        augmented = np.vstack([d, np.sqrt(lam) * np.eye(k)])
        w = np.linalg.lstsq(augmented, np.concatenate([y, np.zeros(k)]), rcond=None)[0]
        for q in members:
            coef = shared.coef_[q].reshape(-1)
            np.testing.assert_allclose(coef[present], w, rtol=1e-8, atol=1e-10)
            np.testing.assert_array_equal(coef[~present], 0.0)


def test_shared_filter_with_auto_alpha_predicts_as_well_as_the_own_fits() -> None:
    # Seeded: a noisy translating 7 x 7 field, 60 training frames; alpha="auto" regularises
    # the per-pixel fits well here, so the two agree to a few per cent; the bound catches
    # a pooled fit that goes wrong.
    train, test = _screens(3, n_frames=60), _screens(4, n_frames=400)
    predictors = {
        "own": lf.EOF(lag=LAG, n_history=3, local_radius=RADIUS),
        "shared": lf.EOF(lag=LAG, n_history=3, local_radius=RADIUS, local_shared=True),
        "integrator": lf.Integrator(lag=LAG),
    }
    results = lf.replay({k: p.fit(train) for k, p in predictors.items()}, test)
    rms = {k: float(np.sqrt(np.nanmean(v**2))) for k, v in results.rms_nm.items()}
    assert rms["shared"] < 0.8 * rms["integrator"]
    assert 0.95 < rms["shared"] / rms["own"] < 1.05


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"local_shared": True}, "local_radius"),
        ({"local_shared": "yes", "local_radius": 1}, "local_shared must be"),
        ({"local_shared": True, "local_radius": 1, "adapt": True}, "adapt=None"),
        ({"local_shared": True, "local_radius": 1, "solver": "cvxpy", "alpha": 1.0}, "cholesky"),
        ({"local_shared": True, "local_radius": 1, "criterion": "gcv"}, "criterion='auto'"),
    ],
)
def test_local_shared_option_errors_name_the_fix(options: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        lf.EOF(**options).fit(_screens(0, n_frames=80))
