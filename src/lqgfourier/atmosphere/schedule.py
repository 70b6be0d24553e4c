"""Non-stationary layers: wind changes (jumps and ramps) and strength drifts over a run."""

from __future__ import annotations

import itertools
import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..core.validation import check_positive

__all__ = ["Schedule", "StrengthChange", "WindChange"]


def _finite(value: object, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    if not math.isfinite(float(value)):
        raise ValueError(f"{name} must be finite, got {value}")
    return float(value)


@dataclass(frozen=True)
class WindChange:
    """One change of a layer's wind: a jump (``duration_s=0``) or a linear ramp.

    From ``time_s`` to ``time_s + duration_s`` the wind direction turns linearly by
    ``turn_deg`` and the speed goes linearly to ``speed``: a ramp turns the wind at a
    constant rate instead of passing through a slow wind, as a linear ramp of
    ``(vx, vy)`` would.

    Parameters
    ----------
    time_s : float
        Start of the change, seconds from the first frame (``>= 0``).
    turn_deg : float, optional
        Signed rotation of the wind direction in degrees, counterclockwise (from ``+x``
        towards ``+y``); 150 turns a ``(10, 0)`` m/s wind to point at 150 degrees.
    speed : float or None, optional
        Wind speed in m/s after the change; None keeps the speed.
    duration_s : float, optional
        Length of the ramp in seconds; 0 (default) is a jump at ``time_s``.

    Raises
    ------
    ValueError
        For a negative or non-finite time, duration or speed, or a non-finite turn.

    Examples
    --------
    >>> import lqgfourier as lf
    >>> lf.atmosphere.WindChange(1.0, turn_deg=90.0, duration_s=0.5).end_s
    1.5
    """

    time_s: float
    turn_deg: float = 0.0
    speed: float | None = None
    duration_s: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "time_s", check_positive(self.time_s, "time_s", allow_zero=True))
        object.__setattr__(self, "turn_deg", _finite(self.turn_deg, "turn_deg"))
        if self.speed is not None:
            object.__setattr__(self, "speed", check_positive(self.speed, "speed", allow_zero=True))
        duration = check_positive(self.duration_s, "duration_s", allow_zero=True)
        object.__setattr__(self, "duration_s", duration)

    @property
    def end_s(self) -> float:
        """Time at which the change is complete, ``time_s + duration_s``."""
        return self.time_s + self.duration_s


@dataclass(frozen=True)
class StrengthChange:
    """One change of a layer's strength (its Cn2 weight): a jump or a linear drift.

    From ``time_s`` to ``time_s + duration_s`` the layer's Cn2 weight goes linearly to
    ``factor`` times the layer's own ``cn2_weight``; its amplitude follows the square
    root. The other layers do not change, so the total ``r0`` of the atmosphere changes.

    Parameters
    ----------
    time_s : float
        Start of the change, seconds from the first frame (``>= 0``).
    factor : float
        Cn2 weight after the change, relative to the layer's ``cn2_weight`` (``>= 0``;
        0 switches the layer off).
    duration_s : float, optional
        Length of the drift in seconds. 0 (default) is a jump: the layer's contribution
        to the screen is rescaled from one frame to the next, the only discontinuity this
        schedule can make.

    Raises
    ------
    ValueError
        For a negative or non-finite time, factor or duration.

    Examples
    --------
    >>> import lqgfourier as lf
    >>> lf.atmosphere.StrengthChange(0.5, factor=2.0, duration_s=1.0).factor
    2.0
    """

    time_s: float
    factor: float
    duration_s: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "time_s", check_positive(self.time_s, "time_s", allow_zero=True))
        object.__setattr__(self, "factor", check_positive(self.factor, "factor", allow_zero=True))
        duration = check_positive(self.duration_s, "duration_s", allow_zero=True)
        object.__setattr__(self, "duration_s", duration)

    @property
    def end_s(self) -> float:
        """Time at which the change is complete, ``time_s + duration_s``."""
        return self.time_s + self.duration_s


def _ordered(changes: Sequence[WindChange | StrengthChange], kind: type, name: str) -> tuple:
    changes = tuple(changes)
    if not all(isinstance(c, kind) for c in changes):
        raise ValueError(f"{name} must be a sequence of lf.atmosphere.{kind.__name__}")
    for before, after in itertools.pairwise(changes):
        if after.time_s < before.end_s:
            raise ValueError(
                f"{name} changes must be in time order and must not overlap: one starts at "
                f"{after.time_s} s before the previous one ends at {before.end_s} s"
            )
    return changes


def _progress(change: WindChange | StrengthChange, times_s: np.ndarray) -> np.ndarray:
    """Fraction of ``change`` done at each time: 0 before it, 1 after it."""
    if change.duration_s == 0.0:
        return (times_s >= change.time_s).astype(float)
    return np.clip((times_s - change.time_s) / change.duration_s, 0.0, 1.0)


@dataclass(frozen=True)
class Schedule:
    """How one layer's wind and strength change along a run.

    Attach it to a layer with ``lf.atmosphere.BoilingLayer(..., schedule=...)`` or
    :func:`lqgfourier.atmosphere.with_schedule`. The layer's position is the integral of
    its velocity, so its turbulence moves continuously through every change.

    Parameters
    ----------
    wind : sequence of WindChange, optional
        Wind changes in time order, not overlapping.
    strength : sequence of StrengthChange, optional
        Strength changes in time order, not overlapping.

    Raises
    ------
    ValueError
        For changes of the wrong type, out of order or overlapping.

    Examples
    --------
    >>> import lqgfourier as lf
    >>> turn = lf.atmosphere.Schedule(wind=[lf.atmosphere.WindChange(1.0, turn_deg=90.0)])
    >>> vx, vy = turn.velocity(10.0, 0.0, [0.5, 1.5])
    >>> vx.round(6).tolist(), vy.round(6).tolist()
    ([10.0, 0.0], [0.0, 10.0])
    """

    wind: Sequence[WindChange] = ()
    strength: Sequence[StrengthChange] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "wind", _ordered(self.wind, WindChange, "wind"))
        object.__setattr__(self, "strength", _ordered(self.strength, StrengthChange, "strength"))

    @property
    def is_stationary(self) -> bool:
        """True when nothing changes."""
        return not self.wind and not self.strength

    def velocity(
        self, vx: float, vy: float, times_s: Sequence[float] | np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The layer's wind velocity at each time.

        Parameters
        ----------
        vx, vy : float
            Velocity before the first change, m/s.
        times_s : array_like
            Times in seconds from the first frame.

        Returns
        -------
        vx, vy : ndarray
            Velocities in m/s, shaped like ``times_s``.
        """
        times = np.asarray(times_s, dtype=float)
        level = math.hypot(vx, vy)
        speed = np.full(times.shape, level)
        angle = np.full(times.shape, math.atan2(vy, vx))
        for change in self.wind:
            done = _progress(change, times)
            target = level if change.speed is None else change.speed
            speed += done * (target - level)
            angle += done * math.radians(change.turn_deg)
            level = target
        return speed * np.cos(angle), speed * np.sin(angle)

    def strength_factor(self, times_s: Sequence[float] | np.ndarray) -> np.ndarray:
        """The layer's Cn2 weight at each time, relative to its ``cn2_weight``.

        Parameters
        ----------
        times_s : array_like
            Times in seconds from the first frame.

        Returns
        -------
        ndarray
            Factors ``>= 0`` shaped like ``times_s`` (1 before the first change).

        Examples
        --------
        >>> import lqgfourier as lf
        >>> drift = lf.atmosphere.StrengthChange(1.0, factor=3.0, duration_s=2.0)
        >>> lf.atmosphere.Schedule(strength=[drift]).strength_factor([0.0, 2.0, 5.0]).tolist()
        [1.0, 2.0, 3.0]
        """
        times = np.asarray(times_s, dtype=float)
        factor = np.ones(times.shape)
        level = 1.0
        for change in self.strength:
            factor += _progress(change, times) * (change.factor - level)
            level = change.factor
        return factor
