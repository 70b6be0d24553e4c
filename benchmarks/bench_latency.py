"""Latency distributions of ``step``: p50, p99, p99.9 and max over >= 20 000 steps.

Usage::

    python benchmarks/run.py --only latency      # as part of the suite
    python benchmarks/bench_latency.py           # standalone; writes results/latency.json
    python benchmarks/bench_latency.py --quick   # 2 000 steps, a smoke test

Every predictor of the registry (the integrator, the leaky integrator, PFC with its
default edge handling and with ``edge="masked"``, the local EOF ``r = 2`` and the global
EOF with its default low-rank filter) is fitted once on 10 000 frames of
``simulate("single-14", n=48, seed=1)`` (20 000 for the EOFs, as ``bench_eof``), pickled,
and stepped in a fresh subprocess, once with ``OPENBLAS_NUM_THREADS=1`` (and the OpenMP
and MKL equivalents) and once with the default threads. Each subprocess pushes 500 frames
to warm up, then times every one of 20 000 public ``step`` calls (validation included)
with ``time.perf_counter_ns``, and also the calling thread's CPU time
(``time.thread_time_ns``), which leaves out the time the process waited for a core.

The budget is that of a 2 kHz loop: 500 us per frame, of which ``step`` may use only a
share (the wavefront sensor, the reconstructor and the mirror take the rest). The machine
is shared: the load average before and after each subprocess is recorded, and the wall
p99 on a loaded machine is an upper bound of the same figure on an idle one.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import pickle
import platform
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _harness import BenchResult  # noqa: E402

import lqgfourier as lf  # noqa: E402

RESULTS = HERE / "results"
SEED = 1
PROFILE = "single-14"
LAG = 2
SIZE = 48
N_TRAIN = 10_000
N_TRAIN_EOF = 20_000
N_WARM = 500
N_STEPS = 20_000
BUDGET_US = 500.0  # a 2 kHz loop
QUANTILES = {"p50": 50.0, "p99": 99.0, "p99.9": 99.9}
SINGLE_THREAD = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


@dataclass(frozen=True)
class Candidate:
    """One predictor of the latency table: how to build it and its p99 target in us."""

    name: str
    build: Any
    n_train: int
    target_us: float | None = None


def candidates() -> list[Candidate]:
    """The predictors of the table, one per registry entry (two PFC edges, two EOFs)."""
    return [
        Candidate("integrator", lambda: lf.Integrator(lag=LAG), N_TRAIN),
        Candidate("leaky", lambda: lf.LeakyIntegrator(lag=LAG), N_TRAIN),
        Candidate("pfc", lambda: lf.PFC(lag=LAG, progress=False), N_TRAIN, 500.0),
        Candidate(
            "pfc (edge='masked')", lambda: lf.PFC(lag=LAG, edge="masked", progress=False), N_TRAIN
        ),
        Candidate("eof local r=2", lambda: lf.EOF(lag=LAG, local_radius=2), N_TRAIN_EOF, 200.0),
        Candidate("eof global low-rank", lambda: lf.EOF(lag=LAG), N_TRAIN_EOF, 500.0),
    ]


def load_average() -> list[float]:
    """The 1, 5 and 15 minute load averages."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return []


def summarise(wall_ns: np.ndarray, cpu_ns: np.ndarray) -> dict[str, float]:
    """Quantiles and maximum of the wall and CPU step times, in us."""
    wall, cpu = wall_ns / 1e3, cpu_ns / 1e3
    out = {name: float(np.percentile(wall, q)) for name, q in QUANTILES.items()}
    out["max"] = float(wall.max())
    out["mean"] = float(wall.mean())
    out |= {f"cpu {name}": float(np.percentile(cpu, q)) for name, q in QUANTILES.items()}
    out["cpu max"] = float(cpu.max())
    out["over budget"] = int(np.count_nonzero(wall > BUDGET_US))
    return out


def time_steps(predictor: Any, frames: np.ndarray, *, n_warm: int, n_steps: int):
    """Wall and thread-CPU nanoseconds of ``n_steps`` ``step`` calls after ``n_warm``.

    The frames are cycled if there are fewer than ``n_warm + n_steps``; the filter state
    just carries on (a jump in the input changes no cost).
    """
    predictor.reset()
    n = frames.shape[0]
    for i in range(n_warm):
        predictor.step(frames[i % n])
    wall = np.empty(n_steps, dtype=np.int64)
    cpu = np.empty(n_steps, dtype=np.int64)
    clock, thread_clock = time.perf_counter_ns, time.thread_time_ns
    for i in range(n_steps):
        frame = frames[(n_warm + i) % n]
        c0 = thread_clock()
        t0 = clock()
        predictor.step(frame)
        t1 = clock()
        c1 = thread_clock()
        wall[i] = t1 - t0
        cpu[i] = c1 - c0
    return wall, cpu


def _worker(pickled: Path, frames_path: Path, out: Path, n_warm: int, n_steps: int) -> None:
    """Subprocess entry: load the fitted predictor and the frames, time the steps."""
    with pickled.open("rb") as f:
        predictor = pickle.load(f)
    frames = np.array(np.load(frames_path, mmap_mode="r"))  # in memory before timing
    gc.collect()
    before = load_average()
    wall, cpu = time_steps(predictor, frames, n_warm=n_warm, n_steps=n_steps)
    np.savez(out, wall=wall, cpu=cpu, load=np.array(before + load_average()))


def run_worker(
    pickled: Path, frames_path: Path, *, single_thread: bool, n_warm: int, n_steps: int
) -> dict[str, Any]:
    """Time the steps of a pickled predictor in a fresh subprocess; return the summary."""
    env = dict(os.environ)
    for key in SINGLE_THREAD:
        env.pop(key, None)
    if single_thread:
        env |= SINGLE_THREAD
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "times.npz"
        subprocess.run(
            [
                sys.executable,
                str(Path(__file__).resolve()),
                "--worker",
                str(pickled),
                str(frames_path),
                str(out),
                str(n_warm),
                str(n_steps),
            ],
            env=env,
            check=True,
        )
        with np.load(out) as saved:
            wall, cpu, load = saved["wall"], saved["cpu"], saved["load"]
    summary = summarise(wall, cpu)
    summary["steps"] = int(wall.size)
    summary["load before"], summary["load after"] = float(load[0]), float(load[3])
    return summary


def measure(*, quick: bool, out: Path | None = None, log=print) -> dict[str, Any]:
    """Fit every candidate, time its steps with one thread and the default threads.

    With ``out``, the results so far are written there after every predictor.
    """
    n_steps = 2_000 if quick else N_STEPS
    n_train_max = max(c.n_train for c in candidates())
    n_test = 2_000 if quick else N_WARM + N_STEPS
    scale = 5 if quick else 1
    screens = lf.atmosphere.simulate(
        PROFILE, n_frames=n_train_max // scale + n_test, n=SIZE, seed=SEED, progress=False
    )
    all_frames = np.asarray(screens.phase)
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        frames_path = Path(tmp) / "frames.npy"
        np.save(frames_path, np.ascontiguousarray(all_frames[n_train_max // scale :]))
        for candidate in candidates():
            n_train = candidate.n_train // scale
            train = screens[n_train_max // scale - n_train : n_train_max // scale]
            start = time.perf_counter()
            predictor = candidate.build().fit(train)
            fit_s = time.perf_counter() - start
            pickled = Path(tmp) / "predictor.pkl"
            with pickled.open("wb") as f:
                pickle.dump(predictor, f)
            row: dict[str, Any] = {
                "name": candidate.name,
                "predictor": repr(predictor),
                "n_train": n_train,
                "fit_s": fit_s,
                "target_p99_us": candidate.target_us,
            }
            if getattr(predictor, "rank_", None) is not None:
                row["rank"] = predictor.rank_
            for label, single in (("1 thread", True), ("default threads", False)):
                log(f"latency: {candidate.name}, {label} ...")
                row[label] = run_worker(
                    pickled, frames_path, single_thread=single, n_warm=N_WARM, n_steps=n_steps
                )
            rows.append(row)
            if out is not None:  # after every predictor, so an interrupted run keeps its rows
                _save(out, _document(rows, n_steps=n_steps, quick=quick))
    return _document(rows, n_steps=n_steps, quick=quick)


def _save(path: Path, data: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    tmp.replace(path)


def _document(rows: list[dict[str, Any]], *, n_steps: int, quick: bool) -> dict[str, Any]:
    return {
        "kind": "step latency",
        "size": SIZE,
        "profile": PROFILE,
        "seed": SEED,
        "lag": LAG,
        "n_warm": N_WARM,
        "n_steps": n_steps,
        "budget_us": BUDGET_US,
        "quick": quick,
        "rows": rows,
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.platform()}",
        "versions": {"numpy": np.__version__, "python": platform.python_version()},
        "date_utc": datetime.now(UTC).strftime("%Y-%m-%d %H:%M"),
    }


def results(data: dict[str, Any]) -> list[BenchResult]:
    """The table rows: the p99 of every predictor (targets where the issue sets one)."""
    out = []
    for row in data["rows"]:
        one, default = row["1 thread"], row["default threads"]
        best = min(one["p99"], default["p99"])
        target = row["target_p99_us"]
        detail = "; ".join(
            f"{label}: p50 {s['p50']:.0f}, p99 {s['p99']:.0f}, p99.9 {s['p99.9']:.0f}, "
            f"max {s['max']:.0f} us (CPU p99 {s['cpu p99']:.0f} us), {s['over budget']} of "
            f"{s['steps']} steps over {data['budget_us']:.0f} us; load {s['load before']:.1f}"
            for label, s in (("1 thread", one), ("default threads", default))
        )
        rank = f", rank {row['rank']}" if "rank" in row else ""
        out.append(
            BenchResult(
                f"{row['name']} step p99, {data['size']}x{data['size']}",
                best,
                "us",
                f"<= {target:.0f} us" if target else "",
                None if target is None or data["quick"] else best <= target,
                f"best of 1 thread / default threads; {data['n_steps']} steps after "
                f"{data['n_warm']}, fit on {row['n_train']} frames{rank}; {detail}",
            )
        )
    return out


def collect(quick: bool) -> list[BenchResult]:
    out = None if quick else RESULTS / "latency.json"
    data = measure(quick=quick, out=out, log=lambda message: print(message, file=sys.stderr))
    return results(data)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2 000 steps, 1/5 of the training")
    parser.add_argument("--worker", nargs=5, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        pickled, frames, out, n_warm, n_steps = args.worker
        _worker(Path(pickled), Path(frames), Path(out), int(n_warm), int(n_steps))
        return 0
    for r in collect(args.quick):
        print(f"{r.name}: {r.value:.4g} {r.unit} {r.target} {r.passed} | {r.detail}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
