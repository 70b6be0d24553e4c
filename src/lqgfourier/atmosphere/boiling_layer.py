"""Boiling layers: a frozen-flow layer that also decorrelates, with an optional schedule."""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.validation import check_positive
from .profiles import Layer
from .schedule import Schedule

__all__ = ["BoilingLayer", "EddyTurnover"]


@dataclass(frozen=True)
class EddyTurnover:
    """Boiling time of each spatial frequency from Kolmogorov's eddy lifetime.

    In Kolmogorov's inertial range an eddy of size ``l`` moves at
    ``u(l) = u_rms (l / L0)^(1/3)`` and lives ``l / u(l)``. With ``l = 1 / f``,

    ``tau(f) = L0^(1/3) max(f, 1/L0)^(-2/3) / u_rms`` seconds,

    so small scales boil faster than large ones, and scales beyond the outer scale live
    as long as the outer scale does.

    Parameters
    ----------
    u_rms : float, optional
        Turbulent velocity of the outer scale in m/s (default 1, an assumption: about a
        tenth of the study's 7-29 m/s winds).
    L0 : float, optional
        Outer scale in metres (default 25, the study's).

    Raises
    ------
    ValueError
        If ``u_rms`` or ``L0`` is not a finite positive number.

    Examples
    --------
    >>> import lqgfourier as lf
    >>> tau = lf.atmosphere.EddyTurnover(u_rms=1.0, L0=25.0)
    >>> [round(float(t), 2) for t in tau([0.04, 1.0, 3.0])]  # 1/L0, 1 and 3 cycles/m
    [25.0, 2.92, 1.41]
    """

    u_rms: float = 1.0
    L0: float = 25.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "u_rms", check_positive(self.u_rms, "u_rms"))
        object.__setattr__(self, "L0", check_positive(self.L0, "L0"))

    def __call__(self, f_cycles_per_m: np.ndarray) -> np.ndarray:
        """Boiling time in seconds of each spatial frequency (cycles per metre)."""
        f = np.maximum(np.asarray(f_cycles_per_m, dtype=float), 1.0 / self.L0)
        return self.L0 ** (1 / 3) * f ** (-2 / 3) / self.u_rms


TauLike = float | Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class BoilingLayer:
    """One turbulent layer that translates with the wind and boils.

    Every spatial frequency ``f`` of the layer follows the AR(1) recursion of
    [Srinath2015]_, ``c(t + 1) = a(f) exp(-2 pi i (k vx + l vy) dt / D) c(t) + w(t)``,
    with ``a(f) = exp(-dt / tau_s(f))`` and ``w`` at the von Karman power times
    ``1 - a^2``; ``tau_s = inf`` is pure frozen flow.

    Parameters
    ----------
    vx, vy : float
        Wind velocity in m/s at the start of the run; the turbulence moves towards
        ``+x``/``+y`` (docs/conventions.rst).
    cn2_weight : float, optional
        Relative Cn2 weight, as for :class:`~lqgfourier.atmosphere.Layer`.
    height_m : float, optional
        Altitude in metres (recorded only).
    tau_s : float or callable, optional
        Boiling time constant in seconds: one value for every spatial frequency
        (``math.inf``, the default, does not boil), or a function of the spatial
        frequency ``|f| > 0`` in cycles per metre returning seconds, such as
        :class:`EddyTurnover`: a k-dependent ``alpha``.
    schedule : Schedule or None, optional
        How the wind and the strength change along the run; None keeps them constant.

    Raises
    ------
    ValueError
        For a non-finite velocity or height, ``cn2_weight <= 0``, a ``tau_s`` that is
        neither a positive number nor callable, or a ``schedule`` of the wrong type.

    References
    ----------
    .. [Srinath2015] S. Srinath, L. A. Poyneer, A. R. Rudy, S. M. Ammons, "Computationally
       efficient autoregressive method for generating phase screens with frozen flow and
       turbulence in optical simulations", Optics Express 23, 33335 (2015).

    Examples
    --------
    >>> import lqgfourier as lf
    >>> layer = lf.atmosphere.BoilingLayer(2.0, 13.5, tau_s=0.5)
    >>> round(float(layer.alpha([1.0], dt=5e-4)[0]), 6)  # exp(-0.5 ms / 0.5 s)
    0.999
    """

    vx: float
    vy: float
    cn2_weight: float = 1.0
    height_m: float = 0.0
    tau_s: TauLike = math.inf
    schedule: Schedule | None = None

    def __post_init__(self) -> None:
        # The frozen-flow record validates the shared fields the same way everywhere.
        base = Layer(self.vx, self.vy, cn2_weight=self.cn2_weight, height_m=self.height_m)
        for name in ("vx", "vy", "cn2_weight", "height_m"):
            object.__setattr__(self, name, getattr(base, name))
        if not callable(self.tau_s):
            tau = self.tau_s
            if not (isinstance(tau, numbers.Real) and not isinstance(tau, bool) and tau > 0):
                raise ValueError(
                    f"tau_s must be a positive time in seconds (math.inf: no boiling) or a "
                    f"function of the spatial frequency, got {tau!r}"
                )
            object.__setattr__(self, "tau_s", float(tau))
        if self.schedule is not None and not isinstance(self.schedule, Schedule):
            raise ValueError(
                f"schedule must be an lf.atmosphere.Schedule or None, got {self.schedule!r}"
            )

    @classmethod
    def from_layer(
        cls,
        layer: Layer | BoilingLayer,
        *,
        tau_s: TauLike = math.inf,
        schedule: Schedule | None = None,
    ) -> BoilingLayer:
        """The boiling version of a frozen-flow :class:`~lqgfourier.atmosphere.Layer`.

        Parameters
        ----------
        layer : Layer or BoilingLayer
            Velocity, weight and height to copy.
        tau_s : float or callable, optional
            Boiling time constant, as in the class.
        schedule : Schedule or None, optional
            Wind and strength changes, as in the class.

        Returns
        -------
        BoilingLayer

        Examples
        --------
        >>> import lqgfourier as lf
        >>> lf.atmosphere.BoilingLayer.from_layer(lf.atmosphere.Layer(3.0, 4.0)).is_frozen
        True
        """
        if isinstance(layer, BoilingLayer):
            return cls(layer.vx, layer.vy, layer.cn2_weight, layer.height_m, tau_s, schedule)
        if not isinstance(layer, Layer):
            raise ValueError(f"layer must be an lf.atmosphere.Layer, got {layer!r}")
        return cls(layer.vx, layer.vy, layer.cn2_weight, layer.height_m, tau_s, schedule)

    @property
    def is_frozen(self) -> bool:
        """True when the layer does not boil (``tau_s`` is infinite)."""
        return not callable(self.tau_s) and math.isinf(self.tau_s)

    def alpha(self, f_cycles_per_m: Any, *, dt: float) -> np.ndarray:
        """The boiling factor ``a(f) = exp(-dt / tau_s(f))`` of each spatial frequency.

        Parameters
        ----------
        f_cycles_per_m : array_like
            Spatial frequencies ``|f| > 0`` in cycles per metre.
        dt : float
            Time between frames in seconds.

        Returns
        -------
        ndarray
            Factors in ``(0, 1]`` shaped like ``f_cycles_per_m`` (1: no boiling).

        Raises
        ------
        ValueError
            If a callable ``tau_s`` returns values of another shape, NaN, or ``<= 0``.
        """
        dt = check_positive(dt, "dt")
        f = np.asarray(f_cycles_per_m, dtype=float)
        if callable(self.tau_s):
            tau = np.asarray(self.tau_s(f), dtype=float)
            if tau.shape != f.shape or np.any(np.isnan(tau)) or np.any(tau <= 0):
                raise ValueError(
                    f"tau_s({self.tau_s!r}) must return positive times in seconds (inf: "
                    "no boiling), one per spatial frequency"
                )
        else:
            tau = np.full(f.shape, float(self.tau_s))
        return np.exp(-dt / tau)
