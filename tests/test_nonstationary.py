"""Non-stationary atmospheres: the velocity measured on the screens follows the schedule,
the screens stay continuous, strengths drift as scheduled, and the schedules themselves.

Expected velocities and displacements come from the schedule's definition written out here
(direction and speed linear in time along a ramp), integrated numerically; never from
``Schedule.velocity`` itself.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import lqgfourier as lf
from lqgfourier.atmosphere import (
    BoilingLayer,
    Schedule,
    StrengthChange,
    WindChange,
    boiling_model,
    simulate_boiling,
    with_schedule,
)

# v0 = (10, 0) m/s; from 0.3 s to 0.8 s the wind turns by +90 degrees while slowing to
# 6 m/s; at 1.2 s it jumps by -120 degrees (to -30 degrees) at 6 m/s.
SCHEDULE = Schedule(
    wind=[
        WindChange(0.3, turn_deg=90.0, speed=6.0, duration_s=0.5),
        WindChange(1.2, turn_deg=-120.0),
    ]
)


def _velocity(t: float) -> tuple[float, float]:
    """The wind of SCHEDULE at time t, from its definition."""
    if t < 0.3:
        speed, angle = 10.0, 0.0
    elif t < 0.8:
        u = (t - 0.3) / 0.5
        speed, angle = 10.0 - 4.0 * u, 90.0 * u
    elif t < 1.2:
        speed, angle = 6.0, 90.0
    else:
        speed, angle = 6.0, -30.0
    return speed * math.cos(math.radians(angle)), speed * math.sin(math.radians(angle))


def _displacement(t0: float, t1: float) -> tuple[float, float]:
    """Integral of the velocity over [t0, t1] in metres (midpoint rule, 2000 steps)."""
    times = t0 + (np.arange(2000) + 0.5) * (t1 - t0) / 2000
    v = np.array([_velocity(t) for t in times])
    return tuple(v.sum(axis=0) * (t1 - t0) / 2000)  # type: ignore[return-value]


def test_schedule_velocity_and_strength_follow_their_definition() -> None:
    times = np.linspace(0.0, 2.0, 401)
    vx, vy = SCHEDULE.velocity(10.0, 0.0, times)
    expected = np.array([_velocity(t) for t in times])
    np.testing.assert_allclose(vx, expected[:, 0], atol=1e-12)
    np.testing.assert_allclose(vy, expected[:, 1], atol=1e-12)
    drift = Schedule(
        strength=[StrengthChange(0.5, factor=3.0, duration_s=1.0), StrengthChange(2.0, 0.5)]
    )
    got = drift.strength_factor([0.0, 0.5, 1.0, 1.5, 1.99, 2.0, 3.0])
    np.testing.assert_allclose(got, [1.0, 1.0, 2.0, 3.0, 3.0, 0.5, 0.5])
    assert Schedule().is_stationary and not drift.is_stationary


@pytest.mark.parametrize("pad_factor", [1.0, 2.0])
def test_measured_velocity_follows_the_schedule(pad_factor: float) -> None:
    # Frozen flow, 48 px over 8 m, frames 0.01 s apart: the content moves by the integral
    # of the velocity. Measured by cross-correlation over windows of 5 frames (0.05 s, up
    # to 3 px) through the ramp and the jump, on the periodic grid and on the cut screens.
    # Over 6 seeds on each grid the sub-pixel estimate was within 0.08 px of the integral
    # on every window (the parabola's bias between integer shifts); 0.2 px (0.67 m/s over
    # a window) leaves 2.5 times that. A position that jumped with the velocity, or
    # integrated the wrong way, would be off by pixels.
    dt, window = 0.01, 5
    layer = BoilingLayer(10.0, 0.0, schedule=SCHEDULE)
    s = simulate_boiling(
        [layer], n_frames=200, dt=dt, seed=3, pad_factor=pad_factor, dtype=np.float64
    )
    px = s.pixel_scale_m
    for t in range(0, 200 - window, 5):
        sy, sx = lf.atmosphere.frame_shift(s.phase[t], s.phase[t + window], max_shift=4)
        ex, ey = _displacement(t * dt, (t + window) * dt)
        assert sx == pytest.approx(ex / px, abs=0.2), (t, sx, ex / px)
        assert sy == pytest.approx(ey / px, abs=0.2), (t, sy, ey / px)


def test_screens_stay_continuous_through_a_jump() -> None:
    # The RMS change between consecutive frames is set by the speed (the screen's gradient
    # times the step), not by where the layer has been: across the jump at 1.2 s (6 m/s on
    # both sides) it matched the steady steps at 6 m/s to 0.3 % (their spread: 0.4 %) in a
    # trial run; 20 % is loose. Restarting the layer from another position would make that
    # step the RMS difference of two unrelated screens, 17 times larger there.
    layer = BoilingLayer(10.0, 0.0, schedule=SCHEDULE)
    s = simulate_boiling([layer], n_frames=200, dt=0.01, seed=3, dtype=np.float64)
    steps = np.sqrt(np.mean(np.diff(s.phase, axis=0) ** 2, axis=(1, 2)))
    jump = steps[119]  # frame 119 (1.19 s) -> 120 (1.20 s) crosses the jump
    calm = np.median(steps[85:115])  # 0.85-1.15 s, steady 6 m/s
    assert jump / calm == pytest.approx(1.0, abs=0.2)
    unrelated = np.sqrt(np.mean((s.phase[0] - s.phase[199]) ** 2))
    assert unrelated > 5 * jump


def test_wind_change_preset_turns_at_mid_run() -> None:
    # single-14 (2, 13.5) m/s turns by 150 degrees at mid-run (0.2 s of 0.4 s here): the
    # measured velocity over 3-frame windows before and after, against (2, 13.5) and the
    # same vector rotated by 150 degrees (tolerance as above).
    dt, window = 0.01, 3
    s = simulate_boiling("single-14-wind-change", n_frames=40, dt=dt, seed=1, dtype=np.float64)
    px = s.pixel_scale_m
    turn = math.radians(150.0)
    after = (
        2.0 * math.cos(turn) - 13.5 * math.sin(turn),
        2.0 * math.sin(turn) + 13.5 * math.cos(turn),
    )
    for t0, (vx, vy) in ((2, (2.0, 13.5)), (12, (2.0, 13.5)), (22, after), (34, after)):
        sy, sx = lf.atmosphere.frame_shift(s.phase[t0], s.phase[t0 + window], max_shift=5)
        assert sx == pytest.approx(vx * window * dt / px, abs=0.2), (t0, sx)
        assert sy == pytest.approx(vy * window * dt / px, abs=0.2), (t0, sy)


def test_strength_drift_scales_the_layer() -> None:
    # A fast-boiling layer (tau = dt: nearly independent frames) whose Cn2 weight drifts
    # from 1 to 4 between 1 s and 2 s: the screen variance (over frames and pixels) quadruples.
    # Over 5 seeds the ratio of the mean variances of frames 200-300 and 0-100 was
    # 3.70-4.24 (5 % RMS: large scales dominate a 48 px screen); 25 % is 5 sigma.
    drift = Schedule(strength=[StrengthChange(1.0, factor=4.0, duration_s=1.0)])
    layer = BoilingLayer(5.0, 0.0, tau_s=0.01, schedule=drift)
    s = simulate_boiling([layer], n_frames=300, dt=0.01, seed=4, dtype=np.float64)
    phase = s.phase - s.phase.mean(axis=(1, 2), keepdims=True)
    early, late = np.mean(phase[:100] ** 2), np.mean(phase[200:] ** 2)
    assert late / early == pytest.approx(4.0, rel=0.25)


def test_model_follows_the_schedule() -> None:
    # The model at time t: the wind phase of the velocity at t + dt/2, the strength at t.
    n, dt = 16, 1e-3
    layers = with_schedule(
        [lf.atmosphere.Layer(10.0, 0.0)],
        Schedule(
            wind=[WindChange(0.3, turn_deg=90.0, speed=6.0, duration_s=0.5)],
            strength=[StrengthChange(0.0, factor=2.0, duration_s=1.0)],
        ),
    )
    boiling = [BoilingLayer.from_layer(layers[0], tau_s=0.05, schedule=layers[0].schedule)]
    kw = {"n": n, "dt": dt, "pad_factor": 1}
    k = np.rint(np.fft.fftfreq(n, d=1 / n))
    kx, ky = np.meshgrid(k, k)
    start = boiling_model(boiling, **kw)
    for time_s, factor in ((0.1, 1.1), (0.55, 1.55), (0.9, 1.9)):
        model = boiling_model(boiling, time_s=time_s, **kw)
        u = min(max((time_s + dt / 2 - 0.3) / 0.5, 0.0), 1.0)
        speed, angle = 10.0 - 4.0 * u, math.radians(90.0 * u)
        vx, vy = speed * math.cos(angle), speed * math.sin(angle)
        rho = math.exp(-dt / 0.05) * np.exp(-2j * np.pi * (kx * vx + ky * vy) * dt / 8.0)
        np.testing.assert_allclose(model.alpha[0], rho, rtol=1e-12)
        np.testing.assert_allclose(model.variance, factor * start.variance, rtol=1e-12)


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: WindChange(-1.0), "time_s must be >= 0"),
        (lambda: WindChange(1.0, speed=-2.0), "speed must be >= 0"),
        (lambda: WindChange(1.0, turn_deg=math.inf), "turn_deg must be finite"),
        (lambda: WindChange(1.0, duration_s=math.nan), "duration_s must be finite"),
        (lambda: StrengthChange(1.0, factor=-1.0), "factor must be >= 0"),
        (
            lambda: Schedule(wind=[WindChange(1.0, duration_s=1.0), WindChange(1.5)]),
            "must not overlap",
        ),
        (
            lambda: Schedule(wind=[StrengthChange(1.0, 2.0)]),
            "sequence of lf.atmosphere.WindChange",
        ),
        (lambda: with_schedule([BoilingLayer(1.0, 0.0)], [Schedule(), None]), "one per layer"),
    ],
)
def test_bad_schedules(build, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        build()
