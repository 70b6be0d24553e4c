"""The online filter of the adaptive PFC: the filter in use, its refits and handovers.

:class:`AdaptiveRun` filters a series chunk by chunk like
:class:`~lqgfourier.kalman.FilterRun` and keeps the last ``window`` frames. Every
``period`` frames it asks a refit (:class:`~lqgfourier.pfc.ScreenRefit` or
:class:`~lqgfourier.pfc.ModeRefit`) for new filters. A new filter starts from a zero state
``warmup + score_frames + lag`` frames before the refit and runs over the end of the
window; its residual on the last ``score_frames`` frames is compared with the residual of
the filter in use on the same frames. If adopted, it keeps filtering every frame beside
the filter in use and takes over ``delay`` frames later: its state at the handover is the
one it reached on the measurements themselves, so the swap has no transient and no state
has to be mapped between two models' bases.

Causality: the refit after frame ``t`` uses frames ``<= t``; the estimates it changes are
those made after frame ``t``, of frames ``>= t + 1 + lag``.
"""

from __future__ import annotations

import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ..kalman.bank import FilterBank, FilterRun
from .adaptive import Adaptation, LayerSet, Proposal

__all__ = ["AdaptationLog", "AdaptiveRun", "Refit"]


# Frames of backlog a late (background) filter catches up on per call of advance().
_CATCH_UP = 8


class Refit(Protocol):
    """What :class:`AdaptiveRun` needs of a refit (:class:`~lqgfourier.pfc.ScreenRefit`,
    :class:`~lqgfourier.pfc.ModeRefit`)."""

    def propose(self, window: np.ndarray) -> Proposal:
        """New filters from a window.

        Parameters
        ----------
        window : ndarray, shape (T, cells)
            Scaled measurements, the newest frame last.

        Returns
        -------
        Proposal
        """
        ...

    def examined(self, proposal: Proposal) -> None:
        """Called with every proposal after it has been scored.

        Parameters
        ----------
        proposal : Proposal
            The scored proposal.
        """
        ...

    def frame_rms(self, error: np.ndarray) -> np.ndarray:
        """Residual RMS of each frame.

        Parameters
        ----------
        error : ndarray, shape (T, cells)
            Scaled prediction errors.

        Returns
        -------
        ndarray, shape (T,)
        """
        ...


@dataclass(frozen=True)
class AdaptationLog:
    """What an adaptive PFC did over one run (``PFC.adaptation_``).

    Frames are counted from the first frame of the run (``predict``'s data, or the first
    :meth:`~lqgfourier.PFC.step` after ``fit`` or ``reset``).

    Attributes
    ----------
    refit_frames : ndarray of int
        The last frame of each refit's window.
    rebuilt : ndarray of bool
        Whether the refit built new filters (False: no change detected, or nothing
        usable found).
    adopted : ndarray of bool
        Whether the new filters were adopted (they predicted the scored frames better).
    score_current, score_new : ndarray of float
        Mean residual RMS (the data's unit) of the filter in use and of the new one on
        the scored frames; NaN where nothing was built.
    explained_current, explained_new : ndarray of float
        Screens: fraction of the window's lagged covariances that the layers in use and
        the new layers explain (NaN for Modes).
    layers : tuple of (LayerSet or None)
        The layers each refit identified (Screens).
    seconds : ndarray of float
        Wall time of each refit.
    cpu_seconds : ndarray of float
        CPU time of the thread that ran each refit (the part of ``seconds`` not spent
        waiting for other processes).
    handover_frames : ndarray of int
        First frame that each adopted filter processed in control: the estimates made
        from that frame on come from it.
    skipped_frames : ndarray of int
        Frames after which a refit was due while the previous one was still running or
        its filter waiting to take over (background: it starts once the worker is free).
    n_late : int
        Adopted filters that came back after their frames had left the buffer
        (background): each restarted from a zero state on the oldest frame still
        buffered and took over at least ``warmup`` frames later.
    """

    refit_frames: np.ndarray
    rebuilt: np.ndarray
    adopted: np.ndarray
    score_current: np.ndarray
    score_new: np.ndarray
    explained_current: np.ndarray
    explained_new: np.ndarray
    layers: tuple[LayerSet | None, ...]
    seconds: np.ndarray
    handover_frames: np.ndarray
    cpu_seconds: np.ndarray = field(default_factory=lambda: np.zeros(0))
    skipped_frames: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    n_late: int = 0


@dataclass
class _Outcome:
    frame: int
    proposal: Proposal
    run: FilterRun | None
    adopted: bool
    score_current: float
    score_new: float
    seconds: float
    cpu_seconds: float


@dataclass
class _Pending:
    run: FilterRun
    cursor: int  # next frame it has to filter
    handover_at: int  # it takes over after this frame at the earliest
    bank: FilterBank  # to restart it from the buffer if its frames have left it


class AdaptiveRun:
    """An adaptive filter run over a series that arrives in chunks.

    Parameters
    ----------
    bank : FilterBank
        The fitted filters, in use from the first frame.
    refit : Refit
        Proposes new filters from a window.
    options : Adaptation
        Window, period, delay, warm-up, score, margin, background.
    lag : int
        Prediction horizon in frames.
    scale : ndarray, shape (cells,), optional
        Per-cell factor from the measurements to the filtered coefficients (as in
        :meth:`~lqgfourier.kalman.FilterBank.start`); refits see scaled windows.
    dtype : {numpy.complex128, numpy.complex64}, optional
        Arithmetic of the filters.
    """

    def __init__(
        self,
        bank: FilterBank,
        refit: Refit,
        options: Adaptation,
        *,
        lag: int,
        scale: np.ndarray | None = None,
        dtype: type | np.dtype = np.complex128,
    ) -> None:
        self.refit = refit
        self.options = options
        self.lag = lag
        self.dtype = np.dtype(dtype)
        self._scale = None if scale is None else np.asarray(scale, dtype=float)
        self._run = self._start(bank)
        cells = bank.n_modes
        self._window = options.window
        self._ring_size = options.window + (options.period if options.background else 0)
        self._ring = np.zeros((self._ring_size, cells), dtype=self.dtype)
        self._pred_size = options.score_frames + lag + 1
        self._preds = np.zeros((self._pred_size, cells), dtype=self.dtype)
        self._seen = 0
        self._pending: _Pending | None = None
        self._job: Future[_Outcome] | None = None
        self._executor: ThreadPoolExecutor | None = None
        self._outcomes: list[_Outcome] = []
        self._handovers: list[int] = []
        self._skipped: list[int] = []
        self._overdue = False
        self._late = 0

    # -- filtering --------------------------------------------------------------------------
    def _start(self, bank: FilterBank) -> FilterRun:
        return bank.start(scale=self._scale, dtype=self.dtype)

    def advance(self, y: np.ndarray) -> np.ndarray:
        """Filter the next frames, refitting and handing over where due.

        Parameters
        ----------
        y : ndarray, shape (T, cells)
            Measurements.

        Returns
        -------
        ndarray, shape (T, cells)
            ``out[t]``: the estimate ``lag`` frames after frame ``t``, of the filter in
            control when frame ``t`` arrived.
        """
        y = np.asarray(y)
        out = np.empty(y.shape, dtype=self.dtype)
        period = self.options.period
        pos = 0
        while pos < y.shape[0]:
            n = min(y.shape[0] - pos, period - self._seen % period)
            if self._pending is not None:
                n = min(n, max(1, self._pending.handover_at - self._seen + 1))
            chunk = y[pos : pos + n]
            # A late filter catches up from the buffer before this chunk overwrites it.
            self._feed_pending(chunk)
            keep = slice(max(0, n - self._ring_size), n)
            frames = np.arange(self._seen, self._seen + n)
            self._ring[frames[keep] % self._ring_size] = chunk[keep]
            pred = self._run.advance(chunk)
            out[pos : pos + n] = pred
            keep = slice(max(0, n - self._pred_size), n)
            self._preds[(frames[keep] + self.lag) % self._pred_size] = pred[keep]
            self._seen += n
            pos += n
            self._after_frames()
        return out

    def _feed_pending(self, chunk: np.ndarray) -> None:
        pending = self._pending
        if pending is None:
            return
        oldest = self._seen - self._ring_size
        if pending.cursor < oldest:
            # Its next frames have left the buffer: restart it from a zero state on the
            # oldest frame still there, which leaves it a whole window to converge.
            pending.run = self._start(pending.bank)
            pending.cursor = oldest
            pending.handover_at = max(pending.handover_at, oldest + self.options.warmup)
            self._late += 1
        if pending.cursor < self._seen:
            stop = min(self._seen, pending.cursor + _CATCH_UP)
            frames = np.arange(pending.cursor, stop)
            pending.run.advance(self._ring[frames % self._ring_size])
            pending.cursor = stop
        if pending.cursor == self._seen:
            pending.run.advance(chunk)
            pending.cursor += chunk.shape[0]

    def _after_frames(self) -> None:
        last = self._seen - 1
        if self._job is not None and self._job.done():
            outcome = self._job.result()
            self._job = None
            self._record(outcome)
        # The handover comes before a refit due at the same frame, which then compares
        # its filter with the errors of the filter just replaced (delay == period only).
        pending = self._pending
        if pending is not None and pending.cursor == self._seen and last >= pending.handover_at:
            self._run = pending.run
            self._pending = None
            self._handovers.append(self._seen)
        opts = self.options
        due = self._seen % opts.period == 0 and self._seen >= self._window
        if due and (self._job is not None or self._pending is not None):
            self._skipped.append(last)
            self._overdue = opts.background
            return
        # Background: a refit that was due while the worker was busy runs now, on the
        # newest frames, rather than a whole period later.
        if due or (self._overdue and self._job is None and self._pending is None):
            self._overdue = False
            window, current = self._snapshot(last)
            if opts.background:
                if self._executor is None:
                    self._executor = ThreadPoolExecutor(max_workers=1)
                self._job = self._executor.submit(self._evaluate, last, window, current)
            else:
                self._record(self._evaluate(last, window, current))
                pending = self._pending
                if pending is not None and last >= pending.handover_at:  # delay 0
                    self._run = pending.run
                    self._pending = None
                    self._handovers.append(self._seen)

    def _record(self, outcome: _Outcome) -> None:
        self._outcomes.append(outcome)
        if outcome.adopted and outcome.run is not None:
            delay = self.options.handover_delay
            bank = outcome.proposal.bank
            assert bank is not None  # adopted filters were built
            self._pending = _Pending(outcome.run, outcome.frame + 1, outcome.frame + delay, bank)

    # -- refits -----------------------------------------------------------------------------
    def _snapshot(self, last: int) -> tuple[np.ndarray, np.ndarray]:
        """The window (frames ``last - window + 1 .. last``) and the errors of the filter
        in use on the scored frames, both scaled."""
        frames = np.arange(last - self._window + 1, last + 1)
        window = self._ring[frames % self._ring_size]
        scored = frames[-self.options.score_frames :]
        truth = window[-scored.size :]
        scale = self._scale
        current = truth * scale.astype(truth.real.dtype) if scale is not None else truth.copy()
        current = current - self._preds[scored % self._pred_size]
        return window.copy(), current

    def _evaluate(self, last: int, window: np.ndarray, current: np.ndarray) -> _Outcome:
        clock, cpu = time.perf_counter(), time.thread_time()
        opts = self.options
        scale = self._scale
        scaled = window * scale.astype(window.real.dtype) if scale is not None else window
        proposal = self.refit.propose(scaled)
        run = None
        adopted = False
        score_current = score_new = float("nan")
        if proposal.bank is not None:
            n_run = min(window.shape[0], opts.warmup + opts.score_frames + self.lag)
            run = self._start(proposal.bank)
            pred = run.advance(window[-n_run:])
            s = opts.score_frames
            error = scaled[-s:] - pred[n_run - s - self.lag : n_run - self.lag]
            score_new = float(np.mean(self.refit.frame_rms(error)))
            score_current = float(np.mean(self.refit.frame_rms(current)))
            adopted = bool(
                np.isfinite(score_new)
                and (opts.margin is None or score_new < (1.0 - opts.margin) * score_current)
            )
        self.refit.examined(proposal)
        seconds, cpu = time.perf_counter() - clock, time.thread_time() - cpu
        return _Outcome(last, proposal, run, adopted, score_current, score_new, seconds, cpu)

    # -- results ----------------------------------------------------------------------------
    def log(self) -> AdaptationLog:
        """What the run did so far."""
        outcomes = self._outcomes
        return AdaptationLog(
            refit_frames=np.array([o.frame for o in outcomes], dtype=int),
            rebuilt=np.array([o.proposal.bank is not None for o in outcomes], dtype=bool),
            adopted=np.array([o.adopted for o in outcomes], dtype=bool),
            score_current=np.array([o.score_current for o in outcomes], dtype=float),
            score_new=np.array([o.score_new for o in outcomes], dtype=float),
            explained_current=np.array([o.proposal.explained[0] for o in outcomes]),
            explained_new=np.array([o.proposal.explained[1] for o in outcomes]),
            layers=tuple(o.proposal.layers for o in outcomes),
            seconds=np.array([o.seconds for o in outcomes], dtype=float),
            cpu_seconds=np.array([o.cpu_seconds for o in outcomes], dtype=float),
            handover_frames=np.array(self._handovers, dtype=int),
            skipped_frames=np.array(self._skipped, dtype=int),
            n_late=self._late,
        )

    def close(self) -> None:
        """Stop the worker thread (background refits), dropping a refit under way."""
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)
            self._executor = None
        self._job = None
