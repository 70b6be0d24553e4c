"""Closed-loop replay: equals the open loop at unit DM gain; diverges beyond the margins."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

import lqgfourier as lf

DT = 5e-4


def _screens(seed: int, n_frames: int = 600, n: int = 8) -> lf.Screens:
    rng = np.random.default_rng(seed)
    phase = np.cumsum(rng.normal(size=(n_frames, n, n)), axis=0) * 10.0
    pupil = lf.circular_mask(n, 2.0, grid_diameter_m=2.0)
    return lf.Screens(phase.astype(np.float32), dt=DT, diameter=2.0, pupil=pupil)


def _complex_modes(seed: int, n_frames: int = 3000, n_modes: int = 4) -> lf.Modes:
    rng = np.random.default_rng(seed)
    w = rng.normal(size=(n_frames, n_modes)) + 1j * rng.normal(size=(n_frames, n_modes))
    return lf.Modes(np.cumsum(w, axis=0), dt=DT)


class ConstantGain(lf.BasePredictor):
    """H = c, a complex constant (the lag-2 optimal predictor of an AR(1) of pole sqrt(c)).

    A test double: its transfer function is the real 2x2 form [[Re c, -Im c], [Im c, Re c]].
    """

    def __init__(self, *, c: complex = 0.5, lag: int = 2) -> None:
        self.c = c
        self.lag = lag

    def _fit(self, data: lf.DataSet) -> None:
        pass

    def _predict(self, data: lf.DataSet) -> np.ndarray:
        out = self._nan_output(data)
        out[self.lag :] = self.c * data.array[: -self.lag]
        return out

    def _step(self, frame: np.ndarray) -> np.ndarray:
        return self.c * frame

    def _transfer_function(self, mode: lf.predictors.ModeLike) -> control.TransferFunction:
        re, im = float(np.real(self.c)), float(np.imag(self.c))
        return control.tf([[[re], [-im]], [[im], [re]]], [[[1.0], [1.0]], [[1.0], [1.0]]], DT)


@pytest.mark.parametrize(
    "make",
    [
        lambda: lf.Integrator(lag=2),
        lambda: lf.Integrator(lag=3),
        lambda: lf.LeakyIntegrator(gain=0.4, leak=0.01, lag=2),
    ],
)
def test_unit_gain_reproduces_open_loop_replay(make: object) -> None:
    train, test = _screens(1)[:100], _screens(2)
    p = make().fit(train)  # type: ignore[operator]
    mask = test.inner_mask(1.5)
    open_loop = lf.replay({"p": p}, test, eval_mask=mask, keep_residuals=True)
    closed = lf.replay_closed_loop(
        p, test, name="p", eval_mask=mask, keep_residuals=True, progress=False
    )
    a, b = open_loop.rms_nm["p"], closed.rms_nm["p"]
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    np.testing.assert_allclose(b[~np.isnan(b)], a[~np.isnan(a)], rtol=1e-9, atol=0)
    assert open_loop.residuals is not None and closed.residuals is not None
    np.testing.assert_allclose(
        closed.residuals["p"][p.lag :], open_loop.residuals["p"][p.lag :], rtol=0, atol=1e-9
    )
    assert closed.info["closed_loop"]["diverged_at_frame"] is None
    assert closed.names == ["p"] and closed["p"].n_warmup == p.lag


def test_unit_gain_reproduces_open_loop_on_complex_modes() -> None:
    test = _complex_modes(3, n_frames=800)
    p = lf.LeakyIntegrator(gain=0.5, lag=2).fit(test)
    a = lf.replay({"leaky": p}, test).rms_nm["leaky"]
    b = lf.replay_closed_loop(p, test, progress=False).rms_nm["leakyintegrator"]
    np.testing.assert_allclose(b[2:], a[2:], rtol=1e-9, atol=0)


@pytest.mark.parametrize(
    ("make", "margin"),
    [
        (lambda: lf.LeakyIntegrator(gain=0.4, lag=2), 2.5),  # z^2 - z + 0.4 g: 1/0.4
        (lambda: lf.Integrator(lag=2), 2.0),  # z^2 - (1 - g): stable for g < 2
        (lambda: ConstantGain(c=0.9 * np.exp(0.6j)), 1 + 1 / 0.9),  # z^2 - (1 - g) c
    ],
)
def test_replay_diverges_where_the_margin_says(make: object, margin: float) -> None:
    test = _complex_modes(4)
    p = make().fit(test)  # type: ignore[operator]
    # The analysis agrees with the closed form first.
    assert lf.stability_margins(p, mode=0).gain_margin == pytest.approx(margin, rel=1e-9)
    inside = lf.replay_closed_loop(p, test, dm_gain=0.97 * margin, progress=False)
    outside = lf.replay_closed_loop(p, test, dm_gain=1.03 * margin, progress=False)
    assert inside.info["closed_loop"]["diverged_at_frame"] is None
    rms_in = inside.rms_nm[inside.names[0]]
    # Bounded: the last frames are no worse than the first scored ones by orders of magnitude
    # (the input is a random walk, whose RMS grows like sqrt(t)).
    assert np.nanmax(rms_in[-300:]) < 100 * np.nanmax(rms_in[:300])
    assert outside.info["closed_loop"]["diverged_at_frame"] is not None
    row = outside[outside.names[0]]
    assert math.isinf(row.mean_nm) and row.strehl == 0.0
    assert "inf" in outside.table()


def test_measurement_noise_adds_to_the_residual() -> None:
    # Quasi-integrator at unit gain: e[t] = phi[t] - phi[t - lag] - v[t - lag], so the mean
    # square residual grows by noise_nm^2 (white noise independent of the turbulence).
    test = _complex_modes(5, n_frames=4000, n_modes=8)
    p = lf.Integrator(lag=2).fit(test)
    clean = lf.replay_closed_loop(p, test, progress=False).rms_nm["integrator"]
    noisy = lf.replay_closed_loop(p, test, noise_nm=0.7, seed=1, progress=False)
    extra = np.nanmean(noisy.rms_nm["integrator"] ** 2) - np.nanmean(clean**2)
    # 4000 x 8 complex samples: the mean of |v|^2 has a relative std of 1/sqrt(32000), and the
    # cross term with the 2 (nm^2) turbulence residual about 2 * sqrt(2 * 0.49 / 32000) nm^2.
    assert extra == pytest.approx(0.49, abs=0.03)
    assert noisy.info["closed_loop"]["noise_nm"] == 0.7
    again = lf.replay_closed_loop(p, test, noise_nm=0.7, seed=1, progress=False)
    np.testing.assert_array_equal(again.rms_nm["integrator"], noisy.rms_nm["integrator"])


def test_noise_on_screens_stays_in_the_pupil() -> None:
    test = _screens(6, n_frames=50)
    p = lf.Integrator(lag=1).fit(test)
    res = lf.replay_closed_loop(p, test, noise_nm=5.0, seed=0, keep_residuals=True, progress=False)
    assert res.residuals is not None
    outside = ~test.pupil
    # Outside the pupil the residual is the noise-free phi[t] - phi[t - 1].
    np.testing.assert_allclose(
        res.residuals["integrator"][1:, outside],
        np.diff(test.phase.astype(float), axis=0)[:, outside],
        rtol=0,
        atol=1e-9,
    )


def test_bad_inputs() -> None:
    test = _screens(7, n_frames=20)
    p = lf.Integrator(lag=2).fit(test)
    with pytest.raises(ValueError, match="dm_gain must be > 0"):
        lf.replay_closed_loop(p, test, dm_gain=0.0)
    with pytest.raises(ValueError, match="noise_nm must be >= 0"):
        lf.replay_closed_loop(p, test, noise_nm=-1.0)
    with pytest.raises(ValueError, match="divergence_factor must be > 1"):
        lf.replay_closed_loop(p, test, divergence_factor=0.5)
    with pytest.raises(ValueError, match="p must be a fitted predictor"):
        lf.replay_closed_loop(object(), test)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="refit on data of this shape"):
        lf.replay_closed_loop(p, _screens(7, n_frames=20, n=4))
    with pytest.raises(lf.NotFittedError, match="not fitted yet"):
        lf.replay_closed_loop(lf.Integrator(), test)
    with pytest.raises(ValueError, match="seed must be an int"):
        lf.replay_closed_loop(p, test, seed=1.5, noise_nm=1.0)  # type: ignore[arg-type]


def _ar1_mode(seed: int, n_frames: int) -> lf.Modes:
    """One complex AR(1) mode with a peak at 40 Hz (pole radius 0.995)."""
    from scipy.signal import lfilter

    rng = np.random.default_rng(seed)
    a = 0.995 * np.exp(2j * np.pi * 40.0 * DT)
    w = rng.normal(size=(n_frames, 1)) + 1j * rng.normal(size=(n_frames, 1))
    return lf.Modes(lfilter([1.0], [1.0, -a], w, axis=0), dt=DT)


@pytest.mark.parametrize(
    "make",
    [
        lambda: lf.PFC(lag=2, nperseg=1024, progress=False),
        lambda: lf.EOF(lag=2, n_history=4, alpha=1e-3, alpha_scale="relative"),
    ],
    ids=["pfc", "eof"],
)
def test_pfc_and_eof_in_closed_loop(make: object) -> None:
    data = _ar1_mode(7, 12_000)
    train, test = data[:8_000], data[8_000:]
    p = make().fit(train)  # type: ignore[operator]
    # Unit DM gain, no noise: the open-loop replay, frame for frame.
    a = lf.replay({"p": p}, test).rms_nm["p"]
    b = lf.replay_closed_loop(p, test, name="p", progress=False).rms_nm["p"]
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    np.testing.assert_allclose(b[~np.isnan(b)], a[~np.isnan(a)], rtol=1e-9, atol=0)
    # The gain margin is where the loop starts to diverge.
    margin = lf.stability_margins(p, mode=0).gain_margin_upper
    inside = lf.replay_closed_loop(p, test, dm_gain=0.97 * margin, progress=False)
    outside = lf.replay_closed_loop(p, test, dm_gain=1.03 * margin, progress=False)
    assert inside.info["closed_loop"]["diverged_at_frame"] is None
    assert outside.info["closed_loop"]["diverged_at_frame"] is not None


@pytest.mark.parametrize(
    ("precision", "rms_rtol", "residual_atol"), [("double", 1e-9, 1e-12), ("single", 3e-4, 1e-5)]
)
def test_pfc_on_screens_unit_gain_reproduces_open_loop(
    precision: str, rms_rtol: float, residual_atol: float
) -> None:
    # Issue 5: with dm_gain = 1 and no noise the loop feeds step() the true screens, so it
    # reproduces the open-loop replay (predict) to 1e-9. That holds with precision="double"
    # (measured: RMS 7e-14 relative, residuals 1e-15 of the screens' peak). In single
    # precision predict() and step() round the edge sources differently (a float32 matrix
    # product over 1024-frame blocks against one matrix-vector product per frame; see
    # lf.PFC's `precision`): measured RMS 3e-5 relative, residuals 5e-7 of the peak.
    screens = lf.atmosphere.simulate(
        "single-14", n_frames=3300, seed=11, n=16, diameter=8 / 3, progress=False
    )
    train, test = screens[:3000], screens[3000:]
    p = lf.PFC(lag=2, nperseg=1024, precision=precision, progress=False).fit(train)
    mask = test.inner_mask(7 / 3)
    open_loop = lf.replay(
        {"integrator": lf.Integrator(lag=2).fit(train), "pfc": p},
        test,
        eval_mask=mask,
        keep_residuals=True,
    )
    closed = lf.replay_closed_loop(
        p, test, name="pfc", eval_mask=mask, keep_residuals=True, progress=False
    )
    a, b = open_loop.rms_nm["pfc"], closed.rms_nm["pfc"]
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    np.testing.assert_allclose(b[~np.isnan(b)], a[~np.isnan(a)], rtol=rms_rtol, atol=0)
    assert open_loop.residuals is not None and closed.residuals is not None
    scale = float(np.max(np.abs(test.phase)))
    np.testing.assert_allclose(
        closed.residuals["pfc"][2:],
        open_loop.residuals["pfc"][2:],
        rtol=0,
        atol=residual_atol * scale,
    )
    assert closed.info["closed_loop"]["diverged_at_frame"] is None
    # The loop really predicts: PFC's ratio to the quasi-integrator (measured 0.14).
    assert open_loop["pfc"].ratio < 0.5
