"""The fitted EOF filter applied to histories, and its per-mode FIR view.

The filter acts on the stacked history ``h(t) = [x(t), x(t-1), ..., x(t - n + 1)]`` of
``p`` features each: a dense ``(p, n p)`` matrix for the global EOF, a sparse one of the
same shape for the local EOF (each pixel from its neighbourhood), so that one product per
chunk of frames applies the whole filter.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..core.realform import real_transfer_function

if TYPE_CHECKING:
    import control

__all__ = [
    "compile_filter",
    "fir_blocks",
    "fir_frequency_response",
    "fir_matrix_transfer_function",
    "fir_response_matrix",
    "fir_transfer_function",
    "mode_fir",
]


# fir_response_matrix refuses to allocate more complex values than this (1.6 GB).
_MAX_RESPONSE_ELEMENTS = 100_000_000


def compile_filter(
    coef: np.ndarray, neighbors: np.ndarray | None, n_history: int, dtype: Any
) -> np.ndarray | Any:
    """The filter as one ``(p, n_history p)`` matrix in ``dtype``: dense, or CSR if local.

    Parameters
    ----------
    coef : ndarray
        Global: ``(p, n_history p)``. Local: ``(p, n_history, a)``, the weight of
        neighbour ``neighbors[q, m]`` of history frame ``j`` for feature ``q``.
    neighbors : ndarray of int, shape (p, a), or None
        Local filters: feature index of each neighbour, -1 for none. None: global.
    n_history : int
        Frames in the history.
    dtype : numpy dtype
        Compute dtype (complex when ``coef`` is).

    Returns
    -------
    ndarray or scipy.sparse.csr_array
    """
    if neighbors is None:
        return np.ascontiguousarray(coef, dtype=dtype)
    import scipy.sparse

    p = coef.shape[0]
    valid = np.broadcast_to((neighbors >= 0)[:, None, :], coef.shape)
    rows = np.broadcast_to(np.arange(p)[:, None, None], coef.shape)[valid]
    cols = (neighbors[:, None, :] + p * np.arange(n_history)[None, :, None])[valid]
    return scipy.sparse.csr_array(
        (coef[valid].astype(dtype), (rows, cols)), shape=(p, n_history * p)
    )


def fir_blocks(coef: np.ndarray, neighbors: np.ndarray | None, n_history: int) -> np.ndarray:
    """The filter as dense blocks ``F_j``, shape ``(n_history, p, p)``.

    ``prediction(t + lag) = sum_j F_j x(t - j)``; for a local filter the blocks are
    mostly zero.

    Parameters
    ----------
    coef, neighbors, n_history
        As for :func:`compile_filter`.

    Returns
    -------
    ndarray, shape (n_history, p, p)
    """
    p = coef.shape[0]
    if neighbors is None:
        return coef.reshape(p, n_history, p).transpose(1, 0, 2).copy()
    out = np.zeros((n_history, p, p), dtype=coef.dtype)
    valid = neighbors >= 0
    rows = np.broadcast_to(np.arange(p)[:, None], neighbors.shape)[valid]
    for j in range(n_history):
        out[j, rows, neighbors[valid]] = coef[:, j, :][valid]
    return out


def mode_fir(
    coef: np.ndarray,
    neighbors: np.ndarray | None,
    n_history: int,
    pupil: np.ndarray,
    mode: tuple[int, int],
) -> np.ndarray:
    r"""The projection of the filter on one Fourier mode of the screen.

    .. math:: h_j = \frac{e^H F_j e}{e^H e}, \qquad
              e(x, y) = e^{+2\pi i (k x + l y)/N} \text{ on the pupil},

    the coefficient ``c[k, l]`` of the prediction when the history holds the pure mode
    ``e`` (numpy's FFT sign). ``F`` is not diagonal in the Fourier basis (pupil edge,
    finite support), so ``e`` also leaks into other modes, which this leaves out.

    Parameters
    ----------
    coef, neighbors, n_history
        As for :func:`compile_filter`.
    pupil : ndarray of bool, shape (N, N)
        The pupil whose pixels are the features, in C order.
    mode : (int, int)
        The Fourier mode ``(k, l)``.

    Returns
    -------
    ndarray, shape (n_history,)
        Complex; real for self-conjugate modes (``2k`` and ``2l`` multiples of ``N``).
    """
    n = pupil.shape[0]
    k, l = mode
    y, x = np.nonzero(pupil)
    e = np.exp(2j * np.pi * (k * x + l * y) / n)
    p = e.size
    norm = float(np.vdot(e, e).real)
    h = np.empty(n_history, dtype=np.complex128)
    for j in range(n_history):
        if neighbors is None:
            fe = coef[:, j * p : (j + 1) * p] @ e
        else:
            valid = neighbors >= 0
            gathered = np.where(valid, e[np.where(valid, neighbors, 0)], 0.0)
            fe = np.sum(coef[:, j, :] * gathered, axis=1)
        h[j] = np.vdot(e, fe) / norm
    if (2 * k) % n == 0 and (2 * l) % n == 0:
        return h.real.copy()
    return h


def fir_transfer_function(h: np.ndarray, dt: float) -> control.TransferFunction:
    """``H(z) = sum_j h[j] z**-j`` as a python-control model.

    A real ``h`` gives a SISO model, a complex one its real 2x2 form
    (:func:`lqgfourier.core.real_transfer_function`).

    Parameters
    ----------
    h : ndarray, shape (n,)
        FIR coefficients.
    dt : float
        Frame time in seconds.

    Returns
    -------
    control.TransferFunction
    """
    import control

    den = np.zeros(len(h))
    den[0] = 1.0
    if not np.iscomplexobj(h):
        return control.tf(list(np.real(h)), list(den), dt)
    return real_transfer_function(np.asarray(h), den, dt)


def fir_frequency_response(h: np.ndarray, freqs_hz: Any, dt: float) -> np.ndarray:
    """``H(exp(2 pi i f dt)) = sum_j h_j exp(-2 pi i f dt j)`` of one FIR filter.

    Parameters
    ----------
    h : ndarray, shape (n_history,)
        Coefficients, ``h_j`` multiplying ``x(t - j)``.
    freqs_hz : array_like
        Frequencies in Hz.
    dt : float
        Frame period, s.

    Returns
    -------
    ndarray, complex, shaped like ``freqs_hz``

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof.filter import fir_frequency_response
    >>> np.round(fir_frequency_response(np.array([2.0, -1.0]), [0.0, 250.0], 1e-3), 12)
    array([1.+0.j, 2.+1.j])
    """
    z_inv = np.exp(-2j * np.pi * np.asarray(freqs_hz, dtype=float) * dt)
    return np.asarray(np.polynomial.polynomial.polyval(z_inv, np.asarray(h)))


def fir_response_matrix(blocks: np.ndarray, freqs_hz: np.ndarray, dt: float) -> np.ndarray:
    """``H(f) = sum_j F_j exp(-2 pi i f dt j)`` of dense FIR blocks.

    Parameters
    ----------
    blocks : ndarray, shape (n_history, p, p)
        From :func:`fir_blocks`.
    freqs_hz : ndarray, shape (n_freq,)
        Frequencies in Hz.
    dt : float
        Frame time in seconds.

    Returns
    -------
    ndarray, shape (n_freq, p, p), complex

    Raises
    ------
    ValueError
        If the result would exceed 1e8 values.
    """
    p = blocks.shape[1]
    if freqs_hz.size * p * p > _MAX_RESPONSE_ELEMENTS:
        raise ValueError(
            f"the response matrix would hold {freqs_hz.size * p * p} values for {p} "
            "features; pass fewer frequencies or use frequency_response(f, mode=...)"
        )
    phase = np.exp(-2j * np.pi * np.outer(freqs_hz, np.arange(blocks.shape[0])) * dt)
    return np.einsum("fj,jab->fab", phase, blocks)


def fir_matrix_transfer_function(blocks: np.ndarray, dt: float) -> control.TransferFunction:
    """Real dense FIR blocks as one MIMO python-control model.

    Parameters
    ----------
    blocks : ndarray, shape (n_history, p, p)
        From :func:`fir_blocks` (real).
    dt : float
        Frame time in seconds.

    Returns
    -------
    control.TransferFunction
    """
    import control

    n_history, p = blocks.shape[0], blocks.shape[1]
    den = [1.0] + [0.0] * (n_history - 1)
    num = [[list(blocks[:, a, b]) for b in range(p)] for a in range(p)]
    return control.tf(num, [[den] * p for _ in range(p)], dt)
