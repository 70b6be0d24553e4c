"""The EOF regression as a cvxpy problem, for constrained and l1-regularised variants."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.validation import check_int, check_positive
from .products import DEFAULT_CHUNK, AlphaScale

__all__ = ["CvxpyRidge", "fit_cvxpy", "solve_local_cvxpy"]


# -- cvxpy ---------------------------------------------------------------------------------
class CvxpyRidge:
    r"""The history regression as a DPP-compliant cvxpy problem in Gram-matrix form.

    Minimises, over the real filter ``F`` (``n_targets x K``),

    .. math:: \operatorname{tr}(F G F^T) - 2 \operatorname{tr}(F B^T)
              + \alpha \|F\|_F^2 + \lambda_1 \|F\|_1
              \quad \text{s.t.} \quad |H_{ab}(e^{i\omega})| \le g_{max},

    the least-squares objective ``||P - F D||_F^2`` up to a constant, written with the
    Gram matrix ``G = D D^T = R^T R`` (``R`` from its eigendecomposition) and
    ``B = P D^T`` so that the problem size is ``K^2``, independent of the number of
    samples (the naive ``sum_squares(D.T @ F.T - P.T)`` grows with them).
    With ``lambda_1 = 0`` and no gain bound the minimiser is the closed form of
    :func:`solve_ridge`.

    ``alpha`` and ``lambda_1`` are :class:`cvxpy.Parameter` objects, so solving again with
    other values reuses the compiled problem (DPP). With ``data_parameters=True``, ``R``
    and ``B`` are parameters too, so one compiled problem serves many systems of the same
    size (each local-EOF pixel).

    The gain bound constrains every entry ``H_ab(z) = sum_j F_j[a, b] z^-j`` of the FIR
    filter (``F_j`` the block of history frame ``j``) on ``n_gain_freqs`` frequencies in
    ``[0, pi]``: a bound on the noise amplification the closed form cannot impose.

    Where it fits: small modal problems (tip/tilt with ``n_history ~ 30``: 60 features),
    each local filter (75 features), up to a few hundred features and targets. Where it
    does not: the full-size global screen problem (6912 features and 2304 targets: 16
    million variables), which the closed form solves (``benchmarks/bench_eof.py`` times
    both). Real data only.

    Parameters
    ----------
    n_targets, n_features : int
        Shape of ``F``.
    n_history : int
        History frames (the blocks of the features), for the gain bound.
    l1 : bool, optional
        Include the L1 term (its weight is the parameter :attr:`l1`).
    max_gain : float, optional
        Bound on ``|H_ab|``; None for no bound.
    n_gain_freqs : int, optional
        Frequencies of the gain bound (default 64).
    data_parameters : bool, optional
        Make ``R`` and ``B`` parameters (see above).
    solver : str, optional
        cvxpy solver name (default ``"CLARABEL"``, an interior-point method).
    solver_options : dict, optional
        Keyword arguments passed to :meth:`cvxpy.Problem.solve` (e.g. ``max_iter``).

    Raises
    ------
    ValueError
        If a size is not a positive integer, ``n_features`` is not a multiple of
        ``n_history``, or ``max_gain <= 0``.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import CvxpyRidge, solve_ridge
    >>> rng = np.random.default_rng(0)
    >>> d = rng.normal(size=(3, 200))
    >>> g, b = d @ d.T, (d[:1] + 0.1 * rng.normal(size=(1, 200))) @ d.T
    >>> problem = CvxpyRidge(1, 3, n_history=1)
    >>> closed, _ = solve_ridge(g, b, alpha=5.0)
    >>> bool(np.allclose(problem.solve(g, b, alpha=5.0), closed, rtol=1e-6))
    True
    """

    def __init__(
        self,
        n_targets: int,
        n_features: int,
        *,
        n_history: int = 1,
        l1: bool = False,
        max_gain: float | None = None,
        n_gain_freqs: int = 64,
        data_parameters: bool = False,
        solver: str = "CLARABEL",
        solver_options: dict[str, Any] | None = None,
    ) -> None:
        self.n_targets = check_int(n_targets, "n_targets", minimum=1)
        self.n_features = check_int(n_features, "n_features", minimum=1)
        self.n_history = check_int(n_history, "n_history", minimum=1)
        if self.n_features % self.n_history:
            raise ValueError(
                f"n_features={n_features} must be a multiple of n_history={n_history}"
            )
        self.use_l1 = bool(l1)
        self.max_gain = None if max_gain is None else check_positive(max_gain, "max_gain")
        self.n_gain_freqs = check_int(n_gain_freqs, "n_gain_freqs", minimum=1)
        self.data_parameters = bool(data_parameters)
        self.solver = solver
        self.solver_options = dict(solver_options or {})
        self.problem: Any = None
        self.n_compiles = 0
        self._data_key: tuple[bytes, bytes] | None = None

    def _build(self, root: np.ndarray, cross: np.ndarray) -> None:
        import cvxpy as cp

        k, m = self.n_features, self.n_targets
        self.coef = cp.Variable((m, k), name="F")
        self.alpha = cp.Parameter(nonneg=True, name="alpha")
        self.l1 = cp.Parameter(nonneg=True, name="l1")
        if self.data_parameters:
            self.root = cp.Parameter((k, k), name="R")
            self.cross = cp.Parameter((m, k), name="B")
            self.root.value, self.cross.value = root, cross
            root_term: Any = self.root
            cross_term: Any = self.cross
        else:
            root_term, cross_term = root, cross
        objective = (
            cp.sum_squares(self.coef @ root_term.T)
            - 2 * cp.sum(cp.multiply(self.coef, cross_term))
            + self.alpha * cp.sum_squares(self.coef)
        )
        if self.use_l1:
            objective = objective + self.l1 * cp.sum(cp.abs(self.coef))
        constraints = []
        if self.max_gain is not None:
            n_in = k // self.n_history
            omega = np.linspace(0.0, np.pi, self.n_gain_freqs)
            lags = np.arange(self.n_history)
            # Re/Im of H_ab(w) = sum_j F[a, j n_in + b] exp(-i w j) as linear maps of F.
            eye = np.eye(n_in)
            cos = np.kron(np.cos(np.outer(lags, omega)), eye)  # (K, n_freq * n_in)
            sin = np.kron(-np.sin(np.outer(lags, omega)), eye)
            re = cp.vec(self.coef @ cos, order="F")
            im = cp.vec(self.coef @ sin, order="F")
            constraints.append(cp.norm(cp.vstack([re, im]), 2, axis=0) <= self.max_gain)
        self.problem = cp.Problem(cp.Minimize(objective), constraints)
        if not self.problem.is_dpp():  # pragma: no cover - a guard on the formulation
            raise RuntimeError("the EOF cvxpy problem is not DPP")
        self.n_compiles += 1

    def solve(
        self, gram: np.ndarray, cross: np.ndarray, *, alpha: float, l1: float = 0.0
    ) -> np.ndarray:
        """Solve for one system.

        Parameters
        ----------
        gram : ndarray, shape (K, K)
            ``D D^T``.
        cross : ndarray, shape (n_targets, K)
            ``P D^T``.
        alpha : float
            Absolute ridge weight (in the Gram's unit).
        l1 : float, optional
            Absolute L1 weight (in the Gram's unit per unit of coefficient).

        Returns
        -------
        ndarray, shape (n_targets, n_features)
            The filter ``F``.

        Raises
        ------
        ValueError
            For complex data, wrong shapes, or a solver status other than optimal.
        """
        gram = np.asarray(gram)
        cross = np.asarray(cross)
        if np.iscomplexobj(gram) or np.iscomplexobj(cross):
            raise ValueError(
                "the cvxpy formulation takes real data only; use solver='cholesky' for "
                "complex modes"
            )
        if gram.shape != (self.n_features,) * 2 or cross.shape != (
            self.n_targets,
            self.n_features,
        ):
            raise ValueError(
                f"expected gram {(self.n_features,) * 2} and cross "
                f"{(self.n_targets, self.n_features)}, got {gram.shape} and {cross.shape}"
            )
        alpha = check_positive(alpha, "alpha", allow_zero=True)
        l1 = check_positive(l1, "l1", allow_zero=True)
        if l1 > 0 and not self.use_l1:
            raise ValueError("l1 > 0 needs a problem built with l1=True")
        # Scale-free data: the solver's tolerances are relative to O(1) numbers, so
        # divide the objective by the mean eigenvalue of the Gram (same minimiser).
        scale = float(np.trace(gram)) / self.n_features
        if not np.isfinite(scale) or scale <= 0:
            scale = 1.0
        values, vectors = np.linalg.eigh(gram / scale)
        root = (vectors * np.sqrt(np.clip(values, 0.0, None))).T  # G/scale = R^T R
        cross_scaled = cross / scale
        if self.problem is None:
            self._build(root, cross_scaled)
        elif self.data_parameters:
            self.root.value, self.cross.value = root, cross_scaled
        else:
            key = (gram.tobytes(), cross.tobytes())
            if self._data_key is not None and key != self._data_key:
                self._build(root, cross_scaled)
        if not self.data_parameters:
            self._data_key = (gram.tobytes(), cross.tobytes())
        self.alpha.value = alpha / scale
        self.l1.value = l1 / scale
        import cvxpy as cp

        try:
            self.problem.solve(solver=self.solver, **self.solver_options)
        except cp.error.SolverError as error:
            raise ValueError(
                f"cvxpy solver {self.solver} failed ({error}); check alpha, l1 and max_gain"
            ) from None
        if self.problem.status != cp.OPTIMAL:
            raise ValueError(
                f"cvxpy returned status {self.problem.status!r}, not optimal; the gain "
                f"bound max_gain={self.max_gain} may be infeasible, or the problem "
                f"ill-posed: increase alpha (alpha={alpha:g} absolute)"
            )
        return np.array(self.coef.value, dtype=np.float64)


def solve_local_cvxpy(
    problem: CvxpyRidge,
    gram: np.ndarray,
    cross: np.ndarray,
    valid: np.ndarray,
    alpha: np.ndarray,
    l1: np.ndarray,
) -> np.ndarray:
    """Solve every pixel's local system with one compiled problem (re-solved per pixel).

    Parameters
    ----------
    problem : CvxpyRidge
        Built with ``n_targets=1`` and ``data_parameters=True``.
    gram : ndarray, shape (p, K, K)
        Per-pixel Gram matrices.
    cross : ndarray, shape (p, K)
        Per-pixel cross products.
    valid : ndarray of bool, shape (p, K)
        Which features of each pixel exist (the others are left at 0).
    alpha, l1 : ndarray, shape (p,)
        Absolute ridge and l1 weights per pixel.

    Returns
    -------
    ndarray, shape (p, K)
    """
    p, k = cross.shape
    coef = np.zeros((p, k))
    for q in range(p):  # fit time only
        g = gram[q].copy()
        missing = ~valid[q]
        # A missing neighbour is a decoupled unit diagonal with no data: weight 0.
        g[missing, missing] = np.trace(g) / max(1, int(valid[q].sum()))
        coef[q] = problem.solve(g, cross[q][None, :], alpha=float(alpha[q]), l1=float(l1[q]))[0]
    coef[~valid] = 0.0
    return coef


def fit_cvxpy(
    frames: Any,
    *,
    lag: int,
    n_history: int,
    alpha: float,
    alpha_scale: AlphaScale,
    l1: float,
    max_gain: float | None,
    mask: np.ndarray | None = None,
    neighbors: np.ndarray | None = None,
    tiles: np.ndarray | None = None,
    chunk: int = DEFAULT_CHUNK,
    progress: bool = False,
    problem: CvxpyRidge | None = None,
) -> tuple[np.ndarray, float | np.ndarray, int, CvxpyRidge]:
    """The global (``neighbors`` None) or local EOF filter through cvxpy.

    Parameters
    ----------
    frames : array_like
        Training frames.
    lag, n_history : int
        The regression's geometry.
    alpha, l1 : float
        Ridge and l1 weights in the unit of ``alpha_scale``.
    alpha_scale : {"absolute", "relative"}
        See :func:`lqgfourier.eof.regularisation`.
    max_gain : float or None
        Bound on the FIR filter's gain.
    mask, neighbors, tiles : ndarray, optional
        Features of image frames; the local EOF's neighbours and tiles.
    chunk : int, optional
        Frames per chunk when streaming.
    progress : bool, optional
        A progress bar over the frames.
    problem : CvxpyRidge, optional
        A compiled problem to reuse when its sizes and options match.

    Returns
    -------
    coef : ndarray
        ``(p, K)`` global, ``(p, K)`` per-pixel rows for a local filter.
    alpha : float or ndarray
        Absolute regularisation (per pixel for a local filter).
    n_samples : int
        Training samples.
    problem : CvxpyRidge
        The problem used (to reuse in the next fit).

    Raises
    ------
    ValueError
        With ``alpha = l1 = 0`` and fewer samples than features, or as
        :meth:`CvxpyRidge.solve`.
    """
    from .normal_equations import history_normal_equations, local_normal_equations
    from .ridge import regularisation

    def reuse(n_targets: int, n_features: int, data_parameters: bool) -> CvxpyRidge:
        # Refitting with another alpha (or, for local filters, other data of the same
        # size) only updates parameters of the compiled problem.
        key = (n_targets, n_features, n_history, l1 > 0, max_gain, data_parameters)
        if problem is not None and getattr(problem, "_key", None) == key:
            return problem
        built = CvxpyRidge(
            n_targets,
            n_features,
            n_history=n_history,
            l1=l1 > 0,
            max_gain=max_gain,
            data_parameters=data_parameters,
        )
        built._key = key  # type: ignore[attr-defined]
        return built

    if neighbors is None:
        ne = history_normal_equations(
            frames, lag=lag, n_history=n_history, mask=mask, chunk=chunk, progress=progress
        )
        n_targets, n_features = ne.cross.shape
        if alpha == 0 and l1 == 0 and ne.n_samples < n_features:
            raise ValueError(
                f"alpha=0 needs at least as many training samples as features "
                f"({n_features}), got {ne.n_samples}; pass more training frames or alpha > 0"
            )
        alpha_abs = float(regularisation(ne.gram, alpha, alpha_scale))
        l1_abs = float(regularisation(ne.gram, l1, alpha_scale))
        solver = reuse(n_targets, n_features, False)
        coef = solver.solve(ne.gram, ne.cross, alpha=alpha_abs, l1=l1_abs)
        return coef, alpha_abs, ne.n_samples, solver
    local = local_normal_equations(
        frames,
        neighbors,
        lag=lag,
        n_history=n_history,
        mask=mask,
        tiles=tiles,
        chunk=chunk,
        progress=progress,
    )
    valid = local.valid
    if alpha == 0 and l1 == 0 and local.n_samples < int(valid.sum(1).max()):
        raise ValueError(
            f"alpha=0 needs at least as many training samples as features, got "
            f"{local.n_samples}; pass more training frames or alpha > 0"
        )
    alphas = regularisation(local.gram, alpha, alpha_scale, valid=valid)
    l1s = regularisation(local.gram, l1, alpha_scale, valid=valid)
    solver = reuse(1, local.cross.shape[1], True)
    coef = solve_local_cvxpy(solver, local.gram, local.cross, valid, alphas, l1s)
    return coef, alphas, local.n_samples, solver
