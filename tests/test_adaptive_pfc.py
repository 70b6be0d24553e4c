"""lf.PFC(adapt=...): refits from a sliding window, handovers, causality, options.

Expected numbers come from the construction of the data (exactly frozen flow whose wind
turns at a known frame, to a known velocity; a complex AR(1) mode whose peak jumps), from
the Riccati optimum of the true AR(1) model (``sigma2 (1 + |a|^2)`` at lag 2 without
noise), from the refit schedule (window, period, delay) and from independent
recomputations of the logged scores.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest
import scipy.signal

import lqgfourier as lf
from lqgfourier.core.metrics import residual_rms

DT = 5e-4
N_TRAIN, N_TEST, T0 = 3000, 4500, 1500  # the wind turns at test frame T0
V0, V1 = (6.0, 8.0), (-9.9282, 1.9282)  # 10 m/s, turned by 120 degrees
ADAPT = lf.pfc.Adaptation(window=1024, period=500)


def _turning_screens(n_frames: int, *, turn: int, seed: int, n: int = 16) -> lf.Screens:
    """Exactly frozen flow on a 2 m grid whose wind jumps from V0 to V1 at frame ``turn``:
    the layer's position is the integral of its velocity, so the screen is continuous."""
    big, diameter = 64, 2.0
    pixel = diameter / n
    rng = np.random.default_rng(seed)
    f = np.fft.fftfreq(big, d=pixel)
    fx, fy = np.meshgrid(f, f, indexing="xy")
    psd = (fx**2 + fy**2 + 1 / 10.0**2) ** (-11 / 6)
    psd[0, 0] = 0.0
    spectrum = (rng.normal(size=(big, big)) + 1j * rng.normal(size=(big, big))) * np.sqrt(psd)
    t = np.arange(n_frames)
    velocity = np.where((t < turn)[:, None], V0, V1)
    position = np.concatenate([[[0.0, 0.0]], np.cumsum(velocity[:-1] * DT, axis=0)])
    shift = np.exp(
        -2j
        * np.pi
        * (fx[None] * position[:, 0, None, None] + fy[None] * position[:, 1, None, None])
    )
    frames = np.fft.ifft2(spectrum[None] * shift).real[:, :n, :n]
    phase = 20.0 * frames / frames.std()
    pupil = lf.circular_mask(n, diameter, grid_diameter_m=diameter)
    return lf.Screens(phase, dt=DT, diameter=diameter, pupil=pupil)


@pytest.fixture(scope="module")
def turning() -> tuple[lf.Screens, lf.Screens]:
    data = _turning_screens(N_TRAIN + N_TEST, turn=N_TRAIN + T0, seed=1)
    return data.split(N_TRAIN)


@pytest.fixture(scope="module")
def fitted(turning: tuple[lf.Screens, lf.Screens]) -> tuple[lf.PFC, lf.PFC, lf.Integrator]:
    train, _ = turning
    static = lf.PFC(lag=2, nperseg=512, progress=False).fit(train)
    adaptive = lf.PFC(lag=2, nperseg=512, progress=False, adapt=ADAPT).fit(train)
    return static, adaptive, lf.Integrator(lag=2).fit(train)


def _window_ratios(rms: np.ndarray, base: np.ndarray, size: int = 250) -> np.ndarray:
    starts = range(0, rms.size - size + 1, size)
    return np.array(
        [np.nanmean(rms[s : s + size]) / np.nanmean(base[s : s + size]) for s in starts]
    )


# -- the wind turns ----------------------------------------------------------------------
def test_adaptive_pfc_recovers_after_the_wind_turns(
    turning: tuple[lf.Screens, lf.Screens], fitted: tuple[lf.PFC, lf.PFC, lf.Integrator]
) -> None:
    _, test = turning
    static, adaptive, integrator = fitted
    res = lf.replay({"integrator": integrator, "static": static, "adaptive": adaptive}, test)
    log = adaptive.adaptation_
    # Refits every `period` frames once a window is full: after frames 1499, 1999, ...
    np.testing.assert_array_equal(log.refit_frames, np.arange(1499, N_TEST - 1, 500))
    # The first window that is at least 90 % after the turn ends at frame 2499 (1024
    # frames from 1476); its filter takes over `delay` frames later. None before the turn.
    assert log.handover_frames.size >= 1
    first = int(log.handover_frames[0])
    assert T0 < first <= 2499 + ADAPT.handover_delay + 1
    adopted = np.flatnonzero(log.adopted)
    layers = log.layers[adopted[0]]
    assert layers is not None
    main = layers.velocities[int(np.argmax(layers.shares))]
    assert np.hypot(*(main - V1)) < 0.3
    # Before the turn both are the static filter; after the handover the adaptive one is
    # back below half the integrator while the static one is worse than the integrator.
    ratios = {
        name: _window_ratios(res.rms_nm[name], res.rms_nm["integrator"])
        for name in ("static", "adaptive")
    }
    before = slice(0, T0 // 250)
    np.testing.assert_array_equal(ratios["adaptive"][before], ratios["static"][before])
    assert ratios["static"][before].max() < 0.5
    after = slice(-(N_TEST - first) // 250 + 1, None)
    assert ratios["adaptive"][after].max() < 0.5
    assert ratios["static"][after].min() > 1.0


def test_handover_has_no_transient(
    turning: tuple[lf.Screens, lf.Screens], fitted: tuple[lf.PFC, lf.PFC, lf.Integrator]
) -> None:
    # The new filter has run on the measurements since its refit, so the first frames
    # after the handover are as good as the later ones. Starting it cold at the handover
    # instead (the transient the handover avoids) makes them clearly worse: the test can
    # tell the two apart.
    _, test = turning
    _, adaptive, _ = fitted
    pred = adaptive.predict(test)
    first = int(adaptive.adaptation_.handover_frames[0])
    rms = residual_rms(test.phase - pred, test.pupil)
    # Estimates made from frame `first` on are of frames first + lag on.
    start = first + 2
    early, later = rms[start : start + 50], rms[start + 200 : start + 700]
    assert early.max() < 1.5 * np.median(later)

    # The same filters, rebuilt from the same window by a fresh refit, started cold.
    index = int(np.flatnonzero(adaptive.adaptation_.adopted)[0])
    frame = int(adaptive.adaptation_.refit_frames[index])
    tr = adaptive.transform_
    run = adaptive._adaptive_run(online=False)
    assert run is not None and tr is not None
    window = tr.forward(test.phase[frame - ADAPT.window + 1 : frame + 1], scaled=False)
    scaled = window.reshape(ADAPT.window, -1) * tr.scale.ravel().astype(np.float32)
    proposal = run.refit.propose(scaled)
    assert proposal.bank is not None
    cold = proposal.bank.start(scale=tr.scale.ravel(), dtype=tr.complex_dtype)
    y = tr.forward(test.phase[first : first + 50], scaled=False)
    cold_pred = tr.inverse(cold.advance(y.reshape(50, -1)).reshape(y.shape))
    cold_rms = residual_rms(test.phase[start : start + 48] - cold_pred[:48], test.pupil)
    assert cold_rms.max() > 3 * np.median(later)


def test_adaptive_equals_static_before_the_first_handover(
    turning: tuple[lf.Screens, lf.Screens], fitted: tuple[lf.PFC, lf.PFC, lf.Integrator]
) -> None:
    _, test = turning
    static, adaptive, _ = fitted
    a, s = adaptive.predict(test), static.predict(test)
    first = int(adaptive.adaptation_.handover_frames[0])
    np.testing.assert_array_equal(a[: first + 2], s[: first + 2])
    assert not np.allclose(a[first + 2 :], s[first + 2 :])


def test_step_equals_predict_through_handovers(
    turning: tuple[lf.Screens, lf.Screens], fitted: tuple[lf.PFC, lf.PFC, lf.Integrator]
) -> None:
    _, test = turning
    _, adaptive, _ = fitted
    segment = test[:3300]
    pred = adaptive.predict(segment)
    adaptive.reset()
    stepped = np.array([adaptive.step(frame) for frame in segment.phase])
    np.testing.assert_allclose(stepped[:-2], pred[2:], rtol=0, atol=1e-4 * np.abs(pred[2:]).max())
    online, offline = adaptive.online_adaptation_, adaptive.adaptation_
    np.testing.assert_array_equal(online.handover_frames, offline.handover_frames)
    assert online.handover_frames.size >= 1


def test_logged_scores_are_the_filters_pupil_rms(
    turning: tuple[lf.Screens, lf.Screens], fitted: tuple[lf.PFC, lf.PFC, lf.Integrator]
) -> None:
    # score_current of the first rebuilt refit is the mean pupil RMS of the static
    # filter's residual on the window's last score_frames frames: recomputed here from
    # predict's output. adopted follows the margin rule on the logged scores.
    _, test = turning
    static, adaptive, _ = fitted
    adaptive.predict(test)
    log = adaptive.adaptation_
    index = int(np.flatnonzero(log.rebuilt)[0])
    frame = int(log.refit_frames[index])
    scored = slice(frame - ADAPT.score_frames + 1, frame + 1)
    residual = test.phase[scored] - static.predict(test)[scored]
    assert log.score_current[index] == pytest.approx(
        float(np.mean(residual_rms(residual, test.pupil))), rel=1e-3
    )
    margin = ADAPT.margin
    assert margin is not None
    for i in np.flatnonzero(log.rebuilt):
        assert log.adopted[i] == (log.score_new[i] < (1 - margin) * log.score_current[i])
    assert not log.rebuilt[0]  # before the turn the fitted layers explain the window


def test_steady_wind_changes_nothing() -> None:
    # The wind does not turn: no refit rebuilds, the adaptive PFC is the static one.
    train, test = _turning_screens(5500, turn=10**6, seed=2).split(N_TRAIN)
    static = lf.PFC(lag=2, nperseg=512, progress=False).fit(train)
    adaptive = lf.PFC(lag=2, nperseg=512, progress=False, adapt=ADAPT).fit(train)
    np.testing.assert_array_equal(adaptive.predict(test), static.predict(test))
    log = adaptive.adaptation_
    np.testing.assert_array_equal(log.refit_frames, [1499, 1999])  # 2498 frames filtered
    assert not log.rebuilt.any()
    assert np.all(log.explained_new - log.explained_current <= ADAPT.detect)


def test_causality_through_handovers(
    turning: tuple[lf.Screens, lf.Screens], fitted: tuple[lf.PFC, lf.PFC, lf.Integrator]
) -> None:
    # tests/test_causality.py's check on data where refits rebuild and hand over: frames
    # from t0 on are perturbed after the first handover and before the second refit.
    _, test = turning
    _, adaptive, _ = fitted
    before = adaptive.predict(test)
    handovers = adaptive.adaptation_.handover_frames
    t0 = int(handovers[0]) + 100
    rng = np.random.default_rng(3)
    perturbed = np.array(test.phase, copy=True)
    perturbed[t0:] += 50.0 * rng.normal(size=perturbed[t0:].shape)
    after = adaptive.predict(test.with_array(perturbed))
    np.testing.assert_array_equal(after[: t0 + 2], before[: t0 + 2])
    assert not np.allclose(after[t0 + 2 :], before[t0 + 2 :])


# -- Modes: the whole fit on the window ------------------------------------------------------
def test_modes_adapt_to_a_moving_peak() -> None:
    # A noise-free complex AR(1) mode whose peak jumps from +40 Hz to -60 Hz: after
    # adapting, the lag-2 error is the Riccati optimum of the new model, s2 (1 + |a|^2)
    # (3000 scored frames of an MA(1) error: a 10 % tolerance is ~3 standard errors).
    radius, sigma2, n, jump = 0.995, 1.0, 16_000, 8000
    rng = np.random.default_rng(5)
    w = np.sqrt(sigma2 / 2) * (rng.normal(size=n) + 1j * rng.normal(size=n))
    alpha = radius * np.exp(2j * np.pi * np.where(np.arange(n) < jump, 40.0, -60.0) * DT)
    x = np.zeros(n, dtype=complex)
    for t in range(1, n):
        x[t] = alpha[t] * x[t - 1] + w[t]
    train, test = lf.Modes(x[:, None], dt=DT).split(4000)
    options = lf.pfc.Adaptation(window=4096, period=1000)
    static = lf.PFC(lag=2, progress=False).fit(train)
    adaptive = lf.PFC(lag=2, progress=False, adapt=options).fit(train)
    optimum = sigma2 * (1 + radius**2)
    scored = slice(test.n_frames - 3000, None)
    errors = {}
    for name, p in (("static", static), ("adaptive", adaptive)):
        pred = p.predict(test)[:, 0]
        errors[name] = float(np.mean(np.abs(test.values[scored, 0] - pred[scored]) ** 2))
    assert errors["adaptive"] == pytest.approx(optimum, rel=0.10)
    assert errors["static"] > 5 * optimum
    log = adaptive.adaptation_
    assert log.handover_frames.size >= 1 and log.handover_frames[0] > jump - 4000
    assert np.all(np.isnan(log.explained_new))


def test_modes_step_equals_predict() -> None:
    rng = np.random.default_rng(6)
    w = rng.normal(size=(6000, 2)) + 1j * rng.normal(size=(6000, 2))
    x = scipy.signal.lfilter([1.0], [1.0, -0.99 * np.exp(0.2j)], w, axis=0)
    train, test = lf.Modes(x, dt=DT).split(3000)
    options = lf.pfc.Adaptation(window=1024, period=400, detect=0.0, margin=None)
    p = lf.PFC(lag=3, progress=False, adapt=options).fit(train)
    pred = p.predict(test)
    assert p.adaptation_.handover_frames.size >= 4
    p.reset()
    stepped = np.array([p.step(frame) for frame in test.values])
    np.testing.assert_allclose(stepped[:-3], pred[3:], rtol=0, atol=1e-10)


# -- background refits -----------------------------------------------------------------------
def test_background_refits_hand_over_without_blocking(
    turning: tuple[lf.Screens, lf.Screens], fitted: tuple[lf.PFC, lf.PFC, lf.Integrator]
) -> None:
    # The refit runs in a worker thread; the new filter catches up on the frames it
    # missed and takes over at least `delay` frames after its refit. When it was done in
    # time the handover is the one predict makes.
    # Frames arrive at 1 kHz (the sleep), as they would from a loop: a worker thread
    # shares the interpreter with the steps and needs their idle time.
    train, test = turning
    options = dataclasses.replace(ADAPT, background=True)
    p = lf.PFC(lag=2, nperseg=512, progress=False, adapt=options).fit(train)
    out = []
    for frame in test.phase[:3500]:
        out.append(p.step(frame))
        time.sleep(1e-3)
    log = p.online_adaptation_
    assert np.all(np.isfinite(out))
    assert log.handover_frames.size >= 1
    adopted = log.refit_frames[log.adopted]
    assert log.handover_frames[0] >= adopted[0] + options.handover_delay + 1
    p.reset()
    assert p.online_adaptation_.refit_frames.size == 0


def test_predict_ignores_background(
    turning: tuple[lf.Screens, lf.Screens], fitted: tuple[lf.PFC, lf.PFC, lf.Integrator]
) -> None:
    # predict runs its refits in line: background=True changes nothing there.
    train, test = turning
    _, adaptive, _ = fitted
    options = dataclasses.replace(ADAPT, background=True)
    p = lf.PFC(lag=2, nperseg=512, progress=False, adapt=options).fit(train)
    np.testing.assert_array_equal(p.predict(test[:3000]), adaptive.predict(test[:3000]))
    np.testing.assert_array_equal(
        p.adaptation_.handover_frames, adaptive.adaptation_.handover_frames
    )


# -- options -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"window": 0}, "window"),
        ({"warmup": 600, "score_frames": 600}, "lengthen the window"),
        ({"margin": 1.0}, "margin"),
        ({"detect": -0.1}, "detect"),
        ({"tau_max": 600}, "tau_max"),
        ({"background": 1}, "background"),
    ],
)
def test_bad_adaptation_options_raise(options: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        lf.pfc.Adaptation(**options)


def test_adapt_argument_forms() -> None:
    assert lf.pfc.adaptation(None) is None and lf.pfc.adaptation(False) is None
    assert lf.pfc.adaptation(True) == lf.pfc.Adaptation()
    assert lf.pfc.adaptation({"period": 300}) == lf.pfc.Adaptation(period=300)
    with pytest.raises(ValueError, match="unexpected keyword"):
        lf.pfc.adaptation({"periods": 300})
    with pytest.raises(ValueError, match="adapt must be"):
        lf.pfc.adaptation("yes")
    screens = _turning_screens(1100, turn=10**6, seed=4)
    with pytest.raises(ValueError, match="adapt must be"):
        lf.PFC(adapt="yes", nperseg=256, progress=False).fit(screens)
    with pytest.raises(ValueError, match="wind=True"):
        lf.PFC(adapt=True, wind=False, nperseg=256, progress=False).fit(screens)
    static = lf.PFC(nperseg=256, progress=False).fit(screens)
    with pytest.raises(AttributeError, match="adaptive PFC"):
        _ = static.online_adaptation_
    assert static.replay_info() == {}


def test_background_refit_back_after_its_frames_left_the_buffer() -> None:
    # A refit that returns after its frames have left the buffer (a slow machine)
    # restarts its filter on the oldest buffered frame instead of losing the change:
    # once handed over, the estimates are those of the new filter run from that frame.
    import threading

    rng = np.random.default_rng(7)
    n, jump = 6000, 1500
    alpha = 0.995 * np.exp(2j * np.pi * np.where(np.arange(n) < jump, 40.0, -60.0) * DT)
    x = np.zeros(n, dtype=complex)
    w = rng.normal(size=n) + 1j * rng.normal(size=n)
    for t in range(1, n):
        x[t] = alpha[t] * x[t - 1] + w[t]
    old = lf.PFC(lag=2, progress=False).fit(lf.Modes(x[:jump, None], dt=DT)).bank_
    new = lf.PFC(lag=2, progress=False).fit(lf.Modes(x[jump:, None], dt=DT)).bank_
    release = threading.Event()

    class SlowRefit:
        def propose(self, window: np.ndarray) -> lf.pfc.Proposal:
            release.wait(timeout=30)
            return lf.pfc.Proposal(new)

        def examined(self, proposal: lf.pfc.Proposal) -> None:
            pass

        def frame_rms(self, error: np.ndarray) -> np.ndarray:
            return np.sqrt(np.mean(np.abs(error) ** 2, axis=1))

    options = lf.pfc.Adaptation(
        window=512, period=2000, warmup=128, score_frames=128, margin=None, background=True
    )
    run = lf.pfc.AdaptiveRun(old, SlowRefit(), options, lag=2)
    ring = options.window + options.period
    out = np.empty(n, dtype=complex)
    for t in range(n):
        out[t] = run.advance(x[t : t + 1, None])[0, 0]
        if t == 1999 + ring + 100:  # the refit after frame 1999 comes back now
            release.set()
            time.sleep(1.0)
    log = run.log()
    run.close()
    assert log.n_late == 1 and log.adopted.tolist()[:1] == [True]
    handover = int(log.handover_frames[0])
    assert handover > 1999 + ring + 100
    # Recorded after frame 1999 + ring + 101; at the next frame the oldest frame still
    # buffered is 1999 + 100 + 2: the restart.
    start = 1999 + 100 + 2
    reference = new.start(dtype=np.complex128).advance(x[start:, None])[:, 0]
    # Until the next handover (the refit after frame 3999 proposes the same filter).
    stop = int(log.handover_frames[1]) if log.handover_frames.size > 1 else n
    np.testing.assert_allclose(
        out[handover:stop], reference[handover - start : stop - start], rtol=1e-9
    )
    assert not np.allclose(out[handover - 5 : handover], reference[handover - start - 5 :][:5])
