"""Turbulence profiles: the :class:`Layer` record and the study's presets."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.validation import SeedLike, as_generator, check_finite, check_positive

__all__ = ["MAUNAKEA", "PRESETS", "CacheWarning", "Layer", "profile"]


class CacheWarning(UserWarning):
    """A cache file was unusable (corrupt or unreadable) and is being regenerated."""


@dataclass(frozen=True)
class Layer:
    """One frozen-flow turbulent layer.

    Parameters
    ----------
    vx, vy : float
        Wind velocity in m/s; the turbulence moves towards +x/+y,
        ``phi(x, y, t + s) = phi(x - vx s, y - vy s, t)`` (see the conventions page,
        docs/conventions.rst).
    cn2_weight : float, optional
        Relative Cn2 weight; the weights of an atmosphere are scaled so that all layers
        together give the requested ``r0``.
    height_m : float, optional
        Altitude in metres (recorded; without scintillation it does not change the screens).

    Raises
    ------
    ValueError
        Naming the field: a velocity or the height that is not a finite number (a
        string, NaN), or ``cn2_weight <= 0``.

    Examples
    --------
    >>> import lqgfourier as lf
    >>> lf.atmosphere.Layer(3.0, 4.0).speed
    5.0
    """

    vx: float
    vy: float
    cn2_weight: float = 1.0
    height_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("vx", "vy", "height_m"):
            object.__setattr__(self, name, check_finite(getattr(self, name), f"Layer {name}"))
        weight = check_positive(self.cn2_weight, "Layer cn2_weight")
        object.__setattr__(self, "cn2_weight", weight)

    @property
    def speed(self) -> float:
        """Wind speed in m/s."""
        return math.hypot(self.vx, self.vy)


@dataclass(frozen=True)
class _Profile:
    speeds: tuple[float, ...]
    heights_m: tuple[float, ...]
    cn2_weights: tuple[float, ...]


MAUNAKEA = _Profile(
    speeds=(6.7, 13.9, 20.8, 29.0, 29.0, 29.0, 29.0),
    heights_m=(0.0, 2100.0, 4100.0, 6500.0, 9000.0, 12000.0, 14800.0),
    # The study's table (x 1e-12) gives another r0 than the one it simulates, so the values
    # are relative weights (the theory page, docs/theory.rst, has the arithmetic).
    cn2_weights=(0.369, 0.219, 0.127, 0.101, 0.046, 0.111, 0.027),
)


"""The Neyman (2004) Maunakea profile of the study: speeds, heights, relative Cn2."""


PRESETS = ("single-7", "single-14", "maunakea")


"""Names accepted by :func:`profile` and :func:`simulate`."""


def profile(name: str, *, seed: SeedLike = None) -> tuple[Layer, ...]:
    """Layers of a preset atmosphere.

    Parameters
    ----------
    name : {"single-7", "single-14", "maunakea"}
        Preset name.
    seed : int, Generator or None
        Draws the random wind directions of ``"maunakea"`` (uniform in [0, 2 pi)).
        :func:`simulate` calls this with its own generator first, so
        ``profile("maunakea", seed=s)`` returns the layers of ``simulate("maunakea", seed=s)``.

    Returns
    -------
    tuple of Layer

    Raises
    ------
    ValueError
        For an unknown ``name``.

    Examples
    --------
    >>> import lqgfourier as lf
    >>> lf.atmosphere.profile("single-14")
    (Layer(vx=2.0, vy=13.5, cn2_weight=1.0, height_m=0.0),)
    >>> [round(layer.speed, 1) for layer in lf.atmosphere.profile("maunakea", seed=0)]
    [6.7, 13.9, 20.8, 29.0, 29.0, 29.0, 29.0]
    """
    if name == "single-7":
        return (Layer(2.13, 6.67),)
    if name == "single-14":
        return (Layer(2.0, 13.5),)
    if name == "maunakea":
        rng = as_generator(seed)
        angles = rng.uniform(0.0, 2 * np.pi, size=len(MAUNAKEA.speeds))
        return tuple(
            Layer(s * math.cos(a), s * math.sin(a), cn2_weight=w, height_m=h)
            for s, a, w, h in zip(
                MAUNAKEA.speeds, angles, MAUNAKEA.cn2_weights, MAUNAKEA.heights_m, strict=True
            )
        )
    raise ValueError(
        f"unknown atmosphere profile {name!r}; choose one of {', '.join(PRESETS)} "
        "or pass a list of lf.atmosphere.Layer"
    )
