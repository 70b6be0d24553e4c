"""A sweep's metric as curves over a swept parameter, one per predictor."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .spec import METRICS
from .sweep import SweepResult, _predictor_names, read_sweep_csv

__all__ = ["SweepCurve", "sweep_curves"]


@dataclass(frozen=True)
class SweepCurve:
    """One line of a sweep plot: a metric of one predictor versus a swept parameter.

    Attributes
    ----------
    label : str
        Legend text: the predictor, and the ``by`` value if any.
    predictor : str
        Predictor name.
    x : ndarray, shape (m,)
        Distinct values of the swept parameter (numbers, or text for e.g. profiles).
    mean, std : ndarray, shape (m,)
        Mean and standard deviation (``ddof=0``) of the metric over the ok runs at each
        ``x`` (e.g. over seeds); ``std`` is 0 for a single run.
    n : ndarray of int, shape (m,)
        Runs averaged at each ``x``.
    """

    label: str
    predictor: str
    x: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    n: np.ndarray


def _rows_of(
    source: SweepResult | str | os.PathLike[str] | Sequence[Mapping[str, Any]],
) -> list[Mapping[str, Any]]:
    if isinstance(source, SweepResult):
        return list(source.rows)
    if isinstance(source, str | os.PathLike):
        return list(read_sweep_csv(source))
    return list(source)


def _sort_key(value: Any) -> tuple[int, Any]:
    return (0, value) if isinstance(value, int | float) else (1, str(value))


def sweep_curves(
    source: SweepResult | str | os.PathLike[str] | Sequence[Mapping[str, Any]],
    *,
    x: str,
    metric: str = "wfe_mean_nm",
    predictors: Sequence[str] | None = None,
    by: str | None = None,
) -> tuple[SweepCurve, ...]:
    """Curves of ``metric`` versus ``x``, one per predictor (and ``by`` value).

    Parameters
    ----------
    source : SweepResult, path of a sweep CSV, or rows
        The sweep's rows; only ``status = "ok"`` rows count.
    x : str
        Column on the x axis (a swept key such as ``"noise_nm"`` or ``"eof.alpha"``).
    metric : str, optional
        One of :data:`lqgfourier.experiments.METRICS` (default ``"wfe_mean_nm"``).
    predictors : sequence of str, optional
        Predictors to include (default: all in the rows).
    by : str, optional
        A column whose values split each predictor's curve (e.g. ``"atmosphere"``); a
        hyperparameter ``"NAME.OPTION"`` splits only predictor ``NAME``'s curve. Runs that
        differ in other columns (e.g. ``seed``) are averaged.

    Returns
    -------
    tuple of SweepCurve

    Raises
    ------
    ValueError
        For an unknown ``metric``, an ``x`` that is not a column, or predictors not in the
        sweep.

    Examples
    --------
    >>> from lqgfourier.experiments import sweep_curves
    >>> rows = [{"status": "ok", "predictors": "integrator", "noise_nm": s, "seed": k,
    ...          "integrator.wfe_mean_nm": 10.0 + s + k} for s in (0.0, 2.0) for k in (0, 1)]
    >>> (curve,) = sweep_curves(rows, x="noise_nm")
    >>> curve.x.tolist(), curve.mean.tolist(), curve.std.tolist()
    ([0.0, 2.0], [10.5, 12.5], [0.5, 0.5])
    """
    if metric not in METRICS:
        raise ValueError(f"metric must be one of {', '.join(METRICS)}, got {metric!r}")
    rows = [row for row in _rows_of(source) if row.get("status") == "ok"]
    if rows and not any(x in row for row in rows):
        raise ValueError(f"x={x!r} is not a column of the sweep; sweep it or choose another")
    names = _predictor_names(rows)
    if predictors is not None:
        unknown = [p for p in predictors if p not in names]
        if unknown:
            raise ValueError(f"predictors {unknown} are not in the sweep ({', '.join(names)})")
        names = list(predictors)
    curves = []
    for name in names:
        splits = by is not None and (("." not in by) or by.startswith(f"{name}."))
        groups: dict[Any, dict[Any, list[float]]] = {}
        for row in rows:
            value = row.get(f"{name}.{metric}")
            if not isinstance(value, int | float) or row.get(x) is None:
                continue
            label = row.get(by) if splits and by is not None else None
            groups.setdefault(label, {}).setdefault(row[x], []).append(float(value))
        for label, by_x in sorted(groups.items(), key=lambda item: _sort_key(item[0])):
            xs = sorted(by_x, key=_sort_key)
            values = [np.asarray(by_x[v]) for v in xs]
            curves.append(
                SweepCurve(
                    label=name if label is None else f"{name} ({by}={label})",
                    predictor=name,
                    x=np.asarray(xs),
                    mean=np.asarray([v.mean() for v in values]),
                    std=np.asarray([v.std() for v in values]),
                    n=np.asarray([v.size for v in values]),
                )
            )
    return tuple(curves)


_METRIC_LABELS = {
    "wfe_mean_nm": "residual WFE, mean over frames (nm)",
    "wfe_std_nm": "residual WFE, std over frames (nm)",
    "strehl": "Marechal Strehl",
    "ratio": "WFE / quasi-integrator WFE",
    "fit_s": "fit time (s)",
    "replay_s": "replay time (s)",
}
