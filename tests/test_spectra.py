"""Welch PSDs of modal coefficients, AR(1) peak fits, DC layers, noise floor, mirroring.

Expected numbers come from closed forms (AR(1) variance ``s2 / (1 - |a|^2)``, Parseval),
from scipy.signal.welch itself (an independent implementation of the PSD), from a direct
O(N^2) evaluation of the expected periodogram, or from seeded simulations with tolerances
sized to their samples.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

import lqgfourier as lf
from lqgfourier.pfc import ModePSD, Peak

DT = 5e-4


def _ar1(alphas: np.ndarray, n_frames: int, seed: int, *, s2: float = 2.0) -> np.ndarray:
    """Complex AR(1) series ``x(t+1) = a x(t) + w``, ``E|w|^2 = s2``, one column per ``a``,
    started in the stationary distribution."""
    rng = np.random.default_rng(seed)
    alphas = np.asarray(alphas, dtype=complex)
    w = rng.normal(size=(n_frames, alphas.size)) + 1j * rng.normal(size=(n_frames, alphas.size))
    w *= np.sqrt(s2 / 2)
    w[0] /= np.sqrt(1 - np.abs(alphas) ** 2)
    return np.stack(
        [scipy.signal.lfilter([1.0], [1.0, -a], w[:, i]) for i, a in enumerate(alphas)], axis=1
    )


# --- the AR(1) model and its normalisation -------------------------------------------------


@pytest.mark.parametrize("alpha", [0.9, 0.99 * np.exp(0.3j), 0.9999 * np.exp(-0.05j)])
def test_ar1_density_integrates_to_variance(alpha: complex) -> None:
    # int S(nu) dnu over [-fs/2, fs/2) = s2 / (1 - |a|^2): the per-Hz convention.
    f = np.fft.fftfreq(2**20, d=DT)
    s = lf.pfc.ar1_psd(f, alpha, 3.0, dt=DT)
    np.testing.assert_allclose(s.sum() * (f[1] - f[0]), 3.0 / (1 - abs(alpha) ** 2), rtol=1e-6)


def test_ar1_density_peaks_at_arg_alpha_with_numpy_sign() -> None:
    # a = |a| exp(+2 pi i nu0 dt) peaks at +nu0 Hz.
    f = np.linspace(-100, 100, 20001)
    s = lf.pfc.ar1_psd(f, 0.995 * np.exp(2j * np.pi * 37.5 * DT), 1.0, dt=DT)
    assert f[np.argmax(s)] == pytest.approx(37.5, abs=0.01)


def _expected_periodogram_direct(
    freqs_hz: np.ndarray, alpha: complex, s2: float, dt: float, window: np.ndarray
) -> np.ndarray:
    """E|sum_t h_t x_t e^{-i w t}|^2 dt / sum h^2 from the full autocovariance matrix."""
    n = window.size
    var = s2 / (1 - abs(alpha) ** 2)
    lags = np.subtract.outer(np.arange(n), np.arange(n))  # t - s
    cov = np.where(lags >= 0, alpha ** np.abs(lags), np.conj(alpha) ** np.abs(lags)) * var
    out = []
    for f in freqs_hz:
        e = window * np.exp(-2j * np.pi * f * dt * np.arange(n))
        out.append(np.real(np.conj(e) @ cov.T @ e))
    # E[X conj X] with X = sum h_t x_t e^{-iwt}: sum_{t,s} h_t h_s R(t - s) e^{-iw(t - s)}.
    return np.array(out) * dt / np.sum(window**2)


@pytest.mark.parametrize("window", ["hamming", "hann", ("tukey", 0.3)])
def test_windowed_ar1_model_matches_direct_sum(window: str | tuple) -> None:
    n = 64
    win = scipy.signal.get_window(window, n)
    freqs = np.array([-300.0, 0.0, 12.3, 40.0, 44.7, 990.0])
    for alpha in [0.97 * np.exp(2j * np.pi * 40 * DT), 0.9995 * np.exp(-0.2j), 0.95]:
        direct = _expected_periodogram_direct(freqs, alpha, 1.5, DT, win)
        model = lf.pfc.ar1_welch_psd(freqs, alpha, 1.5, dt=DT, nperseg=n, window=window)
        np.testing.assert_allclose(model, direct, rtol=1e-9)


def test_windowed_ar1_model_keeps_the_variance_on_the_welch_grid() -> None:
    # Parseval on the N-point grid: only the zero lag survives the sum over bins.
    f = np.fft.fftfreq(1024, d=DT)
    alpha = 0.9998 * np.exp(2j * np.pi * 31.3 * DT)
    welch = lf.pfc.ar1_welch_psd(f, alpha, 1.0, dt=DT, nperseg=1024)
    np.testing.assert_allclose(welch.sum() / (1024 * DT), 1 / (1 - abs(alpha) ** 2), rtol=1e-9)


# --- mode_psd --------------------------------------------------------------------------------


def test_mode_psd_equals_scipy_welch_per_column() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(3000, 5)) + 1j * rng.normal(size=(3000, 5))
    psd = lf.pfc.mode_psd(x, dt=DT, nperseg=256)
    for m in range(5):
        f, p = scipy.signal.welch(
            x[:, m],
            fs=1 / DT,
            window=scipy.signal.get_window("hamming", 256),
            nperseg=256,
            return_onesided=False,
            detrend=False,
        )
        np.testing.assert_allclose(psd.psd[m], np.fft.fftshift(p), rtol=1e-12)
        np.testing.assert_allclose(psd.freqs_hz, np.fft.fftshift(f))
    assert np.all(np.diff(psd.freqs_hz) > 0)
    assert psd.freqs_hz[psd.dc_index] == 0.0
    assert psd.resolution_hz == pytest.approx(1 / (256 * DT))


def test_mode_psd_chunks_give_the_same_result(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(1)
    x = (rng.normal(size=(2048, 40)) + 1j * rng.normal(size=(2048, 40))).astype(np.complex64)
    whole = lf.pfc.mode_psd(x, dt=DT, nperseg=256)
    monkeypatch.setattr(lf.pfc.psd, "_PSD_CHUNK_BYTES", 1)  # one mode per welch call
    chunked = lf.pfc.mode_psd(x, dt=DT, nperseg=256)
    np.testing.assert_array_equal(whole.psd, chunked.psd)


def test_white_noise_density_is_variance_times_dt() -> None:
    # Complex white noise of variance 2 per frame: S = 2 dt per Hz at every frequency.
    rng = np.random.default_rng(2)
    x = rng.normal(size=(20_000, 16)) + 1j * rng.normal(size=(20_000, 16))
    psd = lf.pfc.mode_psd(x, dt=DT, nperseg=512)
    # 16 modes x 512 bins x ~70 dof: the grand mean is within 0.3 % (1 sigma ~0.06 %).
    assert psd.psd.mean() / DT == pytest.approx(2.0, rel=3e-3)


def test_welch_dof_matches_the_scatter_of_white_noise_bins() -> None:
    # A bin's estimate is S chi2(dof) / dof: its relative variance is 2 / dof.
    rng = np.random.default_rng(20)
    x = rng.normal(size=(20_000, 32)) + 1j * rng.normal(size=(20_000, 32))
    psd = lf.pfc.mode_psd(x, dt=DT, nperseg=512)
    rel_var = np.var(psd.psd / (2 * DT))
    assert psd.dof is not None
    assert psd.dof == pytest.approx(lf.pfc.welch_dof("hamming", 512, 256, 20_000))
    # 32 x 512 bins (adjacent bins correlated through the window): ~2 % scatter.
    assert rel_var == pytest.approx(2 / psd.dof, rel=0.08)


def test_welch_psd_of_ar1_matches_model_and_variance() -> None:
    alpha = 0.99 * np.exp(2j * np.pi * 50.0 * DT)
    x = _ar1(np.full(64, alpha), 10_000, seed=3)
    psd = lf.pfc.mode_psd(x, dt=DT)
    var = 2.0 / (1 - abs(alpha) ** 2)
    # Sample variance of 64 series of 10 000 frames with a correlation time of ~100 frames:
    # relative sigma ~ sqrt((1 + r^2) / (1 - r^2) / (64 * 1e4)) ~ 1.2 %.
    np.testing.assert_allclose(psd.variance().mean(), var, rtol=0.05)
    model = lf.pfc.ar1_welch_psd(psd.freqs_hz, alpha, 2.0, dt=DT, nperseg=1024)
    near = np.abs(psd.freqs_hz - 50.0) < 20
    # Mean over 64 modes of ~33-dof bins: sigma ~3 % per bin.
    np.testing.assert_allclose(psd.psd.mean(axis=0)[near], model[near], rtol=0.15)


# --- fit_peaks -------------------------------------------------------------------------------


def test_fit_recovers_known_ar1_parameters_and_sign() -> None:
    rng = np.random.default_rng(4)
    nus = rng.uniform(8.0, 80.0, 32) * rng.choice([-1, 1], 32)
    alphas = 0.998 * np.exp(2j * np.pi * nus * DT)
    x = _ar1(alphas, 10_000, seed=5)
    fit = lf.pfc.fit_peaks(lf.pfc.mode_psd(x, dt=DT), include_dc=False, refine="curve_fit")
    assert fit.summary.n_failed == 0
    assert fit.status == ("fit",) * 32
    main = [max(p, key=lambda q: q.variance) for p in fit.peaks]
    freq = np.array([p.freq_hz for p in main])
    # Seeded: the frequency error of a |a| = 0.998 line (HWHM 0.64 Hz) scatters by ~0.2 Hz.
    np.testing.assert_allclose(freq, nus, atol=1.0)
    assert np.median(np.abs(freq - nus)) < 0.25
    np.testing.assert_allclose(np.angle([p.alpha for p in main]), 2 * np.pi * freq * DT)
    radius = np.array([p.alpha_abs for p in main])
    assert np.median(radius) == pytest.approx(0.998, abs=5e-4)
    ratio = np.array([p.variance for p in main]) / (2.0 / (1 - 0.998**2))
    # A 10 000-frame series holds ~10 correlation times per 1000 frames: variance ~+-15 %.
    assert np.median(ratio) == pytest.approx(1.0, abs=0.15)
    assert np.median([p.sigma2 for p in main]) == pytest.approx(2.0, rel=0.2)
    # The batched Levenberg-Marquardt (the default) reaches curve_fit's optimum.
    batch = lf.pfc.fit_peaks(lf.pfc.mode_psd(x, dt=DT), include_dc=False)
    freq_batch = np.array([max(p, key=lambda q: q.variance).freq_hz for p in batch.peaks])
    np.testing.assert_allclose(freq_batch, freq, atol=1e-4)


def test_frozen_flow_peak_sits_at_the_design_wind_frequency() -> None:
    # Exact FFT shifts of a periodic screen: the conventions page's phi(x - vx t, y - vy t).
    rng = np.random.default_rng(6)
    n, diameter, vx, vy = 16, 4.0, 30.0, -50.0
    fx = np.fft.fftfreq(n, d=diameter / n)
    gx, gy = np.meshgrid(fx, fx)
    base = np.fft.fft2(rng.normal(size=(n, n))) * (gx**2 + gy**2 + 0.1) ** (-11 / 12)
    t = np.arange(4096)[:, None, None] * DT
    frames = np.fft.ifft2(base * np.exp(-2j * np.pi * (gx * vx + gy * vy) * t)).real
    coeffs = lf.transforms.decompose(frames).reshape(len(t), n * n)
    kk, ll = lf.transforms.mode_grid(n)
    modes = list(zip(kk.ravel().tolist(), ll.ravel().tolist(), strict=True))
    fit = lf.pfc.fit_peaks(lf.pfc.mode_psd(coeffs, dt=DT, nperseg=512), modes=modes)
    expected = lf.transforms.wind_frequency_hz(kk.ravel(), ll.ravel(), vx, vy, diameter)
    checked = 0
    for (k, l), peaks, nu in zip(fit.modes, fit.peaks, expected, strict=True):
        if abs(nu) < 3 * 3.9 or abs(k) == n // 2 or abs(l) == n // 2:
            continue
        best = max((p for p in peaks if p.kind == "fit"), key=lambda p: p.variance)
        assert best.freq_hz == pytest.approx(nu, abs=0.5), (k, l)
        checked += 1
    assert checked > 100


def test_two_separated_layers_are_both_found() -> None:
    a1, a2 = 0.998 * np.exp(2j * np.pi * 30 * DT), 0.998 * np.exp(2j * np.pi * -45 * DT)
    x = _ar1([a1], 10_000, seed=7)[:, 0] + 0.5 * _ar1([a2], 10_000, seed=8)[:, 0]
    fit = lf.pfc.fit_peaks(lf.pfc.mode_psd(x[:, None], dt=DT), include_dc=False)
    freqs = sorted(p.freq_hz for p in fit.peaks[0])
    assert len(freqs) == 2
    np.testing.assert_allclose(freqs, [-45, 30], atol=1.0)


def test_peaks_near_dc_are_rejected_and_counted() -> None:
    # A layer at 0.6 Hz is within nu_min = 1.95 Hz of DC: the mode keeps the DC layer only.
    x = _ar1([0.999 * np.exp(2j * np.pi * 0.6 * DT)], 10_000, seed=9)
    fit = lf.pfc.fit_peaks(lf.pfc.mode_psd(x, dt=DT))
    assert fit.status == ("dc-only",)
    assert [p.kind for p in fit.peaks[0]] == ["dc"]
    assert fit.summary.n_dc_only == 1 and fit.summary.n_peaks == 0


def test_shoulder_of_the_dc_peak_is_found() -> None:
    # A layer 2.5 bins from 0 Hz beside a stronger DC process shows only as a shoulder.
    dc = _ar1([0.999], 10_000, seed=10, s2=1.0)[:, 0]
    layer = _ar1([0.999 * np.exp(2j * np.pi * 4.9 * DT)], 10_000, seed=11, s2=0.5)[:, 0]
    fit = lf.pfc.fit_peaks(lf.pfc.mode_psd((dc + layer)[:, None], dt=DT))
    freqs = [p.freq_hz for p in fit.peaks[0] if p.kind == "fit"]
    assert len(freqs) == 1 and freqs[0] == pytest.approx(4.9, abs=1.0)


def test_failed_fit_is_counted_and_other_modes_still_fit() -> None:
    # Mode 0: a one-bin spike (its core has a single bin: nothing to fit). Mode 1: AR(1).
    x = _ar1([0.998 * np.exp(2j * np.pi * 40 * DT)], 10_000, seed=12)
    good = lf.pfc.mode_psd(x, dt=DT)
    spike = np.ones(good.psd.shape[1])
    spike[good.dc_index + 100] = 1e6
    psd = ModePSD(good.freqs_hz, np.vstack([spike, good.psd[0]]), DT, good.nperseg)
    fit = lf.pfc.fit_peaks(psd)
    assert fit.summary.n_failed == 1
    assert fit.status == ("dc-only", "fit")
    assert fit.peaks[1][1].freq_hz == pytest.approx(40, abs=1.0)


def test_dc_layer_rules() -> None:
    x = _ar1([0.99 * np.exp(2j * np.pi * 40 * DT), 0.995], 10_000, seed=13)
    psd = lf.pfc.mode_psd(x, dt=DT)
    study = lf.pfc.fit_peaks(psd, dc_sigma2="max")
    for m in range(2):
        dc = study.peaks[m][0]
        assert dc.kind == "dc" and dc.freq_hz == 0.0 and dc.alpha == 0.999
        # The study's rule, in the AR(1) unit P = S / dt.
        assert dc.sigma2 == pytest.approx(psd.psd[m].max() / DT)
    matched = lf.pfc.fit_peaks(psd, dc_sigma2="matched")
    dc = matched.peaks[0][0]
    assert lf.pfc.ar1_psd(0.0, dc.alpha, dc.sigma2, dt=DT) == pytest.approx(
        psd.psd[0, psd.dc_index]
    )
    fitted = lf.pfc.fit_peaks(psd, fit_dc=True)
    dc = fitted.peaks[1][0]
    assert fitted.summary.n_dc_failed == 0
    assert dc.alpha_abs == pytest.approx(0.995, abs=0.002)
    assert dc.variance == pytest.approx(2.0 / (1 - 0.995**2), rel=0.3)


def test_real_signal_gives_mirrored_peaks() -> None:
    # A real vibration (like Keck tip/tilt) shows at +f and -f with conjugate alphas.
    rng = np.random.default_rng(14)
    t = np.arange(8192) * 1e-3
    x = np.sin(2 * np.pi * 29.0 * t + 0.3) + 0.05 * rng.normal(size=t.size)
    fit = lf.pfc.fit_peaks(lf.pfc.mode_psd(x[:, None], dt=1e-3, nperseg=1024))
    fitted = sorted((p for p in fit.peaks[0] if p.kind == "fit"), key=lambda p: p.freq_hz)
    assert len(fitted) == 2
    assert fitted[0].freq_hz == pytest.approx(-29.0, abs=0.3)
    assert fitted[1].freq_hz == pytest.approx(29.0, abs=0.3)
    assert fitted[0].alpha == pytest.approx(np.conj(fitted[1].alpha), abs=1e-3)


def test_mirror_of_the_hermitian_half_equals_fitting_every_mode() -> None:
    rng = np.random.default_rng(15)
    n = 8
    base = rng.normal(size=(4096 + n, n))
    frames = np.stack([base[t : t + n] for t in range(4096)])  # moves along -y
    frames = frames + 0.1 * rng.normal(size=frames.shape)
    coeffs = lf.transforms.decompose(frames).reshape(4096, n * n)
    kk, ll = lf.transforms.mode_grid(n)
    modes = list(zip(kk.ravel().tolist(), ll.ravel().tolist(), strict=True))
    psd = lf.pfc.mode_psd(coeffs, dt=DT, nperseg=512)
    full = lf.pfc.fit_peaks(psd, modes=modes)
    half = lf.transforms.hermitian_half(n).ravel()
    psd_half = ModePSD(psd.freqs_hz, psd.psd[half], DT, 512, psd.noverlap, psd.n_frames)
    mirrored = lf.pfc.mirror_peaks(
        lf.pfc.fit_peaks(psd_half, modes=[m for m, h in zip(modes, half, strict=True) if h]), n
    )
    assert mirrored.modes == full.modes
    compared = 0
    for a, b in zip(full.peaks, mirrored.peaks, strict=True):
        fa = sorted((p for p in a if p.kind == "fit"), key=lambda p: p.freq_hz)
        fb = sorted((p for p in b if p.kind == "fit"), key=lambda p: p.freq_hz)
        assert len(fa) == len(fb)
        for p, q in zip(fa, fb, strict=True):
            assert (p.k, p.l) == (q.k, q.l)
            assert p.freq_hz == pytest.approx(q.freq_hz, abs=1e-6)
            assert p.alpha == pytest.approx(q.alpha, abs=1e-8)
            assert p.sigma2 == pytest.approx(q.sigma2, rel=1e-6)
            compared += 1
    assert compared > 20


def test_peak_conjugate_and_variance() -> None:
    p = Peak(3, -24, 12.5, 0.99 * np.exp(0.1j), 2.0, "fit")
    q = p.conjugate(48)
    assert (q.k, q.l, q.freq_hz, q.kind) == (-3, -24, -12.5, "fit")
    assert q.alpha == pytest.approx(np.conj(p.alpha))
    assert p.variance == pytest.approx(2.0 / (1 - 0.99**2))


# --- noise -----------------------------------------------------------------------------------


def test_noise_floor_estimate_is_unbiased_for_white_noise() -> None:
    rng = np.random.default_rng(16)
    # The AR(1) floor s2 / (1 + |a|)^2 = 5e-4 per frame is 0.1 % of the noise.
    signal = _ar1(np.full(8, 0.9995 * np.exp(2j * np.pi * 30 * DT)), 10_000, seed=17, s2=2e-3)
    noise_var = 0.5  # per frame, complex: E|v|^2
    noise = np.sqrt(noise_var / 2) * (
        rng.normal(size=signal.shape) + 1j * rng.normal(size=signal.shape)
    )
    est = lf.pfc.estimate_noise_var(lf.pfc.mode_psd(signal + noise, dt=DT))
    # The median of 512 bins of ~33-dof estimates: sigma ~1.5 % per mode.
    np.testing.assert_allclose(est, noise_var, rtol=0.07)
    mean_est = lf.pfc.estimate_noise_var(lf.pfc.mode_psd(signal + noise, dt=DT), statistic="mean")
    np.testing.assert_allclose(mean_est, noise_var, rtol=0.07)


# --- bad input -------------------------------------------------------------------------------


def test_bad_inputs_raise() -> None:
    x = np.zeros((2048, 2), dtype=complex)
    with pytest.raises(ValueError, match="coeffs must be 2-D"):
        lf.pfc.mode_psd(x[:, 0], dt=DT)
    with pytest.raises(ValueError, match="fewer than nperseg=1024"):
        lf.pfc.mode_psd(x[:1000], dt=DT)
    with pytest.raises(ValueError, match="noverlap must be < nperseg"):
        lf.pfc.mode_psd(x, dt=DT, nperseg=256, noverlap=256)
    with pytest.raises(ValueError, match="dt must be > 0"):
        lf.pfc.mode_psd(x, dt=0.0)
    bad = x.copy()
    bad[5, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        lf.pfc.mode_psd(bad, dt=DT)
    psd = lf.pfc.mode_psd(x + 1.0, dt=DT, nperseg=256)
    with pytest.raises(ValueError, match="modes must give one"):
        lf.pfc.fit_peaks(psd, modes=[(0, 0)])
    with pytest.raises(ValueError, match="alpha_range"):
        lf.pfc.fit_peaks(psd, alpha_range=(0.99, 0.9))
    with pytest.raises(ValueError, match="refine must be"):
        lf.pfc.fit_peaks(psd, refine="lsq")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="dc_sigma2"):
        lf.pfc.fit_peaks(psd, dc_sigma2="huge")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="psd must be a ModePSD"):
        lf.pfc.fit_peaks(x)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="band must satisfy"):
        lf.pfc.estimate_noise_var(psd, band=(0.6, 0.5))
    with pytest.raises(ValueError, match="alpha must satisfy"):
        lf.pfc.ar1_welch_psd(0.0, 1.0, 1.0, dt=DT, nperseg=64)
    fit = lf.pfc.fit_peaks(psd, modes=[(1, 0), (2, 0)])
    with pytest.raises(ValueError, match="neither mode"):
        lf.pfc.mirror_peaks(fit, 4)


def test_plot_psd_peaks_draws_the_fits_and_wind_lines() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lqgfourier.plotting import plot_psd_peaks

    alphas = [0.998 * np.exp(2j * np.pi * 30 * DT), 0.998 * np.exp(2j * np.pi * -60 * DT)]
    x = _ar1(alphas, 8192, seed=21)
    psd = lf.pfc.mode_psd(x, dt=DT)
    fit = lf.pfc.fit_peaks(psd, modes=[(3, 1), (-2, 5)])
    fig, ax = plt.subplots()
    try:
        out = plot_psd_peaks(psd, fit, (3, 1), wind_hz=[30.0], ax=ax)
        assert out is ax
        # The PSD, one fitted peak, the wind line.
        assert len(ax.get_lines()) == 3
        assert ax.get_title() == "mode (3, 1)"
        with pytest.raises(ValueError, match="not among the fitted modes"):
            plot_psd_peaks(psd, fit, (9, 9), ax=ax)
        with pytest.raises(ValueError, match="psd has 1 modes but fit has 2"):
            single = ModePSD(psd.freqs_hz, psd.psd[:1], DT, psd.nperseg)
            plot_psd_peaks(single, fit, 0, ax=ax)
    finally:
        plt.close(fig)
