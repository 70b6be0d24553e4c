"""Causal replay: run predictors over a test set and score their residuals.

:func:`replay` asks each predictor for its causal prediction of every test frame,
forms the residual ``truth - prediction`` and reduces it to a per-frame RMS inside an
evaluation mask (piston removed, tip/tilt optionally). :class:`ReplayResult` keeps those
series, summarises them over frames (the reference study's "mean +/- std"), converts to
Strehl by Marechal's formula and renders a Markdown table, CSV or JSON.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..core.data import DataSet, Modes, Screens
from ..core.metrics import modal_rms, residual_rms, strehl
from ..core.validation import check_mask, check_positive
from ..io.atomic import atomic_write_text
from ..predictors.base import BasePredictor, Predictor

__all__ = ["ReplayResult", "ReplaySummary", "replay", "score"]


@dataclass(frozen=True)
class ReplaySummary:
    """One predictor's residual summarised over the scored frames.

    Attributes
    ----------
    name : str
        Predictor name.
    mean_nm, std_nm : float
        Mean and standard deviation (``ddof=0``) over frames of the per-frame RMS, in
        the data's unit (nm for screens).
    strehl : float or None
        Marechal Strehl ``exp(-(2 pi mean / wavelength)**2)``; None for non-nm units.
    ratio : float or None
        ``mean / mean of the baseline``; None without a baseline.
    n_scored : int
        Frames that entered the mean.
    n_warmup : int
        Frames where this predictor had no estimate yet (NaN).
    note : str
        Why the row is not an ordinary score ("" if it is): no valid frame (the test set
        is shorter than the warm-up; mean and std are NaN), infinite residuals (diverged),
        frames without an estimate after the warm-up, or no frame in common with the rest.
    """

    name: str
    mean_nm: float
    std_nm: float
    strehl: float | None
    ratio: float | None
    n_scored: int
    n_warmup: int
    note: str = ""


@dataclass(frozen=True, eq=False)
class ReplayResult:
    """Per-frame residual RMS of several predictors on one test set.

    Attributes
    ----------
    rms_nm : dict of str to ndarray, shape (n_frames,)
        Residual RMS per frame (nm for screens, the data's unit for modes), NaN in
        warm-up, ``inf`` where a closed loop had diverged
        (:func:`~lqgfourier.replay_closed_loop`); ``inf`` frames are scored, so a
        diverged predictor's mean is ``inf``.
    residuals : dict of str to ndarray, or None
        Residual arrays shaped like the test data, kept with ``keep_residuals=True``.
    baseline : str or None
        Name of the predictor ratios refer to.
    wavelength_nm : float
        Wavelength of the Strehl column.
    unit : str
        Unit of ``rms_nm``.
    dt : float
        Frame time of the test set, seconds.
    common_frames : bool
        If True, every summary is taken over the frames where *all* predictors have an
        estimate, so their means compare like with like.
    info : dict
        Free-form provenance (mask size, tip/tilt removal, predictor parameters).
    columns : dict of str to dict of str to float or str
        Extra table columns, ``columns[header][predictor] = value`` (e.g. the gap to a
        prediction bound, :func:`~lqgfourier.bound_columns`); a predictor without a
        value shows an empty cell. Add them with :meth:`with_columns`.
    """

    rms_nm: dict[str, np.ndarray]
    residuals: dict[str, np.ndarray] | None = None
    baseline: str | None = None
    wavelength_nm: float = 500.0
    unit: str = "nm"
    dt: float = 1.0
    common_frames: bool = True
    info: dict[str, Any] = field(default_factory=dict)
    columns: dict[str, dict[str, float | str]] = field(default_factory=dict)

    @property
    def names(self) -> list[str]:
        """Predictor names, in the order given to :func:`replay`."""
        return list(self.rms_nm)

    def scored_frames(self) -> np.ndarray:
        """Boolean mask of the frames that enter the summaries, shape (n_frames,).

        With :attr:`common_frames`, the frames where every predictor that has an estimate
        at all has one: a predictor without any valid frame is reported as such
        (:attr:`ReplaySummary.note`) instead of leaving no frame to the others.
        """
        valid = [~np.isnan(r) for r in self.rms_nm.values()]
        if self.common_frames:
            scoreable = [v for v in valid if v.any()]
            if not scoreable:
                return np.zeros_like(valid[0])
            return np.logical_and.reduce(scoreable)
        return np.logical_or.reduce(valid)

    def summary(self) -> list[ReplaySummary]:
        """One :class:`ReplaySummary` per predictor; :attr:`ReplaySummary.note` says why
        a row is NaN, infinite or scored on other frames than the rest."""
        scored = self.scored_frames()
        means: dict[str, float] = {}
        rows = []
        for name, rms in self.rms_nm.items():
            valid = ~np.isnan(rms)
            use, notes = scored & valid, []
            if not valid.any():
                notes.append(
                    f"no valid frame: no estimate in the {scored.size} test frames (the test "
                    "set is shorter than the warm-up: lag, history or window)"
                )
            elif not use.any():
                use = valid
                notes.append(f"scored on its own {int(valid.sum())} frames: none in common")
            elif gaps := int((~valid[int(np.argmax(valid)) :]).sum()):
                notes.append(f"no estimate at {gaps} frames after its warm-up")
            if (infinite := np.isinf(rms) & use).any():
                notes.append(
                    f"infinite residual at {int(infinite.sum())} frames from frame "
                    f"{int(np.argmax(infinite))} (diverged or overflowed)"
                )
            means[name], std = _mean_std(rms[use])
            rows.append((name, means[name], std, int(use.sum()), int((~valid).sum()), notes))
        base = means.get(self.baseline) if self.baseline is not None else None
        usable_base = base is not None and math.isfinite(base) and base > 0
        out = []
        for name, mean, std, n_scored, n_warmup, notes in rows:
            ratio = mean / base if usable_base and not math.isnan(mean) else None  # type: ignore[operator]
            s = None
            if self.unit == "nm" and not math.isnan(mean):
                s = float(strehl(mean, self.wavelength_nm))
            out.append(
                ReplaySummary(name, mean, std, s, ratio, n_scored, n_warmup, "; ".join(notes))
            )
        return out

    def __getitem__(self, name: str) -> ReplaySummary:
        for row in self.summary():
            if row.name == name:
                return row
        raise KeyError(f"no predictor named {name!r}; have {self.names}")

    def table(self, *, digits: int = 3) -> str:
        """The summary as a Markdown table.

        Parameters
        ----------
        digits : int, optional
            Significant digits of the RMS values.

        Returns
        -------
        str
        """
        unit = self.unit
        summary = self.summary()
        with_notes = any(row.note for row in summary)
        header = [
            "predictor",
            f"WFE mean ({unit})",
            f"std ({unit})",
            f"Strehl @ {self.wavelength_nm:g} nm",
            f"ratio to {self.baseline}" if self.baseline else "ratio",
            "frames scored",
            "warm-up frames",
            *self.columns,
            *(["note"] if with_notes else []),
        ]
        lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for row in summary:
            cells = [
                row.name,
                _cell(row.mean_nm, digits),
                _cell(row.std_nm, digits),
                "n/a" if row.strehl is None else f"{100 * row.strehl:.2f} %",
                "n/a" if row.ratio is None else f"{row.ratio:.3f}",
                str(row.n_scored),
                str(row.n_warmup),
                *(_cell(values.get(row.name), digits) for values in self.columns.values()),
                *([row.note] if with_notes else []),
            ]
            lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.table()

    def with_columns(self, columns: Mapping[str, Mapping[str, float | str]]) -> ReplayResult:
        """A copy with extra table columns added.

        Parameters
        ----------
        columns : mapping of str to mapping of str to float or str
            ``columns[header][predictor] = value``; a header already present is replaced.

        Returns
        -------
        ReplayResult

        Raises
        ------
        ValueError
            If a column names a predictor that is not in the result.
        """
        merged = {header: dict(values) for header, values in self.columns.items()}
        for header, values in columns.items():
            unknown = set(values) - set(self.rms_nm)
            if unknown:
                raise ValueError(
                    f"column {header!r} names predictors {sorted(unknown)} that are not in "
                    f"the result {self.names}"
                )
            merged[str(header)] = dict(values)
        return dataclasses.replace(self, columns=merged)

    def to_csv(self, path: str | Path) -> Path:
        """Write the summary as CSV, one row per predictor.

        Parameters
        ----------
        path : str or path-like
            Destination file, replaced atomically if it exists (a failed write leaves
            the old file whole).

        Returns
        -------
        pathlib.Path
            ``path``.
        """
        path = Path(path)
        fields = list(ReplaySummary.__dataclass_fields__)
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow([*fields, "unit", "baseline", "wavelength_nm", *self.columns])
        for row in self.summary():
            values = ["" if getattr(row, f) is None else getattr(row, f) for f in fields]
            extra = [c.get(row.name, "") for c in self.columns.values()]
            writer.writerow([*values, self.unit, self.baseline or "", self.wavelength_nm, *extra])
        return atomic_write_text(path, buffer.getvalue())

    def to_dict(self) -> dict[str, Any]:
        """Summary and per-frame series as plain JSON-ready Python objects (NaN -> None)."""

        def clean(values: np.ndarray) -> list[float | None]:
            return [float(v) if np.isfinite(v) else None for v in values]

        return {
            "unit": self.unit,
            "baseline": self.baseline,
            "wavelength_nm": self.wavelength_nm,
            "dt": self.dt,
            "common_frames": self.common_frames,
            "summary": [
                {
                    k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                    for k, v in row.__dict__.items()
                }
                for row in self.summary()
            ],
            "rms_nm": {name: clean(rms) for name, rms in self.rms_nm.items()},
            "info": self.info,
            "columns": {
                header: {
                    k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                    for k, v in values.items()
                }
                for header, values in self.columns.items()
            },
        }

    def to_json(self, path: str | Path) -> Path:
        """Write :meth:`to_dict` as JSON.

        Parameters
        ----------
        path : str or path-like
            Destination file, replaced atomically if it exists (a failed write leaves
            the old file whole).

        Returns
        -------
        pathlib.Path
            ``path``.
        """
        return atomic_write_text(Path(path), json.dumps(self.to_dict(), indent=2, default=str))


def _mean_std(values: np.ndarray) -> tuple[float, float]:
    """Mean and standard deviation (ddof=0) of per-frame RMS values, without overflow."""
    if values.size == 0:
        return math.nan, math.nan
    if not np.all(np.isfinite(values)):
        return float(np.mean(values)), math.inf  # a diverged loop: inf frames are scored
    # Squares of RMS values above ~1e154 overflow float64: scale those by the largest first.
    peak = float(np.max(values))
    if peak <= 1e150:
        return float(np.mean(values)), float(np.std(values))
    unit = values / peak
    return float(np.mean(unit)) * peak, float(np.std(unit)) * peak


def _cell(value: float | str | None, digits: int) -> str:
    if value is None or isinstance(value, str):
        return value or ""
    return "n/a" if math.isnan(value) else f"{value:.{digits}g}"


class _LazyPredictions(Mapping[str, np.ndarray]):
    def __init__(self, predictors: Mapping[str, Predictor], test: DataSet) -> None:
        self._predictors = predictors
        self._test = test

    def __getitem__(self, name: str) -> np.ndarray:
        return self._predictors[name].predict(self._test)

    def __iter__(self) -> Iterator[str]:
        return iter(self._predictors)

    def __len__(self) -> int:
        return len(self._predictors)


# A real data set's prediction may carry an imaginary part of this relative size (rounding
# of an FFT-based predictor); a larger one is a bug that would vanish from the RMS.
_IMAGINARY_TOLERANCE = 1e-9


def _checked_prediction(name: object, prediction: Any, truth: np.ndarray) -> np.ndarray:
    """``prediction`` as a numeric array of the truth's shape, real for real data."""
    if not isinstance(name, str):
        raise ValueError(f"predictor names must be strings, got {name!r}")
    prediction = np.asarray(prediction)
    if prediction.dtype == bool or not np.issubdtype(prediction.dtype, np.number):
        raise ValueError(
            f"prediction {name!r} must be a numeric array, got dtype {prediction.dtype}"
        )
    if prediction.shape != truth.shape:
        raise ValueError(
            f"prediction {name!r} has shape {prediction.shape}, expected {truth.shape} (test data)"
        )
    if np.iscomplexobj(prediction) and not np.iscomplexobj(truth):
        with np.errstate(invalid="ignore"):
            imaginary = float(np.nanmax(np.abs(prediction.imag), initial=0.0))
            real = float(np.nanmax(np.abs(prediction.real), initial=0.0))
        if not imaginary <= _IMAGINARY_TOLERANCE * max(real, np.finfo(float).tiny):
            raise ValueError(
                f"prediction {name!r} is complex (imaginary parts up to {imaginary:.3g}) but "
                "the test data are real: the predictor must return real values"
            )
        prediction = prediction.real
    return prediction


def score(
    truth: DataSet,
    predictions: Mapping[str, np.ndarray],
    *,
    eval_mask: np.ndarray | None = None,
    remove_tiptilt: bool = False,
    baseline: str | None = None,
    wavelength_nm: float = 500.0,
    keep_residuals: bool = False,
    common_frames: bool = True,
    info: Mapping[str, Any] | None = None,
) -> ReplayResult:
    """Score given predictions against the truth (the second half of :func:`replay`).

    Parameters
    ----------
    truth : Screens or Modes
        The test data the residuals are taken against.
    predictions : mapping of str to ndarray
        Predictions by name, each shaped like ``truth.array`` (NaN where there is no
        estimate).
    eval_mask, remove_tiptilt, wavelength_nm, keep_residuals, common_frames
        As in :func:`replay`.
    baseline : str or None, optional
        Name the ``ratio`` column refers to (no ``"auto"`` here).
    info : mapping, optional
        Provenance merged into :attr:`ReplayResult.info`.

    Returns
    -------
    ReplayResult

    Raises
    ------
    ValueError
        For no predictions, an unknown ``baseline``, a prediction of the wrong shape or
        not numeric, a complex prediction of real data, or an ``eval_mask`` that does not
        fit (or is given for Modes).

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> truth = lf.Modes(np.ones((3, 2)), dt=1e-3)
    >>> res = lf.score(truth, {"zero": np.zeros((3, 2))})
    >>> res.rms_nm["zero"].tolist()
    [1.0, 1.0, 1.0]
    """
    wavelength_nm = check_positive(wavelength_nm, "wavelength_nm")
    if not isinstance(truth, Screens | Modes):
        raise ValueError(
            f"the test data must be lf.Screens or lf.Modes, got {type(truth).__name__}"
        )
    if not isinstance(predictions, Mapping):
        raise ValueError(f"predictions must map names to arrays, got {type(predictions).__name__}")
    if not predictions:
        raise ValueError("predictors is empty; pass at least one named predictor")
    if baseline is not None and baseline not in predictions:
        raise ValueError(f"baseline={baseline!r} is not among the predictors {list(predictions)}")
    mask = None
    if isinstance(truth, Screens):
        mask = (
            truth.pupil
            if eval_mask is None
            else check_mask(
                eval_mask, "eval_mask", truth.frame_shape, hint="e.g. test.inner_mask(7.0)"
            )
        )
    elif eval_mask is not None:
        raise ValueError("eval_mask applies to Screens only; Modes are scored over all modes")

    rms: dict[str, np.ndarray] = {}
    kept: dict[str, np.ndarray] = {}
    truth_array = np.asarray(truth.array)
    for name, prediction in predictions.items():
        prediction = _checked_prediction(name, prediction, truth_array)
        # float64 (complex128) whatever the inputs: float32 differences overflow above
        # 3.4e38; an overflow beyond float64 gives inf, reported by the summary's note.
        wide = np.complex128 if np.iscomplexobj(truth_array) else np.float64
        with np.errstate(over="ignore", invalid="ignore"):
            residual = np.subtract(truth_array, prediction, dtype=wide)
        if mask is not None:
            rms[name] = residual_rms(residual, mask, remove_tiptilt=remove_tiptilt)
        else:
            rms[name] = modal_rms(residual)
        if keep_residuals:
            kept[name] = residual
    details: dict[str, Any] = {"remove_tiptilt": remove_tiptilt}
    if mask is not None:
        details["eval_pixels"] = int(mask.sum())
    details.update(info or {})
    return ReplayResult(
        rms_nm=rms,
        residuals=kept if keep_residuals else None,
        baseline=baseline,
        wavelength_nm=wavelength_nm,
        unit="nm" if isinstance(truth, Screens) else getattr(truth, "unit", "nm"),
        dt=truth.dt,
        common_frames=common_frames,
        info=details,
    )


def replay(
    predictors: Mapping[str, Predictor] | Predictor,
    test: DataSet,
    *,
    eval_mask: np.ndarray | None = None,
    remove_tiptilt: bool = False,
    baseline: str | None = "auto",
    wavelength_nm: float = 500.0,
    keep_residuals: bool = False,
    common_frames: bool = True,
    measurements: DataSet | None = None,
) -> ReplayResult:
    """Replay fitted predictors causally over a test set and score the residuals.

    Parameters
    ----------
    predictors : mapping of str to Predictor, or one Predictor
        Fitted predictors by name (a single predictor is named after its class).
    test : Screens or Modes
        Test data (the truth); each predictor's ``predict(test)`` gives the estimates.
    eval_mask : ndarray of bool, shape (n, n), optional
        Pixels scored for Screens (default: the pupil). The reference study scores the
        inner 7 m: ``test.inner_mask(7.0)``.
    remove_tiptilt : bool, optional
        Remove the tip/tilt plane over the mask as well as piston.
    baseline : str or None, optional
        Predictor the ``ratio`` column refers to. ``"auto"`` (default) picks
        ``"integrator"`` if present, else the first predictor.
    wavelength_nm : float, optional
        Wavelength of the Strehl column (default 500 nm, the study's).
    keep_residuals : bool, optional
        Keep the residual arrays in :attr:`ReplayResult.residuals`.
    common_frames : bool, optional
        Summarise every predictor over the frames where all have an estimate (default).
    measurements : Screens or Modes, optional
        What the predictors see, when it differs from the truth: e.g. ``test`` plus
        wavefront-sensor noise. Predictions come from ``predict(measurements)`` and are
        scored against ``test``. Must match ``test`` in shape and ``dt``.

    Returns
    -------
    ReplayResult
        ``info["decisions"][name]`` has the switches of a :class:`~lqgfourier.Supervised`
        and the handovers of an adaptive PFC (their ``replay_info()``).

    Raises
    ------
    ValueError
        For a value of ``predictors`` without a ``predict`` method, ``measurements`` that
        do not match ``test``, or as :func:`score`.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> rng = np.random.default_rng(0)
    >>> data = lf.Modes(np.cumsum(rng.normal(size=(2000, 2)), axis=0), dt=1e-3)
    >>> train, test = data.split(1000)
    >>> res = lf.replay({"integrator": lf.Integrator(lag=2).fit(train)}, test)
    >>> res.rms_nm["integrator"].shape, int(res["integrator"].n_warmup)
    ((1000,), 2)
    """
    if not isinstance(test, Screens | Modes):
        raise ValueError(
            f"test must be lf.Screens or lf.Modes, got {type(test).__name__}; wrap arrays "
            "with lf.Screens(phase, dt=..., diameter=...) or lf.Modes(values, dt=...)"
        )
    if not isinstance(predictors, Mapping):
        predictors = {type(predictors).__name__.lower(): predictors}
    for name, p in predictors.items():
        if not isinstance(name, str):
            raise ValueError(f"predictor names must be strings, got {name!r}")
        if not callable(getattr(p, "predict", None)):
            raise ValueError(
                f"predictors[{name!r}] is {type(p).__name__} {p!r}, not a predictor (it has "
                "no predict method); pass fitted predictors, e.g. "
                "{'integrator': lf.Integrator(lag=2).fit(train)}"
            )
    if baseline == "auto":
        baseline = "integrator" if "integrator" in predictors else next(iter(predictors), None)
    if measurements is None:
        measurements = test
    elif type(measurements) is not type(test) or measurements.array.shape != test.array.shape:
        raise ValueError(
            "measurements must be the same kind and shape as test (the truth plus noise), "
            f"got {type(measurements).__name__} {measurements.array.shape} for "
            f"{type(test).__name__} {test.array.shape}"
        )
    elif measurements.dt != test.dt:
        raise ValueError(f"measurements have dt={measurements.dt:g} s but test has {test.dt:g} s")
    # Predictions are made one at a time as score() reaches them, so that only one
    # full-size prediction array is alive at once.
    predictions = _LazyPredictions(predictors, measurements)
    info = {"predictors": {name: repr(p) for name, p in predictors.items()}}
    result = score(
        test,
        predictions,
        eval_mask=eval_mask,
        remove_tiptilt=remove_tiptilt,
        baseline=baseline,
        wavelength_nm=wavelength_nm,
        keep_residuals=keep_residuals,
        common_frames=common_frames,
        info=info,
    )
    # Supervisors and adaptive predictors report what they decided while predicting
    # (switches, handovers): info["decisions"][name].
    decisions = {n: p.replay_info() for n, p in predictors.items() if isinstance(p, BasePredictor)}
    if any(decisions.values()):
        result.info["decisions"] = {name: d for name, d in decisions.items() if d}
    return result
