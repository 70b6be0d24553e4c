"""Adaptive PFC, adaptive EOF and the safety supervisor: a wind change on exact frozen
flow, and costs.

Targets (issue 13):

- the wind turns by >= 90 degrees at t0 (exact frozen flow, ``simulate_boiling`` with
  non-boiling layers): the adaptive PFC is back to <= 0.5x the integrator within 2 s of
  frames after t0 (every 500-frame window ending later is <= 0.5x); the static PFC is
  shown beside it;
- the supervised predictors (over the static and over the adaptive PFC, integrator
  fallback) are <= 1.10x the integrator over every window of 500 frames of every case;
- an adaptive step costs <= 2x a static one, amortised over the refit period, and a
  refit keeps up with real time at 2 kHz (reported as frames per second of refits);
- the adaptive EOF (``lf.EOF(adapt=True)``, local radius 2 on the 48 x 48 cases, global on
  the same cases at 24 x 24: one 5400 x 5400 eigendecomposition per refit at 48 x 48 is
  beyond the time of a benchmark run) the same, beside the static EOF of the same fit,
  and no worse than the static EOF on the Keck tip/tilt telemetry (its guard, on by
  default, keeps the static filter where the refits do not predict better).
  ``OPENBLAS_NUM_THREADS=1`` in the environment measures the refits with one BLAS
  thread (small products whose threads wait for each other on a busy machine); the
  JSON records the setting.

Scores are the study's: residual RMS over the inner 7 m, piston removed, lag 2, 8000
training frames; 12 000 test frames with the turn after 4000 of them (2 s). Seed 1; the
defaults of ``lf.pfc.Adaptation`` and ``lf.Supervised`` are checked on seeds 11 and 12
(``docs/_scripts/adaptive_validation.py``). Times are CPU times of the thread that runs
the work (``time.thread_time``), with wall times beside them: the machine is shared.

``python benchmarks/bench_adaptive.py --json benchmarks/results/adaptive.json`` also
writes the measurements for ``docs/_scripts/adaptive_tables.py``; ``--eof-only`` measures
the EOF parts alone and merges them into that file (the PFC parts kept as they are).
"""

from __future__ import annotations

import copy
import json
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from _harness import BenchResult

import lqgfourier as lf

LAG, SEED, RATE_HZ = 2, 1, 2000.0
WINDOW = 500  # frames of the sliding windows of the targets
CASES = (("single-14", 150.0), ("single-14", 90.0), ("maunakea", 150.0))


def _screens(stem: str, turn_deg: float, *, n: int, n_train: int, n_test: int, t0: int):
    layers = lf.atmosphere.profile(stem, seed=SEED)
    change_s = (n_train + t0) * 5e-4
    turn = lf.atmosphere.Schedule(wind=[lf.atmosphere.WindChange(change_s, turn_deg=turn_deg)])
    turned = lf.atmosphere.with_schedule(layers, turn)
    screens = lf.atmosphere.simulate_boiling(
        turned, n_frames=n_train + n_test, seed=SEED, n=n, diameter=8.0
    )
    return screens.split(n_train)


def _window_ratios(rms: np.ndarray, base: np.ndarray) -> np.ndarray:
    """Mean RMS over mean integrator RMS of every window of WINDOW frames (by start)."""
    valid = ~(np.isnan(rms) | np.isnan(base))
    start = int(np.argmax(valid))
    num = np.concatenate([[0.0], np.cumsum(rms[start:])])
    den = np.concatenate([[0.0], np.cumsum(base[start:])])
    ratios = (num[WINDOW:] - num[:-WINDOW]) / (den[WINDOW:] - den[:-WINDOW])
    return np.concatenate([np.full(start, np.nan), ratios])


def _recovery_s(ratios: np.ndarray, t0: int, limit: float) -> float:
    """Seconds from t0 to the end of the first window after which every window ending
    later is <= limit (inf if none)."""
    ends = np.arange(ratios.size) + WINDOW
    bad = np.flatnonzero((ends > t0) & ~(ratios <= limit))
    if bad.size == 0:
        return 0.0
    last_bad_end = int(ends[bad[-1]])
    if last_bad_end >= ends[-1]:
        return float("inf")
    return (last_bad_end + 1 - t0) / RATE_HZ


def _case(stem: str, turn_deg: float, *, quick: bool) -> dict[str, Any]:
    n, n_train, n_test, t0 = (24, 4000, 6000, 2000) if quick else (48, 8000, 12000, 4000)
    train, test = _screens(stem, turn_deg, n=n, n_train=n_train, n_test=n_test, t0=t0)
    clock = time.perf_counter()
    static = lf.PFC(lag=LAG, progress=False).fit(train)
    fit_s = time.perf_counter() - clock
    adaptive = lf.PFC(lag=LAG, progress=False, adapt=True).fit(train)
    integrator = lf.Integrator(lag=LAG).fit(train)
    predictors = {
        "integrator": integrator,
        "static": static,
        "adaptive": adaptive,
        "supervised static": lf.Supervised(static, refit=False, lag=LAG).fit(train),
        "supervised adaptive": lf.Supervised(adaptive, refit=False, lag=LAG).fit(train),
    }
    result = lf.replay(predictors, test, eval_mask=test.inner_mask(7.0))
    base = result.rms_nm["integrator"]
    log = adaptive.adaptation_  # of the last predict: the supervised one's, same frames
    out: dict[str, Any] = {
        "case": f"{stem}, {turn_deg:g} deg",
        "frames": [n_train, n_test, t0],
        "fit_s": fit_s,
        "handover_frames": log.handover_frames.tolist(),
        "identify_s": [float(s) for s in log.cpu_seconds[~log.rebuilt]],
        "rebuild_s": [float(s) for s in log.cpu_seconds[log.rebuilt]],
    }
    for name, rms in result.rms_nm.items():
        if name == "integrator":
            continue
        ratios = _window_ratios(rms, base)
        before = slice(LAG + 1, t0)
        out[name] = {
            "before": float(np.nanmean(rms[before]) / np.nanmean(base[before])),
            "after_2s": float(
                np.nanmean(rms[t0 + 4000 :]) / np.nanmean(base[t0 + 4000 :])
                if not quick
                else np.nanmean(rms[t0 + 2000 :]) / np.nanmean(base[t0 + 2000 :])
            ),
            "worst_window": float(np.nanmax(ratios)),
            "recovery_s": _recovery_s(ratios, t0, 0.5),
        }
    supervised = predictors["supervised adaptive"]
    assert isinstance(supervised, lf.Supervised)
    out["switches"] = supervised.decisions_.summary()
    return out


def _costs(*, quick: bool) -> dict[str, Any]:
    """Static and adaptive step times on a steady wind; refit times.

    Both predictors step through the same 4000 frames (refits after frames 1999 and
    2999 and 3999: the window fills at 1024, the period is 1000). Times are CPU times of
    the stepping thread (``time.thread_time``), which other processes on the machine do
    not inflate, and wall times beside them; the adaptive one includes its refits, so it
    is the cost amortised over the refit period.
    """
    n = 24 if quick else 48
    screens = lf.atmosphere.simulate_boiling("single-14", n_frames=8000, seed=SEED, n=n)
    train, test = screens.split(4000)
    static = lf.PFC(lag=LAG, progress=False).fit(train)
    options = lf.pfc.Adaptation()
    adaptive = lf.PFC(lag=LAG, progress=False, adapt=options).fit(train)
    frames = np.asarray(test.phase)

    per_frame = _step_times(static, adaptive, frames)
    log = adaptive.online_adaptation_
    refit_cpu = float(np.sum(log.cpu_seconds))
    return {
        "static_step_us": float(per_frame["static"][1]),
        "static_step_wall_us": float(per_frame["static"][0]),
        "amortised_us": float(per_frame["adaptive"][1]),
        "amortised_wall_us": float(per_frame["adaptive"][0]),
        "adaptive_step_us": float(per_frame["adaptive"][1] - 1e6 * refit_cpu / frames.shape[0]),
        "identify_cpu_s": statistics.median(log.cpu_seconds.tolist()),
        "identify_s": statistics.median(log.seconds.tolist()),
        "n_refits": int(log.refit_frames.size),
        "n_rebuilt": int(log.rebuilt.sum()),
        "period": options.period,
    }


def _background(*, quick: bool) -> dict[str, Any]:
    """step() with background refits at a 2 kHz frame clock, through the 150 deg turn."""
    n, n_train, n_test, t0 = (24, 4000, 6000, 2000) if quick else (48, 8000, 12000, 4000)
    train, test = _screens("single-14", 150.0, n=n, n_train=n_train, n_test=n_test, t0=t0)
    options = lf.pfc.Adaptation(background=True)
    p = lf.PFC(lag=LAG, progress=False, adapt=options).fit(train)
    out = np.empty(test.phase.shape)
    slot = 1.0 / RATE_HZ
    start = time.perf_counter()
    late = 0
    for i, frame in enumerate(test.phase):
        wait = start + i * slot - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
        else:
            late += 1
        out[i] = p.step(frame)
    wall = time.perf_counter() - start
    log = p.online_adaptation_
    pupil = test.inner_mask(7.0)
    rms = np.full(test.n_frames, np.nan)
    rms[LAG:] = lf.residual_rms(test.phase[LAG:] - out[:-LAG], pupil)
    base = lf.replay(lf.Integrator(lag=LAG).fit(train), test, eval_mask=pupil).rms_nm
    ratios = _window_ratios(rms, base["integrator"])
    return {
        "frames_per_s": test.n_frames / wall,
        "late_frames": late,
        "handover_frames": log.handover_frames.tolist(),
        "refit_frames": log.refit_frames.tolist(),
        "skipped_frames": log.skipped_frames.tolist(),
        "refit_s": log.seconds.tolist(),
        "refit_cpu_s": log.cpu_seconds.tolist(),
        "recovery_s": _recovery_s(ratios, t0, 0.5),
        "t0": t0,
    }


EOF_KINDS = (("local EOF", 2, 48), ("global EOF", None, 24))  # name, radius, grid


def _static_copy(adaptive: lf.EOF) -> lf.EOF:
    """The same fit without adaptation (the static filter the adaptive one starts from)."""
    static = copy.deepcopy(adaptive)
    static.adapt = None
    static.reset()
    return static


def _eof_case(
    stem: str, turn_deg: float, *, quick: bool, kinds: tuple = EOF_KINDS
) -> dict[str, Any]:
    n_train, n_test, t0 = (4000, 6000, 2000) if quick else (8000, 12000, 4000)
    out: dict[str, Any] = {"case": f"{stem}, {turn_deg:g} deg", "frames": [n_train, n_test, t0]}
    for name, radius, n in kinds:
        grid = 24 if quick else n
        train, test = _screens(stem, turn_deg, n=grid, n_train=n_train, n_test=n_test, t0=t0)
        wall, cpu = time.perf_counter(), time.process_time()
        adaptive = lf.EOF(lag=LAG, local_radius=radius, adapt=True).fit(train)
        fit = (time.perf_counter() - wall, time.process_time() - cpu)
        predictors = {
            "integrator": lf.Integrator(lag=LAG).fit(train),
            "static": _static_copy(adaptive),
            "adaptive": adaptive,
        }
        result = lf.replay(predictors, test, eval_mask=test.inner_mask(7.0))
        base = result.rms_nm["integrator"]
        log = adaptive.adaptation_
        record: dict[str, Any] = {
            "grid": grid,
            "fit_s": fit,
            "refit_cpu_s": float(np.median(log.cpu_seconds)),
            "refit_s": float(np.median(log.seconds)),
            "n_refits": int(log.refit_frames.size),
            "failed_refits": int(log.failed.sum()),
            "alpha_median": float(np.median(log.alpha)),
            "static_alpha": float(adaptive.forgetting_.alpha),
            "target": adaptive.target_,
            # The guard's share of pixels predicted by the refits, before / after the turn.
            "adopted": [
                float(np.mean(log.adopted[log.refit_frames < t0])),
                float(np.mean(log.adopted[log.refit_frames >= t0])),
            ],
            "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS", "default"),
        }
        for which in ("static", "adaptive"):
            rms = result.rms_nm[which]
            ratios = _window_ratios(rms, base)
            before = slice(LAG + 1, t0)
            after = slice(t0 + (2000 if quick else 4000), None)
            record[which] = {
                "before": float(np.nanmean(rms[before]) / np.nanmean(base[before])),
                "after_2s": float(np.nanmean(rms[after]) / np.nanmean(base[after])),
                "worst_window": float(np.nanmax(ratios)),
                "recovery_s": _recovery_s(ratios, t0, 0.5),
            }
        out[name] = record
    return out


def _step_times(static: Any, adaptive: Any, frames: np.ndarray, **more: Any) -> dict[str, Any]:
    """Per-frame (wall, CPU of the stepping thread, CPU of the process) microseconds of
    ``step`` over ``frames``, the better of two runs each, the predictors interleaved so
    that all see the same load. The process CPU runs until a background refit still
    under way at the last frame is done (the worker's share of the frames)."""

    def run(p: Any) -> tuple[float, float, float]:
        p.reset()
        wall, cpu, total = time.perf_counter(), time.thread_time(), time.process_time()
        for frame in frames:
            p.step(frame)
        wall, cpu = time.perf_counter() - wall, time.thread_time() - cpu
        online = getattr(p, "_online", None)  # the adaptive EOF's run of step()
        if online is not None:
            online.wait()
        return wall, cpu, time.process_time() - total

    predictors = {"static": static, "adaptive": adaptive, **more}
    times: dict[str, list[tuple[float, float, float]]] = {k: [] for k in predictors}
    for _ in range(2):
        for k, p in predictors.items():
            times[k].append(run(p))
    best = {k: min(t, key=lambda x: x[1]) for k, t in times.items()}
    return {k: 1e6 * np.array(t) / frames.shape[0] for k, t in best.items()}


def _paced_steps(p: Any, frames: np.ndarray) -> dict[str, Any]:
    """``step`` paced at the 2 kHz frame clock: frames late, and each step's wall time
    (a step that waits for a background refit at its handover included)."""
    p.reset()
    slot, late, took = 1.0 / RATE_HZ, 0, []
    start = time.perf_counter()
    for i, frame in enumerate(frames):
        wait = start + i * slot - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
        else:
            late += 1
        clock = time.perf_counter()
        p.step(frame)
        took.append(time.perf_counter() - clock)
    wall = time.perf_counter() - start
    p._online.wait()
    us = 1e6 * np.array(took)
    return {
        "paced_frames_per_s": frames.shape[0] / wall,
        "paced_late_frames": late,
        "paced_step_median_us": float(np.median(us)),
        "paced_step_p99_us": float(np.percentile(us, 99)),
        "paced_step_max_us": float(us.max()),
        "paced_refit_s": p.online_adaptation_.seconds.tolist(),
    }


def _eof_costs(*, quick: bool, kinds: tuple = EOF_KINDS, steps: int = 2000) -> dict[str, Any]:
    """Static and adaptive EOF step times on a steady wind, refits included (CPU).

    The adaptive EOF with its defaults (refits in the stepping thread) and with
    ``background=True`` (refits in a worker thread, each used ``period`` frames
    later): for the latter, two entries, the stepping thread's CPU per frame (what a
    step costs the control loop) and the CPU of both threads per frame (what the
    refits cost the machine).
    """
    out: dict[str, Any] = {}
    options = lf.eof.forgetting_options(True)
    assert options is not None
    for name, radius, n in kinds:
        grid = 24 if quick else n
        screens = lf.atmosphere.simulate_boiling("single-14", n_frames=6000, seed=SEED, n=grid)
        train, test = screens.split(4000)
        adaptive = lf.EOF(lag=LAG, local_radius=radius, adapt=True).fit(train)
        static = _static_copy(adaptive)
        background = copy.deepcopy(adaptive)
        background.adapt = {"background": True}
        frames = np.asarray(test.phase)[:steps]

        per_frame = _step_times(static, adaptive, frames, background=background)
        paced = _paced_steps(background, frames)
        common = {
            "grid": grid,
            "static_step_us": float(per_frame["static"][1]),
            "static_step_wall_us": float(per_frame["static"][0]),
            "period": options.period,
            "stride": options.stride,
            "static_rank": static.rank_,
            "steps": int(frames.shape[0]),
            "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS", "default"),
        }
        for key, p, column, label in (
            (name, adaptive, 1, "in line"),
            (f"{name}, background refits: stepping thread", background, 1, "stepping thread"),
            (f"{name}, background refits: both threads", background, 2, "both threads"),
        ):
            log = p.online_adaptation_
            out[key] = {
                **common,
                "refits": label,
                "amortised_us": float(
                    per_frame["adaptive" if p is adaptive else "background"][column]
                ),
                "amortised_wall_us": float(
                    per_frame["adaptive" if p is adaptive else "background"][0]
                ),
                "refit_cpu_s": float(np.median(log.cpu_seconds)),
                "refit_s": float(np.median(log.seconds)),
                "n_refits": int(log.refit_frames.size),
                **(paced if p is background else {}),
            }
    return out


VALIDATION_SEEDS = (11, 12)  # the defaults' seeds (docs/_scripts/adaptive_validation.py)


# (stride, delay) pairs: the strides with the refits used at once, then the delays of
# background refits (half a period, a whole period) at stride 8.
STRIDE_OPTIONS = ((1, 0), (4, 0), (8, 0), (16, 0), (8, 250), (8, 500))


def validate_stride(grid: int, pairs: tuple = STRIDE_OPTIONS) -> list[dict[str, Any]]:
    """``Forgetting(stride=..., delay=...)`` of the local EOF on the validation seeds.

    The cases of ``docs/_scripts/adaptive_validation.py`` (single-14 and Maunakea, the
    wind turning 150 deg after 2000 of 6000 test frames, 4000 training frames), at
    ``grid`` pixels, scored as this benchmark scores; never seed 1, the benchmark's.
    """
    rows = []
    for stem, seed in ((s, k) for s in ("single-14", "maunakea") for k in VALIDATION_SEEDS):
        layers = lf.atmosphere.profile(stem, seed=seed)
        turn = lf.atmosphere.Schedule(wind=[lf.atmosphere.WindChange(3.0, turn_deg=150.0)])
        screens = lf.atmosphere.simulate_boiling(
            lf.atmosphere.with_schedule(layers, turn),
            n_frames=10_000,
            seed=seed,
            n=grid,
            diameter=8.0,
        )
        train, test = screens.split(4000)
        pupil = test.inner_mask(7.0)
        base = lf.replay(lf.Integrator(lag=LAG).fit(train), test, eval_mask=pupil).rms_nm
        fitted = lf.EOF(lag=LAG, local_radius=2, adapt=True).fit(train)
        tiles = lf.eof.square_tiles(np.asarray(train.pupil), 2)
        for stride, delay in pairs:
            options = lf.eof.Forgetting(stride=stride, delay=delay)
            fitted.forgetting_ = lf.eof.start_forgetting(
                train.phase, mask=train.pupil, options=options, fitted=fitted, tiles=tiles
            )
            fitted.adapt = options
            rms = lf.replay(fitted, test, eval_mask=pupil).rms_nm["eof"]
            ratios = _window_ratios(rms, base["integrator"])
            log = fitted.adaptation_
            late = slice(4000, None)  # from 1 s after the turn
            rows.append(
                {
                    "case": f"{stem}, seed {seed}",
                    "grid": grid,
                    "stride": stride,
                    "delay": delay,
                    "before": float(
                        np.nanmean(rms[LAG + 1 : 2000])
                        / np.nanmean(base["integrator"][LAG + 1 : 2000])
                    ),
                    "recovery_s": _recovery_s(ratios, 2000, 0.5),
                    "after_1s": float(
                        np.nanmean(rms[late]) / np.nanmean(base["integrator"][late])
                    ),
                    "refit_cpu_s": float(np.median(log.cpu_seconds)),
                }
            )
            print(rows[-1], flush=True)
    return rows


def _keck_eof() -> dict[str, Any]:
    """Static and adaptive EOF on the Keck tip/tilt telemetry (first half trains)."""
    data = lf.telemetry.load_keck()
    train, test = data.split(0.5)
    errors = {}
    for n_history in (3, 30):
        adaptive = lf.EOF(lag=LAG, n_history=n_history, adapt=True).fit(train)
        errors[f"eof-{n_history}"] = test.values - _static_copy(adaptive).predict(test)
        errors[f"eof-{n_history} adaptive"] = test.values - adaptive.predict(test)
    errors["integrator"] = test.values - lf.Integrator(lag=LAG).fit(train).predict(test)
    scored = np.all([np.all(np.isfinite(e), axis=1) for e in errors.values()], axis=0)
    base = np.mean(errors["integrator"][scored] ** 2, axis=0)
    return {
        "axes": list(test.names),
        "frames": [train.n_frames, test.n_frames],
        **{
            k: np.sqrt(np.mean(e[scored] ** 2, axis=0) / base).tolist()
            for k, e in errors.items()
            if k != "integrator"
        },
    }


def measure_eof(quick: bool) -> dict[str, Any]:
    """The adaptive EOF's measurements, as plain values."""
    return {
        "eof_cases": [_eof_case(stem, turn, quick=quick) for stem, turn in CASES],
        "eof_costs": _eof_costs(quick=quick),
        "eof_keck": _keck_eof(),
    }


def measure(quick: bool) -> dict[str, Any]:
    """Every measurement of this module, as plain values."""
    return {
        "cases": [_case(stem, turn, quick=quick) for stem, turn in CASES],
        "costs": _costs(quick=quick),
        "background": _background(quick=quick),
        **measure_eof(quick),
        "quick": quick,
    }


def collect_eof(m: dict[str, Any]) -> list[BenchResult]:
    """The adaptive EOF's results."""
    results = []
    for case in m.get("eof_cases", []):
        for name in (k for k, _, _ in EOF_KINDS if k in case):
            r = case[name]
            a, s = r["adaptive"], r["static"]
            results.append(
                BenchResult(
                    f"adaptive {name} back to <= 0.5x the integrator after the turn, "
                    f"{case['case']} ({r['grid']} px)",
                    a["recovery_s"],
                    "s",
                    "<= 2 s",
                    a["recovery_s"] <= 2.0,
                    f"ratio before {a['before']:.3f}, from 2 s after {a['after_2s']:.3f}; "
                    f"static EOF {s['before']:.3f} before, {s['after_2s']:.3f} after (worst "
                    f"window {s['worst_window']:.2f}); {r['n_refits']} refits of "
                    f"{r['refit_cpu_s']:.2f} s CPU (median), alpha {r['alpha_median']:.0e} "
                    f"(static {r['static_alpha']:.0e}), {r['failed_refits']} failed"
                    + (
                        f"; guard: refits predict {r['adopted'][0]:.2f} / {r['adopted'][1]:.2f} "
                        f"of the pixels before / after the turn; BLAS threads "
                        f"{r['blas_threads']}"
                        if "adopted" in r
                        else ""
                    ),
                )
            )
    for name, c in m.get("eof_costs", {}).items():
        ratio = c["amortised_us"] / c["static_step_us"]
        results.append(
            BenchResult(
                f"adaptive {name} step over the static step, amortised ({c['grid']} px)",
                ratio,
                "x",
                "<= 2",
                ratio <= 2.0,
                f"CPU per frame ({c.get('refits', 'in line')}) over {c.get('steps', 2000)} "
                f"steps: static {c['static_step_us']:.0f} us "
                f"(rank {c['static_rank']}), adaptive {c['amortised_us']:.0f} us with "
                f"{c['n_refits']} refits (stride {c.get('stride', 1)}); wall "
                f"{c['static_step_wall_us']:.0f} and {c['amortised_wall_us']:.0f} us; BLAS "
                f"threads {c.get('blas_threads', 'default')}"
                + (
                    f"; paced at 2 kHz: {c['paced_frames_per_s']:.0f} frames/s, "
                    f"{c['paced_late_frames']} late, step wall median "
                    f"{c['paced_step_median_us']:.0f} us, p99 {c['paced_step_p99_us']:.0f} us, "
                    f"max {c['paced_step_max_us']:.0f} us"
                    if "paced_frames_per_s" in c
                    else ""
                ),
            )
        )
        if c.get("refits", "in line") != "in line":
            continue  # the same refits as the line before: one rate
        fps = c["period"] / c["refit_cpu_s"]
        results.append(
            BenchResult(
                f"adaptive {name} refits keep up: period / refit CPU ({c['grid']} px)",
                fps,
                "frames/s",
                ">= 2000",
                fps >= RATE_HZ,
                f"refit {c['refit_cpu_s']:.3f} s CPU ({c['refit_s']:.3f} s wall) every "
                f"{c['period']} frames",
            )
        )
    k = m.get("eof_keck")
    if k:
        for n_history in (3, 30):
            static, adaptive = k[f"eof-{n_history}"], k[f"eof-{n_history} adaptive"]
            worst = max(a / s for a, s in zip(adaptive, static, strict=True))
            results.append(
                BenchResult(
                    f"Keck tip/tilt: adaptive over static EOF, n_history={n_history}",
                    worst,
                    "x",
                    "<= 1",
                    worst <= 1.0,
                    f"over the integrator, {'/'.join(k['axes'])}: static "
                    f"{static[0]:.3f} / {static[1]:.3f}, adaptive {adaptive[0]:.3f} / "
                    f"{adaptive[1]:.3f} (worse axis shown)",
                )
            )
    return results


def collect(quick: bool, measured: dict[str, Any] | None = None) -> list[BenchResult]:
    m = measure(quick) if measured is None else measured
    results = []
    for case in m["cases"]:
        name = case["case"]
        static, adaptive = case["static"], case["adaptive"]
        results.append(
            BenchResult(
                f"adaptive PFC back to <= 0.5x the integrator after the turn, {name}",
                adaptive["recovery_s"],
                "s",
                "<= 2 s",
                adaptive["recovery_s"] <= 2.0,
                f"handover at test frame {case['handover_frames'][:2]} (turn at "
                f"{case['frames'][2]}); ratio before {adaptive['before']:.3f}, from 2 s after "
                f"{adaptive['after_2s']:.3f}; static PFC {static['before']:.3f} before, "
                f"{static['after_2s']:.3f} after (worst 500-frame window "
                f"{static['worst_window']:.2f}); refits {np.median(case['identify_s']):.2f} s "
                f"CPU (identification), {', '.join(f'{s:.1f}' for s in case['rebuild_s'])} "
                "s CPU (with rebuilt filters)",
            )
        )
        for which in ("supervised static", "supervised adaptive"):
            worst = case[which]["worst_window"]
            results.append(
                BenchResult(
                    f"{which}: worst 500-frame window over the integrator, {name}",
                    worst,
                    "x",
                    "<= 1.10",
                    worst <= 1.10,
                    f"every window of 500 frames of the {case['frames'][1]} test "
                    f"frames; whole run {case[which]['after_2s']:.3f}x after 2 s, "
                    f"{case[which]['before']:.3f}x before the turn",
                )
            )
    c = m["costs"]
    ratio = c["amortised_us"] / c["static_step_us"]
    results.append(
        BenchResult(
            "adaptive step over the static step, amortised over the refit period",
            ratio,
            "x",
            "<= 2",
            ratio <= 2.0,
            f"CPU time per frame over 4000 steps on a steady wind: static "
            f"{c['static_step_us']:.0f} us, adaptive {c['amortised_us']:.0f} us "
            f"({c['adaptive_step_us']:.0f} us of steps, plus a {c['identify_cpu_s']:.2f} s "
            f"refit every {c['period']} frames; {c['n_refits']} refits, {c['n_rebuilt']} "
            f"rebuilt); wall {c['static_step_wall_us']:.0f} and "
            f"{c['amortised_wall_us']:.0f} us on the loaded machine",
        )
    )
    fps = c["period"] / c["identify_cpu_s"]
    results.append(
        BenchResult(
            "refits keep up with the frames: period / refit CPU time",
            fps,
            "frames/s",
            ">= 2000",
            fps >= RATE_HZ,
            f"identification refits (no change: filters kept), {c['identify_cpu_s']:.3f} s "
            f"CPU ({c['identify_s']:.3f} s wall on the loaded machine); a refit that "
            "rebuilds the filters after a change takes the times in the wind-change rows",
        )
    )
    b = m["background"]
    results += collect_eof(m)
    results.append(
        BenchResult(
            "background refits at a 2 kHz frame clock: back to <= 0.5x after the turn",
            b["recovery_s"],
            "s",
            "<= 2 s",
            b["recovery_s"] <= 2.0,
            f"single-14, 150 deg; step() paced at 2 kHz ({b['frames_per_s']:.0f} frames/s "
            f"reached, {b['late_frames']} frames late); refits after frames "
            f"{b['refit_frames']} took {', '.join(f'{s:.1f}' for s in b['refit_s'])} s "
            f"({', '.join(f'{s:.1f}' for s in b['refit_cpu_s'])} s CPU), "
            f"handovers at {b['handover_frames']}, skipped refits {b['skipped_frames']}",
        )
    )
    return results


if __name__ == "__main__":
    quick = "--quick" in sys.argv
    path = Path(sys.argv[sys.argv.index("--json") + 1]) if "--json" in sys.argv else None
    if "--eof-stride-validation" in sys.argv:
        # python bench_adaptive.py --eof-stride-validation 48 --json results/adaptive_stride.json
        grid = int(sys.argv[sys.argv.index("--eof-stride-validation") + 1])
        found = {f"{grid} px": validate_stride(grid)}
        if path is not None:
            old = json.loads(path.read_text()) if path.exists() else {}
            path.write_text(json.dumps({**old, **found}, indent=1) + "\n")
    elif "--eof-only" in sys.argv:
        # Parts in turn, each merged into the JSON as soon as measured (a loaded machine
        # may not finish them all); --eof-cases N and --eof-kinds local|global restrict.
        n_cases = (
            int(sys.argv[sys.argv.index("--eof-cases") + 1]) if "--eof-cases" in sys.argv else 3
        )
        kinds = EOF_KINDS
        if "--eof-kinds" in sys.argv:
            wanted = sys.argv[sys.argv.index("--eof-kinds") + 1]
            kinds = tuple(k for k in EOF_KINDS if k[0].startswith(wanted))
        steps = (
            int(sys.argv[sys.argv.index("--eof-steps") + 1]) if "--eof-steps" in sys.argv else 2000
        )
        measured = {"eof_cases": [], "eof_costs": {}}

        def save() -> None:
            if path is not None:
                old = json.loads(path.read_text())
                path.write_text(json.dumps({**old, **measured}, indent=1) + "\n")

        for stem, turn in CASES[:n_cases]:
            measured["eof_cases"].append(_eof_case(stem, turn, quick=quick, kinds=kinds))
            save()
        measured["eof_costs"] = _eof_costs(quick=quick, kinds=kinds, steps=steps)
        save()
        measured["eof_keck"] = _keck_eof()
        save()
        for r in collect_eof(measured):
            print(r)
    else:
        measured = measure(quick)
        if path is not None:
            path.write_text(json.dumps(measured, indent=1) + "\n")
        for r in collect(quick, measured):
            print(r)
