"""Cost curves: fit time, predict frames/s, ``step`` latency and peak memory versus size.

Usage::

    python benchmarks/run.py --only scale                     # as part of the suite
    python benchmarks/bench_scale.py                          # standalone, every size
    python benchmarks/bench_scale.py --sizes 16 32 --predictors pfc integrator
    python benchmarks/bench_scale.py --quick                  # 16 and 32 only, few frames
    python benchmarks/bench_scale.py --sizes 128 --predictors pfc --n-train 10000
    python benchmarks/bench_scale.py --sizes 128 --predictors pfc --blas-threads 1

On grids of 16, 32, 48, 64, 96 and 128 pixels across the 8 m pupil (hcipy screens of
``simulate("single-14", n=N, seed=1)``, lag 2), each predictor is fitted in a fresh
subprocess on the first ``n_train`` frames and measured there: the fit's wall time, its
peak anonymous memory (``RssAnon`` of ``/proc/self/status`` sampled every 10 ms, so the
pages of the memory-mapped screens are not counted; ``ru_maxrss`` is recorded too),
``predict`` frames/s on the next ``n_test`` frames, and the median and p99 of 1 000 public
``step`` calls after 100 warm-up steps (for the EOF, again with float32 weights,
``EOF.dtype = numpy.float32`` without a refit, with the ratio of the two predictions' RMS
errors on the test frames). The predictors: the integrator, PFC with its default
edge handling, the local EOF ``r = 2`` and the global EOF with its default low-rank filter
(only up to :data:`GLOBAL_MAX_SIZE`, beyond which its Gram matrix of ``(3 N^2)^2`` float64
no longer fits beside the other jobs of a shared machine: 6.1 GB at 96).

``--blas-threads 1`` runs the workers with ``OPENBLAS_NUM_THREADS=1`` (and the OpenMP and
MKL equivalents); the row records it, and a row is kept per predictor, size, training
frames and thread setting. On a shared machine, small multi-threaded LAPACK calls (the
batched eigendecompositions of the fits) wait for busy cores, which that setting avoids.

Each size's screens are simulated once (and cached); the generation time per frame is the
``simulate`` curve. Results go to ``benchmarks/results/scale.json`` as they come, merged
with the sizes already there, so a run can be resumed or extended;
``docs/_scripts/performance_tables.py`` turns the file into the log-log plots and the
fitted exponents of ``docs/performance.rst``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import threading
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _harness import BenchResult  # noqa: E402
from bench_latency import time_steps  # noqa: E402

import lqgfourier as lf  # noqa: E402

RESULTS = HERE / "results"
OUT = RESULTS / "scale.json"
SEED = 1
PROFILE = "single-14"
LAG = 2
SIZES = (16, 32, 48, 64, 96, 128)
N_TRAIN = 5_000
N_TEST = 1_000
N_STEP_WARM = 100
N_STEPS = 1_000
GLOBAL_MAX_SIZE = 64
PREDICTORS = ("integrator", "pfc", "eof local r=2", "eof global low-rank")


def build(name: str) -> Any:
    """The predictor of a curve, with the options it is measured with."""
    if name == "integrator":
        return lf.Integrator(lag=LAG)
    if name == "pfc":
        return lf.PFC(lag=LAG, progress=False)
    if name == "eof local r=2":
        return lf.EOF(lag=LAG, local_radius=2)
    if name == "eof global low-rank":
        return lf.EOF(lag=LAG)
    raise ValueError(f"unknown predictor {name!r}; choose from {PREDICTORS}")


def screens(size: int, n_train: int, n_test: int) -> lf.Screens:
    """The seeded screens of one size (cached, memory-mapped)."""
    return lf.atmosphere.simulate(
        PROFILE, n_frames=n_train + n_test, n=size, seed=SEED, progress=False
    )


def _cache_files() -> set[str]:
    """Names of the cached screen files (a new one means ``simulate`` really ran)."""
    folder = lf.atmosphere.cache_dir()
    if not folder.is_dir():
        return set()
    return {p.name for p in folder.glob("screens-*.npy")}


def _anon_kb() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("RssAnon:"):
                return int(line.split()[1])
    return -1


def _worker(name: str, size: int, n_train: int, n_test: int) -> dict[str, Any]:
    """Subprocess entry: fit, predict and step one predictor on one size."""
    data = screens(size, n_train, n_test)
    train, test = data[:n_train], data[n_train:]
    predictor = build(name)
    start_anon = _anon_kb()
    peak = [start_anon]
    done = threading.Event()

    def sample() -> None:
        while not done.is_set():
            peak[0] = max(peak[0], _anon_kb())
            time.sleep(0.01)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    load_before = os.getloadavg()[0]
    start, cpu = time.perf_counter(), time.process_time()
    predictor.fit(train)
    fit_s = time.perf_counter() - start
    fit_cpu_s = time.process_time() - cpu
    done.set()
    sampler.join()
    peak[0] = max(peak[0], _anon_kb())
    maxrss_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    start = time.perf_counter()
    predictor.predict(test)
    predict_s = time.perf_counter() - start
    frames = np.array(test.phase[: N_STEP_WARM + N_STEPS])
    steps, cpu = time_steps(predictor, frames, n_warm=N_STEP_WARM, n_steps=N_STEPS)
    row = {
        "predictor": name,
        "size": size,
        "n_train": n_train,
        "n_test": n_test,
        "repr": repr(predictor),
        "fit_s": fit_s,
        "fit_peak_anon_gb": (peak[0] - start_anon) * 1024 / 1e9,
        "maxrss_gb": maxrss_kb * 1024 / 1e9,
        "predict_frames_per_s": n_test / predict_s,
        "step_p50_us": float(np.percentile(steps, 50) / 1e3),
        "step_p99_us": float(np.percentile(steps, 99) / 1e3),
        "step_cpu_p50_us": float(np.percentile(cpu, 50) / 1e3),
        "step_cpu_p99_us": float(np.percentile(cpu, 99) / 1e3),
        "load_before": round(load_before, 2),
        "load_after": round(os.getloadavg()[0], 2),
    }
    if getattr(predictor, "rank_", None) is not None:
        row["rank"] = int(predictor.rank_)
    if isinstance(predictor, lf.EOF):
        row |= _float32_step(predictor, test, frames)
    row["blas_threads"] = os.environ.get("OPENBLAS_NUM_THREADS", "default")
    row["fit_cpu_s"] = fit_cpu_s
    return row


def _float32_step(predictor: Any, test: lf.Screens, frames: np.ndarray) -> dict[str, Any]:
    """The same EOF's ``step`` with float32 weights (no refit), and what it costs in error."""
    truth = np.asarray(test.phase)
    errors = {}
    for dtype in (np.float64, np.float32):
        predictor.dtype = dtype
        residual = predictor.predict(test) - truth
        errors[dtype] = float(np.sqrt(np.nanmean(residual**2)))
    steps, cpu = time_steps(predictor, frames, n_warm=N_STEP_WARM, n_steps=N_STEPS)
    predictor.dtype = np.float64
    return {
        "step_float32_p50_us": float(np.percentile(steps, 50) / 1e3),
        "step_float32_p99_us": float(np.percentile(steps, 99) / 1e3),
        "step_float32_cpu_p99_us": float(np.percentile(cpu, 99) / 1e3),
        "float32_rms_ratio": errors[np.float32] / errors[np.float64],
    }


THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def _run_worker(
    name: str, size: int, n_train: int, n_test: int, *, blas_threads: int | None = None
) -> dict[str, Any]:
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARIABLES}
    if blas_threads is not None:
        env |= dict.fromkeys(THREAD_VARIABLES, str(blas_threads))
    out = subprocess.run(
        [
            sys.executable,
            str(Path(__file__).resolve()),
            "--worker",
            name,
            str(size),
            str(n_train),
            str(n_test),
        ],
        capture_output=True,
        text=True,
        env=env,
    )
    if out.returncode != 0:
        return {
            "predictor": name,
            "size": size,
            "n_train": n_train,
            "blas_threads": "default" if blas_threads is None else str(blas_threads),
            "error": out.stderr.strip().splitlines()[-1],
        }
    return json.loads(out.stdout.strip().splitlines()[-1])


def _load(path: Path) -> dict[str, Any]:
    if path.is_file():
        return json.loads(path.read_text())
    return {"kind": "cost curves", "profile": PROFILE, "seed": SEED, "lag": LAG, "rows": []}


def _save(path: Path, data: dict[str, Any]) -> None:
    data["machine"] = f"{platform.machine()}, {os.cpu_count()} cores, {platform.platform()}"
    data["versions"] = {"numpy": np.__version__, "python": platform.python_version()}
    data["date_utc"] = datetime.now(UTC).strftime("%Y-%m-%d %H:%M")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    tmp.replace(path)


def _key(row: dict[str, Any]) -> tuple[Any, ...]:
    return (row["predictor"], row["size"], row.get("n_train"), row.get("blas_threads", "default"))


def _replace(rows: list[dict[str, Any]], row: dict[str, Any]) -> None:
    rows[:] = [r for r in rows if _key(r) != _key(row)] + [row]


def measure(
    sizes=SIZES,
    predictors=PREDICTORS,
    *,
    n_train: int = N_TRAIN,
    n_test: int = N_TEST,
    out: Path | None = OUT,
    blas_threads: int | None = None,
    log=print,
) -> dict[str, Any]:
    """Measure the curves on ``sizes``; merge them into ``out`` after every subprocess."""
    data = _load(out) if out is not None else {"rows": []}
    for size in sizes:
        start = time.perf_counter()
        load = os.getloadavg()[0]
        cached = _cache_files()
        screens(size, n_train, n_test)  # simulated once here, a cache hit in the workers
        elapsed = time.perf_counter() - start
        log(f"scale: simulated {size}x{size} x {n_train + n_test} frames in {elapsed:.0f} s")
        if _cache_files() != cached:  # a cache hit measures nothing
            _replace(
                data["rows"],
                {
                    "predictor": "simulate",
                    "size": size,
                    "n_frames": n_train + n_test,
                    "ms_per_frame": 1e3 * elapsed / (n_train + n_test),
                    "load_before": round(load, 2),
                },
            )
        for name in predictors:
            if name == "eof global low-rank" and size > GLOBAL_MAX_SIZE:
                continue
            log(f"scale: {name} at {size}x{size} ...")
            row = _run_worker(name, size, n_train, n_test, blas_threads=blas_threads)
            log(f"scale: {row}")
            _replace(data["rows"], row)
            if out is not None:
                _save(out, data)
    return data


def results(data: dict[str, Any]) -> list[BenchResult]:
    """One table row per (predictor, size): the fit time, with the rest in the detail."""
    out = []
    for row in sorted(data["rows"], key=lambda r: (r["predictor"], r["size"])):
        n = row["size"]
        if row["predictor"] == "simulate":
            out.append(
                BenchResult(
                    f"simulate {PROFILE}, {n}x{n}",
                    row["ms_per_frame"],
                    "ms/frame",
                    detail=f"{row['n_frames']} frames; load {row['load_before']}",
                )
            )
            continue
        if "error" in row:
            out.append(BenchResult(f"{row['predictor']} fit, {n}x{n}", float("nan"), "s",
                                   detail=f"failed: {row['error']}"))  # fmt: skip
            continue
        rank = f", rank {row['rank']}" if "rank" in row else ""
        threads = row.get("blas_threads", "default")
        threads = "" if threads == "default" else f", {threads} BLAS thread(s)"
        out.append(
            BenchResult(
                f"{row['predictor']} fit, {n}x{n}{threads}",
                row["fit_s"],
                "s",
                detail=f"{row['n_train']} training frames{rank}; peak memory "
                f"{row['fit_peak_anon_gb']:.2f} GB; predict "
                f"{row['predict_frames_per_s']:.0f} frames/s; step p50 "
                f"{row['step_p50_us']:.0f} us, p99 {row['step_p99_us']:.0f} us"
                + (
                    f" (CPU p50 {row['step_cpu_p50_us']:.0f}, p99 {row['step_cpu_p99_us']:.0f} us)"
                    if "step_cpu_p50_us" in row
                    else ""
                )
                + (
                    f"; float32 step p50 {row['step_float32_p50_us']:.0f} us, p99 "
                    f"{row['step_float32_p99_us']:.0f} us (RMS error "
                    f"{row['float32_rms_ratio']:.5f}x float64's)"
                    if "step_float32_p99_us" in row
                    else ""
                )
                + "; load "
                f"{row['load_before']}",
            )
        )
    return out


def collect(quick: bool) -> list[BenchResult]:
    log = lambda message: print(message, file=sys.stderr)  # noqa: E731
    if quick:
        return results(measure((16, 32), n_train=1_500, n_test=1_200, out=None, log=log))
    return results(measure(log=log))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="16 and 32 only, few frames")
    parser.add_argument("--sizes", type=int, nargs="*", default=list(SIZES))
    parser.add_argument("--predictors", nargs="*", default=list(PREDICTORS), choices=PREDICTORS)
    parser.add_argument("--n-train", type=int, default=N_TRAIN)
    parser.add_argument("--blas-threads", type=int, help="BLAS/OpenMP threads of the workers")
    parser.add_argument("--worker", nargs=4, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        name, size, n_train, n_test = args.worker
        print(json.dumps(_worker(name, int(size), int(n_train), int(n_test))))
        return 0
    if args.quick:
        rows = collect(quick=True)
    else:
        log = lambda message: print(message, file=sys.stderr)  # noqa: E731
        rows = results(
            measure(
                args.sizes,
                args.predictors,
                n_train=args.n_train,
                blas_threads=args.blas_threads,
                log=log,
            )
        )
    for r in rows:
        print(f"{r.name}: {r.value:.4g} {r.unit} | {r.detail}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
