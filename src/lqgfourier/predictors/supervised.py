"""A safety supervisor: a predictor that hands control to a fallback while it is losing.

:class:`Supervised` runs a predictor and a fallback (the quasi-integrator by default) side
by side on the measurements. Once frame ``t`` is measured, the error of both estimates of
it is known; the supervisor keeps the mean squared error of the last ``window`` frames of
each and compares their ratio (as an RMS ratio) with two thresholds:

- the predictor in control is replaced by the fallback when the ratio exceeds ``worse``;
- the fallback in control is replaced by the predictor when the ratio falls below
  ``better`` (< ``worse``: the hysteresis);

and after a switch the new controller keeps control for at least ``min_dwell`` frames.
The decision taken after frame ``t`` chooses whose estimate of frame ``t + lag`` is
used, so the output is as causal as the two predictors.

:func:`supervise` is the rule as a pure function of the two error series;
:class:`SupervisorDecisions` records its decisions.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core.data import DataSet, Screens
from ..core.metrics import residual_rms
from ..core.validation import check_int, check_positive
from . import registry
from .base import BasePredictor, ModeLike

if TYPE_CHECKING:
    from collections.abc import Mapping

    import control

__all__ = [
    "FALLBACK",
    "NO_ESTIMATE",
    "PREDICTOR",
    "Supervised",
    "SupervisorDecisions",
    "supervise",
]

PREDICTOR = 0
"""Code of :attr:`SupervisorDecisions.in_control`: the predictor's estimate was used."""

FALLBACK = 1
"""Code of :attr:`SupervisorDecisions.in_control`: the fallback's estimate was used."""

NO_ESTIMATE = -1
"""Code of :attr:`SupervisorDecisions.in_control`: neither had an estimate (warm-up)."""


@dataclass(frozen=True)
class SupervisorDecisions:
    """Who was in control, frame by frame (``Supervised.decisions_``).

    Attributes
    ----------
    in_control : ndarray of int8, shape (n_frames,)
        For each estimated frame: :data:`PREDICTOR` (0), :data:`FALLBACK` (1) or
        :data:`NO_ESTIMATE` (-1). Indexed like the output of ``predict``.
    ratio : ndarray, shape (n_frames,)
        The running RMS ratio predictor / fallback known once frame ``t`` is measured
        (NaN until ``window`` frames of both errors are known).
    switch_frames : ndarray of int
        Estimated frames at which control changed hands (the first frame estimated by
        the new controller).
    to_fallback : ndarray of bool
        For each switch: True if control went to the fallback.
    """

    in_control: np.ndarray
    ratio: np.ndarray
    switch_frames: np.ndarray
    to_fallback: np.ndarray

    @property
    def fallback_fraction(self) -> float:
        """Fraction of the estimated frames on which the fallback was in control."""
        estimated = self.in_control != NO_ESTIMATE
        if not estimated.any():
            return float("nan")
        return float(np.mean(self.in_control[estimated] == FALLBACK))

    def summary(self) -> dict[str, Any]:
        """Switches and the fallback's share as plain values (for JSON reports).

        Returns
        -------
        dict
            ``switch_frames``, ``to_fallback`` (lists) and ``fallback_fraction``.
        """
        return {
            "switch_frames": self.switch_frames.tolist(),
            "to_fallback": self.to_fallback.tolist(),
            "fallback_fraction": self.fallback_fraction,
        }


class _Rule:
    """The hysteresis rule, fed one frame's two errors at a time."""

    def __init__(
        self, *, window: int, worse: float, better: float, min_dwell: int, start: int
    ) -> None:
        self.window = window
        self.worse2 = worse**2  # compared with a ratio of mean squares
        self.better2 = better**2
        self.min_dwell = min_dwell
        self.state = start
        self.dwell = min_dwell  # the first controller was not switched to: no dwell
        self._errors: deque[tuple[float, float]] = deque(maxlen=window)

    def update(self, error_p: float, error_f: float) -> tuple[int, float]:
        """Take the errors of the newest measured frame; return (controller, ratio)."""
        self.dwell += 1
        if np.isfinite(error_p) and np.isfinite(error_f):
            self._errors.append((error_p, error_f))
        ratio = float("nan")
        if len(self._errors) == self.window:
            sums = np.sum(np.array(self._errors), axis=0)
            ratio2 = sums[0] / sums[1] if sums[1] > 0 else (np.inf if sums[0] > 0 else 1.0)
            ratio = float(np.sqrt(ratio2))
            if self.dwell >= self.min_dwell:
                if self.state == PREDICTOR and ratio2 > self.worse2:
                    self.state, self.dwell = FALLBACK, 0
                elif self.state == FALLBACK and ratio2 < self.better2:
                    self.state, self.dwell = PREDICTOR, 0
        return self.state, ratio


def supervise(
    error_predictor: np.ndarray,
    error_fallback: np.ndarray,
    *,
    lag: int,
    window: int = 100,
    worse: float = 1.0,
    better: float = 0.9,
    min_dwell: int = 100,
    start: str = "fallback",
) -> tuple[SupervisorDecisions, np.ndarray]:
    """The supervisor's decisions from the two predictors' per-frame squared errors.

    Parameters
    ----------
    error_predictor, error_fallback : ndarray, shape (n_frames,)
        Squared error of each one's estimate of frame ``t`` (NaN where it has none).
    lag : int
        Frames between the decision and the frame it is for.
    window : int, optional
        Frames of the running mean squared errors.
    worse : float, optional
        Hand over to the fallback when the running RMS ratio predictor / fallback
        exceeds this.
    better : float, optional
        Give control back when it falls below this (``<= worse``).
    min_dwell : int, optional
        Frames a controller keeps control after a switch at least (the first controller
        may be replaced as soon as a window of errors is known).
    start : {"fallback", "predictor"}, optional
        Who is in control before enough errors are known (default the fallback).

    Returns
    -------
    decisions : SupervisorDecisions
    use_fallback : ndarray of bool, shape (n_frames,)
        Whose estimate of each frame to output (True: the fallback's).

    Raises
    ------
    ValueError
        For bad thresholds or series of different lengths.

    Examples
    --------
    The predictor is ten times better, then ten times worse from frame 300 on:

    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> fallback = np.ones(600)
    >>> predictor = np.where(np.arange(600) < 300, 0.01, 100.0)
    >>> d, _ = lf.predictors.supervise(predictor, fallback, lag=2, window=50, min_dwell=10)
    >>> d.switch_frames.tolist(), d.to_fallback.tolist()
    ([51, 302], [False, True])
    """
    e_p = np.asarray(error_predictor, dtype=float)
    e_f = np.asarray(error_fallback, dtype=float)
    if e_p.shape != e_f.shape or e_p.ndim != 1:
        raise ValueError(
            f"error series must be 1-D of one length, got {e_p.shape} and {e_f.shape}"
        )
    rule = _rule(window=window, worse=worse, better=better, min_dwell=min_dwell, start=start)
    lag = check_int(lag, "lag", minimum=1)
    n = e_p.size
    state = np.full(n, rule.state, dtype=np.int8)  # controller of the estimate of frame t
    ratio = np.full(n, np.nan)
    for t in range(n):
        controller, ratio[t] = rule.update(e_p[t], e_f[t])
        if t + lag < n:
            state[t + lag] = controller
    return _decisions(state, ratio, np.isnan(e_p), np.isnan(e_f))


def _rule(*, window: int, worse: float, better: float, min_dwell: int, start: str) -> _Rule:
    window = check_int(window, "window", minimum=1)
    min_dwell = check_int(min_dwell, "min_dwell", minimum=0)
    worse = check_positive(worse, "worse")
    better = check_positive(better, "better")
    if better > worse:
        raise ValueError(
            f"better ({better}) must not exceed worse ({worse}): the predictor must beat "
            "the fallback by more to regain control than it loses by to hand it over"
        )
    if start not in ("fallback", "predictor"):
        raise ValueError(f"start must be 'fallback' or 'predictor', got {start!r}")
    first = FALLBACK if start == "fallback" else PREDICTOR
    return _Rule(window=window, worse=worse, better=better, min_dwell=min_dwell, start=first)


def _decisions(
    state: np.ndarray, ratio: np.ndarray, missing_p: np.ndarray, missing_f: np.ndarray
) -> tuple[SupervisorDecisions, np.ndarray]:
    """Who is in control once the estimates that do not exist are accounted for."""
    use_fallback = (state == FALLBACK) & ~missing_f | (state == PREDICTOR) & missing_p
    in_control = np.where(use_fallback, FALLBACK, PREDICTOR).astype(np.int8)
    in_control[missing_p & missing_f] = NO_ESTIMATE
    estimated = np.flatnonzero(in_control != NO_ESTIMATE)
    codes = in_control[estimated]
    change = np.flatnonzero(codes[1:] != codes[:-1]) + 1
    decisions = SupervisorDecisions(
        in_control=in_control,
        ratio=ratio,
        switch_frames=estimated[change],
        to_fallback=codes[change] == FALLBACK,
    )
    return decisions, use_fallback


def _squared_error(
    truth: np.ndarray, estimate: np.ndarray, pupil: np.ndarray | None
) -> np.ndarray:
    """Per-frame mean squared error: over the pupil, piston removed (screens), or over
    the modes."""
    if pupil is not None:
        return residual_rms(truth - estimate, pupil) ** 2
    return np.mean(np.abs(truth - estimate) ** 2, axis=-1)


class Supervised(BasePredictor):
    """A predictor watched by a safety supervisor that falls back while it is losing.

    Both the predictor and the fallback run on every frame; once a frame is measured the
    supervisor knows the error of both estimates of it and compares their running mean
    squared errors over the last ``window`` frames (the module docstring gives the rule).
    With the quasi-integrator as fallback, the supervised predictor is never much worse
    than the integrator for long: the loss is bounded by the frames it takes the running
    ratio to cross ``worse``.

    Parameters
    ----------
    predictor : str, predictor class or predictor, optional
        The supervised predictor: a registered name (:data:`registry.REGISTRY`,
        built with ``lag`` and ``predictor_options``), a class, or an unfitted instance
        (fitted in place by :meth:`fit`). Default ``"pfc"``.
    fallback : str, predictor class or predictor, optional
        The fallback, likewise (default ``"integrator"``).
    lag : int, optional
        Frames between the newest measurement and the corrected frame (default 2); an
        instance given as predictor or fallback must have the same.
    window : int, optional
        Frames of the running mean squared errors (default 100).
    worse : float, optional
        Hand control to the fallback when the running RMS ratio predictor / fallback
        exceeds this (default 1.0).
    better : float, optional
        Give it back when the ratio falls below this (default 0.9; ``<= worse``).
    min_dwell : int, optional
        Frames a controller keeps control after a switch at least (default 100).
    start : {"fallback", "predictor"}, optional
        Who controls until ``window`` frames of errors are known (default the fallback).
    predictor_options, fallback_options : mapping, optional
        Keyword arguments for a predictor or fallback given by name or class.
    refit : bool, optional
        Fit the predictor and the fallback given as instances in :meth:`fit` (default).
        False uses such instances as they are, fitted already (on the data given to
        :meth:`fit`, or on data like it); those given by name or class are always built
        and fitted.

    Attributes
    ----------
    predictor_, fallback_ : BasePredictor
        The fitted predictor and fallback.
    decisions_ : SupervisorDecisions
        Who was in control on each frame of the last :meth:`predict`;
        ``online_decisions_`` has those of the :meth:`step` calls since the last reset.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> rng = np.random.default_rng(0)
    >>> data = lf.Modes(np.cumsum(rng.normal(size=(3000, 2)), axis=0), dt=1e-3)
    >>> train, test = data.split(2000)
    >>> s = lf.Supervised(lf.LeakyIntegrator(gain=0.5, lag=2), window=50).fit(train)
    >>> res = lf.replay({"integrator": lf.Integrator(lag=2).fit(train), "s": s}, test)
    >>> bool(res["s"].ratio <= 1.1), s.decisions_.in_control.shape
    (True, (1000,))
    """

    def __init__(
        self,
        predictor: Any = "pfc",
        *,
        fallback: Any = "integrator",
        lag: int = 2,
        window: int = 100,
        worse: float = 1.0,
        better: float = 0.9,
        min_dwell: int = 100,
        start: str = "fallback",
        predictor_options: Mapping[str, Any] | None = None,
        fallback_options: Mapping[str, Any] | None = None,
        refit: bool = True,
    ) -> None:
        self.predictor = predictor
        self.fallback = fallback
        self.lag = lag
        self.window = window
        self.worse = worse
        self.better = better
        self.min_dwell = min_dwell
        self.start = start
        self.predictor_options = predictor_options
        self.fallback_options = fallback_options
        self.refit = refit

    # -- fitting ---------------------------------------------------------------------------
    def _new_rule(self) -> _Rule:
        return _rule(
            window=self.window,
            worse=self.worse,
            better=self.better,
            min_dwell=self.min_dwell,
            start=self.start,
        )

    def _check_params(self) -> None:
        self._new_rule()

    def _build(
        self, spec: Any, options: Mapping[str, Any] | None, what: str
    ) -> tuple[BasePredictor, bool]:
        """The predictor that ``spec`` names and whether :meth:`fit` must fit it."""
        lag = self._validated_lag()
        if isinstance(spec, str):
            spec = registry.predictor_class(spec)
        if isinstance(spec, type):
            if not issubclass(spec, BasePredictor):
                raise ValueError(f"{what} must be a predictor class, got {spec!r}")
            return spec(lag=lag, **dict(options or {})), True
        if not isinstance(spec, BasePredictor):
            raise ValueError(
                f"{what} must be a registered name, a predictor class or a predictor, got {spec!r}"
            )
        if options:
            raise ValueError(f"{what}_options apply to a {what} given by name or class")
        if not self.refit and not getattr(spec, "fitted_", False):
            raise ValueError(f"refit=False needs a fitted {what}; fit it first")
        if spec.lag != lag:
            raise ValueError(f"{what} has lag={spec.lag} but Supervised has lag={lag}")
        return spec, bool(self.refit)

    def _fit(self, data: DataSet) -> None:
        self.predictor_, fit_p = self._build(self.predictor, self.predictor_options, "predictor")
        self.fallback_, fit_f = self._build(self.fallback, self.fallback_options, "fallback")
        if fit_p:
            self.predictor_.fit(data)
        if fit_f:
            self.fallback_.fit(data)
        # transfer_function() names modes of the predictor's model grid (a padded one
        # for PFC), which the hooks pass on to it.
        self.mode_grid_ = getattr(self.predictor_, "mode_grid_", self.mode_grid_)

    # -- prediction ------------------------------------------------------------------------
    def _pupil(self) -> np.ndarray | None:
        return self.pupil_ if self.kind_ == "screens" else None

    def _predict(self, data: DataSet) -> np.ndarray:
        truth = np.asarray(data.array)
        pupil = self._pupil() if isinstance(data, Screens) else None
        est_p = self.predictor_.predict(data)
        est_f = self.fallback_.predict(data)
        decisions, use_fallback = supervise(
            _squared_error(truth, est_p, pupil),
            _squared_error(truth, est_f, pupil),
            lag=self._validated_lag(),
            window=self.window,
            worse=self.worse,
            better=self.better,
            min_dwell=self.min_dwell,
            start=self.start,
        )
        self.decisions_ = decisions
        dtype = np.result_type(est_p.dtype, est_f.dtype)
        out = np.where(use_fallback.reshape((-1,) + (1,) * (truth.ndim - 1)), est_f, est_p).astype(
            dtype, copy=False
        )
        return out

    def _step(self, frame: np.ndarray) -> np.ndarray:
        pupil = self._pupil()
        state = self._state
        # The estimates made lag frames ago were of this frame: their errors are known now.
        if len(state["queue"]) == self.lag:
            old_p, old_f = state["queue"].popleft()
            e_p = float(_squared_error(frame[None], old_p[None], pupil)[0])
            e_f = float(_squared_error(frame[None], old_f[None], pupil)[0])
        else:
            e_p = e_f = float("nan")
        controller, ratio = state["rule"].update(e_p, e_f)
        est_p = self.predictor_.step(frame)
        est_f = self.fallback_.step(frame)
        state["queue"].append((est_p, est_f))
        # As in predict: an estimate that does not exist (warm-up) gives way to the other.
        missing_p, missing_f = bool(np.isnan(est_p).any()), bool(np.isnan(est_f).any())
        use_fallback = (controller == FALLBACK and not missing_f) or (
            controller == PREDICTOR and missing_p
        )
        used = FALLBACK if use_fallback else PREDICTOR
        state["controllers"].append(NO_ESTIMATE if missing_p and missing_f else used)
        state["ratios"].append(ratio)
        return est_f if use_fallback else est_p

    def _reset(self) -> None:
        self.predictor_.reset()
        self.fallback_.reset()
        self._state: dict[str, Any] = {
            "rule": self._new_rule(),
            "queue": deque(),
            "controllers": [],
            "ratios": [],
        }

    @property
    def online_decisions_(self) -> SupervisorDecisions:
        """Who was in control on each :meth:`step` since the last reset.

        ``in_control[i]`` is the controller of the estimate returned by the ``i``-th
        step (an estimate of frame ``i + lag``); ``ratio[i]`` the running ratio known
        at that step.

        Raises
        ------
        AttributeError
            Before :meth:`fit`.
        """
        state = getattr(self, "_state", None)
        if state is None:
            raise AttributeError("online_decisions_ exists after fit")
        codes = np.array(state["controllers"], dtype=np.int8)
        ratio = np.array(state["ratios"], dtype=float)
        missing = codes == NO_ESTIMATE
        decisions, _ = _decisions(codes, ratio, missing, missing)
        return decisions

    def replay_info(self) -> dict[str, Any]:
        """The decisions of the last :meth:`predict` as plain values, for replay reports.

        Returns
        -------
        dict
            :meth:`SupervisorDecisions.summary`; empty before any prediction.
        """
        decisions = getattr(self, "decisions_", None)
        return {} if decisions is None else decisions.summary()

    # -- analysis --------------------------------------------------------------------------
    def _transfer_function(self, mode: ModeLike) -> control.TransferFunction:
        # A switched system has no single transfer function; this is the predictor's,
        # the filter in use whenever the supervisor lets it control.
        return self.predictor_._transfer_function(mode)

    def _state_space(self, mode: ModeLike) -> control.StateSpace | None:
        return self.predictor_._state_space(mode)
