"""The realistic battle: boiling, WFS noise and a wind change, static and adaptive side by side.

:func:`run_realistic` simulates each atmosphere boiling (:data:`lqgfourier.atmosphere.
PRESET_BOILING`) with every wind turning by ``turn_deg`` during the test frames, adds white
WFS noise to the measurements (never to the truth the residuals are scored against), fits
the static and adaptive predictors of :data:`REALISTIC_PREDICTORS` on the noisy training
frames and replays them, with :class:`~lqgfourier.Supervised` over the best adaptive one,
over the same test frames (the adaptive predictor that, fitted on all but the last
``n_select`` training frames, predicts those best). It keeps what the report shows: the
running ratio to the integrator versus time (:func:`running_ratio`), the per-mode
prediction bound of the truth before and after the change beside each predictor's modal
error, and the supervisor's switches.
"""

from __future__ import annotations

import inspect
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import atmosphere
from ..core.data import Screens
from ..core.interrupts import check_stop
from ..core.validation import check_int, check_positive
from ..evaluation.bounds import ModeBound, mode_prediction_bound
from ..evaluation.noise import add_wfs_noise
from ..evaluation.open_loop import ReplayResult, replay
from ..predictors import EOF, PFC, Integrator, Supervised
from ..predictors.base import Predictor
from ..predictors.supervised import SupervisorDecisions

__all__ = [
    "REALISTIC",
    "REALISTIC_PREDICTORS",
    "PredictorEntry",
    "RealisticOutcome",
    "RealisticResult",
    "RealisticSizes",
    "realistic_predictors",
    "run_realistic",
    "running_ratio",
]


@dataclass(frozen=True)
class RealisticSizes:
    """The realistic preset: grid, frames, noise and the wind change.

    Attributes
    ----------
    name : str
        Preset name.
    atmospheres : tuple of str
        Frozen-flow presets (``"single-7"``, ``"single-14"``, ``"maunakea"``) made to boil.
    n : int
        Screen side in pixels; the pixel is the study's 1/6 m, so the pupil is ``n / 6`` m.
    n_train : int
        Training frames (noisy), before the test frames.
    n_test : int
        Test frames.
    change_frame : int
        Test frame at which every layer's wind turns.
    turn_deg : float
        Turn of every wind, degrees (a jump).
    noise_nm : float
        White WFS noise per pupil pixel and frame, nm RMS.
    window : int
        Frames of the running ratio and of the worst-window check (issue 13: 500).
    nperseg : int
        Welch segment of the per-mode bounds of the two halves of the test frames.
    n_select : int
        Last training frames on which the adaptive predictors, fitted on the frames
        before them, are compared to choose the one the supervisor watches.
    note : str
        What the preset is, quoted in the report.
    """

    name: str = "realistic"
    atmospheres: tuple[str, ...] = ("single-14", "maunakea")
    n: int = 32
    n_train: int = 6_000
    n_test: int = 8_000
    change_frame: int = 3_000
    turn_deg: float = 150.0
    noise_nm: float = 5.0
    window: int = 500
    nperseg: int = 512
    n_select: int = 1000
    note: str = ""

    @property
    def diameter_m(self) -> float:
        """Pupil (and screen) side, metres: ``n`` pixels of 1/6 m."""
        return self.n / 6.0

    @property
    def eval_diameter_m(self) -> float:
        """Diameter of the scored circle: 7/8 of the pupil, as the study's inner 7 m of 8."""
        return self.diameter_m * 7.0 / 8.0


REALISTIC = RealisticSizes(
    note=(
        "every layer boils (eddy turnover, 1 m/s turbulent velocity), "
        "white WFS noise of 5 nm per pixel on every measurement (training and test), and "
        "every wind turns by 150 degrees 1.5 s into the 4 s of test frames; 32 x 32 "
        "pixels of the study's 1/6 m (a 5.3 m pupil, scored over its inner 7/8) and "
        "6000 training frames, so that the run takes minutes on two cores"
    )
)


"""The default realistic preset (``lqgfourier battle --preset realistic``)."""


@dataclass(frozen=True)
class PredictorEntry:
    """One predictor of the realistic battle.

    Attributes
    ----------
    label : str
        Report name.
    factory : type
        Predictor class, called as ``factory(lag=lag, **options)``.
    options : dict
        Keyword arguments.
    adaptive : bool
        True for an adaptive predictor (a candidate for the supervisor).
    """

    label: str
    factory: type
    options: dict[str, Any] = field(default_factory=dict)
    adaptive: bool = False

    def available(self) -> bool:
        """Whether the class takes every option (``EOF(adapt=...)`` may not exist yet)."""
        return set(self.options) <= set(inspect.signature(self.factory).parameters)


_LOCAL = {"n_history": 3, "local_radius": 2}
REALISTIC_PREDICTORS: tuple[PredictorEntry, ...] = (
    PredictorEntry("integrator", Integrator),
    PredictorEntry("pfc", PFC, {"noise_var": "auto"}),
    PredictorEntry("pfc-adaptive", PFC, {"noise_var": "auto", "adapt": True}, adaptive=True),
    PredictorEntry("eof-local", EOF, dict(_LOCAL)),
    PredictorEntry("eof-local-adaptive", EOF, {**_LOCAL, "adapt": True}, adaptive=True),
)


"""The predictors, static beside adaptive; entries whose class lacks an option are left
out (and named in the result's notes)."""


def realistic_predictors(
    *,
    lag: int = 2,
    progress: bool = False,
    entries: Sequence[PredictorEntry] = REALISTIC_PREDICTORS,
) -> tuple[dict[str, Predictor], tuple[str, ...], tuple[str, ...]]:
    """The realistic battle's unfitted predictors.

    Parameters
    ----------
    lag : int, optional
        Frames of lag of every predictor.
    progress : bool, optional
        Progress bars of PFC's fit.
    entries : sequence of PredictorEntry, optional
        The predictors (default :data:`REALISTIC_PREDICTORS`).

    Returns
    -------
    predictors : dict of str to Predictor
        By label, the available entries.
    adaptive : tuple of str
        Labels of the adaptive ones.
    missing : tuple of str
        Labels of the entries whose class does not take their options.

    Examples
    --------
    >>> from lqgfourier.experiments import realistic_predictors
    >>> predictors, adaptive, _ = realistic_predictors()
    >>> list(predictors)[:3], "pfc-adaptive" in adaptive
    (['integrator', 'pfc', 'pfc-adaptive'], True)
    """
    out: dict[str, Predictor] = {}
    adaptive, missing = [], []
    for entry in entries:
        if not entry.available():
            missing.append(entry.label)
            continue
        options = dict(entry.options)
        if progress and "progress" in inspect.signature(entry.factory).parameters:
            options["progress"] = True
        out[entry.label] = entry.factory(lag=lag, **options)
        if entry.adaptive:
            adaptive.append(entry.label)
    return out, tuple(adaptive), tuple(missing)


def running_ratio(rms: np.ndarray, baseline: np.ndarray, window: int) -> np.ndarray:
    """Mean residual RMS over the baseline's, over the ``window`` frames ending at each frame.

    Parameters
    ----------
    rms, baseline : ndarray, shape (n_frames,)
        Per-frame residual RMS of a predictor and of the baseline (NaN in warm-up).
    window : int
        Frames per window.

    Returns
    -------
    ndarray, shape (n_frames,)
        NaN until ``window`` frames where both are finite have been seen.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.experiments import running_ratio
    >>> r = running_ratio(np.full(6, 1.0), np.full(6, 2.0), 3)
    >>> r.round(2).tolist()
    [nan, nan, 0.5, 0.5, 0.5, 0.5]
    """
    window = check_int(window, "window", minimum=1)
    rms = np.asarray(rms, dtype=float)
    baseline = np.asarray(baseline, dtype=float)
    out = np.full(rms.shape, np.nan)
    valid = np.isfinite(rms) & np.isfinite(baseline)
    if not valid.any():
        return out
    start = int(np.argmax(valid))
    num = np.concatenate([[0.0], np.cumsum(np.where(valid, rms, 0.0)[start:])])
    den = np.concatenate([[0.0], np.cumsum(np.where(valid, baseline, 0.0)[start:])])
    if num.size <= window:
        return out
    out[start + window - 1 :] = (num[window:] - num[:-window]) / (den[window:] - den[:-window])
    return out


@dataclass(frozen=True, eq=False)
class RealisticOutcome:
    """Everything the realistic battle keeps of one atmosphere.

    Attributes
    ----------
    name : str
        Atmosphere preset (made to boil).
    layers : tuple of BoilingLayer
        The true layers with their schedules.
    result : ReplayResult
        Per-frame residual RMS of every predictor (and ``"supervised"``) against the truth.
    predictors : dict of str to Predictor
        The fitted predictors.
    supervised_of : str or None
        The adaptive predictor the supervisor watched.
    decisions : SupervisorDecisions or None
        Its decisions over the test frames.
    ratios : dict of str to ndarray
        :func:`running_ratio` of each predictor to the integrator.
    bounds : dict of str to ModeBound
        Per-mode bound of the truth, ``"before"`` and ``"after"`` the change.
    modal_rms : dict of str to dict of str to float
        Per segment (``"before"``, ``"after"``), each predictor's residual RMS over the
        pupil pixels, piston included (as the bound measures it), nm.
    fit_seconds, replay_seconds : dict of str to float
        CPU seconds of each fit and replay.
    errors : dict of str to str
        Predictors that failed to fit or replay.
    """

    name: str
    layers: tuple[Any, ...]
    result: ReplayResult
    predictors: dict[str, Predictor]
    supervised_of: str | None
    decisions: SupervisorDecisions | None
    ratios: dict[str, np.ndarray]
    bounds: dict[str, ModeBound]
    modal_rms: dict[str, dict[str, float]]
    fit_seconds: dict[str, float]
    replay_seconds: dict[str, float]
    errors: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class RealisticResult:
    """The outcome of :func:`run_realistic`.

    Attributes
    ----------
    sizes : RealisticSizes
        The preset.
    outcomes : dict of str to RealisticOutcome
        One per atmosphere.
    lag : int
        Frames of lag.
    seed : int
        Seed of the simulations and the noise.
    missing : tuple of str
        Predictors of the list left out (their class lacks an option).
    seconds : float
        Total wall time.
    cpu_seconds : float
        Total CPU time of the process.
    """

    sizes: RealisticSizes
    outcomes: dict[str, RealisticOutcome]
    lag: int
    seed: int
    missing: tuple[str, ...]
    seconds: float
    cpu_seconds: float

    def rows(self) -> list[dict[str, Any]]:
        """One row per (atmosphere, predictor): ratios before, after, worst window, bound."""
        sizes = self.sizes
        out = []
        for name, o in self.outcomes.items():
            rms = o.result.rms_nm
            base = rms.get("integrator")
            t0 = sizes.change_frame
            after = slice(t0 + round(2.0 / o.result.dt), None)
            for label, series in rms.items():
                ratio = o.ratios.get(label)
                worst = None
                if ratio is not None and np.isfinite(ratio).any():
                    worst = float(np.nanmax(ratio))
                out.append(
                    {
                        "atmosphere": name,
                        "predictor": label,
                        "wfe_mean_nm": float(np.nanmean(series)),
                        "ratio_before": _mean_ratio(series, base, slice(0, t0)),
                        "ratio_after_2s": _mean_ratio(series, base, after),
                        "worst_window": worst,
                        "modal_before_nm": o.modal_rms["before"].get(label),
                        "modal_after_nm": o.modal_rms["after"].get(label),
                        "floor_before_nm": o.bounds["before"].rms_nm,
                        "floor_after_nm": o.bounds["after"].rms_nm,
                        "fit_cpu_s": o.fit_seconds.get(label),
                        "replay_cpu_s": o.replay_seconds.get(label),
                    }
                )
        return out

    def table(self) -> str:
        """The rows as a Markdown table."""

        def f(value: float | None, spec: str = ".3f") -> str:
            return "" if value is None or not math.isfinite(value) else format(value, spec)

        lines = [
            "| atmosphere | predictor | WFE (nm) | ratio before | ratio from 2 s after | "
            f"worst {self.sizes.window}-frame window | modal RMS / floor before | "
            "modal RMS / floor after |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in self.rows():
            before = f"{f(r['modal_before_nm'], '.2f')} / {f(r['floor_before_nm'], '.2f')}"
            after = f"{f(r['modal_after_nm'], '.2f')} / {f(r['floor_after_nm'], '.2f')}"
            lines.append(
                f"| {r['atmosphere']} | {r['predictor']} | {f(r['wfe_mean_nm'], '.2f')} | "
                f"{f(r['ratio_before'])} | {f(r['ratio_after_2s'])} | "
                f"{f(r['worst_window'])} | {before} | {after} |"
            )
        return "\n".join(lines)


def _mean_ratio(series: np.ndarray, base: np.ndarray | None, frames: slice) -> float | None:
    """Mean RMS over the baseline's mean RMS over ``frames`` (None without both)."""
    if base is None:
        return None
    num, den = series[frames], base[frames]
    keep = np.isfinite(num) & np.isfinite(den)
    if not keep.any() or np.sum(den[keep]) <= 0:
        return None
    return float(np.sum(num[keep]) / np.sum(den[keep]))


def _layers(stem: str, sizes: RealisticSizes, *, seed: int, dt: float, n_train: int) -> tuple:
    layers = atmosphere.boiling_profile(f"{stem}-boiling", seed=seed)
    change_s = (n_train + sizes.change_frame) * dt
    turn = atmosphere.Schedule(wind=(atmosphere.WindChange(change_s, turn_deg=sizes.turn_deg),))
    return atmosphere.with_schedule(layers, turn)


def _modal_rms(residual: np.ndarray, pupil: np.ndarray, frames: slice) -> float:
    values = np.asarray(residual[frames][:, pupil], dtype=float)
    keep = np.all(np.isfinite(values), axis=1)
    return math.sqrt(float(np.mean(values[keep] ** 2))) if keep.any() else math.nan


def _best_adaptive(
    fresh: dict[str, Predictor], adaptive: Sequence[str], train: Screens, frames: int
) -> str | None:
    """The adaptive predictor that, fitted on all but the last ``frames`` training
    frames, predicts those best (its fitted copy is then supervised)."""
    candidates = [label for label in adaptive if label in fresh]
    if len(candidates) <= 1:
        return candidates[0] if candidates else None
    head, tail = train.split(train.n_frames - frames)
    scores = {}
    for label in candidates:
        try:
            predictor = fresh[label].fit(head)
        except (ValueError, np.linalg.LinAlgError):
            continue
        result = replay({label: predictor}, tail, baseline=None)
        scores[label] = float(np.nanmean(result.rms_nm[label]))
    return min(scores, key=scores.__getitem__) if scores else None


def _run_one(
    stem: str,
    sizes: RealisticSizes,
    *,
    lag: int,
    seed: int,
    predictors: Callable[[], tuple[dict[str, Predictor], tuple[str, ...], tuple[str, ...]]],
    log: Callable[[str], None],
) -> RealisticOutcome:
    dt = 5e-4
    layers = _layers(stem, sizes, seed=seed, dt=dt, n_train=sizes.n_train)
    total = sizes.n_train + sizes.n_test
    log(f"[{stem}] simulating {total} boiling frames, {sizes.n} x {sizes.n} px")
    truth = atmosphere.simulate_boiling(
        layers, n_frames=total, seed=seed, n=sizes.n, diameter=sizes.diameter_m, dt=dt
    )
    measured = add_wfs_noise(truth, noise_nm=sizes.noise_nm, seed=seed + 1)
    train, test = measured.split(sizes.n_train)
    truth_test = truth[sizes.n_train :]
    unfitted, adaptive, _ = predictors()
    fitted: dict[str, Predictor] = {}
    fit_s: dict[str, float] = {}
    errors: dict[str, str] = {}
    for label, predictor in unfitted.items():
        check_stop()
        log(f"[{stem}] fitting {label} on {train.n_frames} noisy frames")
        clock = time.process_time()
        try:
            fitted[label] = predictor.fit(train)
        except (ValueError, np.linalg.LinAlgError) as error:
            errors[label] = f"fit failed: {error}"
            continue
        fit_s[label] = time.process_time() - clock
    assert isinstance(train, Screens)  # split keeps the kind of the data
    fresh = {label: p for label, p in predictors()[0].items() if label in fitted}
    chosen = _best_adaptive(fresh, adaptive, train, sizes.n_select)
    if chosen is not None:
        fitted["supervised"] = Supervised(fitted[chosen], lag=lag, refit=False).fit(train)
    mask = truth_test.inner_mask(sizes.eval_diameter_m)
    results: dict[str, ReplayResult] = {}
    replay_s: dict[str, float] = {}
    for label, predictor in fitted.items():
        check_stop()
        log(f"[{stem}] replaying {label} on {test.n_frames} frames")
        clock = time.process_time()
        results[label] = replay(
            {label: predictor},
            truth_test,
            measurements=test,
            eval_mask=mask,
            keep_residuals=True,
            baseline=None,
        )
        replay_s[label] = time.process_time() - clock
    rms = {label: r.rms_nm[label] for label, r in results.items()}
    merged = ReplayResult(
        rms_nm=rms,
        baseline="integrator" if "integrator" in rms else None,
        dt=test.dt,
        info={
            "eval_pixels": int(mask.sum()),
            "predictors": {label: repr(p) for label, p in fitted.items()},
        },
    )
    t0 = sizes.change_frame
    segments = {"before": slice(0, t0), "after": slice(t0, None)}
    bounds = {
        key: mode_prediction_bound(truth_test[seg], lag, nperseg=sizes.nperseg)
        for key, seg in segments.items()
    }
    modal = {
        key: {
            label: _modal_rms(r.residuals[label], truth_test.pupil, seg)
            for label, r in results.items()
            if r.residuals
        }
        for key, seg in segments.items()
    }
    base = rms.get("integrator")
    ratios = {}
    if base is not None:
        ratios = {label: running_ratio(v, base, sizes.window) for label, v in rms.items()}
    supervised = fitted.get("supervised")
    return RealisticOutcome(
        name=stem,
        layers=tuple(layers),
        result=merged,
        predictors=fitted,
        supervised_of=chosen,
        decisions=supervised.decisions_ if isinstance(supervised, Supervised) else None,
        ratios=ratios,
        bounds=bounds,
        modal_rms=modal,
        fit_seconds=fit_s,
        replay_seconds=replay_s,
        errors=errors,
    )


def run_realistic(
    *,
    sizes: RealisticSizes = REALISTIC,
    atmospheres: Sequence[str] | None = None,
    lag: int = 2,
    seed: int = 0,
    entries: Sequence[PredictorEntry] = REALISTIC_PREDICTORS,
    progress: bool = False,
    log: Callable[[str], None] | None = None,
) -> RealisticResult:
    """Run the realistic battle: boiling, WFS noise, a wind change; static beside adaptive.

    Parameters
    ----------
    sizes : RealisticSizes, optional
        Grid, frames, noise and change (default :data:`REALISTIC`).
    atmospheres : sequence of str, optional
        Presets made to boil (default ``sizes.atmospheres``).
    lag : int, optional
        Frames of lag.
    seed : int, optional
        Seed of the simulations (and Maunakea's wind directions); the noise takes
        ``seed + 1``.
    entries : sequence of PredictorEntry, optional
        The predictors (default :data:`REALISTIC_PREDICTORS`).
    progress : bool, optional
        Progress bars of the fits.
    log : callable, optional
        Receives one line per step (default: print to stderr).

    Returns
    -------
    RealisticResult

    Raises
    ------
    ValueError
        For an unknown atmosphere, a change frame outside the test frames, or bad sizes.
    """
    lag = check_int(lag, "lag", minimum=1)
    names = tuple(sizes.atmospheres if atmospheres is None else atmospheres)
    for name in names:
        atmosphere.boiling_profile(f"{name}-boiling", seed=0)  # validates before long work
    check_int(sizes.n, "sizes.n", minimum=8)
    check_int(sizes.n_train, "sizes.n_train", minimum=1)
    if not 0 < sizes.n_select < sizes.n_train:
        raise ValueError(
            f"sizes.n_select={sizes.n_select} must be in (0, n_train={sizes.n_train}): "
            "the adaptive predictors are compared on the last n_select training frames"
        )
    check_positive(sizes.noise_nm, "sizes.noise_nm", allow_zero=True)
    if not sizes.nperseg <= sizes.change_frame <= sizes.n_test - sizes.nperseg:
        raise ValueError(
            f"sizes.change_frame={sizes.change_frame} must leave at least nperseg="
            f"{sizes.nperseg} test frames on each side of the change (n_test={sizes.n_test})"
        )
    if log is None:

        def log(message: str) -> None:
            print(message, file=sys.stderr, flush=True)

    def factories() -> tuple[dict[str, Predictor], tuple[str, ...], tuple[str, ...]]:
        return realistic_predictors(lag=lag, progress=progress, entries=entries)

    missing = factories()[2]
    clock, cpu = time.perf_counter(), time.process_time()
    outcomes = {
        name: _run_one(name, sizes, lag=lag, seed=seed, predictors=factories, log=log)
        for name in names
    }
    return RealisticResult(
        sizes=sizes,
        outcomes=outcomes,
        lag=lag,
        seed=seed,
        missing=missing,
        seconds=time.perf_counter() - clock,
        cpu_seconds=time.process_time() - cpu,
    )
