"""The reduced-rank global filter: the output basis of a dense filter, and the
criterion of each rank on a validation block (``lf.EOF(rank="auto")``)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .eigen import _h
from .selection import RidgeSystems

__all__ = ["output_basis", "reduced_rank_curve"]


def output_basis(coef: np.ndarray, gram: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The directions of the predictions ``F h`` by decreasing energy on the training set.

    The eigenvectors of ``F G F^H`` (``G = D D^H``): the rank-``r`` filter ``U_r U_r^H F``
    on the first ``r`` is the one nearest ``F`` in training prediction error (reduced-
    rank regression, the Eckart-Young theorem for ``F D``).

    Parameters
    ----------
    coef : ndarray, shape (m, K)
        A filter.
    gram : ndarray, shape (K, K)
        The Gram of its training histories.

    Returns
    -------
    energy : ndarray, shape (m,)
        Decreasing.
    basis : ndarray, shape (m, m)
        Orthonormal columns in the same order.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import output_basis
    >>> energy, basis = output_basis(np.array([[1.0, 0.0], [0.0, 0.1]]), np.eye(2))
    >>> np.round(energy, 6).tolist()
    [1.0, 0.01]
    """
    import scipy.linalg

    z = (coef @ gram) @ _h(coef)
    energy, basis = scipy.linalg.eigh((z + _h(z)) / 2, check_finite=False)
    return energy[::-1].copy(), np.ascontiguousarray(basis[:, ::-1])


def reduced_rank_curve(
    coef: np.ndarray,
    basis: np.ndarray,
    validation: RidgeSystems,
    ranks: Sequence[int] | np.ndarray,
) -> np.ndarray:
    """Validation error of the reduced-rank filters ``U_r U_r^H F``, for each rank.

    ``||P_v - U_r U_r^H F D_v||^2 = E_v - sum_{j < r} (2 Re u_j^H X u_j - u_j^H Y u_j)``
    with ``X = F B_v^H`` and ``Y = F G_v F^H``.

    Parameters
    ----------
    coef : ndarray, shape (m, K)
        The full-rank filter, in the form of ``validation``.
    basis : ndarray, shape (m, m)
        From :func:`output_basis`.
    validation : RidgeSystems
        One system (the global EOF).
    ranks : sequence of int
        Ranks to score.

    Returns
    -------
    ndarray, shape (len(ranks),)
        Squared validation error per sample, summed over the targets.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import (history_normal_equations_split, output_basis,
    ...                             reduced_rank_curve, ridge_systems, solve_ridge)
    >>> x = np.random.default_rng(0).normal(size=(300, 3))
    >>> parts = history_normal_equations_split(x, lag=1, n_history=2, split=200)
    >>> coef, _ = solve_ridge(parts.fit.gram, parts.fit.cross, alpha=1.0)
    >>> basis = output_basis(coef, parts.fit.gram)[1]
    >>> reduced_rank_curve(coef, basis, ridge_systems(parts.validation), [1, 3]).shape
    (2,)
    """
    x_mat = coef @ _h(validation.cross[0])
    y_mat = (coef @ validation.gram[0]) @ _h(coef)
    gain = np.sum(basis.conj() * ((2 * x_mat - y_mat) @ basis), axis=0).real
    total = validation.energy[0] - np.cumsum(gain)
    idx = [min(max(int(r), 1), basis.shape[1]) - 1 for r in ranks]
    return np.maximum(total[idx], 0.0) / float(validation.n_samples)
