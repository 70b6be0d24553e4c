"""Ridge solutions of the normal equations (Cholesky), one or a batch of systems."""

from __future__ import annotations

import numpy as np
import scipy.linalg

from ..core.validation import check_positive
from .products import AlphaScale, _conj

__all__ = ["regularisation", "solve_ridge", "solve_ridge_batched"]


# -- solvers -------------------------------------------------------------------------------
def regularisation(
    gram: np.ndarray, alpha: float, alpha_scale: AlphaScale, *, valid: np.ndarray | None = None
) -> np.ndarray:
    r"""The absolute ``alpha`` added to the diagonal of ``D D^H``.

    Parameters
    ----------
    gram : ndarray, shape (..., K, K)
        One or a batch of Gram matrices.
    alpha : float
        ``alpha >= 0``.
    alpha_scale : {"absolute", "relative"}
        ``"absolute"``: ``alpha`` in the Gram's unit, (frame unit)^2 x samples (nm^2
        for screens in nm). ``"relative"``: ``alpha`` times the mean eigenvalue of the
        Gram, ``trace / K`` (over the ``valid`` features only, if given), scale-free.
    valid : ndarray of bool, shape (..., K), optional
        Features that exist (local EOF).

    Returns
    -------
    ndarray, shape gram.shape[:-2]
        The absolute regularisation of each system.

    Raises
    ------
    ValueError
        For ``alpha < 0`` or an unknown ``alpha_scale``.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import regularisation
    >>> float(regularisation(np.diag([2.0, 4.0]), 0.5, "relative"))  # 0.5 * mean(2, 4)
    1.5
    """
    alpha = check_positive(alpha, "alpha", allow_zero=True)
    if alpha_scale == "absolute":
        return np.full(gram.shape[:-2], alpha)
    if alpha_scale != "relative":
        raise ValueError(f"alpha_scale must be 'absolute' or 'relative', got {alpha_scale!r}")
    diag = np.diagonal(gram, axis1=-2, axis2=-1).real
    if valid is None:
        return alpha * diag.mean(axis=-1)
    count = np.maximum(valid.sum(axis=-1), 1)
    return alpha * (diag * valid).sum(axis=-1) / count


def _singular_message(alpha: float, alpha_abs: float, where: str) -> str:
    return (
        f"the regularised normal equations D D^T + alpha I{where} are singular or not "
        f"positive definite (alpha={alpha:g}, {alpha_abs:.3g} absolute); increase alpha, "
        "for instance alpha_scale='relative' with alpha=1e-6, or train on more frames"
    )


def _check_enough_samples(n_samples: int, n_features: int, alpha: float) -> None:
    if alpha == 0 and n_samples < n_features:
        raise ValueError(
            f"alpha=0 needs at least as many training samples as features ({n_features}), "
            f"got {n_samples}; pass more training frames or alpha > 0"
        )


def solve_ridge(
    gram: np.ndarray,
    cross: np.ndarray,
    *,
    alpha: float,
    alpha_scale: AlphaScale = "absolute",
    n_samples: int | None = None,
    overwrite: bool = False,
) -> tuple[np.ndarray, float]:
    r"""``F = cross (gram + alpha I)^{-1}`` by Cholesky (:func:`scipy.linalg.cho_factor`).

    Parameters
    ----------
    gram : ndarray, shape (K, K)
        ``D D^H``, Hermitian positive semi-definite.
    cross : ndarray, shape (p, K)
        ``P D^H``.
    alpha : float
        Regularisation, see :func:`regularisation`.
    alpha_scale : {"absolute", "relative"}, optional
        Unit of ``alpha``.
    n_samples : int, optional
        Training samples behind ``gram``: with ``alpha = 0`` fewer samples than features
        are refused up front.
    overwrite : bool, optional
        Factor ``gram`` in place (saves one ``K x K`` copy).

    Returns
    -------
    coef : ndarray, shape (p, K)
        The filter ``F``.
    alpha_abs : float
        The absolute regularisation used.

    Raises
    ------
    ValueError
        For shapes that do not match, a system that is not finite, or one that is not
        positive definite after regularisation; the message names ``alpha``.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import solve_ridge
    >>> coef, alpha_abs = solve_ridge(np.eye(2) * 3.0, np.array([[2.0, 1.0]]), alpha=1.0)
    >>> coef.tolist(), alpha_abs
    ([[0.5, 0.25]], 1.0)
    """
    gram = np.asarray(gram)
    cross = np.asarray(cross)
    if gram.ndim != 2 or gram.shape[0] != gram.shape[1] or cross.shape[-1] != gram.shape[0]:
        raise ValueError(
            f"gram must be (K, K) and cross (p, K), got {gram.shape} and {cross.shape}"
        )
    alpha_abs = float(regularisation(gram, alpha, alpha_scale))
    if n_samples is not None:
        _check_enough_samples(n_samples, gram.shape[0], float(alpha))
    if not (np.all(np.isfinite(gram)) and np.all(np.isfinite(cross))):
        raise ValueError(
            f"the normal equations contain NaN or infinity (alpha={alpha:g}); check the "
            "training frames for overflow (very large values) and the value of alpha"
        )
    a = gram if overwrite else gram.copy()
    a[np.diag_indices_from(a)] += alpha_abs
    if not np.iscomplexobj(a) and a.flags.c_contiguous:
        # LAPACK works in Fortran order: the transpose of a symmetric C-ordered matrix is
        # the same matrix in Fortran order, which spares a K x K copy.
        a = a.T
    try:
        factor = scipy.linalg.cho_factor(a, lower=False, overwrite_a=True, check_finite=False)
    except np.linalg.LinAlgError:
        raise ValueError(_singular_message(float(alpha), alpha_abs, "")) from None
    # A Cholesky that "succeeds" on a numerically singular matrix leaves a tiny pivot.
    pivots = np.abs(np.diagonal(factor[0])) ** 2
    if not np.all(np.isfinite(pivots)) or pivots.min() <= 1e-13 * pivots.max():
        raise ValueError(_singular_message(float(alpha), alpha_abs, ""))
    solution = scipy.linalg.cho_solve(factor, _conj(cross.T), check_finite=False)
    return np.ascontiguousarray(_conj(solution.T)), alpha_abs


def solve_ridge_batched(
    gram: np.ndarray,
    cross: np.ndarray,
    *,
    alpha: float,
    alpha_scale: AlphaScale = "absolute",
    valid: np.ndarray | None = None,
    n_samples: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Many small ridge systems at once (the local EOF): ``f_q = c_q (G_q + a_q I)^-1``.

    Parameters
    ----------
    gram : ndarray, shape (p, K, K)
        Per-system Gram matrices.
    cross : ndarray, shape (p, K)
        Per-system right-hand sides (one target each).
    alpha, alpha_scale
        See :func:`regularisation` (relative: per system, over its valid features).
    valid : ndarray of bool, shape (p, K), optional
        Features that exist; the others get a unit diagonal and a zero coefficient.
    n_samples : int, optional
        As in :func:`solve_ridge`.

    Returns
    -------
    coef : ndarray, shape (p, K)
        One filter row per system.
    alpha_abs : ndarray, shape (p,)
        The absolute regularisation of each system.

    Raises
    ------
    ValueError
        For shapes that do not match, a system that is not finite, or one that is not
        positive definite after regularisation (the message names the pixel).

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import solve_ridge_batched
    >>> g = np.stack([np.eye(2) * 3.0, np.eye(2) * 7.0])
    >>> coef, _ = solve_ridge_batched(g, np.array([[2.0, 1.0], [4.0, 0.0]]), alpha=1.0)
    >>> np.round(coef, 12).tolist()
    [[0.5, 0.25], [0.5, 0.0]]
    """
    gram = np.asarray(gram)
    cross = np.asarray(cross)
    if gram.ndim != 3 or gram.shape[1] != gram.shape[2] or cross.shape != gram.shape[:2]:
        raise ValueError(
            f"gram must be (p, K, K) and cross (p, K), got {gram.shape} and {cross.shape}"
        )
    alpha_abs = regularisation(gram, alpha, alpha_scale, valid=valid)
    if n_samples is not None:
        n_features = int(valid.sum(axis=1).max()) if valid is not None else gram.shape[1]
        _check_enough_samples(n_samples, n_features, float(alpha))
    if not (np.all(np.isfinite(gram)) and np.all(np.isfinite(cross))):
        raise ValueError(
            f"the normal equations contain NaN or infinity (alpha={alpha:g}); check the "
            "training frames for overflow and the value of alpha"
        )
    a = gram.copy()
    diag = np.einsum("pkk->pk", a)
    diag += alpha_abs[:, None]
    if valid is not None:
        diag[~valid] = 1.0
    rhs = _conj(cross)[:, :, None]
    try:
        chol = np.linalg.cholesky(a)
    except np.linalg.LinAlgError:
        chol = None
    pivots = None if chol is None else np.abs(np.einsum("pkk->pk", chol)) ** 2
    if pivots is not None:
        if valid is not None:
            pivots = np.where(valid, pivots, np.inf)
        scale = np.where(np.isfinite(pivots), pivots, 0.0).max(axis=1, keepdims=True)
        bad = np.flatnonzero(~np.all(pivots > 1e-13 * scale, axis=1))
    if pivots is None or bad.size:
        first = _first_not_pd(a) if pivots is None else int(bad[0])
        raise ValueError(
            _singular_message(float(alpha), float(alpha_abs[first]), f" of pixel {first}")
        )
    assert chol is not None  # a failed factorisation raised above
    solution = _cho_solve_batched(chol, rhs)[:, :, 0]
    coef = _conj(solution)
    if valid is not None:
        coef = np.where(valid, coef, 0.0)
    return coef, alpha_abs


def _cho_solve_batched(chol: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``(L L^H)^-1 rhs`` from the batched lower factors ``chol`` (half an LU solve)."""
    try:  # scipy >= 1.15 batches its LAPACK wrappers
        return np.asarray(scipy.linalg.cho_solve((chol, True), rhs, check_finite=False))
    except ValueError:
        return np.linalg.solve(chol @ _conj(chol.transpose(0, 2, 1)), rhs)


def _first_not_pd(a: np.ndarray) -> int:
    for q in range(a.shape[0]):
        try:
            np.linalg.cholesky(a[q])
        except np.linalg.LinAlgError:
            return q
    return 0
