"""The static EOF filter applied one frame at a time, for ``step``.

:class:`HistoryStep` keeps the stacked history ``[x(t), x(t-1), ..., x(t - n + 1)]`` and
applies the compiled filter to it. The global filter reads the pupil pixels (or the modes)
of each frame. The local filter reads whole frames instead, through :func:`grid_filter`: on
the full ``n x n`` grid each neighbour offset of the local filter is one constant shift of
the flattened frame, so the filter is a sparse matrix of ``n_history (2 r + 1)^2``
diagonals whose product streams through contiguous memory, where the same filter on the
pupil pixels gathers every neighbour by index.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .filter import compile_filter

__all__ = ["HistoryStep", "grid_filter"]


def grid_filter(
    coef: np.ndarray, neighbors: np.ndarray, n_history: int, pupil: np.ndarray, dtype: Any
) -> Any:
    """The local filter on whole flattened frames, as a sparse matrix of diagonals.

    Parameters
    ----------
    coef : ndarray, shape (p, n_history, a)
        The local filter: weight of neighbour ``neighbors[q, m]`` of history frame ``j``
        for pupil pixel ``q`` (as :func:`lqgfourier.eof.filter.compile_filter`).
    neighbors : ndarray of int, shape (p, a)
        Pupil-pixel index of each neighbour, -1 for none.
    n_history : int
        Frames in the history.
    pupil : ndarray of bool, shape (n, n)
        The pupil whose ``p`` pixels are the features, in row-major order.
    dtype : numpy dtype
        Compute dtype.

    Returns
    -------
    scipy.sparse.dia_array, shape (n * n, n_history * n * n)
        Maps the stacked flattened frames ``[x(t), x(t-1), ...]`` to the flattened
        prediction, zero outside the pupil; pixels outside the pupil are never read.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import grid_filter, neighbor_indices
    >>> pupil = np.ones((4, 4), dtype=bool)
    >>> neighbors = neighbor_indices(pupil, 1)
    >>> coef = np.zeros((16, 1, neighbors.shape[1]))
    >>> coef[:, 0, 0] = 1.0  # each pixel from its first neighbour slot
    >>> grid_filter(coef, neighbors, 1, pupil, np.float64).shape
    (16, 16)
    """
    import scipy.sparse

    pupil = np.asarray(pupil, dtype=bool)
    pixels = np.flatnonzero(pupil.ravel())
    n_grid = pupil.size
    on_pupil: Any = compile_filter(coef, neighbors, n_history, dtype)
    on_pupil = on_pupil.tocoo()
    frame, pixel = np.divmod(on_pupil.col, pixels.size)
    rows, cols = pixels[on_pupil.row], frame * n_grid + pixels[pixel]
    # Built from its diagonals (scipy's layout: data[k, j] = A[j - offsets[k], j]), not
    # by COO conversion, which warns above 100 diagonals (histories of 5 or more).
    offsets, which = np.unique(cols - rows, return_inverse=True)
    data = np.zeros((offsets.size, n_history * n_grid), dtype=on_pupil.dtype)
    data[which, cols] = on_pupil.data
    return scipy.sparse.dia_array((data, offsets), shape=(n_grid, n_history * n_grid))


class HistoryStep:
    """The newest ``n_history`` frames, stacked, and a compiled filter applied to them.

    Parameters
    ----------
    compiled : array, sparse array, or tuple (u, w, identity)
        A matrix of ``n_history`` blocks of columns (dense, CSR, or :func:`grid_filter`),
        or the factors of a low-rank filter ``u (w h)``, plus the newest frame if
        ``identity`` (the increment form).
    n_history : int
        Frames in the history.
    dtype : numpy dtype
        Dtype of the history.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import HistoryStep
    >>> step = HistoryStep(np.array([[1.0, -1.0]]), n_history=2, dtype=np.float64)
    >>> step.push(np.array([1.0])) is None  # not enough frames yet
    True
    >>> step.push(np.array([3.0])).tolist()
    [2.0]
    """

    def __init__(self, compiled: Any, *, n_history: int, dtype: Any) -> None:
        # Plain attributes, no closures: a fitted predictor with its step state pickles.
        self._matrix: Any = None
        self._factors: tuple[np.ndarray, np.ndarray] | None = None
        self._identity = False
        if isinstance(compiled, tuple):
            u, w, self._identity = compiled
            self._factors = (u, w)
            width = u.shape[0]
        else:
            self._matrix = compiled
            width = compiled.shape[1] // n_history
        self._width = width
        self._n_history = n_history
        self._buffer = np.zeros(n_history * width, dtype=dtype)
        self._spare = np.empty((n_history - 1) * width, dtype=dtype)
        self._pushed = 0

    def push(self, x: np.ndarray) -> np.ndarray | None:
        """Add the newest frame; return the filter's output, or None during warm-up.

        Parameters
        ----------
        x : ndarray, shape (width,)
            The newest frame's values (``width`` = the filter's columns / ``n_history``).

        Returns
        -------
        ndarray or None
            None until ``n_history`` frames have been pushed.
        """
        buffer, width = self._buffer, self._width
        # Shift by one frame through a spare buffer (the two slices overlap).
        np.copyto(self._spare, buffer[: buffer.size - width])
        buffer[width:] = self._spare
        buffer[:width] = x
        self._pushed += 1
        if self._pushed < self._n_history:
            return None
        if self._factors is None:
            return np.asarray(self._matrix @ buffer)
        u, w = self._factors
        y = u @ (w @ buffer)
        return y + buffer[:width] if self._identity else y
