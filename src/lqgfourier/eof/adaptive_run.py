"""The runs of the adaptive EOF: its start, its refits along the frames, and ``step``.

A fitted ``lf.EOF(adapt=...)`` keeps a :class:`ForgettingStart` (the weighted normal
equations of its training frames and the static filter); each :meth:`~lqgfourier.EOF.predict`
and each :meth:`~lqgfourier.EOF.reset` starts a :class:`ForgettingRun` from it, which adds
the samples of every ``period`` frames to the equations of :mod:`lqgfourier.eof.forgetting`
and refits, using only samples whose target has been measured. Its guard
(``Forgetting(guard=True)``) keeps the static filter while the adaptive filters, scored on
each period before they fit it, have done worse than the static one. With
``Forgetting(background=True)``, ``step`` computes each refit in a worker thread; the
refit's filter is used ``delay`` frames after it, in ``predict`` and ``step`` alike.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .filter import compile_filter
from .forgetting import (
    DecayedEquations,
    Forgetting,
    _filter_errors,
    _sampled_equations,
    forgetting_options,
    select_alpha,
    solve_decayed,
)
from .products import DEFAULT_CHUNK
from .ridge import regularisation
from .tile_systems import TilePlan

__all__ = [
    "ForgettingLog",
    "ForgettingRun",
    "ForgettingStart",
    "run_start",
    "start_forgetting",
    "with_options",
]

# Samples older than this fraction of the newest one's weight are left out of a fit.
_NEGLIGIBLE = 1e-18


@dataclass(frozen=True, eq=False)
class ForgettingStart:
    """The state an adaptive EOF starts each run from (``EOF.forgetting_``).

    Attributes
    ----------
    options : Forgetting
        The options.
    equations : DecayedEquations
        The weighted normal equations of the training frames (the newest weighs 1).
    coef : ndarray
        The static fit's filter (absolute form), used until the first refit.
    neighbors, tiles : ndarray of int or None
        Local EOF geometry; None for the global EOF.
    lag, n_history : int
        The regression's geometry.
    form : {"absolute", "increment"}
        The target form of the refits (the static fit's).
    alpha : float
        Relative regularisation of the refits.
    plan : object or None
        Where the local EOF's per-pixel systems lie in its tiles' products (None: global).
    """

    options: Forgetting
    equations: DecayedEquations
    coef: np.ndarray
    neighbors: np.ndarray | None
    tiles: np.ndarray | None
    lag: int
    n_history: int
    form: str
    alpha: float
    plan: Any = None


def start_forgetting(
    frames: Any,
    *,
    mask: np.ndarray | None,
    options: Forgetting,
    fitted: Any,
    tiles: np.ndarray | None,
    chunk: int = DEFAULT_CHUNK,
) -> ForgettingStart:
    """The start of the adaptive runs of a fitted EOF.

    Parameters
    ----------
    frames : array_like, shape (n_frames, p) or ``(n_frames, *mask.shape)``
        Training frames; only those whose weight is not negligible are read.
    mask : ndarray of bool or None
        Features of image frames (the pupil).
    options : Forgetting
        The options.
    fitted : lqgfourier.EOF
        The static fit (closed form): its ``coef_``, ``alpha_``, ``n_samples_``,
        ``selection_``, ``neighbors_``, ``n_history_``, ``target_``, ``lag``, ``alpha``
        and ``alpha_scale``.
    tiles : ndarray of int or None
        Tiles of a local EOF's products (:func:`lqgfourier.eof.square_tiles`).
    chunk : int, optional
        Frames per chunk.

    Returns
    -------
    ForgettingStart
    """
    factor, lag, n_history = options.factor, int(fitted.lag), int(fitted.n_history_)
    neighbors = fitted.neighbors_
    keep = len(frames)
    if factor < 1:
        keep = min(keep, int(math.log(_NEGLIGIBLE) / math.log(factor)) + lag + n_history)
    features = np.asarray(frames[len(frames) - keep :])
    if mask is not None:
        features = features[:, mask]
    plan = None if neighbors is None else TilePlan(neighbors, tiles, n_history)
    # The run's samples are the targets t with (t + 1) % stride == 0, counted from its
    # first frame: the training's last frame (t = -1) is one.
    eq = _sampled_equations(features, lag, n_history, factor, options.stride, 0, plan, chunk=chunk)
    alpha = options.alpha
    if alpha is None and fitted.selection_ is not None:
        alpha = float(fitted.selection_.alpha)
    elif alpha is None and fitted.alpha_scale == "relative":
        alpha = float(fitted.alpha)
    elif alpha is None:
        # A numeric absolute alpha: the same fraction of the mean eigenvalue as in the
        # static fit, whose Gram is the weighted one times n_samples / weight.
        valid = None if neighbors is None else np.tile(neighbors >= 0, (1, n_history))
        mean_eig = regularisation(eq.gram, 1.0, "relative", valid=valid)
        mean_eig = mean_eig * fitted.n_samples_ / eq.weight
        positive = mean_eig > 0
        ratio = np.asarray(fitted.alpha_, dtype=float) * np.ones_like(mean_eig)
        alpha = float(np.mean(ratio[positive] / mean_eig[positive])) if positive.any() else 0.0
    return ForgettingStart(
        options,
        eq,
        np.asarray(fitted.coef_),
        neighbors,
        tiles,
        lag,
        n_history,
        str(fitted.target_),
        float(alpha),
        plan,
    )


def run_start(start: ForgettingStart | None, adapt: object) -> ForgettingStart | None:
    """The start of a run under the current ``adapt``; None for a static run.

    Parameters
    ----------
    start : ForgettingStart or None
        What ``fit`` built (None if it was static).
    adapt : None, bool, mapping or Forgetting
        The predictor's ``adapt`` now.

    Returns
    -------
    ForgettingStart or None

    Raises
    ------
    ValueError
        If ``adapt`` was set after a static fit, or its factor differs from the fitted one.
    """
    options = forgetting_options(adapt)
    if options is None:
        return None
    if start is None:
        raise ValueError("adapt was set after a static fit; call fit again")
    return with_options(start, options)


@dataclass(frozen=True)
class ForgettingLog:
    """The refits of one adaptive EOF run (``EOF.adaptation_``).

    Frames are counted from the first frame of the run (``predict``'s data, or the
    first :meth:`~lqgfourier.EOF.step` after ``fit`` or ``reset``).

    Attributes
    ----------
    refit_frames : ndarray of int
        The newest frame of each refit: its samples' targets are at most this frame,
        and its filter predicts from the history ending there on.
    failed : ndarray of bool
        Refits whose regularised system was singular (the previous refit was kept).
    weight : ndarray of float
        Effective number of samples behind each refit.
    alpha : ndarray of float
        Relative regularisation of each refit.
    seconds, cpu_seconds : ndarray of float
        Wall and thread CPU time of each refit.
    adopted : ndarray of float
        The fraction of the targets (pixels or modes) that the refitted filter predicts
        after each refit; the guard leaves the others to the static filter (1 without
        the guard).
    static_error, adaptive_error : ndarray of float
        The guard's running errors at each refit, summed over the targets: the static
        filter's and the adaptive filters' squared errors on the periods so far, each
        period scored by the filter of the refit before it and forgotten over
        ``guard_memory`` frames (NaN without the guard).
    """

    refit_frames: np.ndarray
    failed: np.ndarray
    weight: np.ndarray
    alpha: np.ndarray
    seconds: np.ndarray
    cpu_seconds: np.ndarray
    adopted: np.ndarray
    static_error: np.ndarray
    adaptive_error: np.ndarray

    def replay_info(self) -> dict[str, Any]:
        """The refit frames and the guard's choices, as lists (for replay reports).

        Returns
        -------
        dict
            ``refit_frames`` and ``adopted``.
        """
        return {"refit_frames": self.refit_frames.tolist(), "adopted": self.adopted.tolist()}


class ForgettingRun:
    """One adaptive run: the filter, its refits every ``period`` frames, and ``step``.

    Parameters
    ----------
    start : ForgettingStart
        The fitted state (not modified).
    dtype : numpy dtype
        Compute dtype of the filter.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> x = np.sin(0.1 * np.arange(900))[:, None]
    >>> eof = lf.EOF(lag=1, n_history=2, alpha=1e-9, alpha_scale="relative",
    ...              adapt={"period": 100}).fit(lf.Modes(x[:600], dt=1e-3))
    >>> run = lf.eof.ForgettingRun(eof.forgetting_, dtype=np.float64)
    >>> pred = run.predict(x[600:])
    >>> bool(np.allclose(pred, x[602:], atol=1e-6) and run.log().refit_frames[0] == 99)
    True
    """

    def __init__(self, start: ForgettingStart, *, dtype: Any) -> None:
        self._start = start
        self._dtype = np.dtype(dtype)
        self.equations = start.equations
        self.coef = start.coef  # the filter in use
        self.candidate = start.coef  # the newest refit (the static filter before any)
        self.alpha = start.alpha
        self._compile()
        self.n_seen = 0
        self._last = -1  # newest target in the equations (the training ends before 0)
        # The guard's running errors per target: of the static and the adaptive filters.
        self._errors: tuple[Any, Any] = (0.0, 0.0)
        self._records: list[tuple[Any, ...]] = []
        self._ring: np.ndarray | None = None
        self._history: np.ndarray | None = None
        self._spare: DecayedEquations | None = None  # arrays for the next period's samples
        # A refit waiting for its frame (``delay``): (frame, worker thread or None, result).
        self._pending: tuple[int, threading.Thread | None, dict[str, Any]] | None = None

    # -- refits ----------------------------------------------------------------------------
    def _compile(self) -> None:
        s = self._start
        self._filter = compile_filter(self.coef, s.neighbors, s.n_history, self._dtype)

    def _install(self, result: tuple[np.ndarray, Any]) -> None:
        self.coef, self._filter = result

    def _new_samples(self, f: int) -> int | None:
        """First frame of the block whose samples are new at a refit at ``f`` (or None)."""
        s = self._start
        first = max(self._last - s.lag + 1, s.n_history - 1)
        return None if first > f - s.lag else first - s.n_history + 1

    def _refit(self, block: np.ndarray, f: int) -> tuple[np.ndarray, Any]:
        """Add the samples of ``block`` (frames ``f - len(block) + 1 .. f``) and solve.

        Returns the filter to use (and its compiled form) without using it: ``delay``
        frames later, or at once (see :meth:`_install`). Only this method changes the
        equations, so that a worker thread can run it while frames are stepped.
        """
        s = self._start
        wall, cpu = time.perf_counter(), time.thread_time()
        # This block's samples continue the grid of targets t with (t + 1) % stride == 0.
        offset = (f + 1) % s.options.stride
        new = _sampled_equations(
            block,
            s.lag,
            s.n_history,
            s.options.factor,
            s.options.stride,
            offset,
            s.plan,
            out=self._spare,
        )
        if s.options.guard:
            # Neither filter has fitted these samples: the candidate is the refit of the
            # equations before them, so the comparison is out of sample for both.
            decay = s.options.guard_factor ** (f - self._last)
            newest = tuple(
                _filter_errors(
                    new, [s.coef, self.candidate], n_history=s.n_history, neighbors=s.neighbors
                )
            )
            self._errors = (
                decay * self._errors[0] + newest[0],
                decay * self._errors[1] + newest[1],
            )
        if s.options.reselect or (s.options.reselect is None and s.neighbors is None):
            old = self.equations.decayed(s.options.factor, f - self._last)
            self.alpha = select_alpha(
                old, new, form=s.form, n_history=s.n_history, neighbors=s.neighbors
            )
        old = self.equations
        self.equations = old.accumulate(new, s.options.factor, f - self._last)
        self._spare = None if old is s.equations else old
        self._last = f
        failed = False
        try:
            self.candidate = solve_decayed(
                self.equations,
                alpha=self.alpha,
                form=s.form,
                n_history=s.n_history,
                neighbors=s.neighbors,
            )
        except ValueError:  # singular: keep the previous refit
            failed = True
        if s.options.guard:
            # One choice per system: per pixel for the local EOF (a row of the filter
            # predicts one pixel from its own regression, so rows mix freely), one for
            # the whole global filter, a joint regression whose rows are chosen together
            # (per row, the choices of a few hundred noisy scores follow their noise).
            # The first refit scores the static filter against itself and keeps it.
            running, period = self._errors, newest
            if s.neighbors is None:
                running = tuple(np.sum(e, keepdims=True) for e in running)
                period = tuple(np.sum(e, keepdims=True) for e in period)
            chosen = (running[1] < (1.0 - s.options.guard_margin) * running[0]) | (
                period[1] < s.options.guard_fast * period[0]
            )
            rows = np.broadcast_to(chosen, self._errors[0].shape)
            shape = (-1,) + (1,) * (s.coef.ndim - 1)
            coef = np.where(rows.reshape(shape), self.candidate, s.coef)
            adopted = float(np.mean(rows))
            errors = (float(np.sum(self._errors[0])), float(np.sum(self._errors[1])))
        else:
            coef, adopted, errors = self.candidate, 1.0, (math.nan, math.nan)
        compiled = compile_filter(coef, s.neighbors, s.n_history, self._dtype)
        self._records.append(
            (
                f,
                failed,
                self.equations.weight,
                self.alpha,
                time.perf_counter() - wall,
                time.thread_time() - cpu,
                adopted,
                *errors,
            )
        )
        return coef, compiled

    def _schedule(self, block: np.ndarray, f: int, *, background: bool) -> None:
        """Refit at ``f``: in a worker thread (``background``) or now; use its filter at
        ``f + delay`` (now if 0)."""
        delay = self._start.options.handover_delay
        box: dict[str, Any] = {}

        def work() -> None:
            try:
                box["result"] = self._refit(block, f)
            except BaseException as error:  # re-raised by the thread that waits for it
                box["error"] = error

        worker = None
        if background and delay > 0:
            worker = threading.Thread(target=work, name="eof-refit", daemon=True)
            worker.start()
        else:
            work()
        self._pending = (f + delay, worker, box)
        self._handover(f)

    def _handover(self, f: int) -> None:
        """Use the pending refit's filter if it is due at frame ``f`` (waiting for it)."""
        if self._pending is None or self._pending[0] > f:
            return
        _, worker, box = self._pending
        self._pending = None
        if worker is not None:
            worker.join()
        if "error" in box:
            raise box["error"]
        self._install(box["result"])

    def _due(self) -> bool:
        return self.n_seen % self._start.options.period == 0

    # -- applying --------------------------------------------------------------------------
    def _apply(self, features: np.ndarray, lo: int, hi: int) -> np.ndarray:
        """Predictions from the histories ending at frames ``lo .. hi - 1``."""
        n = self._start.n_history
        stacked = np.concatenate([features[lo - j : hi - j] for j in range(n)], axis=1)
        if self._start.neighbors is None:
            return stacked.astype(self._dtype, copy=False) @ self._filter.T
        return (self._filter @ stacked.T.astype(self._dtype, copy=False)).T

    def predict(self, features: np.ndarray) -> np.ndarray:
        """Predictions from every history of ``features``, refitting along the way.

        Parameters
        ----------
        features : ndarray, shape (m, p)
            The run's frames (its first frames: ``predict`` starts a run).

        Returns
        -------
        ndarray, shape (max(0, m - lag - n_history + 1), p)
            Row ``i`` predicts frame ``n_history - 1 + i + lag``.
        """
        s = self._start
        n, lag, period = s.n_history, s.lag, s.options.period
        m = features.shape[0]
        last_history = m - 1 - lag
        out = np.zeros((max(0, last_history - n + 2), features.shape[1]), dtype=self._dtype)
        lo = n - 1

        def advance(to: int) -> int:  # the filter in use on the histories lo .. to - 1
            if to > lo:
                out[lo - n + 1 : to - n + 1] = self._apply(features, lo, to)
            return max(lo, to)

        for f in range(period - 1, last_history + 1, period):
            if self._pending is not None:  # due at or before f: the delay is <= period
                lo = advance(self._pending[0])
                self._handover(f)
            first = self._new_samples(f)
            if first is not None:
                lo = advance(f)
                self._schedule(features[first : f + 1], f, background=False)
        if self._pending is not None and self._pending[0] <= last_history:
            lo = advance(self._pending[0])
            self._handover(last_history)
        advance(last_history + 1)
        self.n_seen = m
        return out

    def step(self, x: np.ndarray) -> np.ndarray | None:
        """Push one frame's features; the prediction ``lag`` frames ahead, None in warm-up.

        Parameters
        ----------
        x : ndarray, shape (p,)
            The newest frame's features.

        Returns
        -------
        ndarray of shape (p,), or None
        """
        s = self._start
        n, p = s.n_history, x.shape[0]
        if self._ring is None:
            self._ring = np.zeros((s.options.period + 2 * (s.lag + n), p), dtype=x.dtype)
            self._history = np.zeros(n * p, dtype=self._dtype)
        ring, history = self._ring, self._history
        assert history is not None
        ring[self.n_seen % ring.shape[0]] = x
        history[p:] = history[:-p].copy()
        history[:p] = x
        self.n_seen += 1
        f = self.n_seen - 1
        self._handover(f)
        if self._due():
            first = self._new_samples(f)
            if first is not None:
                rows = np.arange(first, f + 1) % ring.shape[0]
                self._schedule(ring[rows], f, background=s.options.background)
        if self.n_seen < n:
            return None
        return np.asarray(self._filter @ history)

    def wait(self) -> None:
        """Wait for a background refit under way (its filter is still used at its frame)."""
        if self._pending is not None and self._pending[1] is not None:
            self._pending[1].join()

    def log(self) -> ForgettingLog:
        """The refits so far.

        Returns
        -------
        ForgettingLog
        """
        rec = self._records
        return ForgettingLog(
            refit_frames=np.array([r[0] for r in rec], dtype=int),
            failed=np.array([r[1] for r in rec], dtype=bool),
            weight=np.array([r[2] for r in rec], dtype=float),
            alpha=np.array([r[3] for r in rec], dtype=float),
            seconds=np.array([r[4] for r in rec], dtype=float),
            cpu_seconds=np.array([r[5] for r in rec], dtype=float),
            adopted=np.array([r[6] for r in rec], dtype=float),
            static_error=np.array([r[7] for r in rec], dtype=float),
            adaptive_error=np.array([r[8] for r in rec], dtype=float),
        )


def with_options(start: ForgettingStart, options: Forgetting) -> ForgettingStart:
    """``start`` with other period, alpha or guard (factor and stride need a new fit).

    Parameters
    ----------
    start : ForgettingStart
        A fitted start.
    options : Forgetting
        New options with the same ``factor``.

    Returns
    -------
    ForgettingStart

    Raises
    ------
    ValueError
        If ``options.factor`` or ``options.stride`` differs from the fitted one.
    """
    for name in ("factor", "stride"):
        new, fitted = getattr(options, name), getattr(start.options, name)
        if new != fitted:
            raise ValueError(
                f"adapt: the forgetting {name} {new} differs from the fitted {fitted}; "
                "call fit again"
            )
    alpha = start.alpha if options.alpha is None else float(options.alpha)
    return replace(start, options=options, alpha=alpha)
