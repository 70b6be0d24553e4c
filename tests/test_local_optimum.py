"""``lf.evaluation.local_filter_optimum``: the floor of a local EOF of a given patch and
history on periodic boiling screens with white noise.

References: a closed form for one pixel and one frame; the per-mode Wiener filter (built
here in the Fourier domain) when the patch covers the whole periodic grid; the Kalman
optimum below it; and a seeded simulation of the shared local EOF that reaches it.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import lqgfourier as lf

LAG = 2


def _model(n: int, name: str = "maunakea-boiling", seed: int = 3):
    return lf.atmosphere.boiling_model(name, seed=seed, n=n, diameter=n / 6, pad_factor=1)


def test_one_pixel_one_frame_is_the_scalar_wiener_filter() -> None:
    model, noise = _model(8), 12.0
    n = model.grid_n
    # R(tau) = E[x(t + tau, q) x(t, q)] = sum over modes and layers of var rho^tau / N^4.
    r = [float(np.sum(model.variance * np.real(model.alpha**tau))) / n**4 for tau in (0, LAG)]
    expected = np.sqrt(r[0] - r[1] ** 2 / (r[0] + noise**2))
    got = lf.evaluation.local_filter_optimum(model, noise_nm=noise, lag=LAG, radius=0, n_history=1)
    assert got == pytest.approx(expected, rel=1e-10)


def _mode_wiener_rms(model, noise: float, n_history: int) -> float:
    """Per-mode FIR Wiener predictor from the noisy mode's last ``n_history`` values."""
    n = model.grid_n
    rho = model.alpha.reshape(model.alpha.shape[0], -1)
    var = model.variance.reshape(model.alpha.shape[0], -1)

    def cov(tau: int) -> np.ndarray:  # E[c(t + tau) c(t)^*] per mode, tau >= 0
        return np.sum(var * rho**tau, axis=0)

    j = np.arange(n_history)
    total = 0.0
    for m in range(rho.shape[1]):
        c0 = cov(0)[m].real
        if c0 == 0:
            continue
        # Features y(t - j) = c(t - j) + noise (fft2 units: N^2 noise^2 per mode).
        gram = np.empty((n_history, n_history), dtype=complex)
        for a in j:
            for b in j:
                gram[a, b] = cov(b - a)[m] if b >= a else np.conj(cov(a - b)[m])
        gram += n**2 * noise**2 * np.eye(n_history)
        cross = np.array([cov(LAG + b)[m] for b in j])  # E[c(t + lag) y(t - b)^*]
        total += c0 - np.real(cross @ np.linalg.solve(gram, np.conj(cross)))
    return float(np.sqrt(total / n**4))


def test_whole_grid_patch_is_the_per_mode_wiener_filter() -> None:
    # An odd grid of 5 with radius 2: the patch covers every pixel of the periodic square
    # once, so the best local filter is the best linear filter of whole frames.
    model, noise = _model(5), 8.0
    for n_history in (1, 3):
        got = lf.evaluation.local_filter_optimum(
            model, noise_nm=noise, lag=LAG, radius=2, n_history=n_history
        )
        assert got == pytest.approx(_mode_wiener_rms(model, noise, n_history), rel=1e-8)


def test_bigger_patches_and_histories_approach_the_kalman_optimum() -> None:
    model, noise = _model(16, "single-14-boiling"), 20.0
    kalman = lf.evaluation.exact_optimum(model, noise_nm=noise, lag=LAG).rms_nm
    sizes = [(1, 2), (1, 4), (2, 4), (2, 8)]
    floors = [
        lf.evaluation.local_filter_optimum(model, noise_nm=noise, radius=r, n_history=h)
        for r, h in sizes
    ]
    assert all(a > b for a, b in itertools.pairwise(floors))
    assert floors[-1] > kalman


def test_local_filter_optimum_errors() -> None:
    model = _model(8)
    with pytest.raises(ValueError, match="wider"):
        lf.evaluation.local_filter_optimum(model, noise_nm=1.0, radius=4, n_history=1)
    with pytest.raises(ValueError, match="n_history"):
        lf.evaluation.local_filter_optimum(model, noise_nm=1.0, radius=1, n_history=0)
    with pytest.raises(ValueError, match="noise_nm"):
        lf.evaluation.local_filter_optimum(model, noise_nm=-1.0, radius=1, n_history=1)


def test_shared_local_eof_reaches_its_floor_on_the_interior() -> None:
    # Seeded: 16 x 16 periodic boiling screens, 20 nm of noise, 20 000 training frames for
    # 27 unknowns per kind. Scored on the interior pixels (a whole patch each) over 4000
    # test frames, one realisation: its turbulence power varies by a few per cent (the
    # integrator's replay in test_realistic.py agrees with theory to 3 %), hence 5 %.
    n, noise, radius, n_history = 16, 20.0, 1, 3
    model, truth = lf.evaluation.optimum_screens("single-14-boiling", n=n, n_frames=24_000, seed=7)
    square = np.ones((n, n), dtype=bool)
    measured = lf.add_wfs_noise(truth, noise_nm=noise, seed=8)
    train, _ = measured.split(20_000)
    _, test = truth.split(20_000)
    _, test_measured = measured.split(20_000)
    eof = lf.EOF(lag=LAG, n_history=n_history, local_radius=radius, local_shared=True)
    eof.fit(train)
    interior = np.all(lf.eof.neighbor_indices(square, radius) >= 0, axis=1).reshape(n, n)
    result = lf.replay({"eof": eof}, test, eval_mask=interior, measurements=test_measured)
    rms = float(np.sqrt(np.nanmean(result.rms_nm["eof"] ** 2)))
    floor = lf.evaluation.local_filter_optimum(
        model, noise_nm=noise, lag=LAG, radius=radius, n_history=n_history
    )
    assert rms == pytest.approx(floor, rel=0.05)
