"""Normal equations of the EOF regression, global and local."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.validation import check_int
from .products import (
    DEFAULT_CHUNK,
    _conj,
    _edge_frames,
    _Frames,
    _stream_products,
    lagged_products,
)

__all__ = [
    "LocalNormalEquations",
    "NormalEquations",
    "history_normal_equations",
    "local_normal_equations",
]


# -- normal equations ----------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class NormalEquations:
    """The normal equations of the global history regression.

    Attributes
    ----------
    gram : ndarray, shape (n_history * p, n_history * p)
        ``D D^H``: the sum over training samples of ``h(t) h(t)^H``, in (frame unit)^2 x
        samples. Block ``(i, j)`` pairs ``x(t - i)`` with ``x(t - j)``.
    cross : ndarray, shape (p, n_history * p)
        ``P D^H``: the sum of ``x(t + lag) h(t)^H``.
    n_samples : int
        Training samples ``N = n_frames - lag - n_history + 1``.
    lag, n_history : int
        The regression's geometry.
    """

    gram: np.ndarray
    cross: np.ndarray
    n_samples: int
    lag: int
    n_history: int


@dataclass(frozen=True, eq=False)
class LocalNormalEquations:
    """The per-pixel normal equations of a local EOF.

    Attributes
    ----------
    gram : ndarray, shape (p, n_history * a, n_history * a)
        For each target pixel ``q``, ``sum_t h_q(t) h_q(t)^H`` where ``h_q(t)`` stacks
        the ``a`` neighbours of ``q`` in each history frame (order: history frame, then
        neighbour). Rows and columns of missing neighbours are zero.
    cross : ndarray, shape (p, n_history * a)
        ``sum_t x_q(t + lag) h_q(t)^H``.
    neighbors : ndarray of int, shape (p, a)
        Feature index of each neighbour, -1 where the neighbour is outside the mask.
    n_samples : int
        Training samples.
    lag, n_history : int
        The regression's geometry.
    """

    gram: np.ndarray
    cross: np.ndarray
    neighbors: np.ndarray
    n_samples: int
    lag: int
    n_history: int

    @property
    def valid(self) -> np.ndarray:
        """Boolean ``(p, n_history * a)``: which features exist."""
        return np.tile(self.neighbors >= 0, (1, self.n_history))


def _check_geometry(n_frames: int, lag: int, n_history: int) -> tuple[int, int, int]:
    lag = check_int(lag, "lag", minimum=1)
    n_history = check_int(n_history, "n_history", minimum=1)
    n_samples = n_frames - lag - n_history + 1
    if n_samples < 1:
        raise ValueError(
            f"lag={lag} and n_history={n_history} need at least {lag + n_history} frames, "
            f"got {n_frames}; pass more frames or reduce n_history"
        )
    return lag, n_history, n_samples


def history_normal_equations(
    frames: Any,
    *,
    lag: int,
    n_history: int,
    mask: np.ndarray | None = None,
    chunk: int = DEFAULT_CHUNK,
    dtype: type = np.float64,
    progress: bool = False,
) -> NormalEquations:
    r"""``D D^H`` and ``P D^H`` of the history regression, without building ``D``.

    The training samples are ``t = n_history - 1, ..., n_frames - 1 - lag``: history
    ``h(t) = [x(t), ..., x(t - n_history + 1)]``, target ``x(t + lag)``.

    Parameters
    ----------
    frames : array_like, shape (n_frames, p) or ``(n_frames, *mask.shape)``
        Training series (e.g. nm); a memmap is streamed.
    lag : int
        Frames between the newest history frame and the target, ``>= 1``.
    n_history : int
        Frames in the history vector, ``>= 1``.
    mask : ndarray of bool, optional
        Features of image frames (e.g. the pupil).
    chunk : int, optional
        Frames per chunk.
    dtype : numpy dtype, optional
        Precision of the chunk products (see :func:`lagged_products`).
    progress : bool, optional
        A tqdm progress bar over the frames.

    Returns
    -------
    NormalEquations

    Raises
    ------
    ValueError
        If there are fewer than ``lag + n_history`` frames, or as :func:`lagged_products`.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import history_normal_equations
    >>> x = np.random.default_rng(0).normal(size=(50, 2))
    >>> ne = history_normal_equations(x, lag=2, n_history=3)
    >>> D = np.stack([np.concatenate([x[t], x[t - 1], x[t - 2]]) for t in range(2, 48)], 1)
    >>> P = x[4:].T
    >>> bool(np.allclose(ne.gram, D @ D.T) and np.allclose(ne.cross, P @ D.T))
    True
    """
    reader = _Frames(frames, mask, dtype)
    lag, n_history, n_samples = _check_geometry(reader.n_frames, lag, n_history)
    p = reader.n_features
    n_frames = reader.n_frames
    t0, t1 = n_history - 1, n_frames - 1 - lag
    lags = sorted(set(range(n_history)) | set(range(lag, lag + n_history)))
    products = lagged_products(
        frames, lags, mask=mask, chunk=chunk, dtype=dtype, progress=progress
    )
    index = {d: i for i, d in enumerate(lags)}

    gram = np.empty((n_history * p, n_history * p), dtype=reader.acc_dtype)
    for i in range(n_history):
        for j in range(i, n_history):
            d = j - i
            block = gram[i * p : (i + 1) * p, j * p : (j + 1) * p]
            block[...] = products[index[d]]
            edges = _edge_frames(reader, d, t0 - i, t1 - i)
            if edges is not None:
                block -= edges[0].T @ _conj(edges[1])
            if j > i:
                gram[j * p : (j + 1) * p, i * p : (i + 1) * p] = _conj(block.T)
    cross = np.empty((p, n_history * p), dtype=reader.acc_dtype)
    for j in range(n_history):
        d = lag + j
        block = cross[:, j * p : (j + 1) * p]
        block[...] = products[index[d]]
        edges = _edge_frames(reader, d, t0 + lag, t1 + lag)
        if edges is not None:
            block -= edges[0].T @ _conj(edges[1])
    del products
    return NormalEquations(gram, cross, n_samples, lag, n_history)


def local_normal_equations(
    frames: Any,
    neighbors: np.ndarray,
    *,
    lag: int,
    n_history: int,
    mask: np.ndarray | None = None,
    tiles: np.ndarray | None = None,
    chunk: int = DEFAULT_CHUNK,
    dtype: type = np.float64,
    progress: bool = False,
) -> LocalNormalEquations:
    """Per-pixel normal equations of the local EOF, all pixels at once.

    Each target feature ``q`` is regressed on the features ``neighbors[q]`` of every
    history frame. The per-pixel blocks are gathered from the same windowed lagged
    products as the global regression, restricted to the features each tile of target
    pixels reaches (:func:`grouped_lagged_products`): one pass over the frames, and
    memory for ``(p, K, K)`` systems plus one ``(t + 2r)^2`` square per tile and lag.

    Parameters
    ----------
    frames : array_like, shape (n_frames, p) or ``(n_frames, *mask.shape)``
        Training series.
    neighbors : ndarray of int, shape (p, a)
        Feature indices of each target's neighbours, -1 for none
        (:func:`neighbor_indices`).
    lag, n_history, mask, chunk, dtype, progress
        As in :func:`history_normal_equations`.
    tiles : ndarray of int, shape (p,), optional
        Group label of each target (:func:`square_tiles`); the products are formed per
        group over the features its members reach. Default: one group (full ``p x p``
        products, right for a few features).

    Returns
    -------
    LocalNormalEquations

    Raises
    ------
    ValueError
        For ``neighbors`` or ``tiles`` that do not fit the features, or as
        :func:`history_normal_equations`.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import history_normal_equations, local_normal_equations
    >>> x = np.random.default_rng(0).normal(size=(40, 3))
    >>> everyone = np.array([[0, 1, 2]] * 3)  # every feature sees all three
    >>> local = local_normal_equations(x, everyone, lag=1, n_history=2)
    >>> full = history_normal_equations(x, lag=1, n_history=2)
    >>> bool(np.allclose(local.gram[0], full.gram) and np.allclose(local.cross[1], full.cross[1]))
    True
    """
    reader = _Frames(frames, mask, dtype)
    lag, n_history, n_samples = _check_geometry(reader.n_frames, lag, n_history)
    p = reader.n_features
    neighbors = np.asarray(neighbors)
    if (
        neighbors.ndim != 2
        or neighbors.shape[0] != p
        or not np.issubdtype(neighbors.dtype, np.integer)
    ):
        raise ValueError(
            f"neighbors must be an integer array (p={p}, a), got shape {neighbors.shape}"
        )
    if neighbors.size and (neighbors.max() >= p or neighbors.min() < -1):
        raise ValueError(f"neighbors must hold feature indices in [-1, {p}), got others")
    labels = np.zeros(p, dtype=np.int64) if tiles is None else np.asarray(tiles)
    if labels.shape != (p,) or not np.issubdtype(labels.dtype, np.integer) or labels.min() < 0:
        raise ValueError(f"tiles must hold one non-negative integer label per feature ({p})")
    a = neighbors.shape[1]
    valid = neighbors >= 0
    idx = np.where(valid, neighbors, 0)
    pair_valid = valid[:, :, None] & valid[:, None, :]

    # Each group's members: its targets and every neighbour they reach; ``loc`` and
    # ``self_loc`` are positions inside the group's member list.
    groups, loc, self_loc = [], np.zeros_like(idx), np.zeros(p, dtype=np.int64)
    label_ids, labels = np.unique(labels, return_inverse=True)
    for g in range(len(label_ids)):
        targets = np.flatnonzero(labels == g)
        members = np.union1d(targets, idx[targets][valid[targets]])
        groups.append(members)
        loc[targets] = np.searchsorted(members, idx[targets])
        self_loc[targets] = np.searchsorted(members, targets)
    n_frames = reader.n_frames
    t0, t1 = n_history - 1, n_frames - 1 - lag
    lags = sorted(set(range(n_history)) | set(range(lag, lag + n_history)))
    products = _stream_products(reader, lags, groups, chunk, progress)
    index = {d: i for i, d in enumerate(lags)}
    g_of = labels[:, None, None]

    k = n_history * a
    gram = np.zeros((p, k, k), dtype=reader.acc_dtype)
    for i in range(n_history):
        for j in range(i, n_history):
            d = j - i
            block = products[index[d]][g_of, loc[:, :, None], loc[:, None, :]]
            edges = _edge_frames(reader, d, t0 - i, t1 - i)
            if edges is not None:
                xs, xl = edges[0][:, idx], edges[1][:, idx]  # (n_edge, p, a)
                block -= np.einsum("epa,epb->pab", xs, _conj(xl))
            block *= pair_valid
            gram[:, i * a : (i + 1) * a, j * a : (j + 1) * a] = block
            if j > i:
                gram[:, j * a : (j + 1) * a, i * a : (i + 1) * a] = _conj(block.transpose(0, 2, 1))
    cross = np.zeros((p, k), dtype=reader.acc_dtype)
    for j in range(n_history):
        d = lag + j
        row = products[index[d]][labels[:, None], self_loc[:, None], loc]
        edges = _edge_frames(reader, d, t0 + lag, t1 + lag)
        if edges is not None:
            xs, xl = edges[0], edges[1][:, idx]
            row -= np.einsum("ep,epa->pa", xs, _conj(xl))
        cross[:, j * a : (j + 1) * a] = row * valid
    del products
    return LocalNormalEquations(gram, cross, neighbors, n_samples, lag, n_history)
