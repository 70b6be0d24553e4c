"""Options and records of the adaptive PFC (``lf.PFC(adapt=...)``).

:class:`Adaptation` holds the options of the refits and handovers; :class:`LayerSet` and
:class:`Proposal` are what a refit finds. The stages are in
:mod:`lqgfourier.pfc.window_layers` (the wind layers of a window),
:mod:`lqgfourier.pfc.refits` (one refit of Screens or Modes) and
:mod:`lqgfourier.pfc.handover` (the online run: refits, scores, handovers).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..core.validation import check_int, check_positive, options_from

if TYPE_CHECKING:
    from ..kalman.bank import FilterBank

__all__ = ["Adaptation", "LayerSet", "Proposal", "adaptation"]


@dataclass(frozen=True)
class Adaptation:
    """Options of the adaptive PFC (``lf.PFC(adapt=lf.pfc.Adaptation(...))``).

    Every ``period`` frames the predictor refits its model on the last ``window`` frames
    it has seen. A new filter runs over the end of the window (``warmup`` frames, then
    ``score_frames`` scored ones) and is adopted if it predicted those frames better than
    the filter in use by ``margin``; it takes over ``delay`` frames after the refit,
    having filtered every frame since. The schedule is counted in frames, so
    :meth:`~lqgfourier.PFC.predict` and :meth:`~lqgfourier.PFC.step` make the same
    decisions; ``delay`` stands for the time a refit takes on line.

    Parameters
    ----------
    window : int, optional
        Frames of the sliding window (default 1024).
    period : int, optional
        Frames between refits (default 1000); the first comes once ``window`` frames have
        been seen.
    delay : int or None, optional
        Frames from a refit to the handover; None (default) is ``period // 2``.
    warmup : int, optional
        Frames a new filter runs from a zero state before it is scored (default 256).
    score_frames : int, optional
        Frames at the end of the window on which the new and the current filter are
        compared (default 256); ``warmup + score_frames`` must be below ``window``.
    margin : float or None, optional
        Adopt a new filter if its mean residual RMS on the scored frames is below
        ``(1 - margin)`` times the current one's (default 0.1); None adopts every refit.
    detect : float, optional
        Screens: rebuild the filters only if the new layers explain the window's lagged
        covariances better than the layers in use by this fraction of what a still
        atmosphere leaves unexplained (default 0.1; 0 rebuilds at every refit).
    n_modes : int, optional
        Screens: modes whose PSDs identify the wind (default 400).
    max_layers : int, optional
        Screens: at most this many layers (default 8).
    min_share : float, optional
        Screens: layers with a smaller share of the turbulence are dropped (default 0.02).
    tau_max : int, optional
        Screens: largest lag of the covariances that give the shares and the change test
        (default 64; sixteen lags from 1 to it, spaced geometrically).
    background : bool, optional
        In :meth:`~lqgfourier.PFC.step`, compute refits in a worker thread so that no
        step waits for one: a refit due while another runs starts when the worker is
        free, on the newest ``window`` frames, and the new filter takes over at the
        first step at least ``delay`` frames after its refit once the worker is done (it
        then filters the frames it missed, a few per step).
        Default False: a refit runs inside the step at which it is due, and the
        decisions are those of ``predict`` (which always runs its refits in line).

    Raises
    ------
    ValueError
        For non-positive sizes, a window too short for the warm-up and the score, or a
        margin, detect or min_share outside [0, 1).

    Examples
    --------
    >>> import lqgfourier as lf
    >>> a = lf.pfc.Adaptation(window=1024, period=500)
    >>> a.handover_delay, a.window
    (250, 1024)
    """

    window: int = 1024
    period: int = 1000
    delay: int | None = None
    warmup: int = 256
    score_frames: int = 256
    margin: float | None = 0.1
    detect: float = 0.1
    n_modes: int = 400
    max_layers: int = 8
    min_share: float = 0.02
    tau_max: int = 64
    background: bool = False

    def __post_init__(self) -> None:
        for name in ("window", "period", "score_frames", "n_modes", "max_layers", "tau_max"):
            object.__setattr__(self, name, check_int(getattr(self, name), name, minimum=1))
        object.__setattr__(self, "warmup", check_int(self.warmup, "warmup", minimum=0))
        if self.delay is not None:
            object.__setattr__(self, "delay", check_int(self.delay, "delay", minimum=0))
        for name in ("margin", "detect", "min_share"):
            value = getattr(self, name)
            if name == "margin" and value is None:
                continue
            value = check_positive(value, name, allow_zero=True)
            if value >= 1:
                raise ValueError(f"{name} must lie in [0, 1), got {value}")
            object.__setattr__(self, name, value)
        if self.warmup + self.score_frames >= self.window:
            raise ValueError(
                f"warmup + score_frames ({self.warmup} + {self.score_frames}) must be "
                f"smaller than window ({self.window}); lengthen the window"
            )
        if self.tau_max >= self.window // 2:
            raise ValueError(
                f"tau_max ({self.tau_max}) must be below half the window ({self.window})"
            )
        if not isinstance(self.background, bool):
            raise ValueError(f"background must be True or False, got {self.background!r}")

    @property
    def handover_delay(self) -> int:
        """Frames from a refit to the handover (``delay``, or ``period // 2``)."""
        return self.period // 2 if self.delay is None else int(self.delay)


def adaptation(value: object) -> Adaptation | None:
    """The :class:`Adaptation` that PFC's ``adapt`` argument stands for.

    Parameters
    ----------
    value : None, bool, mapping or Adaptation
        None or False: static; True: the default options; a mapping: options by name
        (as sweep files give them).

    Returns
    -------
    Adaptation or None

    Raises
    ------
    ValueError
        For any other value, or bad options.

    Examples
    --------
    >>> import lqgfourier as lf
    >>> lf.pfc.adaptation({"period": 500}).period
    500
    """
    return options_from(value, Adaptation, name="adapt", see="lf.pfc.Adaptation")


@dataclass(frozen=True)
class LayerSet:
    """Wind layers of a model: velocities and shares.

    Attributes
    ----------
    velocities : ndarray, shape (J, 2)
        ``(vx, vy)`` of each layer, m/s.
    shares : ndarray, shape (J,)
        Share of the turbulence of each layer, summing to 1.
    """

    velocities: np.ndarray
    shares: np.ndarray


@dataclass(frozen=True, eq=False)
class Proposal:
    """What one refit found (:meth:`ScreenRefit.propose`, :meth:`ModeRefit.propose`).

    Attributes
    ----------
    bank : FilterBank or None
        The new filters; None when the model in use still fits (no change detected) or
        nothing usable was found.
    layers : LayerSet or None
        The identified layers (Screens).
    explained : tuple of float
        Screens: the fractions of the window's lagged covariances that the layers in use
        and the new layers explain; NaN for Modes.
    timings_s : dict of str to float
        Wall time of each stage.
    """

    bank: FilterBank | None
    layers: LayerSet | None = None
    explained: tuple[float, float] = (float("nan"), float("nan"))
    timings_s: dict[str, float] = field(default_factory=dict)
