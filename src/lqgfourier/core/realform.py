"""The real 2x2 form of complex matrices and filters.

python-control and filterpy silently drop imaginary parts (docs/conventions.rst), so a
complex number ``a + ib`` acting on a complex signal is handed to them as the real map
``[[a, -b], [b, a]]`` acting on ``(Re, Im)``. This module is the one place that builds it,
for matrices (state spaces) and for transfer functions.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import control

__all__ = ["complex_form", "real_form", "real_transfer_function", "real_vector"]


def real_form(matrix: np.ndarray) -> np.ndarray:
    """Real form of a complex matrix: each entry ``a + ib`` becomes ``[[a, -b], [b, a]]``.

    Parameters
    ----------
    matrix : array_like, shape (m, n)
        Complex (or real) matrix; a scalar or 1-D array is taken as ``(1, n)``.

    Returns
    -------
    ndarray, float64, shape (2m, 2n)
        Ordered so that the real vector of a complex ``x`` is
        ``(Re x_1, Im x_1, Re x_2, Im x_2, ...)`` and ``real_form(A) @ real_vec(x)``
        is ``real_vec(A @ x)``.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.core import real_form
    >>> real_form(0.5 * np.exp(0.5j * np.pi)).round(12).tolist()
    [[0.0, -0.5], [0.5, 0.0]]
    """
    m = np.atleast_2d(np.asarray(matrix, dtype=complex))
    out = np.empty((2 * m.shape[0], 2 * m.shape[1]))
    out[0::2, 0::2] = m.real
    out[0::2, 1::2] = -m.imag
    out[1::2, 0::2] = m.imag
    out[1::2, 1::2] = m.real
    return out


def complex_form(matrix: np.ndarray) -> np.ndarray:
    """Inverse of :func:`real_form`: the complex ``(m, n)`` matrix of a ``(2m, 2n)`` one.

    Parameters
    ----------
    matrix : array_like, shape (2m, 2n)
        A real form, entries ordered as :func:`real_form` orders them.

    Returns
    -------
    ndarray, complex, shape (m, n)

    Raises
    ------
    ValueError
        If ``matrix`` is not 2-D with even sides.
    """
    r = np.asarray(matrix, dtype=float)
    if r.ndim != 2 or r.shape[0] % 2 or r.shape[1] % 2:
        raise ValueError(f"matrix must be 2-D with even sides, got shape {r.shape}")
    return r[0::2, 0::2] + 1j * r[1::2, 0::2]


def real_vector(x: np.ndarray) -> np.ndarray:
    """Interleaved ``(Re x_1, Im x_1, ...)`` of a complex vector (last axis).

    Parameters
    ----------
    x : array_like, shape (..., n)
        Complex (or real) values.

    Returns
    -------
    ndarray, float64, shape (..., 2n)
    """
    x = np.asarray(x, dtype=complex)
    out = np.empty((*x.shape[:-1], 2 * x.shape[-1]))
    out[..., 0::2] = x.real
    out[..., 1::2] = x.imag
    return out


def real_transfer_function(
    num: np.ndarray, den: np.ndarray, dt: float
) -> control.TransferFunction:
    """The real 2x2 form ``[[Re H, -Im H], [Im H, Re H]]`` of ``H = num / den``.

    With a complex ``den`` the four entries share the real denominator
    ``den conj(den)`` (``Re H = Re(num conj(den)) / |den|^2``); with a real ``den`` they
    keep ``den``. Coefficients are python-control's: highest power first.

    Parameters
    ----------
    num, den : array_like, 1-D
        Numerator and denominator coefficients (complex or real).
    dt : float
        Sampling time in seconds (a discrete system).

    Returns
    -------
    control.TransferFunction
        Two inputs ``(Re u, Im u)`` and two outputs ``(Re y, Im y)``.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.core import real_transfer_function
    >>> tf = real_transfer_function(np.array([1j, 0.0]), np.array([1.0, -0.5]), 1e-3)
    >>> np.asarray(tf(1.0)).real.round(12).tolist()  # H(1) = 2i
    [[0.0, -2.0], [2.0, 0.0]]
    """
    import control

    num = np.asarray(num)
    den = np.asarray(den)
    if np.iscomplexobj(den):
        cross = np.convolve(num, np.conj(den))
        den_real = np.convolve(den, np.conj(den)).real
    else:
        cross = num.astype(complex)
        den_real = den.astype(float)
    re, im = cross.real, cross.imag
    return control.tf([[re, -im], [im, re]], [[den_real, den_real], [den_real, den_real]], dt)
