"""Eigendecompositions of the EOF's Gram: complete, partial (the leading pairs) or thin
(from the samples when they are fewer than the features)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["RidgeSpectrum", "partial_spectrum", "ridge_spectrum", "sample_spectrum"]


@dataclass(frozen=True, eq=False)
class RidgeSpectrum:
    """Eigendecomposition of a batch of Gram matrices.

    Attributes
    ----------
    eigenvalues : ndarray, shape (S, L)
        Ascending, clipped at 0 (rounding can leave tiny negative ones); 0 for missing
        features. ``L = K`` for a full decomposition, fewer for a partial one
        (:func:`partial_spectrum`) or a thin one (:func:`sample_spectrum`).
    eigenvectors : ndarray, shape (S, K, L)
        Columns, orthonormal.
    scale : ndarray, shape (S,)
        Mean eigenvalue over the valid features (``trace / K``): the unit of a relative
        ``alpha``.
    residual : ndarray, shape (S,)
        A bound on what the ``L`` directions leave of the Gram (0 when they are exact):
        the rest of the trace, or the Ritz residual if larger. Curves are exact to
        ``residual / alpha``.
    """

    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    scale: np.ndarray
    residual: np.ndarray | None = None

    @property
    def is_complete(self) -> bool:
        """Whether nothing is left out: a complete or a thin spectrum (``residual`` 0)."""
        if self.eigenvalues.shape[1] == self.eigenvectors.shape[1]:
            return True
        return self.residual is not None and not np.any(self.residual > 0)


def ridge_spectrum(
    gram: np.ndarray, *, valid: np.ndarray | None = None, overwrite: bool = False
) -> RidgeSpectrum:
    """``G = V diag(lam) V^H`` for each Gram of a batch.

    Parameters
    ----------
    gram : ndarray, shape (S, K, K)
        Hermitian positive semi-definite.
    valid : ndarray of bool, shape (S, K), optional
        Features that exist; the others (zero rows and columns) get eigenvalue 0 and
        eigenvectors on themselves, which carry no coefficient.
    overwrite : bool, optional
        For one system (``S = 1``), let LAPACK overwrite ``gram`` (saves a ``K x K``
        copy).

    Returns
    -------
    RidgeSpectrum

    Raises
    ------
    ValueError
        For a Gram that is not finite or not square.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import ridge_spectrum
    >>> ridge_spectrum(np.diag([3.0, 1.0])[None]).eigenvalues.tolist()
    [[1.0, 3.0]]
    """
    import scipy.linalg

    gram = np.asarray(gram)
    if gram.ndim != 3 or gram.shape[1] != gram.shape[2]:
        raise ValueError(f"gram must be a batch (S, K, K), got shape {gram.shape}")
    diag = np.einsum("skk->sk", gram).real
    if not np.all(np.isfinite(diag)) or not np.all(np.isfinite(gram)):
        raise ValueError(
            "the normal equations contain NaN or infinity; check the training frames for "
            "overflow (very large values)"
        )
    count = gram.shape[1] if valid is None else np.maximum(valid.sum(axis=1), 1)
    scale = (diag if valid is None else diag * valid).sum(axis=1) / count
    if valid is not None and not valid.all():
        # A negative sentinel on the missing features keeps their eigenvectors apart from
        # the (non-negative) valid spectrum; they are reset to 0 below.
        gram = gram.copy()
        np.einsum("skk->sk", gram)[~valid] = -1.0
    if gram.shape[0] == 1:
        one = gram[0]
        if not np.iscomplexobj(one) and one.flags.c_contiguous:
            # LAPACK works in Fortran order: the transpose of a symmetric C-ordered
            # matrix is the same matrix in Fortran order, which spares a K x K copy.
            one = one.T
        lam, vec = scipy.linalg.eigh(one, overwrite_a=overwrite, check_finite=False, driver="evr")
        lam, vec = lam[None], vec[None]
    else:
        lam, vec = np.linalg.eigh(gram)
    lam = np.maximum(lam, 0.0)  # also resets the sentinels
    return RidgeSpectrum(lam, vec, np.asarray(scale, dtype=float), np.zeros(lam.shape[0]))


def partial_spectrum(
    gram: np.ndarray, n_vectors: int, *, n_iter: int = 2, seed: int = 0
) -> RidgeSpectrum:
    """The leading eigenpairs of one Gram by randomised subspace iteration.

    The history Gram of turbulence concentrates its trace in a few hundred of its
    thousands of eigenvalues; for ``alpha`` far above the rest, their directions all get
    the weight ``1/alpha``, and the filter follows from the leading pairs and the
    projection on the rest (:func:`holdout_curves`). ``n_iter`` power iterations with
    re-orthonormalisation (Halko, Martinsson & Tropp 2011, algorithm 4.4), then
    Rayleigh-Ritz.

    Parameters
    ----------
    gram : ndarray, shape (1, K, K)
        One Hermitian positive semi-definite Gram.
    n_vectors : int
        Pairs to compute, ``L``.
    n_iter : int, optional
        Power iterations (default 2).
    seed : int, optional
        Seed of the random start (the result hardly depends on it).

    Returns
    -------
    RidgeSpectrum
        ``residual`` bounds the rest: the larger of the trace the pairs leave and the
        Frobenius norm of ``G U - U diag(lam)``.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import partial_spectrum
    >>> g = np.diag(10.0 ** -np.arange(8.0))[None]
    >>> spec = partial_spectrum(g, 3)
    >>> np.round(spec.eigenvalues[0], 6).tolist(), bool(spec.residual[0] < 0.02)
    ([0.01, 0.1, 1.0], True)
    """
    import scipy.linalg

    g = gram[0]
    k_dim = g.shape[0]
    size = min(int(n_vectors), k_dim)
    rng = np.random.default_rng(seed)
    q = rng.standard_normal((k_dim, size))
    if np.iscomplexobj(g):
        q = q + 1j * rng.standard_normal((k_dim, size))
    # LU keeps the intermediate bases well scaled at a quarter of the cost of QR; the
    # last one is orthonormalised (Halko et al., section 4.5).
    for _ in range(n_iter):
        q = scipy.linalg.lu(g @ q, permute_l=True, check_finite=False)[0]
    q = scipy.linalg.qr(g @ q, mode="economic", check_finite=False)[0]
    gq = g @ q
    t = _h(q) @ gq
    lam, vec = scipy.linalg.eigh((t + _h(t)) / 2, check_finite=False)
    u = q @ vec
    ritz = np.linalg.norm(gq @ vec - u * lam)
    lam = np.maximum(lam, 0.0)
    trace = float(np.trace(g).real)
    residual = max(trace - float(lam.sum()), float(ritz))
    return RidgeSpectrum(lam[None], u[None], np.array([trace / k_dim]), np.array([residual]))


def sample_spectrum(samples: np.ndarray) -> RidgeSpectrum:
    """The spectrum of ``G = D D^H`` from the samples ``D^H`` when they are fewer than
    the features: a thin SVD, ``O(N^2 K)`` instead of ``O(K^3)``.

    Only the ``N`` directions the samples span are kept; the others have eigenvalue 0 and
    carry no coefficient (``B = P D^H`` is orthogonal to them), so every curve and filter
    of this module is the same as from the full decomposition.

    Parameters
    ----------
    samples : ndarray, shape (N, K)
        One history vector per row (:func:`lqgfourier.eof.history_samples`).

    Returns
    -------
    RidgeSpectrum
        One system; ``eigenvectors`` of shape ``(1, K, min(N, K))``; ``scale`` the mean
        eigenvalue over all ``K`` features.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import ridge_spectrum, sample_spectrum
    >>> d_t = np.random.default_rng(0).normal(size=(3, 5))
    >>> thin, full = sample_spectrum(d_t), ridge_spectrum((d_t.T @ d_t)[None])
    >>> bool(np.allclose(thin.eigenvalues[0], full.eigenvalues[0][-3:]))
    True
    """
    import scipy.linalg

    _, sv, vh = scipy.linalg.svd(samples, full_matrices=False, check_finite=False)
    order = np.argsort(sv)  # ascending, as ridge_spectrum
    lam = (sv[order] ** 2)[None]
    vec = np.ascontiguousarray(_h(vh[order]))[None]
    scale = np.array([np.sum(np.abs(samples) ** 2) / samples.shape[1]])
    return RidgeSpectrum(lam, vec, scale, np.zeros(1))


# -- what follows from a complete spectrum without the Gram (the fit's GCV path) ---------
def _projections(
    spectrum: RidgeSpectrum, cross: np.ndarray, self_index: np.ndarray, forms: Sequence[str]
) -> dict[str, np.ndarray]:
    """``C = B V`` of each target form from one product: ``G[self] V = V[self] diag(lam)``
    for a complete spectrum, so the increment form's ``C`` is the absolute one's minus it."""
    vec, lam = spectrum.eigenvectors, spectrum.eigenvalues
    c_abs = cross @ vec  # (S, m, L)
    out = {"absolute": c_abs}
    if "increment" in forms:
        own = np.take_along_axis(vec, self_index[:, :, None], axis=1)  # (S, m, L)
        out["increment"] = c_abs - own * lam[:, None, :]
    return {f: out[f] for f in forms}


def _spectral_rank_curve(
    spectrum: RidgeSpectrum,
    c: np.ndarray,
    energy: float,
    n_samples: int,
    alpha_rel: float,
    ranks: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Training error of the reduced-rank filters of ``F = C W V^H``, and their basis.

    With a complete spectrum ``F B^H = C W C^H`` and ``F G F^H = C W diag(lam) W C^H``:
    ``output_basis`` and ``reduced_rank_curve`` on the training samples from ``C`` alone,
    ``O(p^2 K)`` instead of ``O(p K^2)``.
    """
    import scipy.linalg

    lam = spectrum.eigenvalues[0]
    cw = c[0] / (lam + alpha_rel * spectrum.scale[0])
    x_mat = cw @ _h(c[0])
    half = cw * np.sqrt(lam)
    y_mat = half @ _h(half)
    _, basis = scipy.linalg.eigh((y_mat + _h(y_mat)) / 2, check_finite=False)
    basis = np.ascontiguousarray(basis[:, ::-1])
    gain = np.sum(basis.conj() * ((2 * x_mat - y_mat) @ basis), axis=0).real
    total = energy - np.cumsum(gain)
    idx = [min(max(int(r), 1), basis.shape[1]) - 1 for r in ranks]
    return np.maximum(total[idx], 0.0) / float(n_samples), basis


def _spectral_filter(
    spectrum: RidgeSpectrum, c: np.ndarray, alpha_abs: np.ndarray, basis: np.ndarray | None
) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray] | None]:
    """``F = C W V^H`` (dense), or the low-rank factors ``(U_r, U_r^H F)`` and their
    product."""
    vec = spectrum.eigenvectors
    cw = c / (spectrum.eigenvalues + np.asarray(alpha_abs)[:, None])[:, None, :]
    if basis is None:
        return cw @ _h(vec), None
    basis = np.ascontiguousarray(basis)
    weights = np.ascontiguousarray((_h(basis) @ cw[0]) @ _h(vec[0]))
    return (basis @ weights)[None], (basis, weights)


def _h(x: np.ndarray) -> np.ndarray:
    """Conjugate transpose of the last two axes (a view for real arrays)."""
    t = np.swapaxes(x, -1, -2)
    return t.conj() if np.iscomplexobj(t) else t
