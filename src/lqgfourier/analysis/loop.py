"""The equivalent closed loop of a predictor with a DM gain."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core.realform import real_form, real_transfer_function
from ..predictors.base import ModeLike, Predictor
from .filters import (
    _Bank,
    _check_freqs,
    _check_gain,
    _evaluate,
    _Filter,
    _filter_of,
    _lag_of,
    _loop_matrix,
    _loop_poles,
    _pad_to,
    _shift,
)

__all__ = ["ClosedLoop", "closed_loop"]


# --------------------------------------------------------------------------------------
# Closed loop
# --------------------------------------------------------------------------------------
def _loop_polynomials(
    num: np.ndarray, den: np.ndarray, lag: int, dm_gain: float
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Coefficient pairs (powers of ``z**-1``) of H, K, L, S and the characteristic one."""
    delayed = _shift(num, lag)
    size = max(delayed.shape[-1], den.shape[-1])
    d = _pad_to(den, size)
    delayed = _pad_to(delayed, size)
    den_k = d - delayed
    char = d - (1.0 - dm_gain) * delayed
    return {
        "H": (num, den),
        "K": (_pad_to(num, size), den_k),
        "L": (dm_gain * delayed, den_k),
        "S": (den_k, char),
    }


def _poly_tf(num: np.ndarray, den: np.ndarray, dt: float, is_complex: bool) -> Any:
    """A transfer function from ``z**-1`` coefficients; the real 2x2 form if complex."""
    import control

    size = max(num.size, den.size)
    num, den = _pad_to(num, size), _pad_to(den, size)
    if not is_complex:
        return control.tf(np.real(num), np.real(den), dt)
    return real_transfer_function(num, np.asarray(den, dtype=complex), dt)


def _ss_tf(
    a: np.ndarray, b: np.ndarray, c: np.ndarray, d: complex, dt: float, is_complex: bool
) -> Any:
    """A transfer function of a complex SISO state space; the real 2x2 form if complex."""
    import control

    if not is_complex:
        sys = control.ss(a.real, b.real[:, None], c.real[None, :], [[float(np.real(d))]], dt)
    else:
        sys = control.ss(
            real_form(a),
            real_form(b[:, None]),
            real_form(c[None, :]),
            real_form(np.array([[d]])),
            dt,
        )
    return control.ss2tf(sys)


def _state_space_loop_tfs(filt: _Filter, lag: int, dm_gain: float) -> dict[str, Any]:
    """H, K, L, S of a state-space filter, built as state spaces, then as transfer functions."""
    a, b, c, d = (x[0] for x in _Bank.of([filt]).state_space())
    n = b.size
    # K: H's input is e plus its own output delayed by lag (states [s; q]).
    ak = _loop_matrix((a[None], b[None], c[None], d[None]), lag, 1.0)[0]
    bk = np.concatenate([b, [d], np.zeros(lag - 1)])
    ck = np.concatenate([c, np.zeros(lag)])
    ck[-1] += d
    # L = g z^-lag K: K's output through another delay line (states [s; q; r]).
    size = n + 2 * lag
    al = np.zeros((size, size), dtype=complex)
    al[: n + lag, : n + lag] = ak
    al[n + lag, : n + lag] = ck
    if lag > 1:
        al[np.arange(n + lag + 1, size), np.arange(n + lag, size - 1)] = 1.0
    bl = np.concatenate([bk, [d], np.zeros(lag - 1)])
    cl = np.zeros(size, dtype=complex)
    cl[-1] = dm_gain
    # S = 1 / (1 + L): unit negative feedback around L (whose direct term is 0).
    as_ = al - np.outer(bl, cl)
    dt, cx = filt.dt, filt.is_complex
    return {
        "H": _ss_tf(a, b, c, d, dt, cx),
        "K": _ss_tf(ak, bk, ck, d, dt, cx),
        "L": _ss_tf(al, bl, cl, 0.0, dt, cx),
        "S": _ss_tf(as_, bl, -cl, 1.0, dt, cx),
    }


@dataclass(frozen=True, eq=False)
class ClosedLoop:
    """The loop of one predictor on one mode with a DM gain ``dm_gain``.

    Attributes
    ----------
    H, K, L, S : control.TransferFunction
        Predictor, equivalent controller, loop and sensitivity (module docstring),
        discrete with ``dt``. SISO for real filters; for complex filters the real 2x2 form
        ``[[Re, -Im], [Im, Re]]`` on ``(Re c, Im c)`` (python-control drops imaginary
        coefficients). For filters given as state spaces of high order, polynomial
        coefficients lose precision; :meth:`response` evaluates the complex scalar
        response accurately in every case.
    poles : ndarray, complex
        Closed-loop poles in ``z``, the roots of ``D - (1 - g) z**-lag N`` (for state
        spaces, the eigenvalues of the loop's state matrix, which include poles at 0 of the
        delay line).
    stable : bool
        All poles strictly inside the unit circle.
    dm_gain : float
        DM/WFS gain ``g`` of the plant.
    lag : int
        Frames of delay.
    dt : float
        Frame time, seconds.
    mode : int or (int, int)
        The mode.
    is_complex : bool
        Whether the filter has complex coefficients.
    """

    H: Any
    K: Any
    L: Any
    S: Any
    poles: np.ndarray
    stable: bool
    dm_gain: float
    lag: int
    dt: float
    mode: ModeLike
    is_complex: bool
    _filter: _Filter = field(repr=False)

    def response(self, which: str, freqs_hz: Any) -> np.ndarray:
        """Complex response of one of the loop's transfer functions.

        Parameters
        ----------
        which : {"H", "K", "L", "S"}
            Predictor, controller, loop or sensitivity.
        freqs_hz : array_like
            Frequencies in Hz.

        Returns
        -------
        ndarray, complex, shaped like ``freqs_hz``

        Raises
        ------
        ValueError
            For another ``which``.
        """
        if which not in ("H", "K", "L", "S"):
            raise ValueError(f"which must be one of ['H', 'K', 'L', 'S'], got {which!r}")
        w = np.exp(-2j * np.pi * _check_freqs(freqs_hz) * self.dt)
        h = _evaluate(self._filter, w)
        x = w**self.lag * h
        g = self.dm_gain
        with np.errstate(divide="ignore", invalid="ignore"):
            return {
                "H": h,
                "K": h / (1.0 - x),
                "L": g * x / (1.0 - x),
                "S": (1.0 - x) / (1.0 - (1.0 - g) * x),
            }[which]


def closed_loop(p: Predictor, *, mode: ModeLike, dm_gain: float = 1.0) -> ClosedLoop:
    """Closed loop of a fitted predictor on one mode, with the plant ``g z**-lag``.

    Parameters
    ----------
    p : Predictor
        A fitted predictor.
    mode : (k, l) or int
        Fourier mode for Screens, column index for Modes.
    dm_gain : float, optional
        DM/WFS gain ``g`` (default 1, the nominal loop where ``S = R``).

    Returns
    -------
    ClosedLoop

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> p = lf.LeakyIntegrator(gain=0.4, lag=2).fit(lf.Modes(np.zeros((4, 1)), dt=5e-4))
    >>> cl = lf.closed_loop(p, mode=0)
    >>> np.sort_complex(np.round(cl.poles, 6)).tolist(), cl.stable  # roots of z^2 - z + 0.4
    ([(0.5-0.387298j), (0.5+0.387298j)], True)
    """
    dm_gain = _check_gain(dm_gain)
    filt = _filter_of(p, mode)
    lag = _lag_of(p)
    if filt.from_state_space:
        tfs = _state_space_loop_tfs(filt, lag, dm_gain)
        poles = _loop_poles(_Bank.of([filt]), lag, 1.0 - dm_gain)[0]
    else:
        polys = _loop_polynomials(filt.num, filt.den, lag, dm_gain)
        tfs = {name: _poly_tf(n, d, filt.dt, filt.is_complex) for name, (n, d) in polys.items()}
        # Trailing zero coefficients are padding (poles at z = 0 of the z**-1 form).
        poles = np.roots(np.trim_zeros(polys["S"][1], "b")).astype(complex)
    stable = bool(np.all(np.abs(poles) < 1.0))
    return ClosedLoop(
        tfs["H"],
        tfs["K"],
        tfs["L"],
        tfs["S"],
        poles,
        stable,
        dm_gain,
        lag,
        filt.dt,
        mode,
        filt.is_complex,
        filt,
    )
