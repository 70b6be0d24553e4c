"""Tests of lqgfourier.noise: white WFS noise on the measurements, never on the truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

import lqgfourier as lf
from lqgfourier.evaluation import add_wfs_noise, noise_sigma, signal_rms

N = 16
PUPIL = lf.circular_mask(N, 8.0, grid_diameter_m=8.0)
M = int(PUPIL.sum())  # 200 pupil pixels


def screens(phase: np.ndarray) -> lf.Screens:
    return lf.Screens(phase, dt=5e-4, diameter=8.0, pupil=PUPIL)


def random_screens(n_frames: int = 400, seed: int = 3) -> lf.Screens:
    rng = np.random.default_rng(seed)
    return screens(np.cumsum(rng.normal(size=(n_frames, N, N)), axis=0))


def test_rms_and_mean_of_the_noise_match_sigma() -> None:
    sigma = 3.0
    noisy = add_wfs_noise(screens(np.zeros((2000, N, N))), noise_nm=sigma, seed=0)
    samples = noisy.phase[:, PUPIL]
    n = samples.size  # 400 000 independent draws
    # Standard errors of a Gaussian sample: sigma / sqrt(n) for the mean and about
    # sigma / sqrt(2 n) for the std; 5 of them each way.
    assert abs(samples.mean()) < 5 * sigma / math.sqrt(n)
    assert abs(samples.std() / sigma - 1.0) < 5 / math.sqrt(2 * n)


def test_noise_is_white_in_time_and_space() -> None:
    noisy = add_wfs_noise(screens(np.zeros((2000, N, N))), noise_nm=1.0, seed=1)
    v = noisy.phase
    inside = PUPIL[:, 1:] & PUPIL[:, :-1]
    temporal = np.mean(v[1:][:, PUPIL] * v[:-1][:, PUPIL])
    spatial = np.mean(v[:, :, 1:][:, inside] * v[:, :, :-1][:, inside])
    # A correlation estimate of independent unit draws has standard error 1/sqrt(n).
    assert abs(temporal) < 5 / math.sqrt(1999 * M)
    assert abs(spatial) < 5 / math.sqrt(2000 * inside.sum())


def test_truth_is_untouched_and_noise_does_not_depend_on_it() -> None:
    truth = random_screens()
    before = truth.phase.copy()
    noisy = add_wfs_noise(truth, noise_nm=2.0, seed=5)
    np.testing.assert_array_equal(truth.phase, before)  # the truth stays noiseless
    alone = add_wfs_noise(screens(np.zeros_like(before)), noise_nm=2.0, seed=5)
    np.testing.assert_allclose(noisy.phase - before, alone.phase, atol=1e-12)
    # Outside the pupil nothing is measured: the measurements equal the truth there.
    np.testing.assert_array_equal(noisy.phase[:, ~PUPIL], before[:, ~PUPIL])
    assert noisy.dt == truth.dt and noisy.diameter == truth.diameter
    np.testing.assert_array_equal(noisy.pupil, truth.pupil)


def test_seeded_draws_repeat_and_differ_between_seeds() -> None:
    truth = random_screens(50)
    a = add_wfs_noise(truth, noise_nm=1.0, seed=7).phase
    b = add_wfs_noise(truth, noise_nm=1.0, seed=7).phase
    c = add_wfs_noise(truth, noise_nm=1.0, seed=8).phase
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_zero_noise_returns_an_equal_copy() -> None:
    truth = random_screens(20)
    out = add_wfs_noise(truth, noise_nm=0.0, seed=0)
    np.testing.assert_array_equal(out.phase, truth.phase)
    assert out.phase is not truth.phase


def test_float32_screens_stay_float32() -> None:
    truth = screens(np.zeros((10, N, N), dtype=np.float32))
    assert add_wfs_noise(truth, noise_nm=1.0, seed=0).phase.dtype == np.float32


def test_complex_modes_get_circular_noise() -> None:
    data = lf.Modes(np.zeros((50_000, 2), dtype=complex), dt=1e-3)
    v = add_wfs_noise(data, noise_nm=2.0, seed=2).values
    n = v.size
    # E|v|^2 = sigma^2, split equally between real and imaginary parts; |v|^2 of
    # circular Gaussian noise is exponential, standard error sigma^2 / sqrt(n).
    assert abs(np.mean(np.abs(v) ** 2) / 4.0 - 1.0) < 5 / math.sqrt(n)
    assert abs(np.mean(v.real**2) / 2.0 - 1.0) < 5 * math.sqrt(2 / n)
    assert abs(np.mean(v.real * v.imag)) < 5 * 2.0 / math.sqrt(n)


def test_signal_rms_of_a_random_walk_is_its_step() -> None:
    rng = np.random.default_rng(4)
    steps = rng.normal(scale=1.5, size=(5000, 3))
    walk = lf.Modes(np.cumsum(steps, axis=0), dt=1e-3)
    # Independently: the RMS of the steps that made the walk (the first is the start).
    np.testing.assert_allclose(signal_rms(walk), np.sqrt(np.mean(steps[1:] ** 2)), rtol=1e-12)


def test_signal_rms_counts_pupil_pixels_only() -> None:
    phase = np.zeros((3, N, N))
    phase[1][PUPIL] = 2.0  # changes of +2 then -2 inside the pupil
    phase[1][~PUPIL] = 1000.0  # outside: not measured, must not count
    assert signal_rms(screens(phase)) == pytest.approx(2.0, rel=1e-12)


def test_snr_sets_sigma_from_the_frame_to_frame_change() -> None:
    truth = random_screens(3000)
    reference = signal_rms(truth)
    assert noise_sigma(truth, snr=4.0) == pytest.approx(reference / 4.0, rel=1e-12)
    assert noise_sigma(truth, snr=math.inf) == 0.0
    noisy = add_wfs_noise(truth, snr=2.0, seed=9)
    residual = (noisy.phase - truth.phase)[:, PUPIL]
    assert abs(residual.std() / (reference / 2.0) - 1.0) < 5 / math.sqrt(2 * residual.size)


def test_quasi_integrator_sees_the_noise_in_replay() -> None:
    # A static truth: the noiseless quasi-integrator is exact, so its whole residual is
    # the noise of frame t - lag, with its piston over the mask removed.
    rng = np.random.default_rng(11)
    truth = screens(np.repeat(rng.normal(size=(1, N, N)) * 50, 600, axis=0))
    sigma = 2.0
    noisy = add_wfs_noise(truth, noise_nm=sigma, seed=12)
    mask = truth.inner_mask(7.0)
    m = int(mask.sum())
    p = lf.Integrator(lag=2).fit(noisy)
    clean = lf.replay({"integrator": p}, truth, eval_mask=mask)
    with_noise = lf.replay({"integrator": p}, truth, eval_mask=mask, measurements=noisy)
    assert clean["integrator"].mean_nm < 1e-9
    rms2 = np.nanmean(with_noise.rms_nm["integrator"] ** 2)
    # E[rms^2] = sigma^2 (1 - 1/m) (piston removed); its estimate over 598 frames of m
    # pixels has relative standard error sqrt(2 / (598 (m - 1))).
    expected = sigma**2 * (1 - 1 / m)
    assert abs(rms2 / expected - 1.0) < 5 * math.sqrt(2 / (598 * (m - 1)))


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({}, "exactly one of noise_nm"),
        ({"noise_nm": 1.0, "snr": 2.0}, "exactly one of noise_nm"),
        ({"noise_nm": -1.0}, "noise_nm must be >= 0"),
        ({"snr": 0.0}, "snr must be > 0"),
        ({"noise_nm": math.nan}, "noise_nm must be finite"),
    ],
)
def test_bad_levels_are_value_errors(kwargs: dict, fragment: str) -> None:
    with pytest.raises(ValueError, match=fragment):
        add_wfs_noise(random_screens(5), **kwargs)


def test_snr_needs_two_frames_and_data_must_be_a_dataset() -> None:
    with pytest.raises(ValueError, match="at least 2 frames"):
        add_wfs_noise(random_screens(1), snr=1.0)
    with pytest.raises(ValueError, match=r"lf\.Screens or lf\.Modes"):
        add_wfs_noise(np.zeros((4, 4)), noise_nm=1.0)  # type: ignore[arg-type]
