"""Weighted normal equations from sampled histories, per tile of pixels, and their solve.

The adaptive EOF (:mod:`lqgfourier.eof.forgetting`) adds the samples of each refit
period to its equations. Scaling each sample's row by the root of its weight, the
stacked histories ``Z`` (one row per sample) give the weighted Gram as ``Z^T Z``: any
set of samples (every ``stride``-th one), no edge frames to correct. For the local EOF
the pixels are grouped in tiles (:func:`lqgfourier.eof.square_tiles`); one product per
tile, over the features its neighbourhoods reach, holds every Gram of its pixels, which
are gathered from it (:class:`TilePlan`). The many small systems are then solved by one
LAPACK factorisation each (:func:`solve_systems`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg

from .products import DEFAULT_CHUNK, _conj
from .ridge import regularisation

__all__ = ["TilePlan", "sampled_products", "solve_systems"]


class TilePlan:
    """Where each pixel's Gram lies in the product of its tile's stacked histories.

    Tile ``g`` stacks, for each history frame, its ``m`` member features and one zero
    column (for missing neighbours): ``n_history (m + 1)`` columns.

    Parameters
    ----------
    neighbors : ndarray of int, shape (p, a)
        Feature index of each neighbour of each pixel, -1 for none.
    tiles : ndarray of int, shape (p,), or None
        Tile label of each pixel; None: one tile.
    n_history : int
        Frames in the history.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof.tile_systems import TilePlan
    >>> plan = TilePlan(np.array([[0, 1], [1, 0]]), None, 2)
    >>> len(plan.tiles), plan.shape
    (1, (2, 2))
    """

    def __init__(self, neighbors: np.ndarray, tiles: np.ndarray | None, n_history: int) -> None:
        p, a = neighbors.shape
        labels = np.zeros(p, dtype=np.int64) if tiles is None else np.asarray(tiles)
        self.n_history, self.shape = n_history, (p, a)
        self.tiles = []
        for g in np.unique(labels):
            targets = np.flatnonzero(labels == g)
            nb = neighbors[targets]
            members = np.union1d(targets, nb[nb >= 0])
            width = members.size + 1
            loc = np.where(nb >= 0, np.searchsorted(members, np.maximum(nb, 0)), width - 1)
            cols = (np.arange(n_history)[:, None, None] * width + loc[None]).transpose(1, 0, 2)
            cols = cols.reshape(targets.size, n_history * a)
            size = n_history * width
            # Flat positions of each pixel's Gram in the tile's product (int32: half the
            # memory of the Grams themselves).
            index = (cols[:, :, None] * size + cols[:, None, :]).astype(np.int32)
            self.tiles.append((targets, members, cols, index))


def sampled_products(
    x: np.ndarray,
    *,
    lag: int,
    n_history: int,
    factor: float,
    stride: int,
    offset: int,
    plan: TilePlan | None,
    chunk: int = DEFAULT_CHUNK,
    out: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Weighted Gram and cross products of the samples whose target is ``offset + k
    stride`` frames before the last frame of ``x``, each weighing ``factor**age``.

    Parameters
    ----------
    x : ndarray, shape (n_frames, p)
        Features of the frames.
    lag, n_history : int
        The regression's geometry (history ending at ``t - lag``, target ``t``).
    factor : float
        Forgetting factor per frame: a target ``u`` frames before the last frame
        weighs ``factor**u``.
    stride, offset : int
        The targets used: ``n_frames - 1 - offset - k stride``, ``k >= 0``.
    plan : TilePlan or None
        Local EOF systems; None: one global system.
    chunk : int, optional
        Samples per chunk (fewer if wide).
    out : tuple of ndarray, optional
        Arrays to write the local Grams and cross products into (spares new pages).

    Returns
    -------
    gram : ndarray, shape (1, n p, n p) or (p, n a, n a)
    cross : ndarray, shape (1, p, n p) or (p, 1, n a)
    energy : ndarray, shape (p,)
        ``sum_s w_s |y_q(s)|^2`` of each target.
    weight : float
        ``sum_s w_s``.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof.tile_systems import sampled_products
    >>> x = np.random.default_rng(0).normal(size=(20, 2))
    >>> gram, cross, energy, weight = sampled_products(
    ...     x, lag=1, n_history=1, factor=0.5, stride=2, offset=0, plan=None)
    >>> t = np.arange(19, 0, -2)  # targets 19, 17, ..., 1 weigh 0.5**(19 - t)
    >>> bool(np.allclose(gram[0], (x[t - 1].T * 0.5 ** (19 - t)) @ x[t - 1]))
    True
    """
    last, p = x.shape[0] - 1, x.shape[1]
    targets = np.arange(last - offset, lag + n_history - 2, -stride)[::-1]
    root = np.sqrt(factor ** (last - targets).astype(float))
    dtype = np.result_type(x, float)
    # The chunk's rows of the n_history + 1 shifted frames: at most 2**23 values (64 MB).
    step = max(1, min(chunk, 2**23 // (p * (n_history + 1))))
    energy = np.zeros(p)
    sums: list[list[np.ndarray]] = []  # per tile (one for the global EOF): product, cross
    groups = [(None, None)] if plan is None else [g[:2] for g in plan.tiles]
    for c0 in range(0, max(1, targets.size), step):
        t, r = targets[c0 : c0 + step], root[c0 : c0 + step, None]
        y = x[t] * r
        blocks = [x[t - lag - j] * r for j in range(n_history)]
        for g, (pixels, members) in enumerate(groups):
            if members is None:
                z, yg = np.concatenate(blocks, axis=1), y
            else:
                width = members.size + 1
                z = np.zeros((t.size, n_history * width), dtype=dtype)
                for j, block in enumerate(blocks):
                    z[:, j * width : j * width + members.size] = block[:, members]
                yg = y[:, pixels]
            # z.T @ z on one buffer is a rank-k update (syrk) for real frames.
            parts = [z.T @ (z if not np.iscomplexobj(z) else z.conj()), yg.T @ _conj(z)]
            if len(sums) <= g:
                sums.append(parts)
            else:
                sums[g][0] += parts[0]
                sums[g][1] += parts[1]
        energy += np.sum(np.abs(y) ** 2, axis=0)
    weight = float(np.sum(root**2))
    if plan is None:
        return sums[0][0][None], sums[0][1][None], energy, weight
    k = n_history * plan.shape[1]
    reuse = out is not None and out[0].shape == (p, k, k) and out[0].dtype == dtype
    gram = out[0] if reuse else np.empty((p, k, k), dtype=dtype)  # type: ignore[index]
    cross = out[1] if reuse else np.empty((p, 1, k), dtype=dtype)  # type: ignore[index]
    for (pixels, _, cols, index), (product, tile_cross) in zip(plan.tiles, sums, strict=True):
        flat = product.reshape(-1)
        for i, q in enumerate(pixels):
            # Straight into the pixel's Gram: no temporary (p, K, K) gather to copy (the
            # indices are in range, mode="clip" skips numpy's buffering).
            np.take(flat, index[i], out=gram[q], mode="clip")
        cross[pixels, 0] = np.take_along_axis(tile_cross, cols, axis=1)
    return gram, cross, energy, weight


def solve_systems(
    gram: np.ndarray, cross: np.ndarray, *, alpha: float, valid: np.ndarray
) -> np.ndarray | Any:
    """:func:`lqgfourier.eof.solve_ridge_batched` with a relative alpha, by one LAPACK
    factorisation and solve per system in one copy of the Grams.

    Parameters
    ----------
    gram : ndarray, shape (p, K, K)
        Per-system Gram matrices.
    cross : ndarray, shape (p, K)
        Per-system right-hand sides.
    alpha : float
        Relative regularisation (a fraction of each Gram's mean eigenvalue over its
        valid features).
    valid : ndarray of bool, shape (p, K)
        Features that exist; the others get a zero coefficient.

    Returns
    -------
    ndarray, shape (p, K)

    Raises
    ------
    ValueError
        If a regularised system is not positive definite (the message names it).

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof.tile_systems import solve_systems
    >>> g = np.stack([np.eye(2) * 3.0, np.eye(2) * 7.0])
    >>> coef = solve_systems(g, np.array([[3.0, 6.0], [7.0, 0.0]]), alpha=0.0,
    ...                      valid=np.ones((2, 2), bool))
    >>> np.round(coef, 12).tolist()
    [[1.0, 2.0], [1.0, 0.0]]
    """
    alpha_abs = regularisation(gram, alpha, "relative", valid=valid)
    a = np.array(gram, dtype=np.result_type(gram, cross))
    diag = np.einsum("pkk->pk", a)
    diag += alpha_abs[:, None]
    diag[~valid] = 1.0
    out = np.array(cross, dtype=a.dtype)
    info = np.zeros(a.shape[0], dtype=int)
    potrf, potrs = scipy.linalg.get_lapack_funcs(("potrf", "potrs"), (a,))
    for q in range(a.shape[0]):
        # a[q].T is Fortran-ordered (factored in place) and is the system A, or conj(A)
        # if complex: solved with cross[q], it gives conj(A^-1 conj(cross)), the row.
        factor, info[q] = potrf(a[q].T, lower=1, overwrite_a=1, clean=0)
        out[q], _ = potrs(factor, out[q], lower=1, overwrite_b=1)
    # A factorisation that "succeeds" on a numerically singular matrix leaves a tiny pivot.
    pivots = np.where(valid, np.abs(diag) ** 2, np.inf)
    scale = np.where(valid, pivots, 0.0).max(axis=1, keepdims=True)
    bad = np.flatnonzero((info != 0) | ~np.all(pivots > 1e-13 * scale, axis=1))
    if bad.size:
        raise ValueError(
            f"the regularised normal equations of pixel {bad[0]} are not positive definite "
            f"(alpha={alpha:g}, {alpha_abs[bad[0]]:.3g} absolute); increase alpha"
        )
    return np.where(valid, out, 0.0)
