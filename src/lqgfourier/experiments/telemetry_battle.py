"""The comparison on the Keck tip/tilt telemetry."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..core.validation import check_int
from ..evaluation.open_loop import ReplayResult, replay
from ..predictors import EOF, PFC, Integrator, LeakyIntegrator
from ..predictors.base import Predictor

__all__ = [
    "STUDY_TELEMETRY",
    "TELEMETRY_HISTORIES",
    "TelemetryOutcome",
    "run_telemetry_battle",
    "telemetry_predictors",
]


STUDY_TELEMETRY: dict[str, tuple[float, float]] = {
    "on-sky": (112.35, 17.27),
    "pfc": (44.96, 18.56),
    "eof": (58.43, 8.02),
}


"""The study's Keck II row (nm at 1633 nm, from wavefront telemetry). Our shipped data are
tip/tilt in arcsec, so only the ratios compare."""


TELEMETRY_HISTORIES = (5, 10, 20, 40, 80)


"""The EOF's candidate history lengths on telemetry (frames), a doubling grid."""


def telemetry_predictors(*, lag: int = 2, progress: bool = True) -> dict[str, Predictor]:
    """The telemetry battle's unfitted predictors, by report name.

    On tip/tilt the disturbance is a few vibration peaks on a slow drift: PFC fits them
    with its noise variance estimated from the PSD floor (telemetry is noisy), and the EOF
    chooses its history length among 5, 10, 20, 40 and 80 frames (up to a few vibration
    periods at 1 kHz), its ``alpha`` and its target form on the last fifth of the
    training frames (:class:`~lqgfourier.EOF`'s defaults).

    Parameters
    ----------
    lag : int, optional
        Frames of lag of every predictor (the study: 2).
    progress : bool, optional
        Progress bars in PFC's fit.

    Returns
    -------
    dict of str to Predictor

    Examples
    --------
    >>> from lqgfourier.experiments import telemetry_predictors
    >>> list(telemetry_predictors(progress=False))
    ['integrator', 'leaky', 'pfc', 'eof']
    """
    return {
        "integrator": Integrator(lag=lag),
        "leaky": LeakyIntegrator(gain=0.5, lag=lag),
        "pfc": PFC(lag=lag, noise_var="auto", progress=progress),
        "eof": EOF(lag=lag, n_history=TELEMETRY_HISTORIES),
    }


@dataclass(frozen=True, eq=False)
class TelemetryOutcome:
    """The telemetry comparison of :func:`run_telemetry_battle`.

    Attributes
    ----------
    name : str
        Label of the data set.
    result : ReplayResult
        Per-frame residual RMS of each predictor on the test part, plus ``"on-sky"``
        (the residual the real loop left, when given), in the data's unit.
    predictors : dict of str to Predictor
        The fitted predictors.
    train, test : Modes
        The two parts of the pseudo-open-loop data.
    fit_seconds : dict of str to float
        Fit wall times.
    errors : dict of str to str
        Predictors that failed, with the error.
    """

    name: str
    result: ReplayResult
    predictors: dict[str, Predictor]
    train: Any
    test: Any
    fit_seconds: dict[str, float]
    errors: dict[str, str] = field(default_factory=dict)


def run_telemetry_battle(
    data: Any,
    *,
    on_sky: Any = None,
    name: str = "telemetry",
    train_fraction: float = 0.5,
    lag: int = 2,
    predictors: Callable[[], Mapping[str, Predictor]] | None = None,
    progress: bool = True,
    log: Callable[[str], None] | None = None,
) -> TelemetryOutcome:
    """Fit predictors on the first part of modal telemetry and replay them on the rest.

    Parameters
    ----------
    data : Modes
        Pseudo-open-loop telemetry (e.g. :func:`lqgfourier.telemetry.load_keck`).
    on_sky : Modes, optional
        The residual the real loop left, frame-aligned with ``data`` (for the Keck files,
        ``Centroid[1:]``); shown as the ``"on-sky"`` row.
    name : str, optional
        Label for the report.
    train_fraction : float, optional
        Fraction of the frames used for training (the first ones).
    lag : int, optional
        Frames of lag (the study: 2).
    predictors : callable, optional
        Returns fresh unfitted predictors by name (default :func:`telemetry_predictors`).
    progress : bool, optional
        Progress bars.
    log : callable, optional
        Receives one line per step (default: stderr).

    Returns
    -------
    TelemetryOutcome

    Raises
    ------
    ValueError
        If ``data`` is not :class:`~lqgfourier.Modes`, ``on_sky`` does not match it, or
        ``lag < 1``.
    """
    import sys

    from ..core.data import Modes
    from ..core.metrics import modal_rms

    if not isinstance(data, Modes):
        raise ValueError(
            f"data must be lf.Modes (modal telemetry), got {type(data).__name__}; load files "
            "with lqgfourier.telemetry.load_modes or load_keck"
        )
    if on_sky is not None and (
        not isinstance(on_sky, Modes) or on_sky.values.shape != data.values.shape
    ):
        raise ValueError(
            "on_sky must be lf.Modes of the same shape as data (frame-aligned residuals), "
            f"got {getattr(on_sky, 'values', np.empty(0)).shape} for {data.values.shape}"
        )
    lag = check_int(lag, "lag", minimum=1)
    if log is None:

        def log(message: str) -> None:
            print(message, file=sys.stderr, flush=True)

    train, test = data.split(float(train_fraction))
    chosen = (
        telemetry_predictors(lag=lag, progress=progress)
        if predictors is None
        else dict(predictors())
    )
    fitted: dict[str, Predictor] = {}
    fit_seconds: dict[str, float] = {}
    errors: dict[str, str] = {}
    for label, predictor in chosen.items():
        log(f"[{name}] fitting {label} on {train.n_frames} frames")
        clock = time.perf_counter()
        try:
            fitted[label] = predictor.fit(train)
        except (ValueError, np.linalg.LinAlgError) as error:
            errors[label] = f"fit failed: {error}"
            log(f"[{name}] {label}: {errors[label]}")
            continue
        fit_seconds[label] = time.perf_counter() - clock
    log(f"[{name}] replaying on {test.n_frames} frames at lag {lag}")
    result = replay(fitted, test)
    if on_sky is not None:
        on_sky_test = on_sky[train.n_frames :]
        rms = dict(result.rms_nm)
        # The real loop's residual has no warm-up; scored over the same frames as the rest.
        rms = {"on-sky": modal_rms(np.asarray(on_sky_test.values)), **rms}
        result = replace(result, rms_nm=rms)
    return TelemetryOutcome(
        name=name,
        result=result,
        predictors=fitted,
        train=train,
        test=test,
        fit_seconds=fit_seconds,
        errors=errors,
    )
