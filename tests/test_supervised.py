"""lf.Supervised: the hysteresis rule, the switches on a crafted sequence, causality.

The switch frames of :func:`lf.predictors.supervise` on deterministic error series are
worked out by hand from the rule (running means over ``window`` frames, thresholds on
the RMS ratio, minimum dwell). On the crafted sequence (a sinusoid that a fixed linear
recursion predicts exactly, then a random walk on which that recursion is worse than the
integrator, then the sinusoid again), the switch frames are bounded by the construction:
no switch before the first bad estimate, and every switch within one window of frames
(plus the lag) after the segment boundary that causes it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest

import lqgfourier as lf
from lqgfourier.core.data import DataSet
from lqgfourier.predictors import FALLBACK, NO_ESTIMATE, PREDICTOR

if TYPE_CHECKING:
    import control

DT = 1e-3
OMEGA = 2 * np.pi * 13.0 * DT  # the sinusoid: 13 Hz at 1 kHz
BAD, GOOD = 1500, 3000  # the random walk runs over frames [BAD, GOOD)


class SinePredictor(lf.BasePredictor):
    """The exact lag-2 predictor of any sinusoid of angular frequency OMEGA per frame:
    ``x(t) = (4 c^2 - 1) x(t - 2) - 2 c x(t - 3)``, ``c = cos(OMEGA)`` (causal, lag 2)."""

    def __init__(self, *, lag: int = 2) -> None:
        self.lag = lag

    def _fit(self, data: DataSet) -> None:
        self._c = np.cos(OMEGA)

    def _predict(self, data: DataSet) -> np.ndarray:
        x = np.asarray(data.array, dtype=float)
        out = self._nan_output(data)
        c = self._c
        out[3:] = (4 * c**2 - 1) * x[1:-2] - 2 * c * x[:-3]
        return out

    def _step(self, frame: np.ndarray) -> np.ndarray:
        self._history.append(np.asarray(frame, dtype=float))
        if len(self._history) < 2:
            return np.full(frame.shape, np.nan)
        x1, x0 = self._history[-1], self._history[-2]  # frames t and t - 1
        c = self._c
        return (4 * c**2 - 1) * x1 - 2 * c * x0  # the estimate of frame t + 2

    def _reset(self) -> None:
        self._history: list[np.ndarray] = []

    def _transfer_function(self, mode: object) -> control.TransferFunction:
        import control

        c = self._c
        return control.tf([4 * c**2 - 1, -2 * c], [1.0, 0.0], DT)


def _crafted(n: int = 4500, seed: int = 0) -> lf.Modes:
    rng = np.random.default_rng(seed)
    t = np.arange(n)
    x = np.cos(OMEGA * t + 0.3)
    walk = x[BAD - 1] + np.cumsum(0.1 * rng.normal(size=GOOD - BAD))
    x[BAD:GOOD] = walk
    # The sinusoid resumes from the walk's last value (continuous), at the same frequency.
    phase = np.arccos(np.clip(walk[-1], -1, 1)) - OMEGA * GOOD
    x[GOOD:] = np.cos(OMEGA * t[GOOD:] + phase)
    return lf.Modes(x[:, None], dt=DT)


# -- the rule ------------------------------------------------------------------------------
def _steps() -> tuple[np.ndarray, np.ndarray]:
    # Predictor / fallback squared errors: ratio 0.5 (RMS), then 2 over [400, 700).
    t = np.arange(1000)
    predictor = np.where((t >= 400) & (t < 700), 4.0, 0.25)
    return predictor, np.ones(1000)


def test_rule_switch_frames_by_hand() -> None:
    # window 50. Frame 49 fills it at ratio^2 0.25 < 0.81: the predictor controls the
    # estimate of frame 51. From frame 400, d bad frames give ratio^2
    # (12.5 + 3.75 d) / 50 > 1 first at d = 11, frame 410: the fallback estimates 412 on.
    # From frame 700, g good frames give (200 - 3.75 g) / 50 < 0.81 first at g = 43,
    # frame 742: the predictor is back for frame 744.
    predictor, fallback = _steps()
    d, use_fallback = lf.predictors.supervise(
        predictor, fallback, lag=2, window=50, worse=1.0, better=0.9, min_dwell=20
    )
    np.testing.assert_array_equal(d.switch_frames, [51, 412, 744])
    np.testing.assert_array_equal(d.to_fallback, [False, True, False])
    np.testing.assert_array_equal(
        np.flatnonzero(np.diff(use_fallback.astype(int))) + 1, [51, 412, 744]
    )
    assert np.isnan(d.ratio[48]) and d.ratio[49] == pytest.approx(0.5)
    assert d.fallback_fraction == pytest.approx((51 + 744 - 412) / 1000)


def test_rule_minimum_dwell() -> None:
    # min_dwell 400 after the switch at frame 49 (the first switch needs no dwell): the
    # fallback takes over at frame 449 (dwell 400), not 410, and hands back at frame 849,
    # not 742.
    predictor, fallback = _steps()
    d, _ = lf.predictors.supervise(predictor, fallback, lag=2, window=50, min_dwell=400)
    np.testing.assert_array_equal(d.switch_frames, [51, 451, 851])


def test_hysteresis_prevents_chattering() -> None:
    # A ratio that wanders between 0.95 and 1.05 every 60 frames: inside the dead band
    # [better, worse] = [0.9, 1.1] nothing switches; without hysteresis (0.98 < 1.0 =
    # better = worse) and without dwell, control changes hands again and again.
    t = np.arange(3000)
    predictor = np.where((t // 60) % 2 == 0, 0.95, 1.05) ** 2
    fallback = np.ones(t.size)
    kwargs = {"lag": 2, "window": 30, "start": "predictor"}
    calm, _ = lf.predictors.supervise(predictor, fallback, worse=1.1, better=0.9, **kwargs)
    assert calm.switch_frames.size == 0
    nervous, _ = lf.predictors.supervise(
        predictor, fallback, worse=1.0, better=1.0, min_dwell=0, **kwargs
    )
    assert nervous.switch_frames.size > 40


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"better": 1.2, "worse": 1.0}, "must not exceed"),
        ({"window": 0}, "window"),
        ({"min_dwell": -1}, "min_dwell"),
        ({"start": "integrator"}, "start"),
    ],
)
def test_rule_rejects_bad_options(kwargs: dict, match: str) -> None:
    predictor, fallback = _steps()
    with pytest.raises(ValueError, match=match):
        lf.predictors.supervise(predictor, fallback, lag=2, **kwargs)
    with pytest.raises(ValueError, match="1-D of one length"):
        lf.predictors.supervise(predictor, fallback[:10], lag=2)


# -- the crafted sequence --------------------------------------------------------------------
@pytest.fixture(scope="module")
def crafted() -> tuple[lf.Modes, lf.Modes]:
    return _crafted().split(500)


def _supervised(**kwargs: object) -> lf.Supervised:
    return lf.Supervised(SinePredictor(lag=2), lag=2, window=100, min_dwell=100, **kwargs)


def test_switches_on_good_bad_good(crafted: tuple[lf.Modes, lf.Modes]) -> None:
    train, test = crafted
    s = _supervised().fit(train)
    out = s.predict(test)
    d = s.decisions_
    bad, good = BAD - 500, GOOD - 500  # the segments in test frames
    # Start on the fallback; the predictor (exact on the sinusoid) takes over once a
    # window of errors is known: its first estimate is of frame 3, the window of frames
    # 3..102 fills at 102, which chooses the estimate of 104.
    assert d.switch_frames[0] == 104 and not d.to_fallback[0]
    # Into the walk: after the first bad estimate (frame bad), within one window.
    assert d.to_fallback[1] and bad + 2 < d.switch_frames[1] <= bad + 100 + 2
    # Back on the sinusoid: not before its history is clean (frame good + 3), and once
    # the bad frames have left the window.
    assert not d.to_fallback[2] and good + 3 + 2 < d.switch_frames[2] <= good + 3 + 100 + 2
    assert d.switch_frames.size == 3
    # The output is the controller's estimate, frame for frame.
    est_p = s.predictor_.predict(test)
    est_f = s.fallback_.predict(test)
    np.testing.assert_array_equal(
        out[2:, 0], np.where(d.in_control[2:] == FALLBACK, est_f[2:, 0], est_p[2:, 0])
    )
    assert np.all(d.in_control[:2] == NO_ESTIMATE) and d.in_control[-1] == PREDICTOR
    # The replay output carries the switches.
    res = lf.replay({"integrator": s.fallback_, "supervised": s}, test)
    assert res.info["decisions"] == {"supervised": d.summary()}
    assert res.info["decisions"]["supervised"]["switch_frames"] == d.switch_frames.tolist()


def test_never_much_worse_than_the_integrator(crafted: tuple[lf.Modes, lf.Modes]) -> None:
    # Over every 500-frame window the supervised predictor stays within 1.10x the
    # integrator, although the predictor alone is ~1.7x it on the walk.
    train, test = crafted
    predictors = {
        "integrator": lf.Integrator(lag=2).fit(train),
        "sine": SinePredictor(lag=2).fit(train),
        "supervised": _supervised().fit(train),
    }
    res = lf.replay(predictors, test)
    base = res.rms_nm["integrator"]
    windows = range(3, test.n_frames - 500 + 1, 250)  # the recursion's first estimate: 3

    def worst(name: str) -> float:
        rms = res.rms_nm[name]
        return max(np.mean(rms[s : s + 500]) / np.mean(base[s : s + 500]) for s in windows)

    assert worst("sine") > 1.5
    assert worst("supervised") <= 1.10
    supervised = predictors["supervised"]
    assert isinstance(supervised, lf.Supervised)
    info = supervised.replay_info()  # the decisions of the replay's predict
    assert info["switch_frames"] == supervised.decisions_.switch_frames.tolist()
    assert info["fallback_fraction"] == pytest.approx(supervised.decisions_.fallback_fraction)


def test_step_equals_predict(crafted: tuple[lf.Modes, lf.Modes]) -> None:
    train, test = crafted
    s = _supervised().fit(train)
    pred = s.predict(test)
    s.reset()
    stepped = np.array([s.step(frame) for frame in test.values])
    np.testing.assert_allclose(stepped[:-2], pred[2:], rtol=0, atol=1e-12)
    online, offline = s.online_decisions_, s.decisions_
    np.testing.assert_array_equal(online.in_control[:-2], offline.in_control[2:])
    np.testing.assert_array_equal(online.switch_frames + 2, offline.switch_frames)


def test_decisions_ignore_future_frames(crafted: tuple[lf.Modes, lf.Modes]) -> None:
    # Perturbing the frames from t0 on changes no decision and no estimate of a frame
    # before t0 + lag (the shared tests/test_causality.py checks the estimates too).
    train, test = crafted
    s = _supervised().fit(train)
    before = s.predict(test)
    control_before = s.decisions_.in_control.copy()
    t0 = BAD - 500 + 40  # inside the walk, before the switch back
    values = np.array(test.values, copy=True)
    values[t0:] += 5.0 * np.random.default_rng(1).normal(size=values[t0:].shape)
    after = s.predict(test.with_array(values))
    np.testing.assert_array_equal(after[: t0 + 2], before[: t0 + 2])
    np.testing.assert_array_equal(s.decisions_.in_control[: t0 + 2], control_before[: t0 + 2])
    assert not np.array_equal(s.decisions_.in_control, control_before)


# -- construction -------------------------------------------------------------------------
def test_predictors_by_name_class_or_instance() -> None:
    data = _crafted()[:1200]
    s = lf.Supervised("leaky", fallback=lf.Integrator, predictor_options={"gain": 0.5}, lag=3)
    s.fit(data)
    assert isinstance(s.predictor_, lf.LeakyIntegrator) and s.predictor_.lag == 3
    assert isinstance(s.fallback_, lf.Integrator)
    assert lf.predictors.registry.predictor_class("supervised") is lf.Supervised
    assert s.transfer_function(0).dt == DT  # the predictor's filter
    with pytest.raises(ValueError, match="lag=2 but Supervised has lag=3"):
        lf.Supervised(lf.Integrator(lag=2), lag=3).fit(data)
    with pytest.raises(ValueError, match="unknown predictor"):
        lf.Supervised("nope").fit(data)
    with pytest.raises(ValueError, match="options apply"):
        lf.Supervised(lf.Integrator(lag=2), predictor_options={"lag": 2}).fit(data)
    with pytest.raises(ValueError, match="must not exceed"):
        lf.Supervised("integrator", better=1.5).fit(data)
    with pytest.raises(AttributeError, match="after fit"):
        _ = lf.Supervised().online_decisions_
    # refit=False keeps a fitted instance as it is and still fits a fallback by name.
    eof = lf.EOF(lag=2, n_history=2).fit(data[:600])
    before = eof.predict(data)
    kept = lf.Supervised(eof, refit=False).fit(data)
    assert kept.predictor_ is eof and kept.fallback_.fitted_
    np.testing.assert_array_equal(eof.predict(data), before)
    assert not np.array_equal(lf.EOF(lag=2, n_history=2).fit(data).predict(data), before)
    with pytest.raises(ValueError, match="needs a fitted predictor"):
        lf.Supervised(lf.LeakyIntegrator(gain=0.5, lag=2), refit=False).fit(data)
    assert lf.Supervised().replay_info() == {}
