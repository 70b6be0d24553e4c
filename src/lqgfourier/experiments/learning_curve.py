"""The EOF's replayed error as a function of its number of training frames."""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core.data import DataSet, Screens
from ..core.validation import check_int
from ..evaluation.open_loop import replay
from ..predictors.base import BasePredictor
from ..predictors.eof import EOF
from ..predictors.integrator import Integrator

__all__ = ["TrainingCurve", "eof_training_curve"]


@dataclass(frozen=True, eq=False)
class TrainingCurve:
    """Residual of EOF configurations versus the number of training frames.

    Attributes
    ----------
    n_train : tuple of int
        Training frames of each point (the first ``n`` frames of the training set).
    rms_nm : dict of str to ndarray, shape (len(n_train),)
        Mean residual RMS over the scored test frames (the data's unit, nm for screens);
        NaN where the fit failed (see ``errors``).
    baseline_nm : dict of str to ndarray, shape (len(n_train),)
        The quasi-integrator's mean RMS over the same frames as each point.
    fit_time_s : dict of str to ndarray, shape (len(n_train),)
        Wall time of each fit, seconds.
    unit : str
        Unit of the RMS columns.
    errors : dict of str to str
        ``"name@n"`` -> the error message of a fit that failed.
    info : dict
        Provenance: predictor parameters, lag, mask size.
    """

    n_train: tuple[int, ...]
    rms_nm: dict[str, np.ndarray]
    baseline_nm: dict[str, np.ndarray]
    fit_time_s: dict[str, np.ndarray]
    unit: str = "nm"
    errors: dict[str, str] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def names(self) -> list[str]:
        """Configuration names."""
        return list(self.rms_nm)

    def ratio(self) -> dict[str, np.ndarray]:
        """``rms / quasi-integrator rms`` per configuration and training size."""
        return {name: self.rms_nm[name] / self.baseline_nm[name] for name in self.rms_nm}

    def table(self, *, digits: int = 3) -> str:
        """Markdown table: one row per training size, RMS and ratio per configuration.

        Parameters
        ----------
        digits : int, optional
            Significant digits of the RMS values and ratios.

        Returns
        -------
        str
        """
        header = ["training frames"]
        for name in self.names:
            header += [f"{name} ({self.unit})", f"{name} / integrator", f"{name} fit (s)"]
        header.append(f"integrator ({self.unit})")
        lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        ratios = self.ratio()
        for i, n in enumerate(self.n_train):
            cells = [str(n)]
            for name in self.names:
                rms = self.rms_nm[name][i]
                cells += [
                    "failed" if math.isnan(rms) else f"{rms:.{digits}g}",
                    "" if math.isnan(rms) else f"{ratios[name][i]:.{digits}g}",
                    f"{self.fit_time_s[name][i]:.2f}",
                ]
            base = np.nanmean([self.baseline_nm[name][i] for name in self.names])
            cells.append(f"{base:.{digits}g}")
            lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.table()


def eof_training_curve(
    train: DataSet,
    test: DataSet,
    *,
    n_train: Sequence[int],
    predictors: Mapping[str, EOF] | None = None,
    lag: int = 2,
    eval_mask: np.ndarray | None = None,
) -> TrainingCurve:
    """Fit each EOF configuration on growing training sets and replay it on ``test``.

    Parameters
    ----------
    train : Screens or Modes
        Training data; point ``i`` uses its first ``n_train[i]`` frames.
    test : Screens or Modes
        Test data (the same for every point).
    n_train : sequence of int
        Training sizes, frames.
    predictors : mapping of str to EOF, optional
        Unfitted configurations (copied before fitting). Default: ``"global"``
        (``EOF(lag=lag)``) and, for Screens, ``"local"`` (``EOF(lag=lag,
        local_radius=2)``).
    lag : int, optional
        Lag of the default configurations and of the quasi-integrator (default 2).
    eval_mask : ndarray of bool, optional
        Scored pixels for Screens (default: the pupil; the study: ``inner_mask(7.0)``).

    Returns
    -------
    TrainingCurve

    Raises
    ------
    ValueError
        If ``n_train`` or ``predictors`` is empty, or asks for more frames than ``train``
        has.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> rng = np.random.default_rng(0)
    >>> x = np.zeros((3000, 1))
    >>> for t in range(2, 3000):
    ...     x[t] = 1.8 * x[t - 1] - 0.9 * x[t - 2] + rng.normal()
    >>> data = lf.Modes(x, dt=1e-3)
    >>> curve = lf.eof_training_curve(data[:2000], data[2000:], n_train=[100, 1000])
    >>> curve.n_train, bool(curve.ratio()["global"][-1] < 1)
    ((100, 1000), True)
    """
    sizes = tuple(check_int(n, "n_train", minimum=1) for n in n_train)
    if not sizes:
        raise ValueError("n_train is empty; pass at least one training size")
    if max(sizes) > train.n_frames:
        raise ValueError(
            f"n_train asks for {max(sizes)} frames but train has {train.n_frames}; "
            "pass a longer training set or smaller sizes"
        )
    if predictors is None:
        predictors = {"global": EOF(lag=lag)}
        if isinstance(train, Screens):
            predictors = {**predictors, "local": EOF(lag=lag, local_radius=2)}
    if not predictors:
        raise ValueError("predictors is empty; pass at least one EOF configuration")
    integrator = Integrator(lag=lag).fit(train[: sizes[0]])
    rms = {name: np.full(len(sizes), np.nan) for name in predictors}
    base = {name: np.full(len(sizes), np.nan) for name in predictors}
    times = {name: np.full(len(sizes), np.nan) for name in predictors}
    errors: dict[str, str] = {}
    for name, template in predictors.items():
        for i, n in enumerate(sizes):
            predictor: BasePredictor = copy.deepcopy(template)
            start = time.perf_counter()
            try:
                predictor.fit(train[:n])
            except ValueError as error:
                errors[f"{name}@{n}"] = str(error)
                continue
            finally:
                times[name][i] = time.perf_counter() - start
            result = replay(
                {name: predictor, "integrator": integrator},
                test,
                eval_mask=eval_mask,
                baseline="integrator",
            )
            rms[name][i] = result[name].mean_nm
            base[name][i] = result["integrator"].mean_nm
    info = {
        "predictors": {name: repr(p) for name, p in predictors.items()},
        "lag": lag,
        "test_frames": test.n_frames,
    }
    if isinstance(test, Screens):
        mask = test.pupil if eval_mask is None else np.asarray(eval_mask, dtype=bool)
        info["eval_pixels"] = int(mask.sum())
    unit = "nm" if isinstance(test, Screens) else getattr(test, "unit", "nm")
    return TrainingCurve(sizes, rms, base, times, unit=unit, errors=errors, info=info)
