"""Latency distributions of ``step``: p50, p99, p99.9 and max over >= 20 000 steps.

Usage::

    python benchmarks/run.py --only latency      # as part of the suite
    python benchmarks/bench_latency.py           # standalone; writes results/latency.json
    python benchmarks/bench_latency.py --quick   # 2 000 steps, a smoke test
    python benchmarks/bench_latency.py --only integrator pfc   # some rows, merged in
    python benchmarks/bench_latency.py --only "eof global" --steps 2000   # a slow one

    # before/after in one run: the committed code beside the working tree
    mkdir /tmp/base && git archive HEAD src/lqgfourier | tar -x -C /tmp/base
    python benchmarks/bench_latency.py --only integrator pfc --baseline /tmp/base/src

Every predictor of the registry (the integrator, the leaky integrator, PFC with its
default edge handling and with ``edge="masked"``, the local EOF ``r = 2`` and the global
EOF with its defaults, and at the rank cap ``lf.eof.RANK_MAX``) is fitted once on 10 000 frames of
``simulate("single-14", n=48, seed=1)`` (20 000 for the EOFs, as ``bench_eof``), pickled,
and stepped in a fresh subprocess, once with ``OPENBLAS_NUM_THREADS=1`` (and the OpenMP
and MKL equivalents) and once with the default threads. Each subprocess pushes 500 frames
to warm up, then times every one of 20 000 public ``step`` calls (validation included)
with ``time.perf_counter_ns``, and also the calling thread's CPU time
(``time.thread_time_ns``), which leaves out the time the process waited for a core.

Each predictor is fitted and stepped in subprocesses. ``--only`` measures the rows whose
name starts with one of the given words and merges them into ``results/latency.json``
(the other rows stay, each with its own date and load). ``--baseline DIR`` also fits and
steps every selected predictor with the ``lqgfourier`` package found in ``DIR`` (first on
``PYTHONPATH``), alternating with the working tree's, so that before and after share one
run and one load; its rows are marked ``"code": "baseline"``.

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
from lqgfourier.eof.records import RANK_MAX  # noqa: E402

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
        # The defaults keep the dense filter at this training size (no rank within the
        # rank rule's tolerance): the low-rank step is measured at RANK_MAX.
        Candidate("eof global (defaults)", lambda: lf.EOF(lag=LAG), N_TRAIN_EOF),
        Candidate(
            f"eof global rank={RANK_MAX}",
            lambda: lf.EOF(lag=LAG, rank=RANK_MAX),
            N_TRAIN_EOF,
            500.0,
        ),
        Candidate(
            f"eof global rank={RANK_MAX} float32",
            lambda: lf.EOF(lag=LAG, rank=RANK_MAX, dtype=np.float32),
            N_TRAIN_EOF,
            500.0,
        ),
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


def _fit_worker(name: str, scale: int, pickled: Path) -> None:
    """Subprocess entry: fit one candidate on its training frames, pickle it, print JSON."""
    candidate = next(c for c in candidates() if c.name == name)
    n_train_max = max(c.n_train for c in candidates()) // scale
    screens = _screens(scale)
    n_train = candidate.n_train // scale
    train = screens[n_train_max - n_train : n_train_max]
    start, cpu = time.perf_counter(), time.process_time()
    predictor = candidate.build().fit(train)
    info = {
        "fit_s": time.perf_counter() - start,
        "fit_cpu_s": time.process_time() - cpu,
        "predictor": repr(predictor),
        "n_train": n_train,
    }
    if getattr(predictor, "rank_", None) is not None:
        info["rank"] = int(predictor.rank_)
    with pickled.open("wb") as f:
        pickle.dump(predictor, f)
    print(json.dumps(info))


def _screens(scale: int) -> Any:
    n_train_max = max(c.n_train for c in candidates()) // scale
    n_test = N_WARM + N_STEPS if scale == 1 else 2_000
    return lf.atmosphere.simulate(
        PROFILE, n_frames=n_train_max + n_test, n=SIZE, seed=SEED, progress=False
    )


def _env(single_thread: bool, source: Path | None) -> dict[str, str]:
    env = dict(os.environ)
    for key in SINGLE_THREAD:
        env.pop(key, None)
    if single_thread:
        env |= SINGLE_THREAD
    if source is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(source), env.get("PYTHONPATH", "")]).rstrip(
            os.pathsep
        )
    return env


def _subprocess(args: list[str], env: dict[str, str]) -> str:
    out = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), *args],
        env=env,
        capture_output=True,
        text=True,
    )
    if out.returncode != 0:  # show why the child failed, not only that it did
        raise RuntimeError(f"{' '.join(args)} failed ({out.returncode}):\n{out.stderr[-3000:]}")
    return out.stdout


def run_fit(name: str, scale: int, pickled: Path, *, source: Path | None) -> dict[str, Any]:
    """Fit one candidate in a subprocess (with the package in ``source``, if given).

    The fit runs with one BLAS thread: on a shared machine the small multi-threaded
    LAPACK calls of the fits wait for busy cores, and the fit's time is not measured here.
    """
    env = _env(True, source)
    text = _subprocess(["--fit", name, str(scale), str(pickled)], env)
    return json.loads(text.strip().splitlines()[-1])


def run_worker(
    pickled: Path,
    frames_path: Path,
    *,
    single_thread: bool,
    n_warm: int,
    n_steps: int,
    source: Path | None = None,
) -> dict[str, Any]:
    """Time the steps of a pickled predictor in a fresh subprocess; return the summary."""
    env = _env(single_thread, source)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "times.npz"
        args = ["--worker", str(pickled), str(frames_path), str(out), str(n_warm), str(n_steps)]
        _subprocess(args, env)
        with np.load(out) as saved:
            wall, cpu, load = saved["wall"], saved["cpu"], saved["load"]
    summary = summarise(wall, cpu)
    summary["steps"] = int(wall.size)
    summary["load before"], summary["load after"] = float(load[0]), float(load[3])
    return summary


def selected(only: list[str] | None) -> list[Candidate]:
    """The candidates whose name starts with one of ``only`` (all for None)."""
    chosen = [c for c in candidates() if only is None or any(c.name.startswith(w) for w in only)]
    if not chosen:
        names = [c.name for c in candidates()]
        raise ValueError(f"--only {only} matches no predictor; names: {names}")
    return chosen


def measure(
    *,
    quick: bool,
    out: Path | None = None,
    only: list[str] | None = None,
    baseline: Path | None = None,
    steps: int | None = None,
    log=print,
) -> dict[str, Any]:
    """Fit every selected candidate, time its steps with one thread and the default threads.

    With ``baseline``, the same with the package in that directory, alternating. With
    ``out``, the rows so far are merged into that file after every predictor. ``steps``
    overrides the number of timed steps (a slow predictor's rows record theirs).
    """
    n_steps = steps if steps is not None else 2_000 if quick else N_STEPS
    scale = 5 if quick else 1
    n_train_max = max(c.n_train for c in candidates()) // scale
    all_frames = np.asarray(_screens(scale).phase)
    codes: list[tuple[str, Path | None]] = [("this tree", None)]
    if baseline is not None:
        codes.insert(0, ("baseline", baseline))
    data = _load(out) if out is not None and not quick else _document([], n_steps, quick)
    with tempfile.TemporaryDirectory() as tmp:
        frames_path = Path(tmp) / "frames.npy"
        np.save(frames_path, np.ascontiguousarray(all_frames[n_train_max:]))
        for candidate in selected(only):
            rows: dict[str, dict[str, Any]] = {}
            for code, source in codes:
                pickled = Path(tmp) / f"{code.replace(' ', '_')}.pkl"
                log(f"latency: fit {candidate.name} ({code}) ...")
                fitted = run_fit(candidate.name, scale, pickled, source=source)
                rows[code] = {"name": candidate.name, "code": code, **fitted}
                rows[code]["target_p99_us"] = candidate.target_us
                rows[code]["source"] = "working tree" if source is None else str(source)
            # Alternate the code versions for each thread setting: one load for both.
            for label, single in (("1 thread", True), ("default threads", False)):
                for code, source in codes:
                    log(f"latency: {candidate.name} ({code}), {label} ...")
                    rows[code][label] = run_worker(
                        Path(tmp) / f"{code.replace(' ', '_')}.pkl",
                        frames_path,
                        single_thread=single,
                        n_warm=N_WARM,
                        n_steps=n_steps,
                        source=source,
                    )
            for row in rows.values():
                row["date_utc"] = datetime.now(UTC).strftime("%Y-%m-%d %H:%M")
                _merge(data, row)
            if out is not None and not quick:  # after every predictor: a partial run keeps rows
                _save(out, _document(data["rows"], N_STEPS, quick))
    return _document(data["rows"], N_STEPS if not quick else n_steps, quick)


def _load(path: Path) -> dict[str, Any]:
    if path.is_file():
        return json.loads(path.read_text())
    return {"rows": []}


def _merge(data: dict[str, Any], row: dict[str, Any]) -> None:
    key = (row["name"], row.get("code", "this tree"))
    order = [c.name for c in candidates()]
    rows = [r for r in data["rows"] if (r["name"], r.get("code", "this tree")) != key] + [row]

    def rank(r: dict[str, Any]) -> tuple[int, bool]:
        known = order.index(r["name"]) if r["name"] in order else len(order)
        return known, r.get("code", "this tree") != "baseline"

    data["rows"] = sorted(rows, key=rank)


def _save(path: Path, data: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    tmp.replace(path)


def _document(rows: list[dict[str, Any]], n_steps: int, quick: bool) -> dict[str, Any]:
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
        code = " (baseline)" if row.get("code") == "baseline" else ""
        out.append(
            BenchResult(
                f"{row['name']}{code} step p99, {data['size']}x{data['size']}",
                best,
                "us",
                f"<= {target:.0f} us" if target else "",
                None if target is None or data["quick"] else best <= target,
                f"best of 1 thread / default threads; {one['steps']} steps after "
                f"{data['n_warm']}, fit on {row['n_train']} frames{rank}; {detail}",
            )
        )
    return out


def collect(
    quick: bool,
    *,
    only: list[str] | None = None,
    baseline: Path | None = None,
    steps: int | None = None,
) -> list[BenchResult]:
    out = None if quick else RESULTS / "latency.json"
    data = measure(
        quick=quick,
        out=out,
        only=only,
        baseline=baseline,
        steps=steps,
        log=lambda message: print(message, file=sys.stderr),
    )
    chosen = {c.name for c in selected(only)}
    data["rows"] = [r for r in data["rows"] if r["name"] in chosen]
    return results(data)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2 000 steps, 1/5 of the training")
    parser.add_argument("--only", nargs="+", help="rows whose name starts with these words")
    parser.add_argument("--baseline", type=Path, help="also measure the lqgfourier in DIR")
    parser.add_argument("--steps", type=int, help=f"timed steps (default {N_STEPS})")
    parser.add_argument("--worker", nargs=5, help=argparse.SUPPRESS)
    parser.add_argument("--fit", nargs=3, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        pickled, frames, out, n_warm, n_steps = args.worker
        _worker(Path(pickled), Path(frames), Path(out), int(n_warm), int(n_steps))
        return 0
    if args.fit:
        name, scale, pickled = args.fit
        _fit_worker(name, int(scale), Path(pickled))
        return 0
    if args.baseline is not None and not (args.baseline / "lqgfourier").is_dir():
        parser.error(f"--baseline {args.baseline} has no lqgfourier package folder")
    steps = args.steps
    for r in collect(args.quick, only=args.only, baseline=args.baseline, steps=steps):
        print(f"{r.name}: {r.value:.4g} {r.unit} {r.target} {r.passed} | {r.detail}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
