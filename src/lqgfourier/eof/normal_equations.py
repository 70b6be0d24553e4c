"""Normal equations of the EOF regression, global and local."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.validation import check_int
from .pooling import PixelGroups
from .products import (
    DEFAULT_CHUNK,
    _conj,
    _edge_frames,
    _Frames,
    _stream_products,
)

__all__ = [
    "HoldoutSplit",
    "LocalNormalEquations",
    "NormalEquations",
    "history_normal_equations",
    "history_normal_equations_split",
    "history_samples",
    "local_normal_equations",
    "local_normal_equations_split",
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
    target_energy : float
        ``sum_t ||x(t + lag)||^2``, the targets' energy (for the residuals of
        :mod:`lqgfourier.eof.selection`).
    target_energies : ndarray, shape (p,), or None
        The same per target, ``sum_t |x_i(t + lag)|^2`` (for criteria per group of
        targets).
    """

    gram: np.ndarray
    cross: np.ndarray
    n_samples: int
    lag: int
    n_history: int
    target_energy: float = float("nan")
    target_energies: np.ndarray | None = None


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
    target_energy : ndarray, shape (p,)
        ``sum_t |x_q(t + lag)|^2`` per target pixel.
    """

    gram: np.ndarray
    cross: np.ndarray
    neighbors: np.ndarray
    n_samples: int
    lag: int
    n_history: int
    target_energy: np.ndarray | None = None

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
    lag, n_history, _ = _check_geometry(reader.n_frames, lag, n_history)
    lags = _history_lags(lag, n_history)
    products = _stream_products(reader, lags, None, chunk, progress)[:, 0]
    return _assemble_history(products, reader, lags, lag, n_history, 0, reader.n_frames - 1)


@dataclass(frozen=True, eq=False)
class HoldoutSplit:
    """Normal equations of a time-blocked hold-out, from one pass over the frames.

    Attributes
    ----------
    fit : NormalEquations or LocalNormalEquations
        The samples whose frames all lie before the split.
    validation : NormalEquations or LocalNormalEquations
        The samples whose frames all lie at or after it (no frame shared with ``fit``).
    full : NormalEquations or LocalNormalEquations
        Every sample, for the refit.
    split : int
        First frame of the validation block.
    """

    fit: Any
    validation: Any
    full: Any
    split: int


def _check_split(n_frames: int, lag: int, n_history: int, split: int) -> int:
    split = check_int(split, "split", minimum=1)
    need = lag + n_history
    if split < need or n_frames - split < need:
        raise ValueError(
            f"split={split} leaves fewer than lag + n_history = {need} frames on one side "
            f"of {n_frames}; pass more frames or move the split"
        )
    return split


def history_normal_equations_split(
    frames: Any,
    *,
    lag: int,
    n_history: int,
    split: int,
    mask: np.ndarray | None = None,
    chunk: int = DEFAULT_CHUNK,
    dtype: type = np.float64,
    progress: bool = False,
) -> HoldoutSplit:
    """The normal equations before and after frame ``split``, and of all frames.

    Parameters
    ----------
    frames, lag, n_history, mask, chunk, dtype, progress
        As in :func:`history_normal_equations`.
    split : int
        First frame of the validation block.

    Returns
    -------
    HoldoutSplit

    Raises
    ------
    ValueError
        If either side of the split holds fewer than ``lag + n_history`` frames.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import history_normal_equations, history_normal_equations_split
    >>> x = np.random.default_rng(0).normal(size=(60, 2))
    >>> parts = history_normal_equations_split(x, lag=1, n_history=2, split=40)
    >>> late = history_normal_equations(x[40:], lag=1, n_history=2)
    >>> bool(np.allclose(parts.validation.gram, late.gram)), parts.fit.n_samples
    (True, 38)
    """
    reader = _Frames(frames, mask, dtype)
    lag, n_history, _ = _check_geometry(reader.n_frames, lag, n_history)
    split = _check_split(reader.n_frames, lag, n_history, split)
    lags = _history_lags(lag, n_history)
    early, total = _stream_products(reader, lags, None, chunk, progress, split=split)
    early, total = early[:, 0], total[:, 0]
    last = reader.n_frames - 1
    fit = _assemble_history(early, reader, lags, lag, n_history, 0, split - 1)
    full = _assemble_history(total, reader, lags, lag, n_history, 0, last)
    total -= early  # the products over s >= split, in place
    del early
    validation = _assemble_history(total, reader, lags, lag, n_history, split, last)
    return HoldoutSplit(fit, validation, full, split)


def history_samples(
    frames: Any,
    *,
    lag: int,
    n_history: int,
    stop: int | None = None,
    mask: np.ndarray | None = None,
) -> np.ndarray:
    """The history vectors ``h(t)`` as rows, for the samples whose frames lie before
    ``stop``: ``D^T``, for when there are fewer samples than features.

    Parameters
    ----------
    frames, lag, n_history, mask
        As in :func:`history_normal_equations`.
    stop : int, optional
        First frame not used (default: all frames).

    Returns
    -------
    ndarray, shape (n_samples, n_history * p)
        float64 (complex128 for complex frames).

    Raises
    ------
    ValueError
        As :func:`history_normal_equations`.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import history_normal_equations, history_samples
    >>> x = np.random.default_rng(0).normal(size=(30, 2))
    >>> d_t = history_samples(x, lag=1, n_history=3)
    >>> bool(np.allclose(d_t.T @ d_t, history_normal_equations(x, lag=1, n_history=3).gram))
    True
    """
    reader = _Frames(frames, mask, np.float64)
    end = reader.n_frames if stop is None else int(stop)
    lag, n_history, _ = _check_geometry(end, lag, n_history)
    block = reader.read(0, end - lag).astype(reader.acc_dtype)
    t = np.arange(n_history - 1, end - lag)
    return np.concatenate([block[t - j] for j in range(n_history)], axis=1)


def _history_lags(lag: int, n_history: int) -> list[int]:
    return sorted(set(range(n_history)) | set(range(lag, lag + n_history)))


def _assemble_history(
    products: np.ndarray,
    reader: _Frames,
    lags: list[int],
    lag: int,
    n_history: int,
    lo: int,
    hi: int,
) -> NormalEquations:
    """The normal equations of the samples whose frames lie in ``[lo, hi]``.

    ``products[i]`` sums ``x(s) x(s - lags[i])^H`` over ``s`` in ``[max(lo, d), hi]``.
    """
    p = reader.n_features
    t0, t1 = lo + n_history - 1, hi - lag
    index = {d: i for i, d in enumerate(lags)}
    window = {"lo": lo, "hi": hi}
    gram = np.empty((n_history * p, n_history * p), dtype=reader.acc_dtype)
    for i in range(n_history):
        for j in range(i, n_history):
            d = j - i
            block = gram[i * p : (i + 1) * p, j * p : (j + 1) * p]
            block[...] = products[index[d]]
            edges = _edge_frames(reader, d, t0 - i, t1 - i, **window)
            if edges is not None:
                block -= edges[0].T @ _conj(edges[1])
            if j > i:
                gram[j * p : (j + 1) * p, i * p : (i + 1) * p] = _conj(block.T)
    cross = np.empty((p, n_history * p), dtype=reader.acc_dtype)
    for j in range(n_history):
        d = lag + j
        block = cross[:, j * p : (j + 1) * p]
        block[...] = products[index[d]]
        edges = _edge_frames(reader, d, t0 + lag, t1 + lag, **window)
        if edges is not None:
            block -= edges[0].T @ _conj(edges[1])
    energies = np.diagonal(products[index[0]]).real.astype(float)
    edges = _edge_frames(reader, 0, t0 + lag, hi, **window)
    if edges is not None:
        energies = energies - np.sum(np.abs(edges[0]) ** 2, axis=0)
    return NormalEquations(
        gram, cross, t1 - t0 + 1, lag, n_history, float(energies.sum()), energies
    )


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
    pool: PixelGroups | None = None,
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
    pool : PixelGroups, optional
        Sum the equations of each kind of pixel (:func:`lqgfourier.eof.pixel_groups`):
        one system per kind, ``neighbors`` those of its first pixel. Default: per pixel.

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
    lag, n_history, _ = _check_geometry(reader.n_frames, lag, n_history)
    geometry = _LocalGeometry(reader.n_features, neighbors, tiles)
    lags = _history_lags(lag, n_history)
    products = _stream_products(reader, lags, geometry.groups, chunk, progress)
    last = reader.n_frames - 1
    return _assemble_local(products, reader, geometry, lags, lag, n_history, 0, last, pool)


def local_normal_equations_split(
    frames: Any,
    neighbors: np.ndarray,
    *,
    lag: int,
    n_history: int,
    split: int,
    mask: np.ndarray | None = None,
    tiles: np.ndarray | None = None,
    chunk: int = DEFAULT_CHUNK,
    progress: bool = False,
    pool: PixelGroups | None = None,
) -> HoldoutSplit:
    """The local normal equations before and after frame ``split``, and of all frames.

    Parameters
    ----------
    frames, neighbors, lag, n_history, mask, tiles, chunk, progress, pool
        As in :func:`local_normal_equations`.
    split : int
        First frame of the validation block.

    Returns
    -------
    HoldoutSplit

    Raises
    ------
    ValueError
        If either side of the split holds fewer than ``lag + n_history`` frames, or as
        :func:`local_normal_equations`.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import local_normal_equations, local_normal_equations_split
    >>> x = np.random.default_rng(0).normal(size=(60, 3))
    >>> nb = np.array([[0, 1], [1, 2], [2, 0]])
    >>> parts = local_normal_equations_split(x, nb, lag=1, n_history=2, split=40)
    >>> late = local_normal_equations(x[40:], nb, lag=1, n_history=2)
    >>> bool(np.allclose(parts.validation.gram, late.gram))
    True
    """
    reader = _Frames(frames, mask, np.float64)
    lag, n_history, _ = _check_geometry(reader.n_frames, lag, n_history)
    split = _check_split(reader.n_frames, lag, n_history, split)
    geometry = _LocalGeometry(reader.n_features, neighbors, tiles)
    lags = _history_lags(lag, n_history)
    early, total = _stream_products(reader, lags, geometry.groups, chunk, progress, split=split)
    last = reader.n_frames - 1
    args = (reader, geometry, lags, lag, n_history)
    fit = _assemble_local(early, *args, 0, split - 1, pool)
    full = _assemble_local(total, *args, 0, last, pool)
    total -= early
    del early
    validation = _assemble_local(total, *args, split, last, pool)
    return HoldoutSplit(fit, validation, full, split)


class _LocalGeometry:
    """Checked neighbours and tiles of a local EOF, and each tile's member features."""

    def __init__(self, p: int, neighbors: np.ndarray, tiles: np.ndarray | None) -> None:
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
        self.neighbors = neighbors
        self.valid = neighbors >= 0
        self.idx = np.where(self.valid, neighbors, 0)
        # Each group's members: its targets and every neighbour they reach; ``loc`` and
        # ``self_loc`` are positions inside the group's member list.
        self.groups: list[np.ndarray] = []
        self.loc = np.zeros_like(self.idx)
        self.self_loc = np.zeros(p, dtype=np.int64)
        label_ids, self.labels = np.unique(labels, return_inverse=True)
        for g in range(len(label_ids)):
            targets = np.flatnonzero(self.labels == g)
            members = np.union1d(targets, self.idx[targets][self.valid[targets]])
            self.groups.append(members)
            self.loc[targets] = np.searchsorted(members, self.idx[targets])
            self.self_loc[targets] = np.searchsorted(members, targets)


def _assemble_local(
    products: np.ndarray,
    reader: _Frames,
    geo: _LocalGeometry,
    lags: list[int],
    lag: int,
    n_history: int,
    lo: int,
    hi: int,
    pool: PixelGroups | None = None,
) -> LocalNormalEquations:
    """The per-pixel (or per-kind, with ``pool``) normal equations of the samples whose
    frames lie in ``[lo, hi]``."""
    p, a = geo.neighbors.shape
    # Summed block by block: a (p, K, K) array of per-pixel systems is never formed.
    add = (lambda per_pixel: per_pixel) if pool is None else pool.sum
    n_systems = p if pool is None else pool.n_groups
    valid, idx, loc = geo.valid, geo.idx, geo.loc
    pair_valid = valid[:, :, None] & valid[:, None, :]
    t0, t1 = lo + n_history - 1, hi - lag
    index = {d: i for i, d in enumerate(lags)}
    window = {"lo": lo, "hi": hi}
    g_of = geo.labels[:, None, None]
    k = n_history * a
    gram = np.zeros((n_systems, k, k), dtype=reader.acc_dtype)
    for i in range(n_history):
        for j in range(i, n_history):
            d = j - i
            block = products[index[d]][g_of, loc[:, :, None], loc[:, None, :]]
            edges = _edge_frames(reader, d, t0 - i, t1 - i, **window)
            if edges is not None:
                xs, xl = edges[0][:, idx], edges[1][:, idx]  # (n_edge, p, a)
                block -= np.matmul(xs.transpose(1, 2, 0), _conj(xl).transpose(1, 0, 2))
            block *= pair_valid
            block = add(block)
            gram[:, i * a : (i + 1) * a, j * a : (j + 1) * a] = block
            if j > i:
                gram[:, j * a : (j + 1) * a, i * a : (i + 1) * a] = _conj(block.transpose(0, 2, 1))
    cross = np.zeros((n_systems, k), dtype=reader.acc_dtype)
    for j in range(n_history):
        d = lag + j
        row = products[index[d]][geo.labels[:, None], geo.self_loc[:, None], loc]
        edges = _edge_frames(reader, d, t0 + lag, t1 + lag, **window)
        if edges is not None:
            xs, xl = edges[0], edges[1][:, idx]
            row -= np.matmul(xs.T[:, None, :], _conj(xl).transpose(1, 0, 2))[:, 0]
        cross[:, j * a : (j + 1) * a] = add(row * valid)
    energy = products[index[0]][geo.labels, geo.self_loc, geo.self_loc].real.copy()
    edges = _edge_frames(reader, 0, t0 + lag, hi, **window)
    if edges is not None:
        energy -= np.sum(np.abs(edges[0]) ** 2, axis=0)
    neighbors = geo.neighbors if pool is None else geo.neighbors[pool.first]
    return LocalNormalEquations(gram, cross, neighbors, t1 - t0 + 1, lag, n_history, add(energy))
