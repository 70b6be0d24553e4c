r"""The classic AO (leaky) integrator, expressed as an open-loop predictor.

An AO integrator drives the deformable mirror from the measured residual ``e``:

.. math:: u[t] = (1 - \ell)\, u[t-1] + g\, e[t], \qquad
          K(z) = \frac{g}{1 - (1 - \ell) z^{-1}},

and the command ``u[t]`` reaches the mirror ``lag`` frames later. Written on the
pseudo-open-loop measurement ``x = e + z^{-lag} u`` the same loop is the predictor

.. math:: H(z) = \frac{K}{1 + z^{-lag} K} = \frac{g}{1 - (1 - \ell) z^{-1} + g z^{-lag}},

so :class:`LeakyIntegrator` replays in open loop exactly as the integrator behaves in
closed loop with a perfect DM, and the analysis layer (rejection, margins) treats it like
any other predictor.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy.signal import lfilter, lfilter_zi

from ..core.data import DataSet
from ..core.validation import check_positive
from .base import BasePredictor, ModeLike

if TYPE_CHECKING:
    import control

__all__ = ["LeakyIntegrator", "leaky_integrator_coefficients"]


def leaky_integrator_coefficients(
    gain: float, leak: float, lag: int
) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator of ``H(z)`` in powers of ``z**-1``.

    Parameters
    ----------
    gain : float
        Integrator gain ``g``.
    leak : float
        Leak ``l`` in [0, 1]; the integrator forgets ``l`` of its command each frame.
    lag : int
        Frames between the measurement and the corrected frame.

    Returns
    -------
    b, a : ndarray, shape (lag + 1,)
        ``H(z) = sum(b[j] z**-j) / sum(a[j] z**-j)``: ``b = [g, 0, ...]`` and
        ``a = [1, -(1 - l), 0, ..., g]`` (``a[lag] += g``), the form
        :func:`scipy.signal.lfilter` takes. The same arrays are the coefficients in
        descending powers of ``z`` after multiplying through by ``z**lag``.

    Examples
    --------
    >>> from lqgfourier.predictors.leaky import leaky_integrator_coefficients
    >>> b, a = leaky_integrator_coefficients(0.4, 0.0, 2)
    >>> b.tolist(), a.tolist()
    ([0.4, 0.0, 0.0], [1.0, -1.0, 0.4])
    """
    b = np.zeros(lag + 1)
    b[0] = gain
    a = np.zeros(lag + 1)
    a[0] = 1.0
    a[1] -= 1.0 - leak
    a[lag] += gain
    return b, a


# A pole this close to the unit circle is a marginal loop: it rings for ever.
_STABLE_RADIUS = 1.0 - 1e-12


def _spectral_radius(a: np.ndarray) -> float:
    """Largest pole modulus of ``1 / sum(a[j] z**-j)`` (the roots of ``a`` in ``z``)."""
    roots = np.roots(a)
    return float(np.max(np.abs(roots))) if roots.size else 0.0


def _stable_gain_limit(leak: float, lag: int) -> float:
    """The gain at which ``H`` becomes unstable, by bisection (stable on (0, limit))."""

    def stable(gain: float) -> bool:
        return _spectral_radius(leaky_integrator_coefficients(gain, leak, lag)[1]) < 1.0

    low, high = 0.0, 1.0
    while stable(high) and high < 1e6:
        low, high = high, 2 * high
    for _ in range(60):
        middle = 0.5 * (low + high)
        low, high = (middle, high) if stable(middle) else (low, middle)
    return low


class LeakyIntegrator(BasePredictor):
    r"""Classic AO integrator ``K = g / (1 - (1 - leak) z^-1)`` as a predictor.

    Through the protocol it is the equivalent predictor on the pseudo-open-loop signal,
    ``H = K / (1 + z^-lag K)``, so its open-loop replay equals the closed loop of the
    integrator with a perfect DM. With ``lag = 2`` and no leak the closed loop is stable
    for ``0 < gain < 1`` (the roots of ``z**2 - z + gain``); the reference study's
    quasi-integrator (:class:`~lqgfourier.Integrator`) is the separate ``H = 1``.

    Parameters
    ----------
    gain : float, optional
        Integrator gain ``g > 0`` (default 0.5).
    leak : float, optional
        Leak in [0, 1] (default 0: a pure integrator); ``leak = 1`` is a proportional
        controller.
    lag : int, optional
        Frames between the newest measurement and the corrected frame (default 2).
    warm_start : bool, optional
        Start the loop converged on the first frame it sees (default True): the command
        history begins at the steady state ``gain / (gain + leak)`` times that frame, as
        if the loop had been closed on it before the replay began. With False the
        commands start at zero, and the start-up transient (hundreds of nm on a
        micron-scale wavefront, decaying over ~1/gain frames) enters the residual.

    Attributes
    ----------
    kind_ : {"screens", "modes"}
        Kind of the training data.
    frame_shape_ : tuple of int
        Shape of one frame of the training data.
    dt_ : float
        Frame time of the training data, seconds.
    b_, a_ : ndarray, shape (lag + 1,)
        Coefficients of ``H(z)`` in powers of ``z**-1``
        (:func:`leaky_integrator_coefficients`).
    spectral_radius_ : float
        Largest modulus of the poles of ``H``; :meth:`predict` refuses an unstable
        predictor (``>= 1``), whose open-loop replay would grow without bound. The fit
        and the analysis functions accept it (they show the instability), and so does
        :meth:`step`, whose closed loop with a real DM gain may be stable.

    References
    ----------
    .. [Madec1999] P.-Y. Madec, "Control techniques", ch. 6 of F. Roddier (ed.),
       *Adaptive Optics in Astronomy*, Cambridge University Press (1999).

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> data = lf.Modes(np.ones((6, 1)), dt=1e-3)
    >>> p = lf.LeakyIntegrator(gain=0.5, lag=1, warm_start=False).fit(data)
    >>> p.predict(data)[:, 0].tolist()  # a step: the loop converges geometrically
    [nan, 0.5, 0.75, 0.875, 0.9375, 0.96875]
    >>> lf.LeakyIntegrator(gain=0.5, lag=1).fit(data).predict(data)[:, 0].tolist()
    [nan, 1.0, 1.0, 1.0, 1.0, 1.0]
    """

    _history: np.ndarray | None = None

    def __init__(
        self, *, gain: float = 0.5, leak: float = 0.0, lag: int = 2, warm_start: bool = True
    ) -> None:
        self.gain = gain
        self.leak = leak
        self.lag = lag
        self.warm_start = warm_start

    def _check_params(self) -> None:
        check_positive(self.gain, "gain")
        leak = check_positive(self.leak, "leak", allow_zero=True)
        if leak > 1.0:
            raise ValueError(f"leak must lie in [0, 1], got {leak}; 0 is a pure integrator")
        if not isinstance(self.warm_start, bool | np.bool_):
            raise ValueError(f"warm_start must be True or False, got {self.warm_start!r}")

    def _fit(self, data: DataSet) -> None:
        self.b_, self.a_ = leaky_integrator_coefficients(
            float(self.gain), float(self.leak), self._validated_lag()
        )
        self.spectral_radius_ = _spectral_radius(self.a_)

    def _predict(self, data: DataSet) -> np.ndarray:
        # An unstable H grows without bound (to 1e67 nm and beyond) instead of predicting;
        # the fit itself is kept, so that the analysis layer can show why.
        if not self.spectral_radius_ < _STABLE_RADIUS:
            limit = _stable_gain_limit(float(self.leak), self.lag)
            raise ValueError(
                f"{self!r} is unstable (pole modulus {self.spectral_radius_:.4g} >= 1): its "
                f"predictions would grow without bound; at lag {self.lag} and leak "
                f"{float(self.leak):g} choose 0 < gain < {limit:.4g}"
            )
        out = self._nan_output(data)
        lag = self.lag
        if data.n_frames > lag:
            x = np.asarray(data.array[:-lag], dtype=out.dtype)
            if self.warm_start:
                # lfilter_zi: the filter state of a unit step held forever; scaled by the
                # first frame it is the loop converged on that frame.
                zi = lfilter_zi(self.b_, self.a_).reshape(-1, *([1] * (x.ndim - 1)))
                out[lag:], _ = lfilter(self.b_, self.a_, x, axis=0, zi=zi * x[:1])
            else:
                out[lag:] = lfilter(self.b_, self.a_, x, axis=0)
        return out

    def _step(self, frame: np.ndarray) -> np.ndarray:
        # u[t] = (1 - leak) u[t-1] + gain (frame - u[t-lag]): the integrator acting on the
        # residual that the command issued lag frames ago leaves.
        dtype = np.result_type(frame.dtype, np.float64)
        if self._history is None:
            self._history = np.zeros((self.lag, *frame.shape), dtype=dtype)
            if self.warm_start:
                self._history[:] = self.gain / (self.gain + self.leak) * frame
        elif dtype != self._history.dtype:
            self._history = self._history.astype(np.result_type(dtype, self._history.dtype))
        history = self._history  # history[j] = u[t-1-j]
        residual = frame - history[self.lag - 1]
        command = (1.0 - self.leak) * history[0] + self.gain * residual
        history[1:] = history[:-1].copy()
        history[0] = command
        return np.array(command, copy=True)

    def _reset(self) -> None:
        self._history = None

    def _transfer_function(self, mode: ModeLike) -> control.TransferFunction:
        import control

        return control.tf(self.b_, self.a_, self.dt_)
