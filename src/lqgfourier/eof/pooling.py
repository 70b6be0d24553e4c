"""One filter shared by the local EOF's interior pixels (``lf.EOF(local_shared=True)``).

In stationary turbulence every pixel whose whole neighbourhood lies in the pupil sees the
same statistics, so its per-pixel regression estimates the same filter from its own
samples alone. Replacing each such pixel's normal equations by their mean over those
pixels gives every one of them the filter fitted on all their samples together: many
times the samples for the same unknowns, which matters where the per-pixel fits are
short of independent samples (WFS noise, slow decorrelation). Pixels nearer the edge,
whose neighbourhoods are cut, keep their own equations. The mean (not the sum) keeps each
pixel's share of the criterion: the hold-out error summed over pixels is then the pooled
filter's error over the pooled pixels.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .normal_equations import HoldoutSplit, LocalNormalEquations

__all__ = ["complete_pixels", "pool_equations", "pool_split"]


def complete_pixels(neighbors: np.ndarray) -> np.ndarray:
    """The pixels whose every neighbour exists (``neighbors >= 0`` on the whole row).

    Parameters
    ----------
    neighbors : ndarray of int, shape (p, a)
        Feature index of each pixel's neighbours, -1 outside the pupil.

    Returns
    -------
    ndarray of bool, shape (p,)

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import complete_pixels, neighbor_indices
    >>> complete_pixels(neighbor_indices(np.ones((4, 4), bool), 1)).reshape(4, 4).sum()
    np.int64(4)
    """
    return np.all(np.asarray(neighbors) >= 0, axis=1)


def pool_equations(ne: LocalNormalEquations, members: np.ndarray) -> LocalNormalEquations:
    """``ne`` with the equations of every member pixel replaced by their mean.

    Parameters
    ----------
    ne : LocalNormalEquations
        Per-pixel normal equations; their arrays are overwritten (no copy of the
        ``(p, K, K)`` Grams).
    members : ndarray of bool, shape (p,)
        The pixels that share one filter (:func:`complete_pixels`).

    Returns
    -------
    LocalNormalEquations
        The same arrays, the members' rows equal.

    Raises
    ------
    ValueError
        If ``members`` does not have one entry per pixel, or a member lacks a neighbour
        (its features would not mean what the others' mean).

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import local_normal_equations, neighbor_indices, pool_equations
    >>> x = np.random.default_rng(0).normal(size=(50, 25))
    >>> nb = neighbor_indices(np.ones((5, 5), bool), 1)
    >>> ne = local_normal_equations(x, nb, lag=1, n_history=1)
    >>> inner = np.all(nb >= 0, axis=1)
    >>> mean = ne.gram[inner].mean(axis=0)
    >>> bool(np.allclose(pool_equations(ne, inner).gram[inner], mean))
    True
    """
    members = np.asarray(members, dtype=bool)
    if members.shape != (ne.gram.shape[0],):
        raise ValueError(
            f"members must have one entry per pixel ({ne.gram.shape[0]}), got shape "
            f"{members.shape}; use complete_pixels(neighbors)"
        )
    if not np.all(ne.neighbors[members] >= 0):
        raise ValueError("every member pixel needs all its neighbours; use complete_pixels")
    if not members.any():
        return ne
    ne.gram[members] = ne.gram[members].mean(axis=0)
    ne.cross[members] = ne.cross[members].mean(axis=0)
    energy = ne.target_energy
    if energy is not None:
        energy = np.array(energy, dtype=float)
        energy[members] = energy[members].mean()
    return replace(ne, target_energy=energy)


def pool_split(split: HoldoutSplit, members: np.ndarray) -> HoldoutSplit:
    """:func:`pool_equations` on each block of a time-blocked hold-out split.

    Parameters
    ----------
    split : HoldoutSplit
        Local normal equations before, after and across the split (overwritten).
    members : ndarray of bool, shape (p,)
        The pixels that share one filter.

    Returns
    -------
    HoldoutSplit

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import local_normal_equations_split, neighbor_indices, pool_split
    >>> x = np.random.default_rng(0).normal(size=(80, 25))
    >>> nb = neighbor_indices(np.ones((5, 5), bool), 1)
    >>> parts = pool_split(local_normal_equations_split(x, nb, lag=1, n_history=1, split=60),
    ...                    np.all(nb >= 0, axis=1))
    >>> bool(np.allclose(parts.validation.cross[6], parts.validation.cross[7]))
    True
    """
    fit, validation, full = (
        pool_equations(ne, members) for ne in (split.fit, split.validation, split.full)
    )
    return HoldoutSplit(fit, validation, full, split.split)
