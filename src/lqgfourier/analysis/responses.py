"""Frequency responses of a predictor: rejection and noise transfer."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..predictors.base import ModeLike, Predictor
from .filters import _check_freqs, _evaluate, _Filter, _filter_of, _lag_of

__all__ = ["FrequencyResponse", "frequency_response", "noise_transfer", "rejection"]


# --------------------------------------------------------------------------------------
# Frequency responses
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class FrequencyResponse:
    """``H`` and ``R`` of one predictor on one mode, evaluated at given frequencies.

    Attributes
    ----------
    freqs_hz : ndarray
        Frequencies in Hz.
    noise_transfer : ndarray, complex
        ``H(z)`` at ``z = exp(2 pi i f dt)``, shaped like ``freqs_hz``.
    rejection : ndarray, complex
        ``R(z) = 1 - z**-lag H(z)``.
    name : str
        Label (the predictor's class name by default).
    mode : int or (int, int)
        The mode.
    lag : int
        The predictor's lag.
    dt : float
        Frame time, seconds.
    """

    freqs_hz: np.ndarray
    noise_transfer: np.ndarray
    rejection: np.ndarray
    name: str
    mode: ModeLike
    lag: int
    dt: float


def _response(filt: _Filter, lag: int, freqs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    w = np.exp(-2j * np.pi * freqs * filt.dt)
    h = _evaluate(filt, w)
    return h, 1.0 - w**lag * h


def frequency_response(
    p: Predictor, freqs_hz: Any, *, mode: ModeLike, name: str | None = None
) -> FrequencyResponse:
    """Noise transfer ``H`` and rejection ``R`` of a fitted predictor on one mode.

    Parameters
    ----------
    p : Predictor
        A fitted predictor (its ``state_space(mode)`` if it has one, as PFC does, else
        its ``transfer_function(mode)``, and its ``lag`` are used).
    freqs_hz : array_like
        Frequencies in Hz (any shape; negative ones matter for complex modes).
    mode : (k, l) or int
        Fourier mode for Screens, column index for Modes.
    name : str, optional
        Label for plots (default: the class name).

    Returns
    -------
    FrequencyResponse

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> p = lf.Integrator(lag=2).fit(lf.Modes(np.zeros((4, 1)), dt=5e-4))
    >>> r = lf.frequency_response(p, [0.0, 500.0], mode=0)
    >>> np.round(np.abs(r.rejection), 12).tolist()  # |1 - exp(-2 pi i f lag dt)|
    [0.0, 2.0]
    """
    freqs = _check_freqs(freqs_hz)
    filt = _filter_of(p, mode)
    lag = _lag_of(p)
    h, r = _response(filt, lag, freqs)
    return FrequencyResponse(freqs, h, r, name or type(p).__name__, mode, lag, filt.dt)


def rejection(p: Predictor, freqs_hz: Any, *, mode: ModeLike) -> np.ndarray:
    """Complex rejection ``R = 1 - z**-lag H(z)``, ``z = exp(2 pi i f dt)``, on one mode.

    Parameters
    ----------
    p : Predictor
        A fitted predictor.
    freqs_hz : array_like
        Frequencies in Hz.
    mode : (k, l) or int
        Fourier mode for Screens, column index for Modes.

    Returns
    -------
    ndarray, complex
        ``R``, shaped like ``freqs_hz``: the open-loop residual of a pure tone of that
        frequency relative to the tone.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> p = lf.LeakyIntegrator(gain=0.5, lag=1).fit(lf.Modes(np.zeros((4, 1)), dt=1e-3))
    >>> complex(np.round(lf.rejection(p, 0.0, mode=0), 12))  # an integrator rejects DC
    0j
    """
    return frequency_response(p, freqs_hz, mode=mode).rejection


def noise_transfer(p: Predictor, freqs_hz: Any, *, mode: ModeLike) -> np.ndarray:
    """Complex noise transfer ``H(z)`` at ``z = exp(2 pi i f dt)`` on one mode.

    The measurement noise ``v`` reaches the residual as ``-z**-lag H v``, so ``|H|`` is
    its gain.

    Parameters
    ----------
    p : Predictor
        A fitted predictor.
    freqs_hz : array_like
        Frequencies in Hz.
    mode : (k, l) or int
        Fourier mode for Screens, column index for Modes.

    Returns
    -------
    ndarray, complex
        ``H``, shaped like ``freqs_hz``.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> p = lf.LeakyIntegrator(gain=0.5, lag=1).fit(lf.Modes(np.zeros((4, 1)), dt=1e-3))
    >>> complex(np.round(lf.noise_transfer(p, 0.0, mode=0), 12))  # H(1) = g / g
    (1+0j)
    """
    return frequency_response(p, freqs_hz, mode=mode).noise_transfer
