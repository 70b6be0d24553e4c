"""The boiling generator against the theory: per-mode AR(1) statistics, structure function,
wind sign, presets, streaming and validation.

The expected numbers come from the formulas of the model written out here (Srinath et al.
2015: ``c(t + 1) = a exp(-2 pi i (k vx + l vy) dt / D) c(t) + w``, ``a = exp(-dt / tau)``)
and from the von Karman PSD ``0.023 r0^(-5/3) (f^2 + L0^-2)^(-11/6)``, never from the
generator's own arrays.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import lqgfourier as lf
from lqgfourier.atmosphere import (
    BoilingLayer,
    EddyTurnover,
    Schedule,
    WindChange,
    boiling_model,
    boiling_profile,
    simulate_boiling,
)

R0, L0, WAVELENGTH = 0.15, 25.0, 500.0


def _von_karman_power(n: int, side_m: float) -> np.ndarray:
    """``E|fft2 coefficient|^2`` (nm^2) of a periodic von Karman screen, numpy's FFT layout.

    Fourier-series coefficients of a field of side G have variance ``Phi(f) / G^2``; fft2
    multiplies them by ``n^2``. Piston and the Nyquist row and column are not simulated.
    """
    f = np.fft.fftfreq(n, d=side_m / n)
    fx, fy = np.meshgrid(f, f)
    phi = 0.023 * R0 ** (-5 / 3) * (fx**2 + fy**2 + L0**-2) ** (-11 / 6)
    power = phi / side_m**2 * n**4 * (WAVELENGTH / (2 * np.pi)) ** 2
    power[0, 0] = 0.0
    if n % 2 == 0:
        power[n // 2, :] = power[:, n // 2] = 0.0
    return power


def _expected_alpha(n: int, side_m: float, dt: float, layer: tuple[float, float, np.ndarray]):
    vx, vy, a = layer
    k = np.rint(np.fft.fftfreq(n, d=1 / n))
    kx, ky = np.meshgrid(k, k)
    return a * np.exp(-2j * np.pi * (kx * vx + ky * vy) * dt / side_m)


def _half_plane(n: int) -> np.ndarray:
    """One mode of each conjugate pair, piston and Nyquist modes excluded."""
    k = np.rint(np.fft.fftfreq(n, d=1 / n)).astype(int)
    kx, ky = np.meshgrid(k, k)
    keep = (kx > 0) | ((kx == 0) & (ky > 0))
    if n % 2 == 0:
        keep &= (np.abs(kx) != n // 2) & (np.abs(ky) != n // 2)
    return keep


@pytest.mark.parametrize("k_dependent", [False, True])
def test_each_mode_is_the_ar1_of_the_theory(k_dependent: bool) -> None:
    # Periodic screens (pad_factor=1) of one layer: the lag-1 correlation of every mode is
    # a(f) exp(-2 pi i (k vx + l vy) dt / D), and its variance the von Karman power. The
    # least-squares estimate of a complex AR(1) coefficient from T frames has
    # E|rho_hat - rho|^2 = (1 - |rho|^2) / T, so the normalised squared errors |z|^2
    # average 1; over the 112 independent modes of a 16 x 16 grid the mean has a standard
    # error of about 0.1: [0.7, 1.3] is 3 sigma. A wrong wind sign (rho conjugated) gives
    # |z|^2 ~ T |2 Im rho|^2 / (1 - |rho|^2), thousands, as would a wrong a.
    n, diameter, dt, n_frames = 16, 8.0, 1e-3, 4000
    vx, vy = 4.0, -3.0
    f = np.fft.fftfreq(n, d=diameter / n)
    f_abs = np.hypot(*np.meshgrid(f, f))
    f_abs[0, 0] = 1 / diameter
    if k_dependent:
        tau = EddyTurnover(u_rms=200.0, L0=L0)  # fast boiling: |a| from 0.92 to 0.98
        a = np.exp(-dt / (L0 ** (1 / 3) * np.maximum(f_abs, 1 / L0) ** (-2 / 3) / 200.0))
    else:
        tau, a = 0.01, np.full((n, n), math.exp(-0.1))
    layers = [BoilingLayer(vx, vy, tau_s=tau)]
    kw = {"n": n, "diameter": diameter, "dt": dt, "pad_factor": 1}
    screens = simulate_boiling(layers, n_frames=n_frames, seed=2, dtype=np.float64, **kw)
    rho = _expected_alpha(n, diameter, dt, (vx, vy, a))
    power = _von_karman_power(n, diameter)

    model = boiling_model(layers, **kw)
    assert model.periodic and model.alpha.shape == (1, n, n)
    np.testing.assert_allclose(model.alpha[0], rho, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(model.variance[0], power, rtol=1e-12)
    np.testing.assert_allclose(model.sigma2[0], (1 - np.abs(rho) ** 2) * power, rtol=1e-12)

    c = np.fft.fft2(screens.phase)
    keep = _half_plane(n)
    rho_hat = np.sum(c[1:] * np.conj(c[:-1]), axis=0) / np.sum(np.abs(c[:-1]) ** 2, axis=0)
    z2 = np.abs(rho_hat - rho) ** 2 / ((1 - np.abs(rho) ** 2) / n_frames)
    assert 0.7 < z2[keep].mean() < 1.3, z2[keep].mean()
    # Per-mode variances: an AR(1) of |rho| ~ 0.9 over 4000 frames has ~400 effective
    # samples (5 % scatter per mode); their mean over 112 modes is within 0.5 %, so 3 %
    # is > 5 sigma and still catches a factor in the normalisation.
    ratio = np.mean(np.abs(c) ** 2, axis=0)[keep] / power[keep]
    assert ratio.mean() == pytest.approx(1.0, abs=0.03)
    # Piston and the Nyquist modes are not simulated; the screens are real.
    assert np.abs(c[:, 0, 0]).max() < 1e-6 * np.abs(c).max()
    assert np.abs(c[:, n // 2, :]).max() < 1e-6 * np.abs(c).max()


def test_two_layers_add_their_correlations() -> None:
    # Independent layers: the mode's lag-1 correlation is sum_j P_j rho_j / sum_j P_j, with
    # P_j the layer's share (cn2 weights 1 and 3) of the von Karman power.
    n, diameter, dt, n_frames = 16, 8.0, 1e-3, 4000
    layers = [
        BoilingLayer(6.0, 0.0, cn2_weight=1.0, tau_s=0.02),
        BoilingLayer(-2.0, 5.0, cn2_weight=3.0, tau_s=0.005),
    ]
    kw = {"n": n, "diameter": diameter, "dt": dt, "pad_factor": 1}
    screens = simulate_boiling(layers, n_frames=n_frames, seed=4, dtype=np.float64, **kw)
    rho1 = _expected_alpha(n, diameter, dt, (6.0, 0.0, math.exp(-dt / 0.02)))
    rho2 = _expected_alpha(n, diameter, dt, (-2.0, 5.0, math.exp(-dt / 0.005)))
    rho = 0.25 * rho1 + 0.75 * rho2
    c = np.fft.fft2(screens.phase)
    keep = _half_plane(n)
    rho_hat = np.sum(c[1:] * np.conj(c[:-1]), axis=0) / np.sum(np.abs(c[:-1]) ** 2, axis=0)
    # The sum of two AR(1) terms is not AR(1), so (1 - |rho|^2) / T is only the scale of the
    # estimator's error here (its exact variance has other terms of the same order).
    z2 = np.abs(rho_hat - rho) ** 2 / ((1 - np.abs(rho) ** 2) / n_frames)
    assert 0.5 < z2[keep].mean() < 2.0, z2[keep].mean()
    model = boiling_model(layers, **kw)
    np.testing.assert_allclose(model.variance.sum(axis=0), _von_karman_power(n, diameter))
    np.testing.assert_allclose(model.variance[1], 0.75 * _von_karman_power(n, diameter))
    mixed = np.sum(model.variance * model.alpha, axis=0)[keep] / model.variance.sum(0)[keep]
    np.testing.assert_allclose(mixed, rho[keep], rtol=1e-12)


def test_structure_function_matches_von_karman() -> None:
    # As the frozen-flow test (tests/test_atmosphere.py): D(r) of the screens against the
    # closed form. tau = dt makes consecutive frames nearly independent (correlation
    # e^-1), so 400 frames are ~250 independent 8 m screens; four seeds scattered by 1-2 %
    # around the grid's own expectation. The 16 m periodic grid (pad_factor 2) misses the
    # power below 1/16 cycles/m and at the Nyquist frequency: its expectation, the sum
    # over its modes of 2 P(k) (1 - cos(2 pi k r / G)), is 0.958 / 0.972 / 0.970 of von
    # Karman at 2 / 4 / 8 pixels. Both comparisons: 5 % to the grid's sum, 10 % to von
    # Karman.
    screens = simulate_boiling(
        [BoilingLayer(10.0, 3.0, tau_s=0.01)], n_frames=400, dt=0.01, seed=11, dtype=np.float64
    )
    big_n, side = 96, 16.0
    power = _von_karman_power(big_n, side) / big_n**4  # variance of each Fourier term
    fx = np.fft.fftfreq(big_n, d=side / big_n)[None, :]
    for d in (2, 4, 8):
        r = d * screens.pixel_scale_m
        grid_sum = 2 * np.sum(power * (1 - np.cos(2 * np.pi * fx * r)))
        closed = lf.atmosphere.von_karman_structure_function(r, r0=R0, L0=L0)
        dx = np.mean((screens.phase[:, :, d:] - screens.phase[:, :, :-d]) ** 2)
        dy = np.mean((screens.phase[:, d:, :] - screens.phase[:, :-d, :]) ** 2)
        for measured in (dx, dy):
            assert measured / grid_sum == pytest.approx(1.0, abs=0.05), (d, measured / grid_sum)
            assert measured / closed == pytest.approx(1.0, abs=0.10), (d, measured / closed)


@pytest.mark.parametrize(("vx", "vy"), [(10.0, 0.0), (0.0, 10.0), (-10.0, 5.0), (5.0, -10.0)])
def test_wind_moves_boiling_turbulence_towards_plus_velocity(vx: float, vy: float) -> None:
    # docs/conventions.rst, as for hcipy's screens: 48 px over 8 m, frames 0.01 s apart, so
    # 10 frames move the content by (vx, vy) * 0.1 s / (1/6 m) = 6 px per 10 m/s. The
    # layer boils (tau 3 s: 97 % correlation left after 0.1 s) on the default 2x grid; the
    # boiling of the large scales moves the correlation peak: over 8 seeds and these 4
    # winds the sub-pixel shift was off by 0.2 px RMS, 0.44 px at most. 1.5 px allows that
    # 3 times over; the opposite sign is off by 12 px, a wrong axis by 6 px or more.
    layer = BoilingLayer(vx, vy, tau_s=3.0)
    s = simulate_boiling([layer], n_frames=11, dt=0.01, seed=7)
    sy, sx = lf.atmosphere.frame_shift(s.phase[0], s.phase[10], max_shift=8)
    assert sx == pytest.approx(vx * 0.6, abs=1.5)
    assert sy == pytest.approx(vy * 0.6, abs=1.5)


def test_frames_do_not_depend_on_the_run_length_and_seed() -> None:
    kw = {"n": 16, "seed": 5, "dtype": np.float64}
    short = simulate_boiling("maunakea-boiling", n_frames=40, **kw)
    long = simulate_boiling("maunakea-boiling", n_frames=300, **kw)
    np.testing.assert_array_equal(short.phase, long.phase[:40])
    again = simulate_boiling("maunakea-boiling", n_frames=40, **kw)
    np.testing.assert_array_equal(again.phase, short.phase)
    other = simulate_boiling("maunakea-boiling", n_frames=40, **(kw | {"seed": 6}))
    assert not np.allclose(other.phase, short.phase)


def test_presets() -> None:
    for name, base in (("single-7-boiling", "single-7"), ("single-14-boiling", "single-14")):
        (layer,) = boiling_profile(name)
        (frozen,) = lf.atmosphere.profile(base)
        assert (layer.vx, layer.vy, layer.tau_s) == (frozen.vx, frozen.vy, EddyTurnover())
        assert layer.schedule is None and not layer.is_frozen
    mk = boiling_profile("maunakea-boiling", seed=3)
    frozen_mk = lf.atmosphere.profile("maunakea", seed=3)
    assert [(b.vx, b.vy, b.cn2_weight, b.height_m) for b in mk] == [
        (f.vx, f.vy, f.cn2_weight, f.height_m) for f in frozen_mk
    ]
    # EddyTurnover(1 m/s, 25 m): tau(f) = 25^(1/3) f^(-2/3) s, so 25 s at 1/L0, 2.92 s at
    # 1 cycle/m, and the ratio between two frequencies f^(-2/3).
    tau = EddyTurnover()
    assert float(tau(np.array(1 / 25))) == pytest.approx(25.0)
    assert float(tau(np.array(0.001))) == pytest.approx(25.0)
    assert float(tau(np.array(1.0))) == pytest.approx(25 ** (1 / 3))
    assert float(tau(np.array(8.0)) / tau(np.array(1.0))) == pytest.approx(0.25)

    (turning,) = boiling_profile("single-14-wind-change", change_time_s=1.5)
    assert turning.is_frozen and turning.schedule == Schedule(
        wind=(WindChange(1.5, turn_deg=150.0),)
    )
    assert all(
        layer.schedule == turning.schedule
        for layer in boiling_profile("maunakea-wind-change", seed=1, change_time_s=1.5)
    )
    # simulate_boiling puts the preset's turn at mid-run by default.
    kw = {"n_frames": 60, "n": 16, "seed": 2, "dtype": np.float64}
    by_name = simulate_boiling("single-14-wind-change", **kw)
    explicit = simulate_boiling(
        boiling_profile("single-14-wind-change", change_time_s=30 * 5e-4), **kw
    )
    np.testing.assert_array_equal(by_name.phase, explicit.phase)
    # The frozen-flow preset names give exact periodic frozen flow.
    assert all(b.is_frozen for b in boiling_profile("maunakea", seed=0))
    # Another boiling strength for a boiling preset, refused where nothing boils.
    assert boiling_profile("single-7-boiling", tau_s=0.5)[0].tau_s == 0.5
    with pytest.raises(ValueError, match="tau_s applies to the"):
        boiling_profile("single-14", tau_s=0.5)


def test_frozen_periodic_flow_is_an_exact_fourier_shift() -> None:
    # tau = inf on the screen's own grid: each mode only turns, by exactly the wind phase.
    n, dt = 16, 1e-3
    layers = [BoilingLayer(3.0, 7.0)]
    s = simulate_boiling(layers, n_frames=50, n=n, dt=dt, pad_factor=1, seed=1, dtype=np.float64)
    c = np.fft.fft2(s.phase)
    rho = _expected_alpha(n, 8.0, dt, (3.0, 7.0, 1.0))
    np.testing.assert_allclose(c[49], c[0] * rho**49, atol=1e-9 * np.abs(c).max())


def test_streaming_to_a_file(tmp_path) -> None:
    path = tmp_path / "boiling.npy"
    kw = {"n_frames": 300, "n": 16, "seed": 9}
    streamed = simulate_boiling("single-7-boiling", out=path, **kw)
    in_ram = simulate_boiling("single-7-boiling", **kw)
    assert not streamed.phase.flags.owndata and not streamed.phase.flags.writeable
    np.testing.assert_array_equal(streamed.phase, in_ram.phase)
    loaded = lf.io.load_dataset(path, verify=True)
    np.testing.assert_array_equal(loaded.array, in_ram.phase)
    meta = lf.io.read_json(lf.io.sidecar_path(path))
    assert meta["provenance"]["layers"][0]["tau_s"] == {
        "type": "EddyTurnover",
        "u_rms": 1.0,
        "L0": 25.0,
    }


def test_model_on_a_padded_grid() -> None:
    model = boiling_model("maunakea-boiling", seed=3, n=16)
    assert model.grid_n == 32 and not model.periodic and model.alpha.shape == (7, 32, 32)
    assert model.grid_diameter_m == 16.0
    alpha, sigma2 = model.mode(-3, 5)
    row, col = lf.transforms.fft_position(-3, 5, 32)
    np.testing.assert_array_equal(alpha, model.alpha[:, row, col])
    np.testing.assert_array_equal(sigma2, model.sigma2[:, row, col])
    # Stationary: innovations refill what the boiling factor takes, sigma2 = (1 - a^2) P
    # (to the rounding of 1 - a^2 for a within 1e-4 of 1).
    np.testing.assert_allclose(
        model.sigma2, (1 - np.abs(model.alpha) ** 2) * model.variance, rtol=1e-9
    )


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"profile": "single-21"}, "unknown atmosphere profile 'single-21'"),
        ({"profile": []}, "non-empty sequence"),
        ({"profile": [object()]}, "non-empty sequence"),
        ({"L0": math.inf}, "L0 must be a finite outer scale"),
        ({"pad_factor": 0.5}, "pad_factor must be >= 1"),
        ({"n_frames": 0}, "n_frames must be >= 1"),
        ({"dtype": np.int16}, "dtype must be float32 or float64"),
        ({"change_time_s": 1.0}, "only for them"),
        ({"profile": [lf.atmosphere.Layer(1.0, 0.0)], "change_time_s": 1.0}, "custom layers"),
    ],
)
def test_bad_parameters(kwargs: dict, message: str) -> None:
    args = {"profile": "single-14-boiling", "n_frames": 2, "n": 8} | kwargs
    with pytest.raises(ValueError, match=message):
        simulate_boiling(**args)


def test_layer_validation() -> None:
    with pytest.raises(ValueError, match="tau_s must be a positive time"):
        BoilingLayer(1.0, 0.0, tau_s=0.0)
    with pytest.raises(ValueError, match="tau_s must be a positive time"):
        BoilingLayer(1.0, 0.0, tau_s="fast")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="vx"):
        BoilingLayer(math.nan, 0.0)
    with pytest.raises(ValueError, match="schedule must be"):
        BoilingLayer(1.0, 0.0, schedule=[WindChange(1.0)])  # type: ignore[arg-type]
    bad = BoilingLayer(1.0, 0.0, tau_s=lambda f: -np.ones_like(f))
    with pytest.raises(ValueError, match="must return positive times"):
        simulate_boiling([bad], n_frames=2, n=8)
    with pytest.raises(ValueError, match="u_rms must be > 0"):
        EddyTurnover(u_rms=0.0)
