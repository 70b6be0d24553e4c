"""The realistic targets of issue 13: the noisy optimum, the supervisor, Keck's bound.

Targets:

- **Boiling with WFS noise** (periodic full-square screens, ``simulate_boiling`` with
  ``pad_factor=1``, white noise on every pixel): the exact per-mode optimum is the lag-2
  error of the steady-state Kalman filter of the generator's own AR(1) model and the true
  noise (``lf.evaluation.exact_optimum``). PFC (``noise_var="auto"``, no edge handling on
  the periodic square) within 1.05x of it, and the local EOF (radius 2, ``alpha="auto"``;
  ``eof-local``: history 3, the default of ``lf.EOF``; ``eof-local-auto``:
  ``n_history="auto"``, the history chosen by the criterion) within 1.05x of it, at the
  noise levels of the noise study (``examples/sweeps/noise_study.toml``: 1, 2, 5, 10,
  20 nm per pixel) and at the issue's 30 nm. single-14 boiling, 48 x 48 pixels over 8 m,
  6000 training and 2000 test frames (the noise study's), seed 1; residual RMS over the
  full square, piston removed, as the root mean square over the test frames.
- **Supervisor**: over every window of 500 frames of the realistic battle
  (``lqgfourier battle --preset realistic``: single-14 and Maunakea boiling, 5 nm of
  noise, a 150-degree wind turn), the supervised predictor is <= 1.10x the integrator.
- **Keck tip/tilt** (night n0088, lag 2, trained on the first half, scored on the
  second): the best predictor within 3 % of the Kolmogorov-Szego bound
  (``lf.mode_prediction_bound`` of the test half) on both axes; each adaptive predictor
  no worse than its static version.

Parts: ``--part optimum``, ``--part optimum-pfc`` (PFC alone, also scored from test frame
``STEADY_FROM``: the optimum is the steady state and the filters start from a zero
state), ``--part optimum-shared`` (``eof-local-shared``: radius 3, ``n_history="auto"``,
``local_shared=True``: one filter per kind of pixel; the radius chosen on validation seed
2, ``docs/_scripts/measure_shared_eof.py``),
``--part realistic``, ``--part keck`` (default all but ``optimum-pfc`` and
``optimum-shared``).
``python benchmarks/bench_realistic.py --json benchmarks/results/realistic.json`` writes
the measurements.
"""

from __future__ import annotations

import inspect
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from _harness import BenchResult

import lqgfourier as lf
from lqgfourier.experiments.telemetry_battle import TELEMETRY_HISTORIES

LAG, SEED = 2, 1
NOISE_LEVELS = (1.0, 2.0, 5.0, 10.0, 20.0, 30.0)
# The optimum is the steady state; PFC's Kalman filters start from a zero state and take
# tens to hundreds of frames to converge at high noise, so the steady-state score starts
# this many frames into the test set (the EOF, without state, is steady after its history).
STEADY_FROM = 500
OPTIMUM_NAMES = ("pfc", "eof-local", "eof-local-auto")


def _eof_adaptive_exists() -> bool:
    return "adapt" in inspect.signature(lf.EOF).parameters


def _optimum_case(
    noise_nm: float, *, n: int, n_train: int, n_test: int, names: tuple[str, ...] = OPTIMUM_NAMES
) -> dict[str, Any]:
    model, truth = lf.evaluation.optimum_screens(
        "single-14-boiling", n=n, n_frames=n_train + n_test, seed=SEED
    )
    optimum = lf.evaluation.exact_optimum(model, noise_nm=noise_nm, lag=LAG)
    square = np.ones((n, n), dtype=bool)
    measured = lf.add_wfs_noise(truth, noise_nm=noise_nm, seed=SEED + 1)
    train, _ = measured.split(n_train)
    _, test = truth.split(n_train)
    _, test_measured = measured.split(n_train)
    every: dict[str, lf.BasePredictor] = {
        "integrator": lf.Integrator(lag=LAG),
        "pfc": lf.PFC(lag=LAG, noise_var="auto", edge="masked", pad_factor=1),
        "eof-local": lf.EOF(lag=LAG, n_history=3, local_radius=2),
        "eof-local-auto": lf.EOF(lag=LAG, n_history="auto", local_radius=2),
        "eof-local-shared": lf.EOF(lag=LAG, n_history="auto", local_radius=3, local_shared=True),
    }
    predictors = {k: p for k, p in every.items() if k == "integrator" or k in names}
    cpu = {}
    for name, p in predictors.items():
        clock = time.process_time()
        p.fit(train)
        cpu[name] = time.process_time() - clock
    result = lf.replay(predictors, test, eval_mask=square, measurements=test_measured)
    out: dict[str, Any] = {
        "noise_nm": noise_nm,
        "optimum_nm": optimum.rms_nm,
        "integrator_model_nm": optimum.integrator_rms_nm,
        "fit_cpu_s": cpu,
    }
    for name, rms in result.rms_nm.items():
        value = float(np.sqrt(np.nanmean(rms**2)))
        steady = float(np.sqrt(np.nanmean(rms[STEADY_FROM:] ** 2)))
        out[name] = {
            "rms_nm": value,
            "over_optimum": value / optimum.rms_nm,
            "steady_rms_nm": steady,
            "steady_over_optimum": steady / optimum.rms_nm,
        }
    for name, model_eof in predictors.items():
        if isinstance(model_eof, lf.EOF):
            out[name]["alpha_median_nm2"] = float(np.median(np.atleast_1d(model_eof.alpha_)))
            out[name]["target"] = model_eof.target_
            out[name]["n_history"] = model_eof.n_history_
            scores = {} if model_eof.selection_ is None else model_eof.selection_.history_scores
            out[name]["history_scores"] = {str(k): v for k, v in scores.items()}
    return out


def _realistic(*, quick: bool) -> dict[str, Any]:
    from lqgfourier.experiments import REALISTIC, RealisticSizes, run_realistic

    sizes = (
        RealisticSizes(n=16, n_train=2000, n_test=4000, change_frame=1500, note="quick")
        if quick
        else REALISTIC
    )
    result = run_realistic(sizes=sizes, seed=0, log=lambda message: None)
    out: dict[str, Any] = {
        "seconds": result.seconds,
        "cpu_seconds": result.cpu_seconds,
        "missing": list(result.missing),
        "rows": result.rows(),
        "supervised_of": {k: o.supervised_of for k, o in result.outcomes.items()},
        "switches": {
            k: (o.decisions.summary() if o.decisions is not None else None)
            for k, o in result.outcomes.items()
        },
    }
    return out


def _keck() -> dict[str, Any]:
    data = lf.telemetry.load_keck()
    train, test = data.split(0.5)
    bound = lf.mode_prediction_bound(test, LAG)
    plain = lf.mode_prediction_bound(test, LAG, debias=False, differences=0)
    predictors: dict[str, lf.BasePredictor] = {
        "integrator": lf.Integrator(lag=LAG),
        "pfc": lf.PFC(lag=LAG, noise_var="auto"),
        "pfc-adaptive": lf.PFC(lag=LAG, noise_var="auto", adapt=True),
        "eof-30": lf.EOF(lag=LAG, n_history=30),
        "eof": lf.EOF(lag=LAG, n_history=TELEMETRY_HISTORIES),
    }
    if _eof_adaptive_exists():
        predictors["eof-30-adaptive"] = lf.EOF(lag=LAG, n_history=30, adapt=True)
    errors, cpu = {}, {}
    for name, p in predictors.items():
        clock = time.process_time()
        p.fit(train)
        errors[name] = test.values - p.predict(test)
        cpu[name] = time.process_time() - clock
    scored = np.all([np.all(np.isfinite(e), axis=1) for e in errors.values()], axis=0)
    base = np.mean(errors["integrator"][scored] ** 2, axis=0)
    out: dict[str, Any] = {
        "axes": list(test.names),
        "scored_frames": int(scored.sum()),
        "bound_over_integrator": np.sqrt(bound.error / base).tolist(),
        "plain_bound_over_integrator": np.sqrt(plain.error / base).tolist(),
        "fit_predict_cpu_s": cpu,
    }
    for name, e in errors.items():
        ms = np.mean(e[scored] ** 2, axis=0)
        out[name] = {
            "over_integrator": np.sqrt(ms / base).tolist(),
            "over_bound": np.sqrt(ms / bound.error).tolist(),
        }
    return out


def measure(quick: bool, parts: tuple[str, ...] = ("optimum", "realistic", "keck")) -> dict:
    """Every measurement of the chosen parts, as plain values."""
    n, n_train, n_test = (24, 3000, 1000) if quick else (48, 6000, 2000)
    out: dict[str, Any] = {"quick": quick, "eof_adaptive": _eof_adaptive_exists()}
    levels = NOISE_LEVELS[2::2] if quick else NOISE_LEVELS
    if "optimum" in parts:
        out["optimum"] = [
            _optimum_case(level, n=n, n_train=n_train, n_test=n_test) for level in levels
        ]
        out["optimum_sizes"] = [n, n_train, n_test]
        # The fit's CPU time depends on it (batched small solves, see the EOF guide).
        out["optimum_openblas_threads"] = os.environ.get("OPENBLAS_NUM_THREADS")
    if "optimum-pfc" in parts:  # PFC alone, scored in the steady state too
        out["optimum_pfc"] = [
            _optimum_case(level, n=n, n_train=n_train, n_test=n_test, names=("pfc",))
            for level in (NOISE_LEVELS[2::2] if quick else NOISE_LEVELS)
        ]
    if "optimum-shared" in parts:  # the local EOF with one filter per kind of pixel
        out["optimum_shared"] = [
            _optimum_case(level, n=n, n_train=n_train, n_test=n_test, names=("eof-local-shared",))
            for level in levels
        ]
        out["optimum_sizes"] = [n, n_train, n_test]
    if "realistic" in parts:
        out["realistic"] = _realistic(quick=quick)
    if "keck" in parts:
        out["keck"] = _keck()
    return out


def collect(quick: bool, measured: dict[str, Any] | None = None) -> list[BenchResult]:
    m = measure(quick) if measured is None else measured
    results = []
    steady_pfc = {case["noise_nm"]: case for case in m.get("optimum_pfc", [])}
    for case in m.get("optimum", []) + m.get("optimum_shared", []):
        level = case["noise_nm"]
        for name in (*OPTIMUM_NAMES, "eof-local-shared"):
            if name not in case:
                continue
            ratio = case[name]["over_optimum"]
            note = "all test frames"
            if name == "pfc" and level in steady_pfc:
                ratio = steady_pfc[level]["pfc"]["steady_over_optimum"]
                note = (
                    f"from test frame {STEADY_FROM} (all frames "
                    f"{steady_pfc[level]['pfc']['over_optimum']:.3f}x: the filters start "
                    "from a zero state)"
                )
            results.append(
                BenchResult(
                    f"{name} over the exact optimum, boiling single-14, {level:g} nm noise",
                    ratio,
                    "x",
                    "<= 1.05",
                    ratio <= 1.05,
                    f"{note}; {case[name]['rms_nm']:.2f} nm (all frames) against the optimum "
                    f"{case['optimum_nm']:.2f} nm (integrator {case['integrator']['rms_nm']:.2f}"
                    f" nm, model {case['integrator_model_nm']:.2f}); sizes "
                    f"{m['optimum_sizes']}; fit {case['fit_cpu_s'][name]:.1f} s CPU"
                    + (
                        f"; history {case[name]['n_history']} (criterion "
                        + ", ".join(
                            f"{k}: {v:.4g}" for k, v in case[name]["history_scores"].items()
                        )
                        + f"), alpha {case[name]['alpha_median_nm2']:.3g} nm^2 (median), "
                        f"{case[name]['target']} target"
                        if name.startswith("eof")
                        else ""
                    ),
                )
            )
    real = m.get("realistic")
    if real:
        for row in real["rows"]:
            if row["predictor"] != "supervised":
                continue
            worst = row["worst_window"]
            results.append(
                BenchResult(
                    f"supervised ({real['supervised_of'][row['atmosphere']]}): worst "
                    f"500-frame window over the integrator, realistic {row['atmosphere']}",
                    worst,
                    "x",
                    "<= 1.10",
                    worst <= 1.10,
                    f"ratio before the change {row['ratio_before']:.3f}, from 2 s after "
                    f"{row['ratio_after_2s']:.3f}; switches "
                    f"{real['switches'][row['atmosphere']]['switch_frames']}; run "
                    f"{real['seconds'] / 60:.1f} min wall, {real['cpu_seconds'] / 60:.1f} min CPU",
                )
            )
    keck = m.get("keck")
    if keck:
        static = [k for k in keck if k in ("pfc", "eof", "eof-30")]
        best = [min(keck[k]["over_bound"][i] for k in static) for i in range(2)]
        for i, axis in enumerate(keck["axes"]):
            results.append(
                BenchResult(
                    f"Keck n0088 {axis}: best predictor over the Kolmogorov-Szego bound",
                    best[i],
                    "x",
                    "<= 1.03",
                    best[i] <= 1.03,
                    "bound "
                    f"{keck['bound_over_integrator'][i]:.3f}x the integrator (without the "
                    "Welch debias and prewhitening "
                    f"{keck['plain_bound_over_integrator'][i]:.3f}x); "
                    + ", ".join(
                        f"{k} {keck[k]['over_integrator'][i]:.3f}x"
                        for k in keck
                        if isinstance(keck[k], dict) and "over_integrator" in keck[k]
                    ),
                )
            )
        for adaptive, stat in (("pfc-adaptive", "pfc"), ("eof-30-adaptive", "eof-30")):
            if adaptive not in keck:
                continue
            worst = max(
                a / s
                for a, s in zip(
                    keck[adaptive]["over_integrator"], keck[stat]["over_integrator"], strict=True
                )
            )
            results.append(
                BenchResult(
                    f"Keck n0088: {adaptive} over {stat} (worse axis)",
                    worst,
                    "x",
                    "<= 1.0",
                    worst <= 1.0 + 1e-9,
                    f"tip/tilt {keck[adaptive]['over_integrator']} against "
                    f"{keck[stat]['over_integrator']} (ratios to the integrator)",
                )
            )
    return results


if __name__ == "__main__":
    quick = "--quick" in sys.argv
    parts = tuple(sys.argv[i + 1] for i, arg in enumerate(sys.argv) if arg == "--part") or (
        "optimum",
        "realistic",
        "keck",
    )
    measured: dict[str, Any] = {}
    for part in parts:  # each part is saved as soon as it is measured
        measured.update(measure(quick, (part,)))
        if "--json" in sys.argv:
            path = Path(sys.argv[sys.argv.index("--json") + 1])
            previous = json.loads(path.read_text()) if path.exists() else {}
            path.write_text(json.dumps({**previous, **measured}, indent=1) + "\n")
    for r in collect(quick, measured):
        print(r)
