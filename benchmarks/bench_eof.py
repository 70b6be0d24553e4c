"""EOF benchmarks: fit speed and memory (the alpha selection included), replay and step
speed of the dense and the low-rank filter, the alternatives, the prediction targets with
a hindsight scan of alpha on the test set, and the training-size study.

Usage::

    python benchmarks/run.py --only eof            # everything, as part of the suite
    python benchmarks/bench_eof.py                 # the same, standalone
    python benchmarks/bench_eof.py --part speed alternatives --quick

Parts:

- ``speed``: the global 6912 x 60 000 problem (48x48 pixels all in the pupil, n_history 3,
  60 000 frames of a ``.npy`` memmap) fitted with the defaults (``alpha="auto"``: the
  selection, GCV at this size, the target form and the rank included) in a subprocess that
  reports its wall time and peak RSS (``resource.getrusage``), and at a fixed alpha for
  reference; the local EOF (``r = 2``) fitted on 48x48 x 20 000 frames of
  ``simulate("single-14")``; replay (frames/s) and ``step`` (us) of the local EOF and of
  the global EOF, dense and low-rank, with the low-rank filter's residual over the dense
  one's on the test frames.
- ``alternatives``: on a small problem (100 modes x n_history 3 = 300 features, 5000
  frames) the streamed Cholesky closed form against cvxpy (compile + solve, and a re-solve
  with another alpha reusing the compiled problem) and ``numpy.linalg.lstsq`` on the
  explicit ridge-augmented history matrix, with ratios measured in the same run.
- ``prediction``: lag 2, inner 7 m: local EOF (20 000 training frames) and global EOF
  (60 000) against the quasi-integrator on ``single-14``, ``single-7`` and ``maunakea``,
  each with a hindsight scan of alpha on the test set (the chosen alpha's residual over
  the scan's best; with an alpha per edge ring, the default's own replay over the scan's
  best); Keck tip/tilt (``OpenLoop_n0088.npy``, the telemetry battle's EOF).
- ``prediction-global``: the same without the local cases.
- ``training``: residual versus training frames for global and local EOF on
  ``single-14`` (:func:`lqgfourier.eof_training_curve`), written as a Markdown table and a
  PNG plot in ``benchmarks/results/``.

The machine is shared: every time is a median of repeats, and the load average at the
start of each part is quoted in the details.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _harness import BenchResult, median_time  # noqa: E402

import lqgfourier as lf  # noqa: E402

RESULTS = HERE / "results"
KECK = lf.telemetry.keck_directory() / "OpenLoop_n0088.npy"  # shipped, or $LQGFOURIER_KECK_DIR
SEED = 1
N_TEST = 10_000


def _load() -> str:
    return f"load {os.getloadavg()[0]:.1f}"


# -- synthetic frozen flow on disk (the memory benchmark must not depend on hcipy) ------
def write_frozen_flow(path: Path, n_frames: int, *, n: int = 48, seed: int = 0) -> None:
    """A sub-pixel frozen flow (0.25 px/frame) with 0.1 % noise, float32 nm, as .npy."""
    rng = np.random.default_rng(seed)
    speed = 0.25
    width = n + int(np.ceil(n_frames * speed)) + 2
    ky = np.fft.fftfreq(n)[:, None]
    kx = np.fft.fftfreq(width)[None]
    strip = np.fft.ifft2(
        np.fft.fft2(rng.normal(size=(n, width))) * (1e-3 + kx**2 + ky**2) ** (-11 / 12)
    ).real
    strip *= 100.0 / strip.std()
    out = np.lib.format.open_memmap(path, mode="w+", dtype=np.float32, shape=(n_frames, n, n))
    for c0 in range(0, n_frames, 4096):
        t = np.arange(c0, min(n_frames, c0 + 4096))
        pos = t * speed
        i = np.floor(pos).astype(int)
        f = (pos - i)[:, None, None]
        cols = i[:, None] + np.arange(n)[None]
        left = strip[:, cols].transpose(1, 0, 2)
        right = strip[:, cols + 1].transpose(1, 0, 2)
        block = (1 - f) * left + f * right
        out[c0 : c0 + len(t)] = block + 0.1 * rng.normal(size=block.shape)
    out.flush()
    del out


def _child(kind: str, arg: str) -> None:
    """Run in a subprocess: one fit, printed as JSON with its time and the peak RSS."""
    import resource

    if kind in ("global", "global-fixed"):
        screens = lf.Screens(np.load(arg, mmap_mode="r"), dt=5e-4, diameter=8.0)
        # Every pixel in the pupil; the defaults choose alpha, the target form and rank.
        eof = lf.EOF(lag=2, n_history=3) if kind == "global" else lf.EOF(alpha=1.0, rank=None)
    else:
        screens = lf.atmosphere.simulate("single-14", n_frames=int(arg), seed=SEED, progress=False)
        eof = lf.EOF(lag=2, n_history=3, local_radius=2)
    start = time.perf_counter()
    eof.fit(screens)
    elapsed = time.perf_counter() - start
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    summary = eof.selection_.summary() if eof.selection_ is not None else ""
    print(json.dumps({"seconds": elapsed, "peak_gb": peak_kb / 1e6, "selection": summary}))


def _timed_fits(kind: str, arg: str, repeat: int) -> tuple[float, float, str]:
    """Median fit time over the better of two BLAS thread settings, peak RSS, details.

    OpenBLAS's threads wait for each other at every call; when other jobs hold the two
    cores that wait can cost more than the second thread gains, so both the default and
    ``OPENBLAS_NUM_THREADS=1`` are measured and the faster is reported.
    """
    medians, peaks, notes = {}, [], []
    for threads in (None, "1"):
        env = dict(os.environ)
        if threads is not None:
            env["OPENBLAS_NUM_THREADS"] = threads
        runs = []
        for _ in range(repeat):
            load = os.getloadavg()[0]
            out = subprocess.run(
                [sys.executable, __file__, "--child", kind, arg],
                check=True,
                capture_output=True,
                text=True,
                env=env,
            )
            runs.append(json.loads(out.stdout.strip().splitlines()[-1]) | {"load": load})
        label = "default threads" if threads is None else "OPENBLAS_NUM_THREADS=1"
        medians[label] = float(np.median([r["seconds"] for r in runs]))
        peaks += [r["peak_gb"] for r in runs]
        times = ", ".join(f"{r['seconds']:.1f} s (load {r['load']:.1f})" for r in runs)
        notes.append(f"{label}: {times}")
    best = min(medians, key=medians.__getitem__)
    chosen = runs[-1].get("selection", "")
    tail = f"; chose {chosen}" if chosen else ""
    return medians[best], max(peaks), f"best: {best}; " + "; ".join(notes) + tail


def _global_fit(quick: bool) -> list[BenchResult]:
    n_frames = 6_000 if quick else 60_000
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "frozen_flow.npy"
        write_frozen_flow(path, n_frames)
        seconds, peak, notes = _timed_fits("global", str(path), 1 if quick else 3)
        fixed_s, fixed_peak, fixed_notes = _timed_fits("global-fixed", str(path), 1)
    detail = (
        f"48x48 px x n_history 3 = 6912 features, {n_frames} frames of a float32 .npy "
        f"memmap, float64 products, alpha='auto' (criterion='auto': the hold-out of the last "
        f"fifth, an alpha per edge ring; target form and rank included), medians over "
        f"subprocess runs; {notes}"
    )
    return [
        BenchResult(
            "global EOF fit, 6912 x 60 000" if not quick else "global EOF fit (quick size)",
            seconds,
            "s",
            "<= 20 s",
            seconds <= 20 if not quick else None,
            detail,
        ),
        BenchResult(
            "global EOF fit, peak RSS",
            peak,
            "GB",
            "<= 3 GB",
            peak <= 3 if not quick else None,
            "max ru_maxrss of the fitting subprocesses (includes the memmapped frames read)",
        ),
        BenchResult(
            "global EOF fit at a fixed alpha (no selection)",
            fixed_s,
            "s",
            detail=f"alpha=1 nm^2, Cholesky, the same frames; peak RSS {fixed_peak:.2f} GB; "
            f"{fixed_notes}",
        ),
    ]


def _speed_rows(name: str, predictor: lf.EOF, test: lf.Screens, targets: bool) -> list:
    """Replay (frames/s) and step (us) in float64 and float32."""
    frames = np.asarray(test.phase[:2_000])
    results = []
    for dtype in (np.float64, np.float32):
        predictor.dtype = dtype  # applied without refitting
        replay_s = median_time(lambda p=predictor: p.predict(test), repeat=3)
        rate = test.n_frames / replay_s
        predictor.reset()
        times = []
        for frame in frames:
            start = time.perf_counter()
            predictor.step(frame)
            times.append(time.perf_counter() - start)
        step_us = float(np.median(times[10:]) * 1e6)
        label = f"{name}, {np.dtype(dtype).name}"
        check = targets and dtype is np.float64
        results += [
            BenchResult(
                f"{label} replay",
                rate,
                "frames/s",
                ">= 5000 frames/s" if check else "",
                rate >= 5000 if check else None,
                f"predict() on {test.n_frames} frames of 48x48, median of 3; {_load()}",
            ),
            BenchResult(
                f"{label} step",
                step_us,
                "us",
                "<= 500 us" if check else "",
                step_us <= 500 if check else None,
                f"median of {len(times) - 10} step() calls",
            ),
        ]
    predictor.dtype = np.float64
    return results


def _local_fit_and_replay(quick: bool) -> list[BenchResult]:
    n_train = 2_000 if quick else 20_000
    n_test = 1_000 if quick else 5_000
    screens = lf.atmosphere.simulate(
        "single-14", n_frames=n_train + n_test, seed=SEED, progress=False
    )
    train, test = screens[:n_train], screens[n_train:]
    fit_s, _, notes = _timed_fits("local", str(n_train), 1 if quick else 3)
    results = [
        BenchResult(
            f"local EOF fit (r=2), 48x48 x {n_train}",
            fit_s,
            "s",
            "<= 20 s",
            fit_s <= 20 if not quick else None,
            f"1804 pupil px, 5x5 x 3 = 75 features each, alpha='auto'; {notes}",
        )
    ]
    local = lf.EOF(lag=2, n_history=3, local_radius=2).fit(train)
    results += _speed_rows("local EOF (r=2)", local, test, targets=True)
    # Replay speed does not depend on the training size: fit the global EOF on fewer. The
    # defaults choose the low-rank filter; the dense one refits at the same alpha and form.
    n_global = min(n_train, 8_000)
    low = lf.EOF(lag=2, n_history=3).fit(train[:n_global])
    sel = low.selection_
    dense = lf.EOF(
        lag=2, alpha=sel.alpha, alpha_scale="relative", target=sel.target, rank=None
    ).fit(train[:n_global])
    scored = lf.replay(
        {"integrator": lf.Integrator(lag=2).fit(train), "low": low, "dense": dense},
        test,
        eval_mask=test.inner_mask(7.0),
    )
    ratio = scored["low"].mean_nm / scored["dense"].mean_nm
    rank = "dense (no rank within tolerance)" if low.rank_ is None else f"rank {low.rank_}"
    results.append(
        BenchResult(
            "global EOF, low-rank residual / dense residual",
            ratio,
            "x",
            "<= 1.02",
            ratio <= 1.02 if not quick else None,
            f"{n_global} training frames of single-14 (seed {SEED}), {test.n_frames} test, "
            f"lag 2, inner 7 m; chose {sel.summary()}; low rank {scored['low'].ratio:.4f}x, "
            f"dense {scored['dense'].ratio:.4f}x the integrator",
        )
    )
    results += _speed_rows(f"global EOF, low-rank ({rank})", low, test, targets=True)
    results += _speed_rows("global EOF, dense", dense, test, targets=False)
    return results


def _speed(quick: bool) -> list[BenchResult]:
    return _global_fit(quick) + _local_fit_and_replay(quick)


# -- alternatives on a small problem ---------------------------------------------------
def _alternatives(quick: bool) -> list[BenchResult]:
    import cvxpy as cp

    import lqgfourier as lf

    rng = np.random.default_rng(0)
    n_modes, n_frames = (30, 2_000) if quick else (100, 5_000)
    # Independent AR(2) modes: a well-posed regression every method can solve.
    x = np.zeros((n_frames, n_modes))
    a1 = rng.uniform(1.0, 1.8, n_modes)
    for t in range(2, n_frames):
        x[t] = a1 * x[t - 1] - 0.85 * x[t - 2] + rng.normal(size=n_modes)
    data = lf.Modes(x, dt=1e-3)
    alpha = 10.0
    load = _load()

    closed = lf.EOF(lag=2, n_history=3, alpha=alpha)
    closed_s = median_time(lambda: closed.fit(data), repeat=5)

    def lstsq() -> np.ndarray:
        ts = np.arange(2, n_frames - 2)
        design = np.concatenate([x[ts - j] for j in range(3)], axis=1)  # D^T
        aug = np.vstack([design, np.sqrt(alpha) * np.eye(design.shape[1])])
        rhs = np.vstack([x[ts + 2], np.zeros((design.shape[1], n_modes))])
        return np.linalg.lstsq(aug, rhs, rcond=None)[0].T

    lstsq_s = median_time(lstsq, repeat=3)
    lstsq_err = np.linalg.norm(lstsq() - closed.coef_) / np.linalg.norm(closed.coef_)

    ne = lf.eof.history_normal_equations(x, lag=2, n_history=3)
    start = time.perf_counter()
    problem = lf.eof.CvxpyRidge(n_modes, 3 * n_modes, n_history=3)
    first = problem.solve(ne.gram, ne.cross, alpha=alpha)
    cvx_first_s = time.perf_counter() - start
    resolve_s = median_time(lambda: problem.solve(ne.gram, ne.cross, alpha=2 * alpha), repeat=3)
    cvx_err = np.linalg.norm(first - closed.coef_) / np.linalg.norm(closed.coef_)
    size = f"{3 * n_modes} features x {n_modes} targets, {n_frames} frames"
    return [
        BenchResult(
            "small problem: closed form (stream + Cholesky)",
            closed_s,
            "s",
            detail=f"{size}; median of 5; {load}",
        ),
        BenchResult(
            "small problem: numpy lstsq / closed form",
            lstsq_s / closed_s,
            "x",
            detail=f"lstsq {lstsq_s:.3g} s on the explicit augmented D; rel. diff {lstsq_err:.1e}",
        ),
        BenchResult(
            "small problem: cvxpy first solve / closed form",
            cvx_first_s / closed_s,
            "x",
            detail=f"cvxpy {cp.__version__} CLARABEL, Gram form, compile + solve "
            f"{cvx_first_s:.3g} s; rel. diff {cvx_err:.1e}",
        ),
        BenchResult(
            "small problem: cvxpy re-solve (new alpha) / closed form",
            resolve_s / closed_s,
            "x",
            detail=f"DPP: alpha is a Parameter, compiled once; re-solve {resolve_s:.3g} s",
        ),
    ]


# -- prediction targets ------------------------------------------------------------------
def _scan(evaluate, chosen: float, quick: bool) -> dict[float, float]:
    """Test residual of each relative alpha: decades over the default grid, then quarter
    decades around the best decade, and the chosen alpha itself."""
    grid = lf.eof.DEFAULT_ALPHAS
    coarse = [a for a in grid if abs(np.log10(a) - round(np.log10(a))) < 1e-9]
    if quick:
        coarse = coarse[::3]
    values = {a: evaluate(a) for a in coarse}
    best = min(values, key=lambda a: np.nan_to_num(values[a], nan=np.inf))
    for step in (-0.75, -0.5, -0.25, 0.25, 0.5, 0.75):
        values[float(best * 10**step)] = evaluate(float(best * 10**step))
    values.setdefault(chosen, evaluate(chosen))
    return values


def _scan_summary(values: dict[float, float], chosen: float) -> tuple[float, float, int]:
    finite = {a: v for a, v in values.items() if np.isfinite(v)}
    best = min(finite, key=finite.__getitem__)
    return finite[chosen] / finite[best], best, len(values) - len(finite)


def _case_record(result, fit_s: float, sel, scan: dict[float, float]) -> dict:
    """One prediction case: the replay at the chosen alpha beside its hindsight scan."""
    excess, best, failed = _scan_summary(scan, sel.alpha)
    if sel.group_alphas is not None:
        # An alpha per edge ring is no point of the single-alpha scan: its own replay is
        # compared with the scan's best.
        excess = result["eof"].mean_nm / min(v for v in scan.values() if np.isfinite(v))
    return {
        "eof_nm": result["eof"].mean_nm,
        "eof_std": result["eof"].std_nm,
        "integrator_nm": result["integrator"].mean_nm,
        "ratio": result["eof"].ratio,
        "fit_s": fit_s,
        "selection": sel.summary(),
        "excess": excess,
        "best_alpha": best,
        "chosen_alpha": sel.alpha,
        "group_alphas": None if sel.group_alphas is None else sel.group_alphas.tolist(),
        "scan_size": len(scan),
        "scan_failed": failed,
    }


def _global_case(profile: str, n_train: int, quick: bool) -> dict:
    """The global EOF with the defaults, and a hindsight scan of alpha on the test set."""
    from lqgfourier.eof import history_normal_equations, solve_ridge

    n_total = n_train + (1_000 if quick else N_TEST)
    screens = lf.atmosphere.simulate(profile, n_frames=n_total, seed=SEED, progress=False)
    train, test = screens[:n_train], screens[n_train:]
    eof = lf.EOF(lag=2, n_history=3)
    start = time.perf_counter()
    eof.fit(train)
    fit_s = time.perf_counter() - start
    mask = test.inner_mask(7.0)
    integrator = lf.Integrator(lag=2).fit(train)
    result = lf.replay({"integrator": integrator, "eof": eof}, test, eval_mask=mask)
    sel = eof.selection_
    # The scan solves the training normal equations at each alpha (the chosen form, dense)
    # and scores the predictions exactly as replay does.
    pupil = screens.pupil
    ne = history_normal_equations(train.phase, lag=2, n_history=3, mask=pupil)
    p = int(pupil.sum())
    x = np.asarray(test.phase, dtype=np.float64)[:, pupil]
    hist = np.concatenate([x[2 - j : len(x) - 2 - j] for j in range(3)], axis=1)
    cross = ne.cross - ne.gram[:p] if sel.target == "increment" else ne.cross
    reference = integrator.predict(test)

    def evaluate(alpha: float) -> float:
        try:
            coef, _ = solve_ridge(ne.gram, cross, alpha=alpha, alpha_scale="relative")
        except ValueError:  # not positive definite at this alpha
            return float("nan")
        pred = np.full(test.phase.shape, np.nan)
        pred[4:] = 0.0
        pred[4:, pupil] = hist @ coef.T + (x[2:-2] if sel.target == "increment" else 0.0)
        scored = lf.score(
            test, {"integrator": reference, "eof": pred}, eval_mask=mask, baseline="integrator"
        )
        return scored["eof"].mean_nm

    return _case_record(result, fit_s, sel, _scan(evaluate, sel.alpha, quick))


def _local_case(profile: str, n_train: int, quick: bool) -> dict:
    """The local EOF with the defaults, and a hindsight scan of its shared alpha."""
    n_total = n_train + (1_000 if quick else N_TEST)
    screens = lf.atmosphere.simulate(profile, n_frames=n_total, seed=SEED, progress=False)
    train, test = screens[:n_train], screens[n_train:]
    mask = test.inner_mask(7.0)
    integrator = lf.Integrator(lag=2).fit(train)
    eof = lf.EOF(lag=2, n_history=3, local_radius=2)
    start = time.perf_counter()
    eof.fit(train)
    fit_s = time.perf_counter() - start
    result = lf.replay({"integrator": integrator, "eof": eof}, test, eval_mask=mask)
    sel = eof.selection_

    def evaluate(alpha: float) -> float:
        fixed = lf.EOF(
            lag=2, alpha=alpha, alpha_scale="relative", target=sel.target, local_radius=2
        )
        try:
            fixed.fit(train)
        except ValueError:
            return float("nan")
        return lf.replay({"eof": fixed}, test, eval_mask=mask, baseline=None)["eof"].mean_nm

    return _case_record(result, fit_s, sel, _scan(evaluate, sel.alpha, quick))


STUDY = {  # the reference study: (quasi-integrator nm, EOF nm, EOF / integrator)
    "single-7": (6.45, 1.75),
    "single-14": (12.84, 0.67),
    "maunakea": (36.84, 7.19),
}


def _scan_row(name: str, case: dict, quick: bool) -> BenchResult:
    return BenchResult(
        f"{name}: chosen alpha / hindsight best (test RMS)",
        case["excess"],
        "x",
        "<= 1.10",
        case["excess"] <= 1.10 if not quick else None,
        f"chosen {case['chosen_alpha']:.3g}, best of {case['scan_size']} scanned "
        f"{case['best_alpha']:.3g} (relative; decades, then quarter decades around the "
        f"best; {case['scan_failed']} not positive definite)",
    )


def _report_case(name: str, case: dict) -> None:
    # Each case takes minutes: print it as it ends, so that an interrupted run keeps it.
    print(
        f"eof prediction case {name}: {json.dumps(case, default=str)}", file=sys.stderr, flush=True
    )


def _local_rows(profile: str, n_local: int, target: float, quick: bool) -> list[BenchResult]:
    loc = _local_case(profile, n_local, quick)
    _report_case(f"{profile} local", loc)
    rows: list[BenchResult] = []
    rows.append(
        BenchResult(
            f"{profile}: local EOF (r=2) / integrator",
            loc["ratio"],
            "x",
            f"<= {target}x",
            loc["ratio"] <= target if not quick else None,
            f"EOF {loc['eof_nm']:.3g} +/- {loc['eof_std']:.2g} nm vs integrator "
            f"{loc['integrator_nm']:.3g} nm; {n_local} training frames, "
            f"{N_TEST} test, lag 2, inner 7 m, seed {SEED}; fit {loc['fit_s']:.1f} s; "
            f"{loc['selection']}",
        )
    )
    rows.append(_scan_row(f"{profile}: local EOF", loc, quick))
    return rows


def _prediction(quick: bool, *, local: bool = True) -> list[BenchResult]:
    results = []
    targets = {"single-14": 0.03, "single-7": 0.10, "maunakea": 0.10}
    n_local = 2_000 if quick else 20_000
    n_global = 4_000 if quick else 60_000
    for profile, target in targets.items():
        # The longest run first, so that the shorter request is served from its cache.
        glob = _global_case(profile, n_global, quick)
        _report_case(f"{profile} global", glob)
        integ, eof_study = STUDY[profile]
        if local:
            results += _local_rows(profile, n_local, target, quick)
        results.append(
            BenchResult(
                f"{profile}: global EOF / integrator",
                glob["ratio"],
                "x",
                f"study {eof_study / integ:.3f}x",
                None,
                f"EOF {glob['eof_nm']:.3g} +/- {glob['eof_std']:.2g} nm vs integrator "
                f"{glob['integrator_nm']:.3g} nm (study: {eof_study} vs {integ} nm); "
                f"{n_global} training frames; fit {glob['fit_s']:.1f} s; {glob['selection']}",
            )
        )
        results.append(_scan_row(f"{profile}: global EOF", glob, quick))
    results.append(_keck())
    return results


def _keck() -> BenchResult:
    values = np.load(KECK)
    data = lf.Modes(values, dt=1e-3, names=("tip", "tilt"), unit="arcsec")
    train, test = data.split(0.5)
    eof = lf.experiments.telemetry_predictors(progress=False)["eof"].fit(train)
    result = lf.replay({"integrator": lf.Integrator(lag=2).fit(train), "eof": eof}, test)
    gain = 1 - result["eof"].ratio
    return BenchResult(
        "Keck tip/tilt: EOF improvement over the integrator",
        100 * gain,
        "%",
        ">= 22.6 %",
        gain >= 0.226,
        f"OpenLoop_n0088 pseudo-open loop, first half train / second half test, lag 2, "
        f"the telemetry battle's EOF ({eof.selection_.summary()}); EOF "
        f"{result['eof'].mean_nm:.4g} vs integrator {result['integrator'].mean_nm:.4g} "
        "arcsec; 22.6 % was n_history 30 at a fixed alpha",
    )


# -- training-size study -----------------------------------------------------------------
def _training(quick: bool) -> list[BenchResult]:
    sizes = [500, 1_000, 2_000] if quick else [2_000, 5_000, 10_000, 20_000, 40_000, 60_000]
    n_test = 1_000 if quick else N_TEST
    screens = lf.atmosphere.simulate(
        "single-14", n_frames=max(sizes) + n_test, seed=SEED, progress=False
    )
    train, test = screens[: max(sizes)], screens[max(sizes) :]
    curve = lf.eof_training_curve(
        train,
        test,
        n_train=sizes,
        predictors={
            "global": lf.EOF(lag=2, n_history=3),
            "local r=2": lf.EOF(lag=2, n_history=3, local_radius=2),
        },
        eval_mask=test.inner_mask(7.0),
    )
    RESULTS.mkdir(exist_ok=True)
    stem = "eof_training_curve" + ("_quick" if quick else "")
    text = (
        "# EOF residual versus training frames\n\n"
        f"`simulate('single-14', seed={SEED})`, lag 2, n_history 3, alpha='auto' (chosen "
        "on the training set: the hold-out on its last fifth), inner 7 m, "
        f"{n_test} test frames after the training frames.\n\n{curve.table()}\n"
    )
    (RESULTS / f"{stem}.md").write_text(text)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ax = lf.plot_training_curve(curve)
    ax.set_title("EOF on single-14 (lag 2, inner 7 m)")
    ax.figure.tight_layout()
    ax.figure.savefig(RESULTS / f"{stem}.png", dpi=120)
    plt.close(ax.figure)
    ratios = curve.ratio()
    return [
        BenchResult(
            f"training curve: {name} / integrator at {n} frames",
            float(ratios[name][i]),
            "x",
            detail=f"{curve.rms_nm[name][i]:.3g} nm; table, plot: benchmarks/results/{stem}.*",
        )
        for name in curve.names
        for i, n in enumerate(curve.n_train)
    ]


PARTS = {
    "speed": _speed,
    "alternatives": _alternatives,
    "prediction": _prediction,
    # The global cases only (the local EOF's fit did not change with the edge rings).
    "prediction-global": partial(_prediction, local=False),
    "training": _training,
}


def collect(quick: bool, parts: list[str] | None = None) -> list[BenchResult]:
    """Run the chosen parts (default: all) and return their results."""
    results: list[BenchResult] = []
    for name in parts or list(PARTS):
        results += PARTS[name](quick)
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--part", nargs="*", choices=sorted(PARTS))
    parser.add_argument("--child", nargs=2, metavar=("KIND", "ARG"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        _child(*args.child)
        return 0
    from run import format_table, header

    results = collect(args.quick, args.part)
    print(header() + "\n" + format_table([("eof", r) for r in results]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
