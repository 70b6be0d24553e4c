"""The adaptive EOF (``lf.EOF(adapt=...)``): forgetting normal equations and their refits.

Expected values come from brute force (explicit weighted history matrices and numpy
solves), from the static fit, and from a seeded wind turn whose bounds are the issue's
target (<= 0.5x the integrator after the turn) on one side and a sanity floor on the other.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import lqgfourier as lf
from lqgfourier.eof import (
    Forgetting,
    ForgettingRun,
    decayed_normal_equations,
    solve_decayed,
)


def _histories(x: np.ndarray, lag: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Columns h(s) = [x(s), ..., x(s - n + 1)] and targets x(s + lag), s = n-1 .. T-1-lag."""
    samples = range(n - 1, x.shape[0] - lag)
    d = np.stack([np.concatenate([x[s - j] for j in range(n)]) for s in samples], axis=1)
    p = np.stack([x[s + lag] for s in samples], axis=1)
    return d, p


def _series(n_frames: int, p: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.normal(size=(n_frames, p)), axis=0)
    return x + rng.normal(size=x.shape)


@pytest.mark.parametrize("factor", [0.97, 1.0])
def test_decayed_equations_equal_brute_force_weights(factor):
    x = _series(80, 4, 0)
    lag, n = 2, 3
    eq = decayed_normal_equations(x, lag=lag, n_history=n, factor=factor)
    d, p = _histories(x, lag, n)
    w = factor ** np.arange(d.shape[1])[::-1]  # the newest sample weighs 1
    np.testing.assert_allclose(eq.gram[0], (d * w) @ d.T, rtol=1e-10, atol=1e-8)
    np.testing.assert_allclose(eq.cross[0], (p * w) @ d.T, rtol=1e-10, atol=1e-8)
    np.testing.assert_allclose(eq.energy[0], np.sum(w * p**2), rtol=1e-10)
    np.testing.assert_allclose(eq.weight, w.sum(), rtol=1e-12)


def test_local_decayed_equations_are_the_global_ones_restricted():
    x = _series(60, 5, 1)
    lag, n, factor = 1, 2, 0.95
    neighbors = np.array([[0, 1, -1], [0, 1, 2], [1, 2, 3], [2, 3, 4], [3, 4, -1]])
    local = decayed_normal_equations(x, lag=lag, n_history=n, factor=factor, neighbors=neighbors)
    d, p = _histories(x, lag, n)
    w = factor ** np.arange(d.shape[1])[::-1]
    for q in range(5):
        cols = np.concatenate([neighbors[q] + 5 * j for j in range(n)])
        ok = np.concatenate([neighbors[q] >= 0] * n)
        dq = np.where(ok[:, None], d[np.where(ok, cols, 0)], 0.0)
        np.testing.assert_allclose(local.gram[q], (dq * w) @ dq.T, rtol=1e-10, atol=1e-8)
        np.testing.assert_allclose(local.cross[q, 0], (p[q] * w) @ dq.T, rtol=1e-10, atol=1e-8)


def _fitted(kind: str, **adapt) -> tuple[lf.EOF, lf.Modes, lf.Modes]:
    data = lf.Modes(_series(900, 4, 2), dt=1e-3)
    train, test = data[:400], data[400:]
    radius = None if kind == "global" else 0
    eof = lf.EOF(
        lag=2,
        n_history=3,
        alpha=1e-3,
        alpha_scale="relative",
        target="absolute",
        local_radius=radius,
        adapt={"reselect": False, **adapt},
    ).fit(train)
    return eof, train, test


@pytest.mark.parametrize("kind", ["global", "local"])
def test_block_refits_accumulate_the_brute_force_decayed_sums(kind):
    factor, period, lag, n = 0.99, 100, 2, 3
    eof, train, test = _fitted(kind, factor=factor, period=period, stride=1)  # every sample
    run = ForgettingRun(eof.forgetting_, dtype=np.float64)
    run.predict(test.values[:350])
    f = 299  # the last refit: samples with targets <= 299 of the run
    assert run.log().refit_frames.tolist() == [99, 199, 299]
    d_tr, p_tr = _histories(train.values, lag, n)
    d_te, p_te = _histories(test.values[: f + 1], lag, n)
    # Training sample s (last s_max) weighs factor**(s_max - s) at the end of training,
    # then every weight decays by factor**(f + 1) over the run's frames 0 .. f.
    w_tr = factor ** (np.arange(d_tr.shape[1])[::-1] + f + 1)
    w_te = factor ** np.arange(d_te.shape[1])[::-1]
    gram = (d_tr * w_tr) @ d_tr.T + (d_te * w_te) @ d_te.T
    cross = (p_tr * w_tr) @ d_tr.T + (p_te * w_te) @ d_te.T
    if kind == "global":
        np.testing.assert_allclose(run.equations.gram[0], gram, rtol=1e-9)
        np.testing.assert_allclose(run.equations.cross[0], cross, rtol=1e-9)
    else:  # radius 0: mode q from its own history, features q, q + 4, q + 8
        for q in range(4):
            idx = [q, q + 4, q + 8]
            np.testing.assert_allclose(run.equations.gram[q], gram[np.ix_(idx, idx)], rtol=1e-9)
            np.testing.assert_allclose(run.equations.cross[q, 0], cross[q, idx], rtol=1e-9)


def test_no_forgetting_and_a_refit_at_the_end_equal_the_static_fit_on_the_same_samples():
    eof, train, test = _fitted("global", factor=1.0, period=300, stride=1)
    run = ForgettingRun(eof.forgetting_, dtype=np.float64)
    run.predict(test.values[:302])  # one refit, at frame 299: every test target <= 299
    d = np.concatenate(
        [_histories(train.values, 2, 3)[0], _histories(test.values[:300], 2, 3)[0]], 1
    )
    p = np.concatenate(
        [_histories(train.values, 2, 3)[1], _histories(test.values[:300], 2, 3)[1]], 1
    )
    g = d @ d.T
    alpha_abs = 1e-3 * np.trace(g) / g.shape[0]
    expected = np.linalg.solve(g + alpha_abs * np.eye(g.shape[0]), d @ p.T).T
    np.testing.assert_allclose(run.candidate, expected, rtol=1e-8, atol=1e-10)
    # The guard scored the static filter against itself (the only refit): it kept it.
    np.testing.assert_array_equal(run.coef, eof.forgetting_.coef)
    assert run.log().adopted.tolist() == [0.0]


def test_before_the_first_refit_the_adaptive_filter_is_the_static_one():
    eof, _, test = _fitted("global", factor=0.99, period=10_000)
    adaptive = eof.predict(test)
    eof.adapt = None  # the same fit, static
    np.testing.assert_array_equal(adaptive, eof.predict(test))


@pytest.mark.parametrize("kind", ["global", "local"])
@pytest.mark.parametrize("reselect", [False, True])
def test_step_makes_the_decisions_of_predict(kind, reselect):
    eof, _, test = _fitted(kind, factor=0.98, period=64, reselect=reselect)
    predicted = eof.predict(test)
    eof.reset()
    stepped = np.stack([eof.step(frame) for frame in test.values])
    np.testing.assert_allclose(stepped[:-2], predicted[2:], rtol=1e-9, atol=1e-9)
    assert eof.online_adaptation_.refit_frames.tolist() == list(range(63, 500, 64))
    assert eof.replay_info()["refit_frames"] == list(range(63, 497, 64))
    offline = eof.replay_info()["adopted"]
    assert eof.online_adaptation_.adopted.tolist()[: len(offline)] == offline


def test_solve_decayed_recovers_an_exact_ar2_with_forgetting():
    x = np.zeros((300, 1))
    x[:2, 0] = 1.0, 0.5
    for t in range(2, 300):
        x[t] = 1.6 * x[t - 1] - 0.8 * x[t - 2]
    eq = decayed_normal_equations(x, lag=1, n_history=2, factor=0.9)
    coef = solve_decayed(eq, alpha=0.0, form="increment", n_history=2)
    np.testing.assert_allclose(coef, [[1.6, -0.8]], atol=1e-8)


def _turn(seed: int) -> tuple[lf.Screens, lf.Screens]:
    layers = lf.atmosphere.profile("single-14", seed=seed)
    n_train, t0 = 3000, 1000
    turn = lf.atmosphere.Schedule(
        wind=[lf.atmosphere.WindChange((n_train + t0) * 5e-4, turn_deg=150.0)]
    )
    data = lf.atmosphere.simulate_boiling(
        lf.atmosphere.with_schedule(layers, turn),
        n_frames=n_train + 3500,
        seed=seed,
        n=24,
        diameter=8.0,
    )
    return data.split(n_train)


def test_on_a_wind_turn_the_adaptive_local_eof_recovers_and_the_static_does_not():
    train, test = _turn(5)
    # A fixed alpha spares the selection (alpha="auto" chooses 1e-10 on noiseless flow).
    options = {"lag": 2, "local_radius": 2, "alpha": 1e-8, "alpha_scale": "relative"}
    options["target"] = "increment"  # what "auto" chooses here
    eof = lf.EOF(**options, adapt={"factor": 0.998, "period": 250}).fit(train)
    integrator = lf.Integrator(lag=2).fit(train)
    static = lf.EOF(**options).fit(train)
    result = lf.replay({"i": integrator, "s": static, "a": eof}, test)
    after = slice(1000 + 2000, None)  # from 1 s after the turn on (2 kHz)
    base = np.nanmean(result.rms_nm["i"][after])
    static_ratio = np.nanmean(result.rms_nm["s"][after]) / base
    adaptive_ratio = np.nanmean(result.rms_nm["a"][after]) / base
    assert 0.7 < static_ratio < 3.0  # the static filter predicts the old wind
    assert 1e-4 < adaptive_ratio < 0.5  # the target, after 1 s instead of 2
    assert result.info["decisions"]["a"]["refit_frames"][0] == 249
    refits = np.asarray(result.info["decisions"]["a"]["refit_frames"])
    adopted = np.asarray(result.info["decisions"]["a"]["adopted"])
    assert adopted[refits >= 1000 + 2000].min() > 0.9  # the guard hands over after the turn


def test_options_are_checked():
    with pytest.raises(ValueError, match="factor"):
        Forgetting(factor=1.5)
    with pytest.raises(ValueError, match="factor"):
        Forgetting(factor=0.0)
    with pytest.raises(ValueError, match="period"):
        Forgetting(period=0)
    with pytest.raises(ValueError, match="guard_margin"):
        Forgetting(guard_margin=1.0)
    with pytest.raises(ValueError, match="guard_fast"):
        Forgetting(guard_fast=-0.1)
    with pytest.raises(ValueError, match="guard_memory"):
        Forgetting(guard_memory=0.0)
    with pytest.raises(ValueError, match="guard"):
        Forgetting(guard="yes")  # type: ignore[arg-type]
    assert Forgetting(guard_memory=math.inf).guard_factor == 1.0
    with pytest.raises(ValueError, match="adapt"):
        lf.EOF(adapt="often").fit(lf.Modes(_series(100, 2, 0), dt=1e-3))
    with pytest.raises(ValueError, match="adapt"):
        lf.EOF(adapt={"speed": 2}).fit(lf.Modes(_series(100, 2, 0), dt=1e-3))
    with pytest.raises(ValueError, match="cholesky"):
        lf.EOF(solver="cvxpy", alpha=1.0, target="absolute", adapt=True).fit(
            lf.Modes(_series(100, 2, 0), dt=1e-3)
        )
    static = lf.EOF(n_history=2).fit(lf.Modes(_series(100, 2, 0), dt=1e-3))
    static.adapt = True
    with pytest.raises(ValueError, match="call fit again"):
        static.predict(lf.Modes(_series(50, 2, 1), dt=1e-3))
    eof, _, test = _fitted("global", factor=0.99)
    eof.adapt = {"factor": 0.9}
    with pytest.raises(ValueError, match="forgetting factor"):
        eof.predict(test)
    eof.adapt = {"factor": 0.99, "period": 50}  # a new period needs no refit
    eof.predict(test)
    assert eof.adaptation_.refit_frames[0] == 49


@pytest.mark.parametrize("kind", ["global", "local"])
def test_filter_error_equals_the_weighted_residuals_of_each_target(kind):
    from lqgfourier.eof.forgetting import filter_error

    x = _series(70, 5, 3)
    lag, n, factor = 2, 2, 0.97
    neighbors = (
        None
        if kind == "global"
        else np.array([[0, 1, -1], [0, 1, 2], [1, 2, 3], [2, 3, 4], [3, 4, -1]])
    )
    eq = decayed_normal_equations(x, lag=lag, n_history=n, factor=factor, neighbors=neighbors)
    rng = np.random.default_rng(4)
    d, p = _histories(x, lag, n)
    w = factor ** np.arange(d.shape[1])[::-1]
    if kind == "global":
        coef = rng.normal(size=(5, 10))
        residual = p - coef @ d
    else:
        coef = rng.normal(size=(5, n, 3)) * (neighbors >= 0)[:, None, :]
        dense = lf.eof.filter.fir_blocks(coef, neighbors, n)  # (n, p, p)
        residual = p - np.concatenate(list(dense), axis=1) @ d
    expected = np.sum(w * residual**2, axis=1)
    got = filter_error(eq, coef, n_history=n, neighbors=neighbors)
    np.testing.assert_allclose(got, expected, rtol=1e-9)


def _tone(n_frames: int, change: int | None, seed: int) -> np.ndarray:
    """Two noisy sinusoids (an exact AR(2) each); their frequencies change at ``change``."""
    t = np.arange(n_frames)
    f = np.where(t < (n_frames if change is None else change), 0.013, 0.041)
    phase = 2 * np.pi * np.cumsum(np.stack([f, 1.3 * f], axis=1), axis=0)
    return np.sin(phase) + 0.05 * np.random.default_rng(seed).normal(size=phase.shape)


def _tone_eof(guard: bool, change: int | None, seed: int = 0) -> tuple[lf.EOF, lf.Modes]:
    x = _tone(6000 + 3000, None if change is None else 6000 + change, seed)
    data = lf.Modes(x, dt=1e-3)
    # Ten frames of history on a 100-frame memory: the refits fit the noise, the
    # 6000-frame static fit does not.
    eof = lf.EOF(
        lag=2,
        n_history=10,
        alpha=1e-6,
        alpha_scale="relative",
        target="absolute",
        adapt={"factor": 0.99, "period": 100, "reselect": False, "guard": guard},
    ).fit(data[:6000])
    return eof, data[6000:]


def test_on_stationary_data_the_guard_keeps_the_static_filter():
    guarded, test = _tone_eof(True, None)
    unguarded, _ = _tone_eof(False, None)
    refitted = np.nanmean((test.values - unguarded.predict(test)) ** 2)
    unguarded.adapt = None
    static = np.nanmean((test.values - unguarded.predict(test)) ** 2)
    assert refitted > 1.05 * static  # without the guard, adapting loses here
    guarded_prediction = guarded.predict(test)
    assert guarded.adaptation_.adopted.max() == 0.0
    guarded.adapt = None
    np.testing.assert_array_equal(guarded_prediction, guarded.predict(test))


def test_after_a_change_the_guard_switches_to_the_refits():
    eof, test = _tone_eof(True, 1000)
    predicted = eof.predict(test)
    log = eof.adaptation_
    frames = log.refit_frames
    assert log.adopted[frames < 1000].max() == 0.0  # stationary before the change
    assert np.all(log.adopted[frames >= 1150] == 1.0)  # within two periods after it
    static = eof.forgetting_.coef
    eof.adapt = None
    late = slice(1500, None)
    adaptive_error = np.nanmean((test.values - predicted)[late] ** 2)
    static_error = np.nanmean((test.values - eof.predict(test))[late] ** 2)
    assert adaptive_error < 0.2 * static_error
    assert static is eof.forgetting_.coef


def test_the_guard_decides_causally():
    eof, test = _tone_eof(True, 1000)
    before = eof.predict(test)
    log = eof.adaptation_
    t0, lag = 1450, 2
    perturbed = test.values.copy()
    perturbed[t0:] += 5.0 * np.random.default_rng(9).normal(size=perturbed[t0:].shape)
    after = eof.predict(test.with_array(perturbed))
    np.testing.assert_array_equal(after[: t0 + lag], before[: t0 + lag])
    early = log.refit_frames < t0
    np.testing.assert_array_equal(eof.adaptation_.adopted[early], log.adopted[early])
    assert not np.array_equal(eof.adaptation_.adopted, log.adopted)  # the noise counts


# -- stride, delay, background (the costs of a refit) --------------------------------------
def _sampled_sums(x, lag, n, factor, stride, offset, neighbors=None):
    """Brute force: the weighted Gram / cross of the samples s = s_max - offset - k stride."""
    d, p = _histories(x, lag, n)
    age = np.arange(d.shape[1])[::-1]  # samples from the newest (age 0)
    keep = (age >= offset) & ((age - offset) % stride == 0)
    w = factor ** age[keep]
    d, p = d[:, keep], p[:, keep]
    if neighbors is None:
        return (d * w) @ d.T, (p * w) @ d.T, w.sum()
    grams, crosses = [], []
    n_feat = x.shape[1]
    for q in range(n_feat):
        cols = np.concatenate([neighbors[q] + n_feat * j for j in range(n)])
        ok = np.concatenate([neighbors[q] >= 0] * n)
        dq = np.where(ok[:, None], d[np.where(ok, cols, 0)], 0.0)
        grams.append((dq * w) @ dq.T)
        crosses.append((p[q] * w) @ dq.T)
    return np.stack(grams), np.stack(crosses), w.sum()


_NEIGHBORS = np.array([[0, 1, -1], [0, 1, 2], [1, 2, 3], [2, 3, 4], [3, 4, -1]])


@pytest.mark.parametrize("kind", ["global", "local"])
@pytest.mark.parametrize(("stride", "offset"), [(1, 0), (3, 0), (3, 2), (7, 4)])
def test_strided_equations_equal_explicit_weighted_sums_of_the_sampled_frames(
    kind, stride, offset
):
    x = _series(90, 5, 6)
    lag, n, factor = 2, 3, 0.96
    neighbors = None if kind == "global" else _NEIGHBORS
    # chunk=4: several chunks of samples are summed
    eq = decayed_normal_equations(
        x,
        lag=lag,
        n_history=n,
        factor=factor,
        neighbors=neighbors,
        stride=stride,
        offset=offset,
        chunk=4,
    )
    gram, cross, weight = _sampled_sums(x, lag, n, factor, stride, offset, neighbors)
    if kind == "global":
        np.testing.assert_allclose(eq.gram[0], gram, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(eq.cross[0], cross, rtol=1e-12, atol=1e-9)
    else:
        np.testing.assert_allclose(eq.gram, gram, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(eq.cross[:, 0], cross, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(eq.weight, weight, rtol=1e-13)


@pytest.mark.parametrize("kind", ["global", "local"])
def test_stride_one_equals_the_lagged_product_equations_of_scaled_frames(kind):
    # The method before strides: frames scaled by factor**((U - u) / 2), the lagged
    # products of lqgfourier.eof.normal_equations, a constant per block divided out.
    x = _series(200, 5, 7)
    lag, n, factor = 2, 3, 0.97
    scale = factor ** ((x.shape[0] - 1 - np.arange(x.shape[0])) / 2.0)
    per_frame = 5 if kind == "global" else 3
    d = np.repeat(factor ** (np.arange(n) / 2.0), per_frame)
    if kind == "global":
        ne = lf.eof.history_normal_equations(x * scale[:, None], lag=lag, n_history=n)
        gram, cross = ne.gram[None], ne.cross[None]
        eq = decayed_normal_equations(x, lag=lag, n_history=n, factor=factor)
    else:
        ne = lf.eof.local_normal_equations(x * scale[:, None], _NEIGHBORS, lag=lag, n_history=n)
        gram, cross = ne.gram, ne.cross[:, None]
        eq = decayed_normal_equations(x, lag=lag, n_history=n, factor=factor, neighbors=_NEIGHBORS)
    gram = gram / (factor**lag * np.outer(d, d))
    cross = cross / (factor ** (lag / 2.0) * d)
    np.testing.assert_allclose(eq.gram, gram, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(eq.cross, cross, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("kind", ["global", "local"])
def test_strided_refits_accumulate_the_brute_force_sums_on_one_grid(kind):
    # period 100 is no multiple of the stride 3: each block continues the grid of the
    # targets t with (t + 1) % 3 == 0 (t counted from the run's first frame).
    factor, period, lag, n, stride = 0.99, 100, 2, 3, 3
    eof, train, test = _fitted(kind, factor=factor, period=period, stride=stride)
    run = ForgettingRun(eof.forgetting_, dtype=np.float64)
    run.predict(test.values[:350])
    f = 299
    assert run.log().refit_frames.tolist() == [99, 199, 299]
    both = np.concatenate([train.values, test.values[: f + 1]])
    # On the joined frames the grid is every third target counted back from the newest
    # (f, whose (f + 1) % 3 == 0); no sample straddles the training's end and the run,
    # whose targets are the run's frames >= lag + n - 1 = 4 ... and the training's.
    d, p = _histories(both, lag, n)
    targets = np.arange(n - 1, both.shape[0] - lag) + lag - train.n_frames  # run frames
    first_run = lag + n - 1  # the run's first target with a whole history in the run
    keep = ((targets + 1) % stride == 0) & ((targets < 0) | (targets >= first_run))
    w = factor ** (f - targets[keep])
    d, p = d[:, keep], p[:, keep]
    gram, cross = (d * w) @ d.T, (p * w) @ d.T
    if kind == "global":
        np.testing.assert_allclose(run.equations.gram[0], gram, rtol=1e-9)
        np.testing.assert_allclose(run.equations.cross[0], cross, rtol=1e-9)
    else:
        for q in range(4):
            idx = [q, q + 4, q + 8]
            np.testing.assert_allclose(run.equations.gram[q], gram[np.ix_(idx, idx)], rtol=1e-9)
            np.testing.assert_allclose(run.equations.cross[q, 0], cross[q, idx], rtol=1e-9)
    np.testing.assert_allclose(run.equations.weight, w.sum(), rtol=1e-12)


def test_the_batched_local_solve_equals_numpy_solves():
    from lqgfourier.eof.tile_systems import solve_systems

    rng = np.random.default_rng(8)
    for dtype in (float, complex):
        h = rng.normal(size=(30, 40, 6)).astype(dtype)
        if dtype is complex:
            h = h + 1j * rng.normal(size=h.shape)
        gram = np.einsum("pnk,pnl->pkl", h, h.conj())
        valid = np.ones((30, 6), bool)
        valid[4, 1] = False
        gram[4, 1, :] = gram[4, :, 1] = 0.0
        cross = rng.normal(size=(30, 6)).astype(dtype)
        cross[4, 1] = 0.0
        got = solve_systems(gram, cross, alpha=1e-3, valid=valid)
        for q in range(30):
            ok = valid[q]
            g = gram[q][np.ix_(ok, ok)]
            a = g + 1e-3 * np.trace(g).real / ok.sum() * np.eye(ok.sum())
            expected = np.linalg.solve(a, cross[q, ok].conj()).conj()
            np.testing.assert_allclose(got[q, ok], expected, rtol=1e-10)
            assert np.all(got[q, ~ok] == 0)
    singular = np.stack([np.eye(3), np.zeros((3, 3))])
    with pytest.raises(ValueError, match="pixel 1"):
        solve_systems(singular, np.ones((2, 3)), alpha=0.0, valid=np.ones((2, 3), bool))


@pytest.mark.parametrize("kind", ["global", "local"])
def test_a_refit_is_used_delay_frames_later_in_predict_and_in_background_step(kind):
    delay, period = 20, 64
    eof, _, test = _fitted(kind, factor=0.98, period=period, delay=delay, guard=False)
    predicted = eof.predict(test)
    eof.adapt = {"factor": 0.98, "period": period, "reselect": False, "guard": False}
    undelayed = eof.predict(test)
    eof.adapt = None
    static = eof.predict(test)
    # Row t of predict is the estimate of frame t (history ending at t - lag = t - 2).
    first_refit = period - 1
    until = first_refit + delay + 2  # histories before the first refit's filter is used
    # (to rounding: the run applies its filter in segments, the static one at once)
    np.testing.assert_allclose(predicted[:until], static[:until], rtol=1e-12, atol=1e-9)
    assert not np.allclose(predicted[until : until + 5], static[until : until + 5], rtol=1e-6)
    np.testing.assert_allclose(
        undelayed[: first_refit + 2], static[: first_refit + 2], rtol=1e-12, atol=1e-9
    )
    assert not np.allclose(
        undelayed[first_refit + 2 : until], static[first_refit + 2 : until], rtol=1e-6
    )
    eof.adapt = {
        "factor": 0.98,
        "period": period,
        "reselect": False,
        "guard": False,
        "background": True,
        "delay": delay,
    }
    eof.reset()
    stepped = np.stack([eof.step(frame) for frame in test.values])
    np.testing.assert_allclose(stepped[:-2], predicted[2:], rtol=1e-9, atol=1e-9)
    assert eof.online_adaptation_.refit_frames.tolist() == list(range(63, 500, 64))


def test_background_refits_run_in_a_worker_thread_and_are_waited_for():
    eof, _, test = _fitted("local", factor=0.98, period=64, background=True)
    assert eof.forgetting_.options.handover_delay == 64  # the period
    run = ForgettingRun(eof.forgetting_, dtype=np.float64)
    for frame in test.values[:64]:
        run.step(frame)
    worker = run._pending[1]
    assert worker is not None and worker.name == "eof-refit"
    run.wait()
    assert not worker.is_alive() and run.log().refit_frames.tolist() == [63]


def test_stride_delay_and_background_options_are_checked():
    with pytest.raises(ValueError, match="stride"):
        Forgetting(stride=0)
    with pytest.raises(ValueError, match="delay"):
        Forgetting(delay=-1)
    with pytest.raises(ValueError, match="delay"):
        Forgetting(period=100, delay=101)
    with pytest.raises(ValueError, match="background"):
        Forgetting(background="yes")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="offset"):
        decayed_normal_equations(
            np.ones((10, 2)), lag=1, n_history=1, factor=0.9, stride=2, offset=2
        )
    assert Forgetting(period=100).handover_delay == 0
    assert Forgetting(period=100, background=True).handover_delay == 100
    assert Forgetting(period=100, background=True, delay=0).handover_delay == 0
    eof, _, test = _fitted("global", factor=0.99, stride=2)
    eof.adapt = {"factor": 0.99, "stride": 3}
    with pytest.raises(ValueError, match="forgetting stride"):
        eof.predict(test)
