"""Rejection, closed loop and stability margins, against closed forms and python-control."""

from __future__ import annotations

import math
from typing import Any

import control
import numpy as np
import pytest

import lqgfourier as lf

DT = 5e-4


def _modes(n_modes: int = 1, dt: float = DT) -> lf.Modes:
    return lf.Modes(np.zeros((8, n_modes)), dt=dt)


class ComplexFilter(lf.BasePredictor):
    """A fixed complex filter H = num(z^-1) / den(z^-1) on complex modes (a test double).

    Its transfer function is given in the real 2x2 form [[Re, -Im], [Im, Re]] built here,
    independently of lqgfourier.analysis: Re H = Re(n conj(d)) / |d|^2 as polynomials.
    """

    def __init__(self, *, num: Any = (1.0,), den: Any = (1.0,), lag: int = 2) -> None:
        self.num = num
        self.den = den
        self.lag = lag

    def _fit(self, data: lf.DataSet) -> None:
        pass

    def _coefficients(self) -> tuple[np.ndarray, np.ndarray]:
        n = np.asarray(self.num, dtype=complex)
        d = np.asarray(self.den, dtype=complex)
        size = max(n.size, d.size)
        return np.pad(n, (0, size - n.size)), np.pad(d, (0, size - d.size))

    def _step(self, frame: np.ndarray) -> np.ndarray:
        n, d = self._coefficients()
        self._x.insert(0, np.asarray(frame, dtype=complex))
        y = sum(n[j] * self._x[j] for j in range(min(len(self._x), n.size)))
        y = y - sum(d[j] * self._y[j - 1] for j in range(1, min(len(self._y) + 1, d.size)))
        y = y / d[0]
        self._y.insert(0, y)
        return np.array(y)

    def _reset(self) -> None:
        self._x: list[np.ndarray] = []
        self._y: list[np.ndarray] = []

    def _transfer_function(self, mode: lf.predictors.ModeLike) -> control.TransferFunction:
        n, d = self._coefficients()
        cross = np.convolve(n, np.conj(d))
        dd = np.convolve(d, np.conj(d)).real
        a, b = cross.real, cross.imag
        return control.tf([[a, -b], [b, a]], [[dd, dd], [dd, dd]], self.dt_)


def _critical_gains(num: np.ndarray, den: np.ndarray, lag: int) -> tuple[float, float]:
    """Gains where a closed-loop root of D - (1 - g) z^-lag N crosses |z| = 1, by bisection
    on numpy.roots (independent of the frequency-domain margins)."""

    def radius(g: float) -> float:
        size = max(den.size, num.size + lag)
        poly = np.zeros(size, dtype=complex)
        poly[: den.size] += den
        poly[lag : lag + num.size] -= (1.0 - g) * num
        return float(np.max(np.abs(np.roots(poly))))

    def cross(lo: float, hi: float) -> float:
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if (radius(mid) < 1.0) == (radius(lo) < 1.0):
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    assert radius(1.0) < 1.0
    upper = cross(1.0, 50.0) if radius(50.0) >= 1.0 else math.inf
    lower = cross(1e-9, 1.0) if radius(1e-9) >= 1.0 else 0.0
    return lower, upper


# -- rejection -------------------------------------------------------------------------------
@pytest.mark.parametrize("lag", [1, 2, 3])
def test_quasi_integrator_rejection_closed_form(lag: int) -> None:
    screens = lf.Screens(np.zeros((4, 8, 8)), dt=DT, diameter=8.0)
    p = lf.Integrator(lag=lag).fit(screens)
    f = np.linspace(-1000.0, 1000.0, 801)
    expected = np.abs(1 - np.exp(-2j * np.pi * f * lag * DT))
    for mode in [(0, 0), (3, -2), (-4, -4)]:
        r = lf.rejection(p, f, mode=mode)
        assert r.shape == f.shape
        np.testing.assert_allclose(np.abs(r), expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(lf.noise_transfer(p, f, mode=(1, 1)), 1.0, rtol=0, atol=1e-15)


def test_leaky_rejection_and_noise_transfer_closed_form() -> None:
    gain, leak, lag = 0.4, 0.02, 2
    p = lf.LeakyIntegrator(gain=gain, leak=leak, lag=lag).fit(_modes())
    f = np.array([[0.0, 10.0], [250.0, -333.0]])
    w = np.exp(-2j * np.pi * f * DT)
    k = gain / (1 - (1 - leak) * w)
    np.testing.assert_allclose(lf.rejection(p, f, mode=0), 1 / (1 + w**lag * k), rtol=1e-12)
    np.testing.assert_allclose(lf.noise_transfer(p, f, mode=0), k / (1 + w**lag * k), rtol=1e-12)
    r = lf.frequency_response(p, f, mode=0, name="leaky")
    assert r.name == "leaky" and r.lag == lag and r.dt == DT and r.freqs_hz.shape == (2, 2)


# -- closed loop ------------------------------------------------------------------------------
def test_closed_loop_transfer_functions_leaky() -> None:
    gain, leak, lag = 0.4, 0.03, 2
    p = lf.LeakyIntegrator(gain=gain, leak=leak, lag=lag).fit(_modes())
    cl = lf.closed_loop(p, mode=0, dm_gain=1.3)
    assert all(isinstance(t, control.TransferFunction) for t in (cl.H, cl.K, cl.L, cl.S))
    assert cl.H.dt == DT and cl.S.dt == DT and not cl.is_complex
    f = np.array([1.0, 77.0, 400.0, 950.0])
    z = np.exp(2j * np.pi * f * DT)
    k = gain / (1 - (1 - leak) / z)  # the classic integrator controller
    loop = 1.3 * z**-lag * k
    np.testing.assert_allclose(cl.K(z), k, rtol=1e-10)
    np.testing.assert_allclose(cl.L(z), loop, rtol=1e-10)
    np.testing.assert_allclose(cl.S(z), 1 / (1 + loop), rtol=1e-10)
    np.testing.assert_allclose(cl.response("S", f), 1 / (1 + loop), rtol=1e-10)
    # Closed-loop poles: roots of z^2 - (1 - leak) z + 1.3 gain (lag 2).
    expected = np.roots([1.0, -(1 - leak), 1.3 * gain])
    np.testing.assert_allclose(np.sort_complex(cl.poles), np.sort_complex(expected), atol=1e-12)
    assert cl.stable


def test_sensitivity_equals_rejection_at_nominal_gain() -> None:
    p = ComplexFilter(num=[0.3 + 0.2j, 0.1j], den=[1.0, -0.9 * np.exp(0.5j)]).fit(_modes())
    cl = lf.closed_loop(p, mode=0)
    assert cl.is_complex and cl.S.noutputs == 2
    f = np.linspace(-900.0, 900.0, 37)
    np.testing.assert_allclose(cl.response("S", f), lf.rejection(p, f, mode=0), rtol=1e-12)
    # The real 2x2 form evaluates to [[Re S, -Im S], [Im S, Re S]] of the complex response,
    # where Re S(z) means the filter with the real parts of the impulse response.
    z = np.exp(2j * np.pi * 123.0 * DT)
    m = cl.S(z)
    s_z = cl.response("S", np.array([123.0]))[0]
    s_conj = np.conj(cl.response("S", np.array([-123.0]))[0])  # coefficients conjugated
    np.testing.assert_allclose(m[0, 0], (s_z + s_conj) / 2, rtol=1e-10)
    np.testing.assert_allclose(m[1, 0], (s_z - s_conj) / 2j, rtol=1e-10)
    np.testing.assert_allclose(m[0, 1], -m[1, 0], rtol=1e-12)


# -- margins: closed forms ---------------------------------------------------------------------
def test_leaky_integrator_margins_closed_form() -> None:
    # L = g / (z (z - 1)): the phase is -180 deg at w = pi/3, where |L| = g: gain margin 1/g
    # at 1/(6 dt) = 333.3 Hz. |L| = 1 at sin(w/2) = g/2, where the phase margin is
    # 90 deg - 1.5 w. Characteristic polynomial z^2 - z + g.
    p = lf.LeakyIntegrator(gain=0.4, lag=2).fit(_modes())
    m = lf.stability_margins(p, mode=0)
    wc = 2 * math.asin(0.2)
    assert m.gain_margin == pytest.approx(2.5, rel=1e-10)
    assert m.gain_margin_upper == pytest.approx(2.5, rel=1e-10) and m.gain_margin_lower == 0.0
    assert m.phase_crossover_hz == pytest.approx(1 / (6 * DT), rel=1e-10)
    assert m.phase_crossover_hz == pytest.approx(333.333333, rel=1e-8)
    assert m.phase_margin_deg == pytest.approx(90 - 1.5 * math.degrees(wc), rel=1e-10)
    assert m.gain_crossover_hz == pytest.approx(wc / (2 * math.pi * DT), rel=1e-10)
    assert m.spectral_radius == pytest.approx(math.sqrt(0.4), rel=1e-12) and m.stable
    # The extra delay that reaches -1: phase lag / crossover frequency, in frames.
    assert m.delay_margin_frames == pytest.approx(math.radians(90 - 1.5 * math.degrees(wc)) / wc)
    assert m.dm_gain == 1.0


@pytest.mark.parametrize("gain", [0.1, 0.3, 0.6, 0.95, 1.2])
def test_leaky_gain_margin_is_one_over_gain(gain: float) -> None:
    p = lf.LeakyIntegrator(gain=gain, lag=2).fit(_modes())
    m = lf.stability_margins(p, mode=0)
    assert m.gain_margin == pytest.approx(1 / gain, rel=1e-10)
    assert m.stable == (gain < 1)


def test_gain_one_is_the_stability_limit() -> None:
    m = _modes()
    below = lf.stability_margins(lf.LeakyIntegrator(gain=0.999, lag=2).fit(m), mode=0)
    above = lf.stability_margins(lf.LeakyIntegrator(gain=1.001, lag=2).fit(m), mode=0)
    assert below.stable and not above.stable
    assert below.spectral_radius == pytest.approx(math.sqrt(0.999), rel=1e-12)
    assert above.spectral_radius == pytest.approx(math.sqrt(1.001), rel=1e-12)
    # And through the DM gain: g = 0.4 is stable up to a DM gain of 2.5.
    p = lf.LeakyIntegrator(gain=0.4, lag=2).fit(m)
    assert lf.closed_loop(p, mode=0, dm_gain=2.49).stable
    assert not lf.closed_loop(p, mode=0, dm_gain=2.51).stable
    at = lf.stability_margins(p, mode=0, dm_gain=2.0)
    assert at.gain_margin == pytest.approx(1.25, rel=1e-10) and at.dm_gain == 2.0


@pytest.mark.parametrize("dm_gain", [0.5, 1.0, 1.5])
def test_quasi_integrator_margins_closed_form(dm_gain: float) -> None:
    # L = g / (z^2 - 1): real and negative at z = +-i (w = pi/2, fs/4) where L = -g/2; the
    # closed loop z^2 - (1 - g) is stable for 0 < g < 2; max |S| = 2 / (2 - g) at z^2 = -1.
    p = lf.Integrator(lag=2).fit(_modes())
    m = lf.stability_margins(p, mode=0, dm_gain=dm_gain)
    assert m.gain_margin == pytest.approx(2 / dm_gain, rel=1e-10)
    assert m.phase_crossover_hz == pytest.approx(1 / (4 * DT), rel=1e-10)
    assert m.modulus_margin == pytest.approx((2 - dm_gain) / 2, rel=1e-9)
    assert m.modulus_crossover_hz == pytest.approx(1 / (4 * DT), rel=1e-6)
    assert m.spectral_radius == pytest.approx(math.sqrt(abs(1 - dm_gain)), abs=1e-7)
    if dm_gain == 1.0:  # |L| = 1 at |2 sin w| = 1: w = pi/6, phase -120 deg
        assert m.phase_margin_deg == pytest.approx(60.0, rel=1e-10)
        assert m.gain_crossover_hz == pytest.approx(1 / (12 * DT), rel=1e-10)


def test_lag_one_crossing_at_nyquist() -> None:
    # L = g z^-1 / (1 - b z^-1) is real at z = -1, L = -g / (1 + b): gain margin (1 + b) / g,
    # closed-loop root b - g k crossing -1. (python-control 0.10.2 misses this crossing and
    # returns inf.)
    gain, leak = 0.3, 0.01
    m = lf.stability_margins(lf.LeakyIntegrator(gain=gain, leak=leak, lag=1).fit(_modes()), mode=0)
    assert m.gain_margin == pytest.approx((2 - leak) / gain, rel=1e-10)
    assert m.phase_crossover_hz == pytest.approx(1 / (2 * DT), rel=1e-10)


@pytest.mark.parametrize(("gain", "leak", "lag"), [(0.4, 0.0, 2), (0.5, 0.05, 3), (0.2, 0.0, 4)])
def test_margins_agree_with_python_control(gain: float, leak: float, lag: int) -> None:
    p = lf.LeakyIntegrator(gain=gain, leak=leak, lag=lag).fit(_modes())
    ours = lf.stability_margins(p, mode=0)
    gm, pm, sm, w180, wc, _ = control.stability_margins(lf.closed_loop(p, mode=0).L)
    to_hz = 1 / (2 * math.pi)
    assert ours.gain_margin == pytest.approx(gm, rel=1e-9)
    assert ours.phase_margin_deg == pytest.approx(pm, rel=1e-9)
    assert ours.phase_crossover_hz == pytest.approx(w180 * to_hz, rel=1e-9)
    assert ours.gain_crossover_hz == pytest.approx(wc * to_hz, rel=1e-9)
    # python-control locates min |1 + L| by root finding to ~1e-7 in |1 + L|.
    assert ours.modulus_margin == pytest.approx(sm, rel=1e-6)


def test_complex_constant_predictor_margin_closed_form() -> None:
    # The optimal lag-2 predictor of a complex AR(1) of pole a is H = a^2; the loop's
    # characteristic polynomial z^2 - (1 - g) a^2 is stable for g < 1 + 1/|a|^2.
    a = 0.95 * np.exp(0.3j)
    p = ComplexFilter(num=[a**2], den=[1.0]).fit(_modes())
    m = lf.stability_margins(p, mode=0)
    assert m.gain_margin == pytest.approx(1 + 1 / abs(a) ** 2, rel=1e-10)
    # L = g x / (1 - x), x = a^2 z^-2, is real and negative where a^2 z^-2 = -|a|^2:
    # arg z = (arg a^2 - pi) / 2, a negative frequency.
    w180 = (2 * 0.3 - math.pi) / 2
    assert m.phase_crossover_hz == pytest.approx(w180 / (2 * math.pi * DT), rel=1e-10)
    assert m.stable and m.spectral_radius == pytest.approx(0.0, abs=1e-12)


def test_complex_iir_margins_match_closed_loop_roots() -> None:
    num = np.array([0.3 + 0.2j, 0.1j])
    den = np.array([1.0, -0.9 * np.exp(0.5j)])
    p = ComplexFilter(num=num, den=den).fit(_modes())
    m = lf.stability_margins(p, mode=0)
    lower, upper = _critical_gains(num, den, 2)
    assert m.gain_margin_upper == pytest.approx(upper, rel=1e-9)
    assert m.gain_margin_lower == pytest.approx(lower, rel=1e-9)
    assert m.gain_margin in (m.gain_margin_upper, m.gain_margin_lower)
    # The minimum of |1 + L| against a brute-force evaluation on 2 million frequencies.
    f = np.linspace(-1 / (2 * DT), 1 / (2 * DT), 2_000_001)
    w = np.exp(-2j * np.pi * f * DT)
    x = w**2 * (num[0] + num[1] * w) / (den[0] + den[1] * w)
    brute = np.min(np.abs(1 + x / (1 - x)))
    assert m.modulus_margin == pytest.approx(brute, rel=1e-9)


# -- maps ------------------------------------------------------------------------------------
def test_margin_map_on_screens_and_modes() -> None:
    screens = lf.Screens(np.zeros((4, 8, 8)), dt=DT, diameter=8.0)
    p = lf.LeakyIntegrator(gain=0.4, lag=2).fit(screens)
    mm = lf.margin_map(p)
    assert mm.gain_margin.shape == (8, 8) and mm.kind == "screens" and mm.n_unstable == 0
    np.testing.assert_allclose(mm.gain_margin, 2.5, rtol=1e-10)
    np.testing.assert_allclose(mm.phase_crossover_hz, 1 / (6 * DT), rtol=1e-10)
    one = mm.at((3, -2))
    assert one.gain_margin == pytest.approx(2.5, rel=1e-10) and one.stable
    unstable = lf.margin_map(p, dm_gain=2.6)
    assert unstable.n_unstable == 64
    pm = lf.LeakyIntegrator(gain=0.4, lag=2).fit(_modes(3))
    mmodes = lf.margin_map(pm, name="leaky")
    assert mmodes.gain_margin.shape == (3,) and mmodes.name == "leaky"
    assert mmodes.at(2).gain_margin == pytest.approx(2.5, rel=1e-10)


def test_margin_map_matches_single_mode_margins_for_mixed_filters() -> None:
    # A map over modes whose filters differ in order and in being real or complex.
    class PerMode(ComplexFilter):
        def _transfer_function(self, mode: lf.predictors.ModeLike) -> control.TransferFunction:
            index = mode
            if index == 0:
                return control.tf([0.4, 0, 0], [1, -1, 0.4], self.dt_)
            self.num = [0.3 + 0.2j * index, 0.1j]
            self.den = [1.0, -0.9 * np.exp(0.5j * index)]
            return super()._transfer_function(mode)

    p = PerMode().fit(_modes(3))
    mm = lf.margin_map(p)
    for index in range(3):
        one = lf.stability_margins(p, mode=index)
        for field in ("gain_margin", "phase_margin_deg", "modulus_margin", "phase_crossover_hz"):
            assert getattr(mm, field)[index] == pytest.approx(getattr(one, field), rel=1e-10)
    assert mm.gain_margin[0] == pytest.approx(2.5, rel=1e-10)


def test_rejection_maps() -> None:
    screens = lf.Screens(np.zeros((4, 8, 8)), dt=DT, diameter=8.0)
    p = lf.Integrator(lag=2).fit(screens)
    rm = lf.rejection_map(p, 100.0)
    np.testing.assert_allclose(rm.magnitude, abs(1 - np.exp(-2j * np.pi * 100.0 * 2 * DT)))
    assert rm.wind is None and rm.kind == "screens"
    wm = lf.wind_rejection_map(p, 2.0, 13.5)
    # FFT layout: row = l % n, column = k % n; nu = -(k vx + l vy) / D.
    for k, l in [(1, 0), (0, 1), (-3, 2), (-4, -4)]:
        nu = -(k * 2.0 + l * 13.5) / 8.0
        assert wm.freq_hz[l % 8, k % 8] == pytest.approx(nu, rel=1e-12)
        expected = 1 - np.exp(-2j * np.pi * nu * 2 * DT)
        assert wm.rejection[l % 8, k % 8] == pytest.approx(expected, abs=1e-12)
    assert wm.wind == (2.0, 13.5)
    per_mode = lf.rejection_map(p, np.arange(64.0).reshape(8, 8))
    assert per_mode.rejection[2, 3] == pytest.approx(1 - np.exp(-2j * np.pi * 19 * 2 * DT))
    leaky = lf.LeakyIntegrator(gain=0.4, lag=2).fit(screens)
    expected = lf.rejection(leaky, 57.0, mode=(2, 1))
    assert lf.rejection_map(leaky, 57.0).rejection[1, 2] == pytest.approx(expected, abs=1e-14)


# -- errors ----------------------------------------------------------------------------------
def test_bad_inputs() -> None:
    p = lf.LeakyIntegrator(gain=0.4).fit(_modes())
    with pytest.raises(ValueError, match="dm_gain must be > 0"):
        lf.stability_margins(p, mode=0, dm_gain=0.0)
    with pytest.raises(ValueError, match="dm_gain must be > 0"):
        lf.closed_loop(p, mode=0, dm_gain=-1.0)
    with pytest.raises(ValueError, match="freqs_hz must be finite"):
        lf.rejection(p, [1.0, np.nan], mode=0)
    with pytest.raises(ValueError, match="p must be a fitted predictor"):
        lf.rejection(object(), [1.0], mode=0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="out of range for 1 modes"):
        lf.rejection(p, [1.0], mode=3)
    with pytest.raises(ValueError, match="needs a predictor fitted on Screens"):
        lf.wind_rejection_map(p, 1.0, 2.0)
    with pytest.raises(ValueError, match="scalar or an array of the map's shape"):
        lf.rejection_map(p, np.zeros(4))
    with pytest.raises(ValueError, match="n_grid must be >= 16"):
        lf.stability_margins(p, mode=0, n_grid=4)
    with pytest.raises(ValueError, match="which must be one of"):
        lf.closed_loop(p, mode=0).response("T", [1.0])
    with pytest.raises(ValueError, match="call fit first"):
        lf.margin_map(lf.LeakyIntegrator())

    class Returns(ComplexFilter):
        def __init__(self, *, tf: Any = None, lag: int = 2) -> None:
            self.tf = tf
            self.lag = lag

        def _transfer_function(self, mode: lf.predictors.ModeLike) -> Any:
            return self.tf

    cases = [
        (control.tf([1.0, 0.0, 0.0], [1.0, 0.5], DT), "is not causal"),
        (control.tf([1.0], [1.0, 0.5]), "must be discrete"),
        (
            control.tf([[[1.0], [1.0]], [[0.5], [1.0]]], [[[1.0], [1.0]], [[1.0], [1.0]]], DT),
            "differ from the real form",
        ),
        ("H", "must return a control.TransferFunction"),
    ]
    for tf, message in cases:
        with pytest.raises(ValueError, match=message):
            lf.rejection(Returns(tf=tf).fit(_modes()), [1.0], mode=0)


# -- state-space filters ---------------------------------------------------------------------
class KalmanLike(lf.BasePredictor):
    """A PFC-like filter H = h (I - F z^-1)^-1 k, F = (I - k 1^T) diag(alpha), h = alpha^lag,
    of nine AR(1) terms with clustered poles near the unit circle (a test double). It returns
    the exact real-form state space, or with ``as_tf=True`` its polynomial transfer function."""

    def __init__(self, *, as_tf: bool = False, lag: int = 2) -> None:
        self.as_tf = as_tf
        self.lag = lag

    def _fit(self, data: lf.DataSet) -> None:
        pass

    @staticmethod
    def matrices() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        alpha = 0.997 * np.exp(1j * (0.2 + 0.004 * np.arange(9)))
        k = np.full(9, 0.08) * np.exp(0.1j)
        f = (np.eye(9) - np.outer(k, np.ones(9))) @ np.diag(alpha)
        return f, k, alpha**2

    def _system(self) -> Any:
        f, k, h = self.matrices()

        def real(m: np.ndarray) -> np.ndarray:
            m = np.atleast_2d(m)
            return np.block([[m.real, -m.imag], [m.imag, m.real]])

        return control.ss(real(f), real(k[:, None]), real(h @ f), real(np.array([[h @ k]])), DT)

    def _state_space(self, mode: lf.predictors.ModeLike) -> Any:
        return None if self.as_tf else self._system()

    def _transfer_function(self, mode: lf.predictors.ModeLike) -> Any:
        return control.ss2tf(self._system())


def test_state_space_filters_are_evaluated_accurately() -> None:
    f, k, h = KalmanLike.matrices()
    assert np.max(np.abs(np.linalg.eigvals(f))) < 1
    p = KalmanLike().fit(_modes())
    freqs = np.linspace(-1000.0, 1000.0, 401)
    w = np.exp(-2j * np.pi * freqs * DT)
    direct = np.array([h @ np.linalg.solve(np.eye(9) - f * ww, k) for ww in w])
    np.testing.assert_allclose(lf.noise_transfer(p, freqs, mode=0), direct, rtol=1e-10)
    np.testing.assert_allclose(lf.rejection(p, freqs, mode=0), 1 - w**2 * direct, rtol=1e-10)
    # The same filter as python-control's polynomial transfer function has lost precision.
    with pytest.raises(lf.analysis.FilterPrecisionError, match="lost precision"):
        lf.rejection(KalmanLike(as_tf=True).fit(_modes()), freqs, mode=0)


def test_state_space_margins_match_python_control_closed_loops() -> None:
    p = KalmanLike().fit(_modes())
    m = lf.stability_margins(p, mode=0)
    hss = p.filter_system(0)  # the state space in real form, 2 in / 2 out
    shift = np.array([[0.0, 0.0], [1.0, 0.0]])  # two frames of delay on each of (Re, Im)
    delay = control.ss(
        np.kron(np.eye(2), shift),
        np.kron(np.eye(2), [[1.0], [0.0]]),
        np.kron(np.eye(2), [[0.0, 1.0]]),
        np.zeros((2, 2)),
        DT,
    )

    def radius(g: float) -> float:
        # Closed-loop poles of u = H (e + (1 - g) z^-2 u), built by python-control.
        loop = control.feedback(hss, (1.0 - g) * delay, sign=1)
        return float(np.max(np.abs(loop.poles())))

    assert radius(1.0) < 1.0
    g_up = m.gain_margin_upper
    assert radius(0.999 * g_up) < 1.0 < radius(1.001 * g_up)
    if m.gain_margin_lower > 0:
        assert radius(1.001 * m.gain_margin_lower) < 1.0 < radius(0.999 * m.gain_margin_lower)
    cl = lf.closed_loop(p, mode=0, dm_gain=1.3)
    assert cl.stable == (radius(1.3) < 1.0)
    np.testing.assert_allclose(np.max(np.abs(cl.poles)), radius(1.3), rtol=1e-8)


def test_delay_margin_against_longer_lags() -> None:
    # g = 0.4 tolerates 2.40 extra frames (previous test): lag 2 + 2 is stable, 2 + 3 is not.
    m = _modes()
    assert lf.closed_loop(lf.LeakyIntegrator(gain=0.4, lag=4).fit(m), mode=0).stable
    assert not lf.closed_loop(lf.LeakyIntegrator(gain=0.4, lag=5).fit(m), mode=0).stable


# -- PFC and EOF -----------------------------------------------------------------------------
def _ar1_modes(seed: int, n_frames: int, freq_hz: float = 40.0) -> lf.Modes:
    """Two complex AR(1) modes with a resolved peak at freq_hz (pole radius 0.995)."""
    from scipy.signal import lfilter

    rng = np.random.default_rng(seed)
    a = 0.995 * np.exp(2j * np.pi * freq_hz * DT)
    w = rng.normal(size=(n_frames, 2)) + 1j * rng.normal(size=(n_frames, 2))
    return lf.Modes(lfilter([1.0], [1.0, -a], w, axis=0), dt=DT)


def test_pfc_rejects_a_resolved_peak_and_is_stable() -> None:
    # Issue 5's target: |R| at the peak <= 0.3x the quasi-integrator's (measured: 0.04x),
    # and the nominal closed loop stable on every mode.
    train = _ar1_modes(1, 8000)
    pfc = lf.PFC(lag=2, nperseg=1024, progress=False).fit(train)
    integrator = lf.Integrator(lag=2).fit(train)
    for column in range(2):
        peaks = [p.freq_hz for p in pfc.peak_fit_.peaks[column] if p.kind == "fit"]
        peak = min(peaks, key=lambda f: abs(f - 40.0))
        assert abs(peak - 40.0) < 2.0
        ratio = abs(lf.rejection(pfc, peak, mode=column)) / abs(
            lf.rejection(integrator, peak, mode=column)
        )
        assert ratio <= 0.3
    margins = lf.margin_map(pfc)
    assert margins.n_unstable == 0 and np.all(margins.spectral_radius < 1)


@pytest.fixture(scope="module")
def single_layer_screens() -> lf.Screens:
    return lf.atmosphere.simulate(
        "single-14", n_frames=4000, seed=11, n=16, diameter=8 / 3, progress=False
    )


@pytest.fixture(scope="module", params=[2 / 3, 0.0], ids=["layer-model", "psd-fits"])
def single_layer_pfc(
    request: pytest.FixtureRequest, single_layer_screens: lf.Screens
) -> tuple[lf.PFC, lf.Screens]:
    # Both filter models: the default (modes below 2/3 of Nyquist on the layer-only
    # model) and the per-mode PSD fits everywhere (layer_cutoff=0).
    pfc = lf.PFC(lag=2, nperseg=1024, layer_cutoff=request.param, progress=False)
    return pfc.fit(single_layer_screens), single_layer_screens


def _response(sys: Any, freqs: np.ndarray) -> np.ndarray:
    """Complex H of a SISO system or of a 2x2 real form [[Re, -Im], [Im, Re]] (column 0)."""
    z = np.exp(2j * np.pi * freqs * DT)
    r = np.array([np.asarray(sys(zz)).reshape(sys.noutputs, sys.ninputs) for zz in z])
    return r[:, 0, 0] + (1j * r[:, 1, 0] if sys.noutputs == 2 else 0.0)


def _impulse_dft(p: lf.PFC, mode: tuple[int, int], freqs: np.ndarray) -> np.ndarray:
    """H of a PFC mode from the impulse response of its running filter bank (the modal
    recursion of predict, not the matrices of state_space), DFT'd, truncated where the
    slowest closed-loop pole has decayed below 1e-14."""
    from lqgfourier.kalman import bank_from_gains

    alpha, gain = p._mode_filter(p.mode_grid_.to_model(mode))
    f = (np.eye(alpha.size) - np.outer(gain, np.ones(alpha.size))) * alpha
    radius = float(np.max(np.abs(np.linalg.eigvals(f))))
    # A single noise-free term has F = 0: its impulse response is one sample.
    n = max(8, int(np.ceil(np.log(1e-14) / np.log(radius)))) if radius > 0 else 8
    y = np.zeros((n, 1), dtype=complex)
    y[0] = 1.0
    h = bank_from_gains(alpha[None], gain[None], lag=p.lag).run(y)[:, 0]
    z = np.exp(2j * np.pi * freqs * DT)
    return np.array([np.sum(h * zz ** -np.arange(n)) for zz in z])


@pytest.mark.slow
def test_pfc_state_space_is_the_running_filter(
    single_layer_pfc: tuple[lf.PFC, lf.Screens],
) -> None:
    # The state space against the impulse response of the filter that predict() runs, on
    # the modes with the most AR(1) terms (10 here) and on low-order ones. Measured: 5e-15
    # at most (the analysis' evaluation of it: 3e-14). The polynomial transfer function
    # agrees on the low-order modes (measured up to 3e-10 with 3 terms) but not on the
    # high-order ones (2e-2 to 1.6 relative), which is why the analysis uses state_space.
    pfc, _ = single_layer_pfc
    modes = [(k, l) for k in range(-8, 8) for l in range(-8, 8)]
    n_terms = {m: pfc._mode_filter(pfc.mode_grid_.to_model(m))[0].size for m in modes}
    high = sorted(modes, key=lambda m: -n_terms[m])[:3]
    low = [*[m for m in modes if n_terms[m] <= 3 and m != (0, 0)][:3], (0, 0)]
    assert min(n_terms[m] for m in high) >= 8
    freqs = np.array([-700.0, -150.0, -40.0, -10.0, 10.0, 40.0, 150.0, 700.0])
    for mode in high + low:
        expected = _impulse_dft(pfc, mode, freqs)
        sys = pfc.state_space(mode)
        # Complex terms: the real form, 2 states each; real terms: 1 state each. (0, 0) has
        # real coefficients (its terms are real or come in conjugate pairs): SISO.
        alpha = pfc._mode_filter(pfc.mode_grid_.to_model(mode))[0]
        assert sys.dt == DT
        assert sys.nstates == (2 if np.any(alpha.imag) else 1) * n_terms[mode]
        assert (sys.ninputs, sys.noutputs) == ((1, 1) if mode == (0, 0) else (2, 2))
        np.testing.assert_allclose(_response(sys, freqs), expected, rtol=1e-11, err_msg=mode)
        # The analysis evaluates the same filter (it prefers state_space).
        np.testing.assert_allclose(
            lf.noise_transfer(pfc, freqs, mode=mode), expected, rtol=1e-10, err_msg=mode
        )
    for mode in low:
        tf = pfc.transfer_function(mode)
        np.testing.assert_allclose(
            _response(tf, freqs), _response(pfc.state_space(mode), freqs), rtol=1e-7
        )
    # Conjugate modes have conjugated filters: H_{-k,-l}(z) = conj(H_{k,l}(conj z)).
    mode = high[0]
    np.testing.assert_allclose(
        _response(pfc.state_space((-mode[0], -mode[1])), freqs),
        np.conj(_response(pfc.state_space(mode), -freqs)),
        rtol=1e-12,
    )


@pytest.mark.slow
def test_pfc_single_layer_resolved_peak(single_layer_pfc: tuple[lf.PFC, lf.Screens]) -> None:
    # Issue 5's target: |R_pfc| <= 0.3 |R_int| at the wind frequency of modes with a
    # resolved peak. Measured (n = 16 over 8/3 m, 4000 frames) on these modes: 0.016 to
    # 0.017 with the layer-only model, 0.068, 0.092, 0.131, 0.076 with the PSD fits.
    pfc, screens = single_layer_pfc
    integrator = lf.Integrator(lag=2).fit(screens)
    resolution = 1 / (1024 * DT)
    for k, l in [(-3, -2), (-2, 2), (2, -3), (0, 3)]:
        nu = float(lf.transforms.wind_frequency_hz(k, l, 2.0, 13.5, screens.diameter))
        assert abs(nu) > 4 * resolution  # resolved: well away from the DC peak
        r_pfc = abs(lf.rejection(pfc, nu, mode=(k, l)))
        r_int = abs(lf.rejection(integrator, nu, mode=(k, l)))
        assert r_pfc <= 0.3 * r_int, (k, l, r_pfc / r_int)


def _unit_delay_feedback_radius(sys: Any, lag: int, dm_gain: float) -> float:
    """Largest closed-loop pole of u = H (e + (1 - g) z^-lag u), built by python-control
    from the predictor's state space (independent of lqgfourier.analysis)."""
    width = sys.ninputs
    shift = np.diag(np.ones(lag - 1), -1)
    first, last = np.zeros((lag, 1)), np.zeros((1, lag))
    first[0, 0], last[0, -1] = 1.0, 1.0
    delay = control.ss(
        np.kron(np.eye(width), shift),
        np.kron(np.eye(width), first),
        np.kron(np.eye(width), last),
        np.zeros((width, width)),
        sys.dt,
    )
    loop = control.feedback(sys, (1.0 - dm_gain) * delay, sign=1)
    return float(np.max(np.abs(loop.poles())))


@pytest.mark.slow
def test_pfc_single_layer_stable_on_every_mode(
    single_layer_pfc: tuple[lf.PFC, lf.Screens],
) -> None:
    # Issue 5's target: the nominal loop (dm_gain = 1) is stable on every mode. With the
    # polynomial transfer functions 55 (layer-only model) and 68 (PSD fits) of these 256
    # modes were unusable (lost precision); the state spaces give all of them. Measured:
    # upper gain margins 1.68 to 2.02 and 1.68 to 2.07.
    pfc, _ = single_layer_pfc
    margins = lf.margin_map(pfc)
    assert margins.stable.shape == (16, 16)
    unstable = np.argwhere(~margins.stable)
    assert margins.n_unstable == 0, f"{margins.n_unstable} unstable modes: {unstable[:10]}"
    assert np.all(margins.spectral_radius < 1.0)
    assert np.all(np.isfinite(margins.gain_margin_upper))
    # python-control's closed loop, from the state space, crosses the unit circle at the
    # margin map's gain limit on the least robust mode (and a typical one).
    index = lf.transforms.mode_index(16)
    for row, col in [
        np.unravel_index(np.argmin(margins.gain_margin_upper), (16, 16)),
        (3, 13),
    ]:
        mode = (int(index[col]), int(index[row]))
        g_up = float(margins.gain_margin_upper[row, col])
        sys = pfc.state_space(mode)
        assert _unit_delay_feedback_radius(sys, pfc.lag, 1.0) < 1.0
        assert _unit_delay_feedback_radius(sys, pfc.lag, 0.999 * g_up) < 1.0, mode
        assert _unit_delay_feedback_radius(sys, pfc.lag, 1.001 * g_up) > 1.0, mode
        single = lf.stability_margins(pfc, mode=mode)
        assert single.gain_margin_upper == pytest.approx(g_up, rel=1e-9)
        cl = lf.closed_loop(pfc, mode=mode, dm_gain=1.0)
        assert cl.stable
        np.testing.assert_allclose(
            np.max(np.abs(cl.poles), initial=0.0),
            _unit_delay_feedback_radius(sys, pfc.lag, 1.0),
            rtol=1e-8,
            atol=1e-12,
        )


def _periodic_ar1_screens(n_frames: int, seed: int, bin_hz: float) -> tuple[lf.Screens, Any]:
    """An 8x8 periodic field whose Fourier modes are independent complex AR(1) processes
    (pole 0.97) with peaks at nu = -(k vx + l vy) / D on the Welch bins of 4096 frames."""
    from scipy.signal import lfilter

    rng = np.random.default_rng(seed)
    n, r = 8, 0.97
    index = lf.transforms.mode_index(n)
    k, l = np.meshgrid(index, index, indexing="xy")
    nu = lf.transforms.wind_frequency_hz(k, l, 8 * bin_hz, 12 * bin_hz, 1.0)
    coeffs = np.zeros((n_frames + 500, n, n), dtype=complex)
    for row, col in zip(*np.nonzero(lf.transforms.hermitian_half(n)), strict=True):
        partner = ((-row) % n, (-col) % n)
        if partner == (row, col):
            coeffs[:, row, col] = lfilter([1.0], [1.0, -r], rng.normal(size=n_frames + 500))
            continue
        w = rng.normal(size=n_frames + 500) + 1j * rng.normal(size=n_frames + 500)
        x = lfilter([1.0], [1.0, -r * np.exp(2j * np.pi * nu[row, col] * DT)], w)
        coeffs[:, row, col], coeffs[:, partner[0], partner[1]] = x, np.conj(x)
    phase = np.fft.ifft2(coeffs[500:]).real * n
    return lf.Screens(phase, dt=DT, diameter=1.0), nu


@pytest.mark.slow
def test_eof_projected_rejection_matches_the_replay() -> None:
    # The projected H of a global EOF against the mode's empirical rejection, residual PSD
    # over input PSD at the wind peak, from an open-loop replay. On a periodic field of
    # independent modes the projection is exact up to EOF's estimation noise (160 000
    # training frames); Welch segments of 4096 frames keep |R|^2 flat over the window.
    # Measured: ratios 0.948 to 1.048 over these eight modes, mean deviation 2.5 %.
    from scipy.signal import welch

    bin_hz = 1 / (4096 * DT)
    train, nu = _periodic_ar1_screens(160_000, 1, bin_hz)
    test, _ = _periodic_ar1_screens(65_536, 2, bin_hz)
    eof = lf.EOF(lag=2, n_history=3, alpha=1e-6, alpha_scale="relative").fit(train)
    res = lf.replay({"eof": eof}, test, keep_residuals=True)
    assert res.residuals is not None
    c_in = lf.transforms.decompose(test.phase[4:])
    c_res = lf.transforms.decompose(res.residuals["eof"][4:])
    deviations = []
    for k, l in [(1, 0), (0, 1), (1, 1), (-2, 1), (2, 3), (-3, -1), (3, -2), (-1, 3)]:
        row, col = l % 8, k % 8
        f, p_in = welch(c_in[:, row, col], fs=1 / DT, nperseg=4096, return_onesided=False)
        _, p_res = welch(c_res[:, row, col], fs=1 / DT, nperseg=4096, return_onesided=False)
        i = int(np.argmin(np.abs(f - nu[row, col])))
        assert f[i] == pytest.approx(nu[row, col], abs=1e-9)
        expected = abs(lf.rejection(eof, f[i], mode=(k, l))) ** 2
        deviations.append(p_res[i] / p_in[i] / expected - 1)
    deviations = np.abs(deviations)
    assert np.max(deviations) < 0.06 and np.mean(deviations) < 0.03
