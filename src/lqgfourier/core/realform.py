"""The real 2x2 form of complex matrices and filters, for libraries that take real numbers only."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    pass

__all__ = ["complex_form", "real_form", "real_vector"]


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
    """Inverse of :func:`real_form`: the complex ``(m, n)`` matrix of a ``(2m, 2n)`` one."""
    r = np.asarray(matrix, dtype=float)
    if r.ndim != 2 or r.shape[0] % 2 or r.shape[1] % 2:
        raise ValueError(f"matrix must be 2-D with even sides, got shape {r.shape}")
    return r[0::2, 0::2] + 1j * r[1::2, 0::2]


def real_vector(x: np.ndarray) -> np.ndarray:
    """Interleaved ``(Re x_1, Im x_1, ...)`` of a complex vector (last axis)."""
    x = np.asarray(x, dtype=complex)
    out = np.empty((*x.shape[:-1], 2 * x.shape[-1]))
    out[..., 0::2] = x.real
    out[..., 1::2] = x.imag
    return out
