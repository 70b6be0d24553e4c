"""Kolmogorov-Szego prediction bounds against closed forms; the per-mode floor in reports."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import lfilter

import lqgfourier as lf

DT = 5e-4
FREQS = np.fft.fftfreq(2048, d=DT)  # the two-sided grid of welch(..., return_onesided=False)


def _ar1_psd(a: complex, s2: float) -> np.ndarray:
    # Density per Hz: P(w) dt with P(w) = s2 / |1 - a e^{-iw}|^2.
    return s2 * DT / np.abs(1 - a * np.exp(-2j * np.pi * FREQS * DT)) ** 2


@pytest.mark.parametrize("lag", [1, 2, 7])
def test_white_noise(lag: int) -> None:
    s2 = 4.0
    psd = np.full(FREQS.size, s2 * DT)  # variance = integral of psd over fs = s2
    assert lf.prediction_bound(psd, FREQS, lag) == pytest.approx(s2, rel=1e-12)


@pytest.mark.parametrize("a", [0.9, -0.5, 0.3 + 0.6j, 0.98 * np.exp(-2.1j)])
@pytest.mark.parametrize("lag", [1, 2, 5])
def test_ar1_closed_form(a: complex, lag: int) -> None:
    s2 = 2.5
    expected = s2 * (1 - abs(a) ** (2 * lag)) / (1 - abs(a) ** 2)
    assert lf.prediction_bound(_ar1_psd(a, s2), FREQS, lag) == pytest.approx(expected, rel=1e-9)


def test_ar2_against_its_impulse_response() -> None:
    # x[t] = a1 x[t-1] + a2 x[t-2] + w[t]: the lag-step error is s2 * sum_{j<lag} psi_j^2
    # with psi the impulse response of 1 / (1 - a1 z^-1 - a2 z^-2) (minimum phase here).
    a1, a2, s2, lag = 1.2, -0.5, 1.5, 4
    w = np.exp(-2j * np.pi * FREQS * DT)
    psd = s2 * DT / np.abs(1 - a1 * w - a2 * w**2) ** 2
    psi = lfilter([1.0], [1.0, -a1, -a2], np.eye(1, lag)[0])
    assert lf.prediction_bound(psd, FREQS, lag) == pytest.approx(s2 * np.sum(psi**2), rel=1e-9)


def test_order_axis_and_deterministic_series() -> None:
    psd = _ar1_psd(0.8, 1.0)
    order = np.argsort(FREQS)
    expected = 1.0 + 0.8**2
    assert lf.prediction_bound(psd[order], FREQS[order], 2) == pytest.approx(expected, rel=1e-9)
    stacked = np.stack([psd, 2 * psd, psd])  # (3, n_freq): frequency on the last axis
    np.testing.assert_allclose(
        lf.prediction_bound(stacked, FREQS, 2), [expected, 2 * expected, expected], rtol=1e-9
    )
    np.testing.assert_allclose(
        lf.prediction_bound(stacked.T, FREQS, 2, axis=0),
        [expected, 2 * expected, expected],
        rtol=1e-9,
    )
    band = psd.copy()
    band[np.abs(FREQS) > 300] = 0.0  # band-limited: predictable exactly (Kolmogorov)
    assert lf.prediction_bound(band, FREQS, 3) == 0.0


def test_differenced_spectrum_gives_the_bound_of_the_series() -> None:
    # y = (1 - z^-1) x has P_y = |1 - e^{-iw}|^2 P_x, whose log has the same mean: the bound
    # of x from P_y. The exact zero at 0 Hz is replaced by its neighbour (an error of order
    # log(n) / n in the mean log, 2e-4 for n = 65536).
    a, s2, lag = 0.95 * np.exp(0.4j), 1.5, 3
    f = np.fft.fftfreq(65536, d=DT)
    w = np.exp(-2j * np.pi * f * DT)
    psd_y = s2 * DT * np.abs(1 - w) ** 2 / np.abs(1 - a * w) ** 2
    psd_y[0] = psd_y[1]
    expected = s2 * (1 - abs(a) ** (2 * lag)) / (1 - abs(a) ** 2)
    got = lf.prediction_bound(psd_y, f, lag, differences=1)
    assert got == pytest.approx(expected, rel=1e-3)
    with pytest.raises(ValueError, match="differences must be >= 0"):
        lf.prediction_bound(psd_y, f, lag, differences=-1)


def test_frozen_flow_floor_is_below_the_quasi_integrator() -> None:
    # A per-mode floor must lie below the error of the quasi-integrator, itself a per-mode
    # predictor of the masked coefficients. Without differencing the Welch leakage floors
    # the steep turbulence spectra and raises the estimate: measured 7.7 nm with the
    # default, 16.9 nm without differencing, for an integrator error of 20.0 nm (at 48 x 48,
    # 2000 frames, the plain estimate was 33 nm, above the integrator's 16 nm).
    screens = lf.atmosphere.simulate(
        "single-14", n_frames=4000, seed=11, n=16, diameter=8 / 3, progress=False
    )
    p = lf.Integrator(lag=2).fit(screens)
    res = lf.replay({"integrator": p}, screens, keep_residuals=True)
    modal = lf.bound_columns(res, lf.mode_prediction_bound(screens, 2), pupil=screens.pupil)
    gap = modal["gap to floor"]["integrator"]
    plain = lf.mode_prediction_bound(screens, 2, differences=0)
    assert gap > 1.0
    assert plain.rms_nm > 1.5 * lf.mode_prediction_bound(screens, 2).rms_nm


def test_bad_inputs() -> None:
    psd = _ar1_psd(0.5, 1.0)
    with pytest.raises(ValueError, match="two-sided grid"):
        lf.prediction_bound(psd[: FREQS.size // 2 + 1], np.abs(FREQS[: FREQS.size // 2 + 1]), 1)
    with pytest.raises(ValueError, match="uniform grid"):
        lf.prediction_bound(psd[:4], np.array([0.0, 1.0, 3.0, -1.0]), 1)
    with pytest.raises(ValueError, match="finite and >= 0"):
        lf.prediction_bound(-psd, FREQS, 1)
    with pytest.raises(ValueError, match="lag must be >= 1"):
        lf.prediction_bound(psd, FREQS, 0)
    with pytest.raises(ValueError, match="must be smaller than the number of frequencies"):
        lf.prediction_bound(psd[:8], np.fft.fftfreq(8, d=DT), 8)
    with pytest.raises(ValueError, match="but freqs_hz has"):
        lf.prediction_bound(psd[:-1], FREQS, 1)


def _complex_ar1(a: complex, n_frames: int, n_modes: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    w = (
        rng.normal(size=(n_frames + 2000, n_modes))
        + 1j * rng.normal(size=(n_frames + 2000, n_modes))
    ) / math.sqrt(2)
    return lfilter([1.0], [1.0, -a], w, axis=0)[2000:]


def _welch_factor(n_frames: int, nperseg: int) -> float:
    """exp(E log(chi2_nu / nu)) with Welch's equivalent degrees of freedom (Welch 1967) for
    Hamming segments overlapping by half, written out here from the window."""
    from scipy.signal import get_window
    from scipy.special import digamma

    w = get_window("hamming", nperseg)
    half = nperseg // 2
    k = (n_frames - nperseg) // half + 1
    rho = np.sum(w[:half] * w[half:]) / np.sum(w**2)
    nu = 2 * k / (1 + 2 * (1 - 1 / k) * rho**2)
    return float(np.exp(digamma(nu / 2) - np.log(nu / 2)))


def test_mode_bound_on_simulated_ar1() -> None:
    # 20 000 frames, Welch segments of 1024: the raw estimate is low by the log-chi2 bias
    # (1.5 %), which debias removes. The spread over 40 modes is ~1 % per mode, 0.2 % on
    # the mean; the window's leakage on this sharp peak (|a| = 0.99) is below that.
    a = 0.99 * np.exp(0.3j)
    modes = lf.Modes(_complex_ar1(a, 20_000, 40, seed=0), dt=DT)
    expected = 1 + abs(a) ** 2
    b = lf.mode_prediction_bound(modes, 2, nperseg=1024)
    assert b.error.shape == (40,) and b.kind == "modes" and b.lag == 2
    assert np.mean(b.error) == pytest.approx(expected, rel=0.006)
    plain = lf.mode_prediction_bound(modes, 2, nperseg=1024, differences=0)
    raw = lf.mode_prediction_bound(modes, 2, nperseg=1024, debias=False, differences=0)
    np.testing.assert_allclose(raw.error / plain.error, _welch_factor(20_000, 1024), rtol=1e-12)
    assert np.mean(raw.error) == pytest.approx(expected * _welch_factor(20_000, 1024), rel=0.006)
    np.testing.assert_allclose(b.variance, 1 / (1 - abs(a) ** 2), rtol=0.35)
    assert b.rms_nm == pytest.approx(math.sqrt(np.mean(b.error)), rel=1e-12)


def test_mode_bound_on_white_screens_is_the_pixel_rms() -> None:
    # White pixels of std sigma: every masked coefficient is white, the floor is its variance,
    # and by Parseval the summed floor is sigma as an RMS over the pupil pixels. 256 modes of
    # 4096 frames: the mean is precise to ~0.3 %.
    rng = np.random.default_rng(2)
    sigma = 3.0
    pupil = lf.circular_mask(16, 2.0, grid_diameter_m=2.0)
    screens = lf.Screens(sigma * rng.normal(size=(4096, 16, 16)), dt=DT, diameter=2.0, pupil=pupil)
    b = lf.mode_prediction_bound(screens, 1, nperseg=256)
    assert b.error.shape == (16, 16) and b.n_pixels == int(pupil.sum())
    assert b.rms_nm == pytest.approx(sigma, rel=0.01)
    assert np.mean(b.ratio) == pytest.approx(1.0, rel=0.01)


def test_bound_columns_in_the_replay_table(tmp_path: Path) -> None:
    # On white noise the quasi-integrator's residual phi[t] - phi[t-lag] has twice the
    # variance: gap sqrt(2) to the floor, which is the variance itself.
    rng = np.random.default_rng(3)
    modes = lf.Modes(rng.normal(size=(8192, 6)), dt=DT)
    p = lf.Integrator(lag=2).fit(modes)
    res = lf.replay({"integrator": p}, modes, keep_residuals=True)
    bound = lf.mode_prediction_bound(modes, 2, nperseg=256)
    cols = lf.bound_columns(res, bound)
    assert cols["modal RMS (nm)"]["integrator"] == pytest.approx(math.sqrt(2), rel=0.02)
    assert cols["gap to floor"]["integrator"] == pytest.approx(math.sqrt(2), rel=0.02)
    table = res.with_columns(cols)
    text = table.table()
    assert "| gap to floor |" in text.splitlines()[0] and "per-mode floor (nm)" in text
    assert res.columns == {}  # with_columns returns a copy
    rows = list(csv.reader(table.to_csv(tmp_path / "r.csv").open()))
    assert rows[0][-3:] == list(cols) and float(rows[1][-1]) == pytest.approx(
        cols["gap to floor"]["integrator"]
    )
    data = json.loads(table.to_json(tmp_path / "r.json").read_text())
    assert data["columns"]["gap to floor"]["integrator"] == pytest.approx(
        cols["gap to floor"]["integrator"]
    )
    with pytest.raises(ValueError, match="keep_residuals=True"):
        lf.bound_columns(lf.replay({"integrator": p}, modes), bound)
    with pytest.raises(ValueError, match="not in the result"):
        res.with_columns({"x": {"pfc": 1.0}})
    with pytest.raises(ValueError, match="needs at least 256 frames"):
        lf.mode_prediction_bound(modes[:100], 2, nperseg=256)
    assert lf.evaluation.welch_log_bias(8192, 256) == pytest.approx(_welch_factor(8192, 256))
    with pytest.raises(ValueError, match="must be >= nperseg"):
        lf.evaluation.welch_log_bias(100, 256)
    with pytest.raises(ValueError, match="differences is empty"):
        lf.mode_prediction_bound(modes, 2, nperseg=256, differences=())
