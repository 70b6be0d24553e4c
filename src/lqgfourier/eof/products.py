"""Lagged products of frame histories, streamed in chunks over the training frames.

Every block of the EOF's normal equations is a lagged product ``sum_s x(s) x(s-d)^H`` of
the frames with themselves, so one pass over the frames gives them all without building
the history matrix (the theory page, docs/theory.rst).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

import numpy as np

from ..core.validation import check_int

__all__ = ["grouped_lagged_products", "lagged_products"]


AlphaScale = Literal["absolute", "relative"]


DEFAULT_CHUNK = 4096


"""Frames per chunk when streaming: bounds the temporaries to ``chunk x p`` values."""


# -- reading frames chunk by chunk ---------------------------------------------------------
class _Frames:
    """Chunked, checked read access to ``frames[a:b]`` as a ``(b - a, p)`` array.

    ``frames`` may be a numpy memmap; only the requested rows are read.
    """

    def __init__(self, frames: Any, mask: np.ndarray | None, dtype: type) -> None:
        array = np.asarray(frames) if not isinstance(frames, np.ndarray) else frames
        self.full_mask = False  # a mask selecting every pixel is read without indexing
        if array.ndim < 1 or array.shape[0] < 1:
            raise ValueError(f"frames must be an array (n_frames, ...), got shape {array.shape}")
        if mask is not None:
            mask = np.asarray(mask, dtype=bool)
            if array.shape[1:] != mask.shape:
                raise ValueError(
                    f"mask has shape {mask.shape} but the frames are {array.shape[1:]}; "
                    "pass a mask of one frame's shape"
                )
            if not mask.any():
                raise ValueError("mask selects no pixel; pass a mask with pixels set")
            self.n_features = int(mask.sum())
            self.full_mask = bool(mask.all())
        else:
            if array.ndim != 2:
                raise ValueError(
                    f"frames must be 2-D (n_frames, n_features) without a mask, got shape "
                    f"{array.shape}; pass mask= to select pixels of image frames"
                )
            self.n_features = int(array.shape[1])
        if np.issubdtype(array.dtype, np.complexfloating):
            self.complex = True
            dtype = np.complex64 if np.dtype(dtype) == np.float32 else np.complex128
        elif np.issubdtype(array.dtype, np.number) and array.dtype != bool:
            self.complex = False
        else:
            raise ValueError(f"frames must be numeric, got dtype {array.dtype}")
        self.array = array
        self.mask = mask
        self.dtype = np.dtype(dtype)
        self.n_frames = int(array.shape[0])

    def read(self, a: int, b: int) -> np.ndarray:
        block = np.asarray(self.array[a:b])
        if self.mask is None or self.full_mask:
            block = block.reshape(b - a, self.n_features)
        else:
            block = block[:, self.mask]
        out = block.astype(self.dtype, copy=True)
        # One reduction is much cheaper than an isfinite() pass; NaN and inf propagate.
        if not np.isfinite(out.sum()):
            rows = np.flatnonzero(~np.isfinite(out).all(axis=1))
            if rows.size == 0:
                raise ValueError(
                    f"frames {a}..{b - 1} hold values too large to sum in float64; rescale "
                    "the data (e.g. to nm) before fitting"
                )
            bad = a + int(rows[0])
            raise ValueError(
                f"frames contain NaN or infinite values (first at frame {bad}); remove or "
                "interpolate those frames before fitting"
            )
        return out

    @property
    def acc_dtype(self) -> np.dtype:
        return np.dtype(np.complex128 if self.complex else np.float64)


def _conj(x: np.ndarray) -> np.ndarray:
    return x.conj() if np.iscomplexobj(x) else x


# -- lagged products -----------------------------------------------------------------------
def lagged_products(
    frames: Any,
    lags: Sequence[int],
    *,
    mask: np.ndarray | None = None,
    chunk: int = DEFAULT_CHUNK,
    dtype: type = np.float64,
    progress: bool = False,
) -> np.ndarray:
    r"""Lagged products ``S_d = sum_{s=d}^{T-1} x(s) x(s-d)^H`` streamed over chunks.

    Parameters
    ----------
    frames : array_like, shape (n_frames, n_features) or ``(n_frames, *mask.shape)``
        The series ``x(s)``; a numpy memmap is read chunk by chunk. Any unit (nm).
    lags : sequence of int
        The lags ``d >= 0``.
    mask : ndarray of bool, optional
        Selects the features of image frames (e.g. the pupil pixels), in C order.
    chunk : int, optional
        Frames per chunk (default 4096).
    dtype : {numpy.float64, numpy.float32}, optional
        Precision of each chunk's matrix product. The chunk results are always summed in
        float64 (complex128 for complex frames). float32 is faster but loses the small
        differences between nearly collinear frames (the theory page, docs/theory.rst,
        explains why the default is float64).
    progress : bool, optional
        A tqdm progress bar over the frames.

    Returns
    -------
    ndarray, shape (len(lags), n_features, n_features)
        ``S[i]`` for lag ``lags[i]`` in the frames' unit squared, float64 (complex128).

    Raises
    ------
    ValueError
        For frames that are not numeric, hold NaN or infinity, or do not match ``mask``;
        a negative lag; ``chunk < 1``.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import lagged_products
    >>> x = np.arange(6.0).reshape(3, 2)  # 3 frames, 2 features
    >>> lagged_products(x, [0, 1])[1].tolist()  # x(1) x(0)^T + x(2) x(1)^T
    [[8.0, 14.0], [10.0, 18.0]]
    """
    reader = _Frames(frames, mask, dtype)
    return _stream_products(reader, lags, None, chunk, progress)[:, 0]


def grouped_lagged_products(
    frames: Any,
    lags: Sequence[int],
    groups: Sequence[np.ndarray],
    *,
    mask: np.ndarray | None = None,
    chunk: int = DEFAULT_CHUNK,
    dtype: type = np.float64,
) -> np.ndarray:
    """The lagged products restricted to groups of features: ``S_d[g][:, g]`` per group.

    A local EOF needs ``S_d[u, v]`` only for pixels ``u, v`` near each other. Grouping
    the target pixels into square tiles and taking for each tile the features its
    neighbourhoods reach, the products shrink from ``p x p`` to a few ``(t + 2r)^2``
    squares.

    Parameters
    ----------
    frames, lags, mask, chunk, dtype
        As in :func:`lagged_products`.
    groups : sequence of ndarray of int
        Feature indices of each group.

    Returns
    -------
    ndarray, shape (len(lags), len(groups), g_max, g_max)
        ``out[i, k, :n_k, :n_k] = S_{lags[i]}[groups[k]][:, groups[k]]`` (``n_k`` the
        size of group ``k``); zero padding beyond.

    Raises
    ------
    ValueError
        For an empty ``groups``, a group that is not a non-empty 1-D array of valid
        feature indices, or as :func:`lagged_products`.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import grouped_lagged_products, lagged_products
    >>> x = np.random.default_rng(0).normal(size=(30, 4))
    >>> out = grouped_lagged_products(x, [1], [np.array([0, 2]), np.array([3])])
    >>> full = lagged_products(x, [1])[0]
    >>> bool(np.allclose(out[0, 0], full[np.ix_([0, 2], [0, 2])]))
    True
    """
    reader = _Frames(frames, mask, dtype)
    checked = []
    for group in groups:
        group = np.asarray(group)
        if group.ndim != 1 or not np.issubdtype(group.dtype, np.integer) or group.size == 0:
            raise ValueError("each group must be a non-empty 1-D array of feature indices")
        if group.min() < 0 or group.max() >= reader.n_features:
            raise ValueError(f"group indices must lie in [0, {reader.n_features})")
        checked.append(group)
    if not checked:
        raise ValueError("groups is empty; pass at least one group of features")
    return _stream_products(reader, lags, checked, chunk)


# Groups up to this many features have their lag products merged into one wide BLAS
# call (fewer calls pay off for small tiles); above it, separate calls are faster
# (measured at 2304 features: the merged call ran 1.5x slower than four separate ones).
_MERGE_MAX = 512


def _stream_products(
    reader: _Frames,
    lags: Sequence[int],
    groups: list[np.ndarray] | None,
    chunk: int,
    progress: bool = False,
    *,
    split: int | None = None,
) -> Any:
    """One pass over the frames accumulating ``S_d`` (per group, or for all features).

    With ``split``, returns ``(at_split, total)``: the sums over ``s < split`` and over
    every ``s`` (a copy of the accumulators when the pass reaches frame ``split``).
    """
    from tqdm.auto import tqdm

    chunk = check_int(chunk, "chunk", minimum=1)
    lag_list = [check_int(d, "lag", minimum=0) for d in lags]
    sizes = [reader.n_features] if groups is None else [len(g) for g in groups]
    size = max(sizes)
    out = np.zeros((len(lag_list), len(sizes), size, size), dtype=reader.acc_dtype)
    dmax = max(lag_list, default=0)
    previous = reader.read(0, 0)  # the last dmax frames of the chunks before
    bar = tqdm(
        total=reader.n_frames,
        desc="EOF normal equations",
        unit="frame",
        leave=False,
        disable=not progress,
    )
    # Chunk boundaries, with one at ``split`` so that the snapshot falls between chunks.
    bounds = sorted(set(range(0, reader.n_frames, chunk)) | ({split} if split else set()))
    stops = [*bounds[1:], reader.n_frames]
    at_split = None
    for c0, c1 in zip(bounds, stops, strict=True):
        if c0 == split:
            at_split = out.copy()
        bar.update(c1 - c0)
        current = reader.read(c0, c1)
        ext = np.concatenate([previous, current]) if len(previous) else current
        off = len(previous)
        m = c1 - c0
        for k, n_k in enumerate(sizes):
            # Gathering a group's columns once per chunk keeps the products contiguous.
            sub = ext if groups is None else np.ascontiguousarray(ext[:, groups[k]])
            merged = [i for i, d in enumerate(lag_list) if d > 0 and c0 >= d]
            if len(merged) > 1 and n_k <= _MERGE_MAX:
                # One wide product for all lags: fewer, larger BLAS calls, which matters
                # when the cores are shared (each call waits for all its threads).
                a = sub[off : off + m]
                wide = np.concatenate(
                    [sub[off - lag_list[i] : off + m - lag_list[i]] for i in merged], axis=1
                )
                prod = a.T @ _conj(wide)
                for n, i in enumerate(merged):
                    out[i, k, :n_k, :n_k] += prod[:, n * n_k : (n + 1) * n_k]
            else:
                merged = []
            for i, d in enumerate(lag_list):
                start = max(0, d - c0)  # rows s >= d only
                if i in merged or start >= m:
                    continue
                a = sub[off + start : off + m]
                # For d = 0, a.T @ a on one buffer lets numpy use the rank-k update (syrk).
                b = a if d == 0 else sub[off + start - d : off + m - d]
                prod = a.T @ _conj(b)
                out[i, k, :n_k, :n_k] += prod
        previous = ext[len(ext) - min(dmax, len(ext)) :] if dmax else ext[:0]
    bar.close()
    if split is None:
        return out
    return (out.copy() if at_split is None else at_split), out


def _edge_frames(
    reader: _Frames, d: int, a: int, b: int, *, lo: int = 0, hi: int | None = None
) -> tuple[np.ndarray, np.ndarray] | None:
    """Frames ``(x(s), x(s-d))`` for ``s`` in ``[max(lo, d), a) U (b, hi]``: what a window
    omits from a product summed over ``s`` in ``[max(lo, d), hi]`` (default: all frames).

    The window sum ``sum_{s=a}^{b} x(s) x(s-d)^H`` equals ``S_d - xs.T @ conj(xl)``.
    """
    t_end = reader.n_frames if hi is None else hi + 1
    start = max(lo, d)
    heads, lagged = [], []
    if a > start:
        heads.append(reader.read(start, a))
        lagged.append(reader.read(start - d, a - d))
    if b < t_end - 1:
        heads.append(reader.read(b + 1, t_end))
        lagged.append(reader.read(b + 1 - d, t_end - d))
    if not heads:
        return None
    return np.concatenate(heads).astype(reader.acc_dtype), np.concatenate(lagged).astype(
        reader.acc_dtype
    )
