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
import json
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..core.data import DataSet, Screens
from ..core.metrics import modal_rms, residual_rms, strehl
from ..core.validation import check_mask, check_positive
from ..predictors.base import Predictor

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
    """

    name: str
    mean_nm: float
    std_nm: float
    strehl: float | None
    ratio: float | None
    n_scored: int
    n_warmup: int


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
        """Boolean mask of the frames that enter the summaries, shape (n_frames,)."""
        valid = [~np.isnan(r) for r in self.rms_nm.values()]
        if self.common_frames:
            return np.logical_and.reduce(valid)
        return np.logical_or.reduce(valid)

    def summary(self) -> list[ReplaySummary]:
        """One :class:`ReplaySummary` per predictor."""
        scored = self.scored_frames()
        means: dict[str, float] = {}
        rows = []
        for name, rms in self.rms_nm.items():
            use = scored & ~np.isnan(rms)
            mean = float(np.mean(rms[use])) if use.any() else math.nan
            with np.errstate(invalid="ignore"):  # inf - inf in the std of a diverged loop
                std = float(np.std(rms[use])) if use.any() else math.nan
            if math.isinf(mean):
                std = math.inf
            means[name] = mean
            rows.append((name, mean, std, int(use.sum()), int(np.isnan(rms).sum())))
        base = means.get(self.baseline) if self.baseline is not None else None
        out = []
        for name, mean, std, n_scored, n_warmup in rows:
            ratio = mean / base if base else None
            s = float(strehl(mean, self.wavelength_nm)) if self.unit == "nm" else None
            out.append(ReplaySummary(name, mean, std, s, ratio, n_scored, n_warmup))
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
        header = [
            "predictor",
            f"WFE mean ({unit})",
            f"std ({unit})",
            f"Strehl @ {self.wavelength_nm:g} nm",
            f"ratio to {self.baseline}" if self.baseline else "ratio",
            "frames scored",
            "warm-up frames",
            *self.columns,
        ]
        lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for row in self.summary():
            cells = [
                row.name,
                f"{row.mean_nm:.{digits}g}",
                f"{row.std_nm:.{digits}g}",
                "n/a" if row.strehl is None else f"{100 * row.strehl:.2f} %",
                "n/a" if row.ratio is None else f"{row.ratio:.3f}",
                str(row.n_scored),
                str(row.n_warmup),
                *(_cell(values.get(row.name), digits) for values in self.columns.values()),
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
            Destination file (replaced if it exists).

        Returns
        -------
        pathlib.Path
            ``path``.
        """
        path = Path(path)
        fields = list(ReplaySummary.__dataclass_fields__)
        with path.open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow([*fields, "unit", "baseline", "wavelength_nm", *self.columns])
            for row in self.summary():
                values = ["" if getattr(row, f) is None else getattr(row, f) for f in fields]
                extra = [c.get(row.name, "") for c in self.columns.values()]
                writer.writerow(
                    [*values, self.unit, self.baseline or "", self.wavelength_nm, *extra]
                )
        return path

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
            Destination file (replaced if it exists).

        Returns
        -------
        pathlib.Path
            ``path``.
        """
        path = Path(path)
        path.write_text(json.dumps(self.to_dict(), indent=2, default=str))
        return path


def _cell(value: float | str | None, digits: int) -> str:
    if value is None:
        return ""
    if isinstance(value, str):
        return value
    return f"{value:.{digits}g}"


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
        For no predictions, an unknown ``baseline``, a prediction of the wrong shape, or
        an ``eval_mask`` that does not fit (or is given for Modes).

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
        prediction = np.asarray(prediction)
        if prediction.shape != truth_array.shape:
            raise ValueError(
                f"prediction {name!r} has shape {prediction.shape}, expected "
                f"{truth_array.shape} (the test data)"
            )
        residual = truth_array - prediction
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

    Raises
    ------
    ValueError
        For ``measurements`` that do not match ``test``, or as :func:`score`.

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
    if not isinstance(predictors, Mapping):
        predictors = {type(predictors).__name__.lower(): predictors}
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
    return score(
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
