"""The local EOF with one filter shared by its interior pixels (``local_shared=True``).

Expected values come from independent constructions: the pooled filter equals a ridge
regression of the stacked samples of every interior pixel (numpy's lstsq on the design
matrix, built here pixel by pixel), and the edge pixels equal the per-pixel fit.
"""

from __future__ import annotations

import numpy as np
import pytest

import lqgfourier as lf
from lqgfourier.eof import (
    complete_pixels,
    local_normal_equations,
    local_normal_equations_split,
    neighbor_indices,
    pool_equations,
    pool_split,
)

LAG, N_HISTORY, RADIUS = 2, 2, 1


def _screens(seed: int, n_frames: int = 300, n: int = 7) -> lf.Screens:
    rng = np.random.default_rng(seed)
    base = rng.normal(size=(n, n + n_frames))
    base = np.fft.ifft(np.fft.fft(base, axis=1) * np.exp(-0.2 * np.arange(n + n_frames)), axis=1)
    frames = np.stack([base.real[:, t : t + n] for t in range(n_frames)])
    frames = frames + 0.3 * rng.normal(size=frames.shape)
    return lf.Screens(frames, dt=5e-4, diameter=1.0, pupil=np.ones((n, n), dtype=bool))


def test_complete_pixels_are_those_a_whole_patch_from_the_edge() -> None:
    pupil = lf.circular_mask(12, 1.0, grid_diameter_m=1.0)
    inner = complete_pixels(neighbor_indices(pupil, 2))
    depth = lf.eof.edge_rings(pupil, n_rings=12)  # 0: the outer ring of pixels
    # A patch of radius 2 fits inside exactly when every pixel of its square is in the
    # pupil; checked pixel by pixel on the grid, independently of neighbor_indices.
    rows, cols = np.nonzero(pupil)
    expected = [
        pupil[max(r - 2, 0) : r + 3, max(c - 2, 0) : c + 3].sum() == 25
        for r, c in zip(rows, cols, strict=True)
    ]
    np.testing.assert_array_equal(inner, expected)
    assert inner.any() and not inner[depth == 0].any()


def test_pool_equations_replaces_members_by_their_mean_and_keeps_the_rest() -> None:
    x = np.random.default_rng(0).normal(size=(60, 25))
    nb = neighbor_indices(np.ones((5, 5), dtype=bool), 1)
    original = local_normal_equations(x, nb, lag=1, n_history=2)
    gram, cross = original.gram.copy(), original.cross.copy()
    energy = np.array(original.target_energy, dtype=float)
    inner = complete_pixels(nb)
    pooled = pool_equations(original, inner)
    for q in np.flatnonzero(inner):
        np.testing.assert_allclose(pooled.gram[q], gram[inner].mean(axis=0), rtol=1e-13)
        np.testing.assert_allclose(pooled.cross[q], cross[inner].mean(axis=0), rtol=1e-13)
        assert pooled.target_energy[q] == pytest.approx(energy[inner].mean(), rel=1e-13)
    np.testing.assert_array_equal(pooled.gram[~inner], gram[~inner])
    np.testing.assert_array_equal(pooled.target_energy[~inner], energy[~inner])


def test_pool_split_pools_each_block_on_its_own() -> None:
    x = np.random.default_rng(1).normal(size=(90, 25))
    nb = neighbor_indices(np.ones((5, 5), dtype=bool), 1)
    inner = complete_pixels(nb)
    late = local_normal_equations(x[60:], nb, lag=1, n_history=2)
    parts = pool_split(local_normal_equations_split(x, nb, lag=1, n_history=2, split=60), inner)
    np.testing.assert_allclose(parts.validation.gram[inner][0], late.gram[inner].mean(axis=0))


def test_pool_equations_refuses_members_without_a_whole_patch() -> None:
    x = np.random.default_rng(0).normal(size=(30, 9))
    nb = neighbor_indices(np.ones((3, 3), dtype=bool), 1)
    ne = local_normal_equations(x, nb, lag=1, n_history=1)
    with pytest.raises(ValueError, match="complete_pixels"):
        pool_equations(ne, np.ones(9, dtype=bool))
    with pytest.raises(ValueError, match="one entry per pixel"):
        pool_equations(ne, np.ones(4, dtype=bool))


def _design(frames: np.ndarray, nb: np.ndarray, q: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows [x_nb(t), x_nb(t - 1)] and targets x_q(t + lag) of pixel q, sample by sample."""
    rows, targets = [], []
    for t in range(N_HISTORY - 1, frames.shape[0] - LAG):
        rows.append(np.concatenate([frames[t - j][nb[q]] for j in range(N_HISTORY)]))
        targets.append(frames[t + LAG][q])
    return np.array(rows), np.array(targets)


def test_shared_filter_is_the_ridge_fit_of_the_stacked_interior_samples() -> None:
    data = _screens(2)
    alpha = 3.0  # nm^2 per sample-mean Gram: absolute, so the pooled sum takes n * alpha
    shared = lf.EOF(
        lag=LAG,
        n_history=N_HISTORY,
        local_radius=RADIUS,
        alpha=alpha,
        target="absolute",
        local_shared=True,
    ).fit(data)
    own = lf.EOF(
        lag=LAG, n_history=N_HISTORY, local_radius=RADIUS, alpha=alpha, target="absolute"
    ).fit(data)
    frames = data.array.reshape(data.n_frames, -1)
    nb = shared.neighbors_
    inner = complete_pixels(nb)
    designs = [_design(frames, nb, q) for q in np.flatnonzero(inner)]
    d = np.concatenate([a for a, _ in designs])
    y = np.concatenate([b for _, b in designs])
    k = d.shape[1]
    # Ridge of the stacked rows by lstsq on the augmented system [D; sqrt(lam) I] w = [y; 0].
    lam = alpha * len(designs)
    w = np.linalg.lstsq(
        np.vstack([d, np.sqrt(lam) * np.eye(k)]), np.concatenate([y, np.zeros(k)]), rcond=None
    )[0]
    for q in np.flatnonzero(inner):
        np.testing.assert_allclose(shared.coef_[q].reshape(-1), w, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(shared.coef_[~inner], own.coef_[~inner], rtol=1e-10, atol=1e-12)
    assert not np.allclose(own.coef_[inner][0], own.coef_[inner][1])  # own fits do differ


def test_shared_filter_with_auto_alpha_predicts_as_well_as_the_own_fits() -> None:
    # Seeded: a noisy translating 7 x 7 field, 60 training frames; alpha="auto" regularises
    # the per-pixel fits well here, so the two agree to about 1 % (seeds 3, 5, 7: 0.997,
    # 0.988, 1.010); the bound of 3 % catches a pooled fit that goes wrong.
    train, test = _screens(3, n_frames=60), _screens(4, n_frames=400)
    predictors = {
        "own": lf.EOF(lag=LAG, n_history=3, local_radius=RADIUS),
        "shared": lf.EOF(lag=LAG, n_history=3, local_radius=RADIUS, local_shared=True),
        "integrator": lf.Integrator(lag=LAG),
    }
    results = lf.replay({k: p.fit(train) for k, p in predictors.items()}, test)
    rms = {k: float(np.sqrt(np.nanmean(v**2))) for k, v in results.rms_nm.items()}
    assert rms["shared"] < 0.8 * rms["integrator"]
    assert 0.97 < rms["shared"] / rms["own"] < 1.03


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"local_shared": True}, "local_radius"),
        ({"local_shared": "yes", "local_radius": 1}, "local_shared must be"),
        ({"local_shared": True, "local_radius": 1, "adapt": True}, "adapt=None"),
    ],
)
def test_local_shared_option_errors_name_the_fix(options: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        lf.EOF(**options).fit(_screens(0, n_frames=80))
