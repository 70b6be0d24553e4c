"""Wind-layer identification from the modes' peaks, layer peaks, the study's table.

Expected velocities are the ones used to build the data (synthetic peaks, synthetic AR(1)
modes, hcipy atmospheres of known profile); expected frequencies come from
``lf.transforms.wind_frequency_hz`` (the conventions page's formula, implemented independently of
:mod:`lqgfourier.wind`); expected counts in the identification table are counted by hand.
The hcipy targets (issue 3: velocity within 0.2 m/s, >= 95 % of the resolvable modes
identified within 2 Hz) are the slow tests at the end.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal

import lqgfourier as lf
from lqgfourier.pfc import FitSummary, Peak, PeakFit

DT = 5e-4


def _synthetic_peaks(
    velocities: list[tuple[float, float]], *, n: int, diameter: float, seed: int
) -> list[list[Peak]]:
    """One peak per layer per mode at the wind frequency plus 0.3 Hz noise, and one
    random outlier peak in a third of the modes."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(-n // 2 + 1, n // 2):
        for l in range(0, n // 2):
            if k <= 0 and l == 0:
                continue
            peaks = []
            for vx, vy in velocities:
                nu = float(lf.transforms.wind_frequency_hz(k, l, vx, vy, diameter))
                if abs(nu) > 2.0:
                    nu += rng.normal(scale=0.3)
                    peaks.append(Peak(k, l, nu, 0.998 * np.exp(2j * np.pi * nu * DT), 1.0, "fit"))
            if rng.uniform() < 1 / 3:
                nu = rng.uniform(-100, 100)
                peaks.append(Peak(k, l, nu, 0.99 * np.exp(2j * np.pi * nu * DT), 0.1, "fit"))
            out.append(peaks)
    return out


def test_two_layers_from_noisy_synthetic_peaks() -> None:
    truth = [(4.0, -9.0), (-15.0, 3.0)]
    peaks = _synthetic_peaks(truth, n=32, diameter=8.0, seed=1)
    layers = lf.pfc.identify_layers(peaks, diameter=8.0, n=32)
    assert len(layers) == 2
    found = sorted((round(layer.vx), round(layer.vy)) for layer in layers)
    assert found == sorted((round(vx), round(vy)) for vx, vy in truth)
    for layer in layers:
        vx, vy = min(truth, key=lambda v: math.hypot(v[0] - layer.vx, v[1] - layer.vy))
        # ~450 peaks with 0.3 Hz noise and |k| up to 15 over D = 8 m: sigma ~ 0.01 m/s.
        assert math.hypot(layer.vx - vx, layer.vy - vy) < 0.05
        # 0.3 Hz noise, plus the ~2 % of outliers that fall within the 2 Hz tolerance.
        assert 0.25 < layer.rms_residual_hz < 0.6
        assert layer.alpha_abs == pytest.approx(0.998)
        assert 0.4 < layer.power_share < 0.6  # equal variances per layer, outliers 5 %
        assert layer.speed == pytest.approx(math.hypot(vx, vy), abs=0.05)


def test_no_fitted_peaks_gives_no_layer() -> None:
    assert lf.pfc.identify_layers([[Peak(1, 0, 0.0, 0.999, 1.0, "dc")]], diameter=8.0) == []


def test_nyquist_modes_are_ignored_with_n() -> None:
    # Only k = -n/2 modes carry peaks (of the wrong sign half of the time): no layer.
    peaks = [[Peak(-8, l, float(l), 0.99, 1.0, "fit")] for l in range(-7, 8) if l]
    assert lf.pfc.identify_layers(peaks, diameter=8.0, n=16) == []


def test_identify_layers_from_synthetic_ar1_modes() -> None:
    # Every mode of a 16 x 16 grid an AR(1) at its wind frequency: PSDs, fits, vote.
    n, diameter, vx, vy = 16, 2.0, -3.0, 1.5
    kk, ll = lf.transforms.mode_grid(n)
    half = lf.transforms.hermitian_half(n).ravel()
    k, l = kk.ravel()[half], ll.ravel()[half]
    nu = lf.transforms.wind_frequency_hz(k, l, vx, vy, diameter)
    alpha = 0.997 * np.exp(2j * np.pi * nu * DT)
    rng = np.random.default_rng(2)
    w = rng.normal(size=(8192, k.size)) + 1j * rng.normal(size=(8192, k.size))
    x = np.stack([scipy.signal.lfilter([1], [1, -a], w[:, i]) for i, a in enumerate(alpha)], 1)
    modes = list(zip(k.tolist(), l.tolist(), strict=True))
    fit = lf.pfc.fit_peaks(lf.pfc.mode_psd(x, dt=DT), modes=modes)
    layers = lf.pfc.identify_layers(fit, diameter=diameter, n=n)
    assert len(layers) == 1
    assert math.hypot(layers[0].vx - vx, layers[0].vy - vy) < 0.05


def test_layer_peaks_frequencies_and_variance_split() -> None:
    layers = [
        lf.pfc.WindLayer(2.0, 13.5, 0.6, 100, 0.997, 0.2),
        lf.pfc.WindLayer(-7.0, 1.0, 0.2, 80, 0.995, 0.2),
    ]
    modes = [(-19, -15), (3, 4), (0, 0)]
    variance = np.array([4.0, 1.0, 2.0])
    out = lf.pfc.layer_peaks(layers, modes, diameter=8.0, dt=DT, variance=variance)
    for (k, l), peaks, var in zip(modes, out, variance, strict=True):
        assert [p.kind for p in peaks] == ["wind", "wind"]
        expected = sorted(
            float(lf.transforms.wind_frequency_hz(k, l, layer.vx, layer.vy, 8.0))
            for layer in layers
        )
        np.testing.assert_allclose(sorted(p.freq_hz for p in peaks), expected)
        # Shares 0.6 : 0.2 normalised to 0.75 : 0.25 of the mode's variance.
        assert sum(p.variance for p in peaks) == pytest.approx(var)
        for p in peaks:
            assert np.angle(p.alpha) == pytest.approx(2 * np.pi * p.freq_hz * DT)
    merged = lf.pfc.layer_peaks(layers, [(0, 0)], diameter=8.0, dt=DT, merge_hz=1.0)
    (p,) = merged[0]
    assert p.freq_hz == 0.0 and p.alpha_abs == pytest.approx(0.997)
    assert p.variance == pytest.approx(1.0)
    with pytest.raises(ValueError, match="variance must have one value per mode"):
        lf.pfc.layer_peaks(layers, modes, diameter=8.0, dt=DT, variance=[1.0])


def _fit(modes: tuple[tuple[int, int], ...], peaks: tuple[tuple[Peak, ...], ...]) -> PeakFit:
    status = tuple("fit" if any(p.kind == "fit" for p in mp) else "dc-only" for mp in peaks)
    summary = FitSummary(len(modes), status.count("fit"), status.count("dc-only"), 0, 0, 0, 0, 0,
                         0, 0, 0)  # fmt: skip
    return PeakFit(peaks, modes, status, summary, 1.95, DT)


def test_fill_unresolved_only_touches_dc_only_modes() -> None:
    dc = Peak(1, 0, 0.0, 0.999, 5.0, "dc")
    own = Peak(2, 1, -10.0, 0.99, 1.0, "fit")
    fit = _fit(((1, 0), (2, 1)), ((dc,), (Peak(2, 1, 0.0, 0.999, 5.0, "dc"), own)))
    layer = lf.pfc.WindLayer(1.0, 0.0, 1.0, 50, 0.996, 0.1)
    filled = lf.pfc.fill_unresolved(fit, [layer], diameter=8.0, variance=[3.0, 1.0])
    assert filled.status == ("wind", "fit")
    assert filled.peaks[1] == fit.peaks[1]
    assert filled.peaks[0][0] == dc
    (extra,) = filled.peaks[0][1:]
    assert extra.kind == "wind" and extra.freq_hz == pytest.approx(-1 / 8)
    assert extra.variance == pytest.approx(3.0)


def test_peak_identification_counts_by_hand() -> None:
    # Layer (8, 0) m/s with D = 8 m: mode (k, 0) expects -k Hz; layer (0, 4): -l/2 Hz.
    modes = ((1, 0), (3, 0), (5, 0), (6, 2), (0, 6))
    peaks = (
        (Peak(1, 0, -1.0, 0.99, 1.0, "fit"),),  # unresolvable (|nu| < 1.95), found
        (Peak(3, 0, -4.5, 0.99, 1.0, "fit"),),  # 1.5 Hz off: found
        (Peak(5, 0, -7.5, 0.99, 1.0, "fit"),),  # 2.5 Hz off: not found
        (Peak(6, 2, -1.0, 0.99, 5.0, "fit"), Peak(6, 2, -6.2, 0.99, 1.0, "fit")),
        (Peak(0, 6, 0.0, 0.999, 1.0, "dc"),),  # expects 0 Hz: unresolvable, DC not counted
    )
    fit = _fit(modes, peaks)
    table = lf.pfc.peak_identification(fit, [(8.0, 0.0)], diameter=8.0)
    (row,) = table.rows
    assert (row.n_modes, row.n_found, row.n_resolvable, row.n_found_resolvable) == (5, 3, 3, 2)
    assert row.fraction_resolvable == pytest.approx(2 / 3)
    strongest = lf.pfc.peak_identification(fit, [(8.0, 0.0)], diameter=8.0, criterion="strongest")
    assert strongest.rows[0].n_found == 2  # mode (6, 2): its strongest peak is at -1 Hz
    two = lf.pfc.peak_identification(fit, [(8.0, 0.0), (0.0, 4.0)], diameter=8.0)
    # Layer (0, 4) expects 0, 0, 0, -1, -3 Hz: found in (1, 0) and (6, 2) (peaks at -1 Hz);
    # only (0, 6) is resolvable (3 Hz from 0 Hz and from layer (8, 0)'s 0 Hz), not found.
    second = two.rows[1]
    assert (second.n_found, second.n_resolvable, second.n_found_resolvable) == (2, 1, 0)
    # Layer (8, 0): (1, 0) and (0, 6) are within 1.95 Hz of the other layer or of DC.
    assert (two.rows[0].n_resolvable, two.rows[0].n_found_resolvable) == (3, 2)
    assert "3 / 5" in table.table()
    with pytest.raises(ValueError, match="criterion"):
        lf.pfc.peak_identification(fit, [(8.0, 0.0)], diameter=8.0, criterion="best")
    with pytest.raises(ValueError, match="true_velocities is empty"):
        lf.pfc.peak_identification(fit, [], diameter=8.0)


def test_bad_inputs_raise() -> None:
    with pytest.raises(ValueError, match="diameter must be > 0"):
        lf.pfc.identify_layers([], diameter=0.0)
    with pytest.raises(ValueError, match="v_step"):
        lf.pfc.identify_layers([], diameter=8.0, v_max=1.0, v_step=2.0)
    with pytest.raises(ValueError, match="Peak objects"):
        lf.pfc.identify_layers([[1.0]], diameter=8.0)
    with pytest.raises(ValueError, match="alpha_abs"):
        lf.pfc.layer_peaks([lf.pfc.WindLayer(1, 1, 1, 1, 1.0, 0)], [(1, 1)], diameter=8.0, dt=DT)


# --- the targets on hcipy atmospheres (48 x 48, 10 000 frames) -------------------------


def _pipeline(profile: str, seed: int) -> tuple[PeakFit, list[lf.pfc.WindLayer], lf.Screens]:
    screens = lf.atmosphere.simulate(profile, n_frames=10_000, seed=seed, progress=False)
    n = screens.n
    half = lf.transforms.hermitian_half(n).ravel()
    kk, ll = lf.transforms.mode_grid(n)
    modes = list(zip(kk.ravel()[half].tolist(), ll.ravel()[half].tolist(), strict=True))
    coeffs = np.concatenate(
        [
            lf.transforms.decompose(screens.phase[s : s + 2000], screens.pupil).reshape(-1, n * n)[
                :, half
            ]
            for s in range(0, screens.n_frames, 2000)
        ]
    )
    fit = lf.pfc.fit_peaks(lf.pfc.mode_psd(coeffs, dt=screens.dt), modes=modes)
    layers = lf.pfc.identify_layers(fit, diameter=screens.diameter, n=n)
    return lf.pfc.mirror_peaks(fit, n), layers, screens


@pytest.mark.slow
@pytest.mark.parametrize("profile", ["single-14", "single-7"])
def test_single_layer_targets(profile: str) -> None:
    fit, layers, screens = _pipeline(profile, seed=1)
    (truth,) = lf.atmosphere.profile(profile)
    assert len(layers) == 1
    # Issue 3: velocity within 0.2 m/s (measured 0.11 and 0.09 m/s, seed 1).
    assert math.hypot(layers[0].vx - truth.vx, layers[0].vy - truth.vy) < 0.2
    (row,) = lf.pfc.peak_identification(fit, [truth], diameter=screens.diameter).rows
    assert row.n_modes == 2304
    # Issue 3: >= 95 % of the resolvable modes (study: 1989 and 1909 of 2304 in all).
    assert row.fraction_resolvable >= 0.95
    assert row.n_found > {"single-14": 1989, "single-7": 1909}[profile]


@pytest.mark.slow
def test_maunakea_layers_are_found() -> None:
    _, layers, _ = _pipeline("maunakea", seed=1)
    truth = lf.atmosphere.profile("maunakea", seed=1)
    # Measured (seed 1): all 7 layers, each within 0.14 m/s.
    matched = 0
    for t in truth:
        best = min(layers, key=lambda layer: math.hypot(layer.vx - t.vx, layer.vy - t.vy))
        matched += math.hypot(best.vx - t.vx, best.vy - t.vy) < 0.3
    assert matched == 7
    assert len(layers) == 7


# -- the layer-only model of PFC's low-order modes ---------------------------------------------
def _two_layer_fit() -> tuple[PeakFit, list[lf.pfc.WindLayer]]:
    """Two layers carrying 0.8 and 0.2 of every mode (16 m grid, 1.95 Hz resolution).

    Where both layers and DC are resolved each gets its own peak; elsewhere (the low-order
    modes) a single merged peak holds all of the mode's variance at one layer's frequency,
    as the PSD fits give it: summing peaks over all modes (the vote's power_share) then
    credits that layer with the merged power.
    """
    layers = [
        lf.pfc.WindLayer(13.0, -4.0, 0.5, 100, 0.998, 0.1),
        lf.pfc.WindLayer(-6.0, 2.0, 0.5, 100, 0.997, 0.1),
    ]
    modes, peaks = [], []
    for k in range(-12, 13):
        for l in range(0, 13):
            nus = [float(layer.frequency_hz(k, l, 16.0)) for layer in layers]
            var = 1.0 / (1 + k * k + l * l)  # low modes carry most of the power
            resolved = min(abs(nus[0]), abs(nus[1]), abs(nus[0] - nus[1])) >= 2 * 1.95
            shares = (0.8, 0.2) if resolved else (1.0, 0.0)
            mode = [Peak(k, l, 0.0, 0.999, 0.1 * var, "dc")]
            for nu, share in zip(nus, shares, strict=True):
                if share:
                    alpha = 0.99 * np.exp(2j * np.pi * nu * DT)
                    mode.append(Peak(k, l, nu, complex(alpha), share * var * (1 - 0.99**2), "fit"))
            modes.append((k, l))
            peaks.append(tuple(mode))
    return _fit(tuple(modes), tuple(peaks)), layers


def test_layer_shares_use_the_resolved_modes_only() -> None:
    fit, layers = _two_layer_fit()
    # The construction's weights exactly: every resolved mode has fractions (0.8, 0.2).
    np.testing.assert_allclose(
        lf.pfc.layer_shares(fit, layers, diameter=16.0), [0.8, 0.2], rtol=1e-12
    )
    # Summing over every mode instead, as the vote's power_share does, is biased by the
    # merged low-order peaks (an independent computation from the same peaks).
    total = np.zeros(2)
    for (k, l), mode_peaks in zip(fit.modes, fit.peaks, strict=True):
        nus = np.array([float(layer.frequency_hz(k, l, 16.0)) for layer in layers])
        for p in mode_peaks:
            if p.kind == "fit":
                total[int(np.argmin(np.abs(nus - p.freq_hz)))] += p.variance
    assert total[0] / total.sum() > 0.9
    # No mode with every layer resolved: the normalised power shares.
    few = lf.pfc.layer_shares(fit, layers, diameter=16.0, min_separation=100.0)
    np.testing.assert_allclose(few, [0.5, 0.5])
    assert lf.pfc.layer_shares(fit, [], diameter=16.0).shape == (0,)
    with pytest.raises(ValueError, match="fit must be a PeakFit"):
        lf.pfc.layer_shares([], layers, diameter=16.0)  # type: ignore[arg-type]


def test_layer_model_peaks_terms() -> None:
    layers = [
        lf.pfc.WindLayer(2.0, 13.5, 0.6, 100, 0.997, 0.2),
        lf.pfc.WindLayer(-7.0, 1.0, 0.2, 80, 0.995, 0.2),
        lf.pfc.WindLayer(5.0, 5.0, 0.1, 60, 0.99, 0.2),
    ]
    modes = [(-19, -15), (3, 4), (0, 0)]
    out = lf.pfc.layer_model_peaks(
        layers, modes, diameter=8.0, dt=DT, shares=[3.0, 1.0, 0.0], variance=[4.0, 1.0, 2.0],
        radius=0.9999,
    )  # fmt: skip
    for (k, l), terms, var in zip(modes[:2], out[:2], [4.0, 1.0], strict=True):
        # One term per layer of nonzero share, at its exact frequency, |alpha| = radius,
        # driven by share * variance * (1 - |a_layer|^2); no DC term.
        assert [t.kind for t in terms] == ["wind", "wind"]
        nu = lf.transforms.wind_frequency_hz
        expected = {
            float(nu(k, l, 2.0, 13.5, 8.0)): 0.75 * var * (1 - 0.997**2),
            float(nu(k, l, -7.0, 1.0, 8.0)): 0.25 * var * (1 - 0.995**2),
        }
        assert sorted(t.freq_hz for t in terms) == pytest.approx(sorted(expected))
        for t in terms:
            key = min(expected, key=lambda f, t=t: abs(f - t.freq_hz))
            assert t.sigma2 == pytest.approx(expected[key], rel=1e-12)
            assert t.alpha_abs == pytest.approx(0.9999, rel=1e-12)
            assert np.angle(t.alpha) == pytest.approx(2 * np.pi * t.freq_hz * DT, abs=1e-12)
    # Mode (0, 0): both layers at 0 Hz, one alpha, so one term with the summed variance.
    (dc,) = out[2]
    assert dc.freq_hz == 0.0
    assert dc.sigma2 == pytest.approx(2.0 * (0.75 * (1 - 0.997**2) + 0.25 * (1 - 0.995**2)))
    with pytest.raises(ValueError, match="radius must lie in"):
        lf.pfc.layer_model_peaks(layers, modes, diameter=8.0, dt=DT, shares=[1, 1, 1],
                               variance=[1, 1, 1], radius=1.0)  # fmt: skip
    with pytest.raises(ValueError, match="shares must be 3 finite values"):
        lf.pfc.layer_model_peaks(layers, modes, diameter=8.0, dt=DT, shares=[1, 1],
                               variance=[1, 1, 1])  # fmt: skip
    with pytest.raises(ValueError, match="variance must be finite"):
        lf.pfc.layer_model_peaks(layers, modes, diameter=8.0, dt=DT, shares=[1, 1, 1],
                               variance=[1, 1])  # fmt: skip
