"""The EOF fit as functions: frames in, the filter and the record of its selection out.

:func:`fit_global_ridge` and :func:`fit_local_ridge` stream the normal equations, choose
what ``"auto"`` leaves open (the regularisation, the target form, the rank, the history
length) by a validated criterion (:mod:`lqgfourier.eof.selection`), and refit on every
training frame. The predictor :class:`lqgfourier.EOF` is a thin layer over them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import partial
from typing import Any, Literal

import numpy as np

from .eigen import (
    RidgeSpectrum,
    _adaptive_spectrum,
    _h,
    _projections,
    _spectral_filter,
    _spectral_rank_curve,
    ridge_spectrum,
    sample_spectrum,
)
from .histories import history_candidates, search_histories
from .normal_equations import (
    HoldoutSplit,
    history_normal_equations,
    history_normal_equations_split,
    history_samples,
    local_normal_equations,
    local_normal_equations_split,
)
from .products import AlphaScale, _Frames
from .records import RANK_LIMIT, RANK_TOLERANCE, RidgeFit, RidgeSelection, rank_grid
from .ridge import regularisation, solve_ridge, solve_ridge_batched
from .selection import (
    FORMS,
    RidgeSystems,
    gcv_curves,
    holdout_curves,
    increment_form,
    output_basis,
    reduced_rank_curve,
    ridge_systems,
    spectral_coef,
)

__all__ = ["fit_global_ridge", "fit_local_ridge"]


Criterion = Literal["auto", "holdout", "gcv"]


def _criterion(criterion: str) -> Criterion:
    """The criterion ``"auto"`` stands for: the time-blocked hold-out. GCV treats
    neighbouring frames as independent samples, and on slow frozen flow it can choose a
    filter far worse than the quasi-integrator at any number of samples per feature
    (the EOF guide); the hold-out scores frames that its filter has not seen."""
    return "holdout" if criterion == "auto" else criterion  # type: ignore[return-value]


# -- choosing ------------------------------------------------------------------------------
def _choose(curves: dict[str, np.ndarray]) -> tuple[str, int]:
    """(form, alpha index) minimising the criterion."""
    form = min(curves, key=lambda f: float(np.nanmin(curves[f])))
    return form, int(np.nanargmin(curves[form]))


def _forms(target: str) -> tuple[str, ...]:
    return FORMS if target == "auto" else (target,)


def _in_form(systems: RidgeSystems, form: str) -> RidgeSystems:
    return increment_form(systems) if form == "increment" else systems


def _with_identity(coef: np.ndarray, systems: RidgeSystems, form: str) -> np.ndarray:
    """The absolute filter: the increment filter plus 1 at each target's own feature."""
    if form != "increment":
        return coef
    out = coef.copy()
    s_idx = np.arange(out.shape[0])[:, None]
    m_idx = np.arange(out.shape[1])[None, :]
    out[s_idx, m_idx, systems.self_index] += 1.0
    return out


def _refit_dense(
    full: RidgeSystems, form: str, alpha_rel: float, *, keep_gram: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Cholesky refit on every sample; ``full.gram`` is overwritten unless ``keep_gram``."""
    target = _in_form(full, form)
    if full.gram.shape[0] == 1:
        coef, alpha = solve_ridge(
            full.gram[0],
            target.cross[0],
            alpha=alpha_rel,
            alpha_scale="relative",
            overwrite=not keep_gram,
        )
        return coef[None], np.array([alpha])
    coef, alphas = solve_ridge_batched(
        full.gram, target.cross[:, 0], alpha=alpha_rel, alpha_scale="relative", valid=full.valid
    )
    return coef[:, None, :], alphas


# -- the criterion, one history length -----------------------------------------------------
@dataclass
class _Candidate:
    fit: RidgeFit
    score: float


def _select(
    full: RidgeSystems,
    split: HoldoutSplit | None,
    *,
    criterion: Criterion,
    alphas: np.ndarray,
    target: str,
    rank: int | str | None,
    n_history: int,
    split_frame: int | None,
    samples: Any = None,
) -> _Candidate:
    forms = _forms(target)
    n_sys, n_targets, k_dim = full.cross.shape
    low_rank = n_sys == 1 and rank is not None
    if criterion == "holdout":
        assert split is not None
        fit_sys, val_sys = ridge_systems(split.fit), ridge_systems(split.validation)
        fits = [_in_form(fit_sys, f) for f in forms]
        vals = [_in_form(val_sys, f) for f in forms]

        def score(spectrum: RidgeSpectrum) -> list[np.ndarray]:
            return holdout_curves(spectrum, fits, vals, alphas)

        if samples is not None and fit_sys.n_samples < k_dim:
            spectrum = sample_spectrum(samples(split.split))
            scores = score(spectrum)
        else:
            # The reduced-rank step needs the fit Gram after the decomposition.
            spectrum, scores = _adaptive_spectrum(
                fit_sys.gram, fit_sys.valid, score, keep_gram=low_rank
            )
        baseline = float(increment_form(val_sys).energy.sum() / val_sys.n_samples)
        n_fit, n_val = fit_sys.n_samples, val_sys.n_samples
    else:
        # Every form is taken before the decomposition, which may overwrite the Gram.
        in_forms: dict[str, RidgeSystems] = {f: _in_form(full, f) for f in FORMS}
        if samples is not None and full.n_samples < k_dim:
            spectrum = sample_spectrum(samples(None))
        else:
            spectrum = ridge_spectrum(full.gram, valid=full.valid, overwrite=True)
        projected = _projections(spectrum, full.cross, full.self_index, forms)
        scores = [gcv_curves(spectrum, in_forms[f], alphas, projected=projected[f]) for f in forms]
        baseline = float(in_forms["increment"].energy.sum() / full.n_samples)
        n_fit = n_val = full.n_samples
    total = float(n_sys * n_targets)
    curves = {f: c.sum(axis=0) / total for f, c in zip(forms, scores, strict=True)}
    form, i_alpha = _choose(curves)
    alpha_rel = float(alphas[i_alpha])
    ranks: np.ndarray | None = None
    per_rank: np.ndarray | None = None
    chosen: int | None = int(rank) if isinstance(rank, int) and low_rank else None
    if rank == "auto" and low_rank:
        ranks = rank_grid(k_dim, n_targets)
        if ranks.size:
            # The reduced-rank filters of the fit-block filter, scored on the validation
            # block (GCV: on the training samples, without a correction for the rank).
            if criterion == "holdout":
                on, scored_on = fits[forms.index(form)], vals[forms.index(form)]
                f_fit = spectral_coef(spectrum, on, alpha_rel * spectrum.scale)[0]
                basis = output_basis(f_fit, fit_sys.gram[0])[1]
                per_rank = reduced_rank_curve(f_fit, basis, scored_on, ranks) / total
                dense = float(curves[form][i_alpha])
            else:
                # GCV: the training error of each rank against the dense filter's (the
                # criterion has no correction for the rank).
                scored = in_forms[form]
                per_rank, basis = _spectral_rank_curve(
                    spectrum, projected[form], scored.energy[0], scored.n_samples, alpha_rel,
                    np.append(ranks, n_targets),
                )  # fmt: skip
                per_rank, dense = per_rank[:-1] / total, float(per_rank[-1] / total)
            chosen = _smallest_rank(per_rank, ranks, dense)
    factors = None
    if criterion == "holdout":
        coef, alpha_abs = _refit_dense(full, form, alpha_rel, keep_gram=chosen is not None)
        if chosen is not None:
            factors = _reduce(coef[0], full.gram[0], chosen)
    else:
        alpha_abs = alpha_rel * spectrum.scale
        if chosen is not None and per_rank is None:  # an explicit rank
            scored = in_forms[form]
            _, basis = _spectral_rank_curve(
                spectrum, projected[form], scored.energy[0], 1, alpha_rel, np.array([1])
            )
        coef, factors = _spectral_filter(
            spectrum, projected[form], alpha_abs, None if chosen is None else basis[:, :chosen]
        )
    del spectrum
    if factors is not None:
        coef = (factors[0] @ factors[1])[None]
    coef = _with_identity(coef, full, form)
    selection = RidgeSelection(
        criterion=criterion,
        alphas=alphas,
        curves=curves,
        baseline=baseline / total,
        alpha=alpha_rel,
        target=form,
        ranks=ranks,
        rank_curve=per_rank,
        rank=chosen,
        n_history=n_history,
        n_fit=n_fit,
        n_validation=n_val,
        split=split_frame,
    )
    fitted = RidgeFit(
        coef=coef,
        alpha=np.asarray(alpha_abs, dtype=float),
        target=form,
        n_history=n_history,
        n_samples=full.n_samples,
        factors=factors,
        selection=selection,
    )
    return _Candidate(fitted, selection.score)


def _smallest_rank(per_rank: np.ndarray, ranks: np.ndarray, dense: float) -> int | None:
    """The smallest rank within :data:`RANK_TOLERANCE` (RMS) of the dense filter, else the
    largest (at most :data:`RANK_MAX`) if within :data:`RANK_LIMIT`, else None (dense)."""
    ok = np.flatnonzero(per_rank <= dense * (1 + RANK_TOLERANCE) ** 2)
    if ok.size:
        return int(ranks[ok[0]])
    return int(ranks[-1]) if per_rank[-1] <= dense * (1 + RANK_LIMIT) ** 2 else None


def _reduce(coef: np.ndarray, gram: np.ndarray, rank: int) -> tuple[np.ndarray, np.ndarray]:
    """Factors ``(U_r, U_r^H F)`` of the reduced-rank filter nearest ``F`` on ``gram``."""
    basis = output_basis(coef, gram)[1][:, : min(rank, coef.shape[0])]
    return np.ascontiguousarray(basis), np.ascontiguousarray(_h(basis) @ coef)


def _fixed(
    full: RidgeSystems,
    *,
    alpha: float,
    alpha_scale: AlphaScale,
    target: str,
    rank: int | str | None,
    n_history: int,
) -> RidgeFit:
    """A fixed ``alpha``: Cholesky, and the reduced-rank factors for an explicit rank."""
    form = "absolute" if target == "auto" else target
    systems = _in_form(full, form)
    alpha_abs = regularisation(full.gram, alpha, alpha_scale, valid=full.valid)
    factors: tuple[np.ndarray, np.ndarray] | None = None
    if full.gram.shape[0] == 1:
        low_rank = isinstance(rank, int)
        one, _ = solve_ridge(
            full.gram[0],
            systems.cross[0],
            alpha=alpha,
            alpha_scale=alpha_scale,
            n_samples=full.n_samples,
            overwrite=not low_rank,
        )
        if low_rank:
            factors = _reduce(one, full.gram[0], int(rank))  # type: ignore[arg-type]
            one = factors[0] @ factors[1]
        coef = one[None]
    else:
        many, _ = solve_ridge_batched(
            full.gram,
            systems.cross[:, 0],
            alpha=alpha,
            alpha_scale=alpha_scale,
            valid=full.valid,
            n_samples=full.n_samples,
        )
        coef = many[:, None, :]
    return RidgeFit(
        coef=_with_identity(coef, full, form),
        alpha=np.atleast_1d(np.asarray(alpha_abs, dtype=float)),
        target=form,
        n_history=n_history,
        n_samples=full.n_samples,
        factors=factors,
    )


def _split_frame(n_frames: int, holdout: float, need: int) -> int:
    """First validation frame: ``holdout`` of the frames, each side holding a sample."""
    if n_frames < 2 * need:
        raise ValueError(
            f"alpha='auto' with criterion='holdout' needs at least 2 (lag + n_history) = "
            f"{2 * need} training frames, got {n_frames}; pass more frames, "
            "criterion='gcv' or a numeric alpha"
        )
    return min(n_frames - need, max(need, n_frames - round(holdout * n_frames)))


def _run(
    build: Any,
    build_split: Any,
    build_samples: Any,
    n_frames: int,
    *,
    n_features: int,
    n_systems: int,
    local: bool,
    lag: int,
    n_history: int | Sequence[int] | str,
    alpha: float | str,
    alpha_scale: AlphaScale,
    target: str,
    criterion: Criterion,
    holdout: float,
    alphas: Sequence[float],
    rank: int | str | None,
) -> RidgeFit:
    histories, greedy = history_candidates(
        n_history, n_systems=n_systems, frame_features=n_features, n_frames=n_frames, lag=lag
    )
    if alpha != "auto":
        if len(histories) > 1:
            raise ValueError(
                "several n_history values need alpha='auto' (the criterion chooses among "
                "them); pass one n_history or alpha='auto'"
            )
        full = ridge_systems(build(histories[0]))
        return _fixed(
            full,
            alpha=float(alpha),
            alpha_scale=alpha_scale,
            target=target,
            rank=rank,
            n_history=histories[0],
        )
    grid = np.asarray(alphas, dtype=float)

    def evaluate(n: int) -> _Candidate:
        chosen_criterion = _criterion(criterion)
        if chosen_criterion == "holdout":
            split = build_split(n, _split_frame(n_frames, holdout, lag + n))
            full = ridge_systems(split.full)
        else:
            split, full = None, ridge_systems(build(n))
        return _select(
            full,
            split,
            criterion=chosen_criterion,
            alphas=grid,
            target=target,
            rank=rank,
            n_history=n,
            split_frame=None if split is None else split.split,
            samples=None if build_samples is None else partial(build_samples, n),
        )

    best, scores = search_histories(evaluate, lambda c: c.score, histories, greedy=greedy)
    assert best.fit.selection is not None
    return replace(best.fit, selection=replace(best.fit.selection, history_scores=scores))


def fit_global_ridge(
    frames: Any,
    *,
    lag: int,
    n_history: int | Sequence[int] | str,
    alpha: float | str,
    mask: np.ndarray | None = None,
    alpha_scale: AlphaScale = "absolute",
    target: str = "auto",
    criterion: Criterion = "auto",
    holdout: float = 0.2,
    alphas: Sequence[float] | None = None,
    rank: int | str | None = "auto",
    chunk: int,
    progress: bool = False,
) -> RidgeFit:
    """Fit the global history filter, choosing what ``"auto"`` leaves open.

    Parameters
    ----------
    frames : array_like
        Training frames, ``(n_frames, p)`` or ``(n_frames, *mask.shape)``.
    lag : int
        Frames between the newest history frame and the target.
    n_history : int, sequence of int or "auto"
        History length, or candidates for the criterion (``alpha="auto"`` only; ``"auto"``:
        :data:`lqgfourier.eof.histories.HISTORY_CANDIDATES` within a cost cap).
    alpha : float or "auto"
        Regularisation, or ``"auto"``: the relative ``alpha`` of ``alphas`` that minimises
        the criterion.
    mask : ndarray of bool, optional
        The features of image frames.
    alpha_scale : {"absolute", "relative"}, optional
        Unit of a numeric ``alpha`` (:func:`lqgfourier.eof.regularisation`).
    target : {"auto", "absolute", "increment"}, optional
        Target form; ``"auto"`` lets the criterion choose (with a numeric ``alpha``: the
        absolute form, the study's regression).
    criterion : {"auto", "holdout", "gcv"}, optional
        Time-blocked hold-out (the last ``holdout`` of the frames, then a refit on all),
        GCV on all frames (on request only), or ``"auto"``: the hold-out.
    holdout : float, optional
        Fraction of the frames in the validation block.
    alphas : sequence of float, optional
        Relative grid of ``"auto"`` (default :data:`lqgfourier.eof.DEFAULT_ALPHAS`).
    rank : int, "auto" or None, optional
        Low-rank filter on the leading eigenvectors of the Gram: a rank, ``"auto"`` (the
        smallest rank within :data:`RANK_TOLERANCE` of the best, with ``alpha="auto"``;
        dense otherwise), or None (dense).
    chunk : int
        Frames per chunk when streaming.
    progress : bool, optional
        A progress bar over the frames.

    Returns
    -------
    RidgeFit

    Raises
    ------
    ValueError
        For too few frames, frames that are not finite, or bad options.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import fit_global_ridge
    >>> x = np.cumsum(np.random.default_rng(0).normal(size=(600, 3)), axis=0)
    >>> fit = fit_global_ridge(x, lag=1, n_history=2, alpha="auto", chunk=256)
    >>> fit.coef.shape, fit.selection.criterion
    ((1, 3, 6), 'holdout')
    """
    from .selection import DEFAULT_ALPHAS

    def build(n: int) -> Any:
        return history_normal_equations(
            frames, lag=lag, n_history=n, mask=mask, chunk=chunk, progress=progress
        )

    def build_split(n: int, split: int) -> HoldoutSplit:
        return history_normal_equations_split(
            frames, lag=lag, n_history=n, split=split, mask=mask, chunk=chunk, progress=progress
        )

    def build_samples(n: int, stop: int | None) -> np.ndarray:
        return history_samples(frames, lag=lag, n_history=n, stop=stop, mask=mask)

    return _run(
        build,
        build_split,
        build_samples,
        len(frames),
        n_features=_Frames(frames, mask, np.float64).n_features,
        n_systems=1,
        local=False,
        lag=lag,
        n_history=n_history,
        alpha=alpha,
        alpha_scale=alpha_scale,
        target=target,
        criterion=criterion,
        holdout=holdout,
        alphas=DEFAULT_ALPHAS if alphas is None else alphas,
        rank=rank,
    )


def fit_local_ridge(
    frames: Any,
    neighbors: np.ndarray,
    *,
    lag: int,
    n_history: int | Sequence[int] | str,
    alpha: float | str,
    mask: np.ndarray | None = None,
    tiles: np.ndarray | None = None,
    alpha_scale: AlphaScale = "absolute",
    target: str = "auto",
    criterion: Criterion = "auto",
    holdout: float = 0.2,
    alphas: Sequence[float] | None = None,
    chunk: int,
    progress: bool = False,
) -> RidgeFit:
    """Fit the local filters (one small system per pixel) with one shared choice.

    ``"auto"`` chooses one relative ``alpha`` and one target form for every pixel (each
    pixel's ``alpha`` is that fraction of its own Gram's mean eigenvalue), minimising the
    criterion summed over the pixels.

    Parameters
    ----------
    frames, lag, n_history, alpha, mask, alpha_scale, target, criterion, holdout, alphas
        As in :func:`fit_global_ridge`.
    neighbors : ndarray of int, shape (p, a)
        Feature indices of each pixel's neighbours, -1 for none.
    tiles : ndarray of int, shape (p,), optional
        Tiles of the products (:func:`lqgfourier.eof.local_normal_equations`).
    chunk : int
        Frames per chunk when streaming.
    progress : bool, optional
        A progress bar over the frames.

    Returns
    -------
    RidgeFit
        ``coef`` of shape ``(p, 1, n_history * a)``.

    Raises
    ------
    ValueError
        As :func:`fit_global_ridge`.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import fit_local_ridge
    >>> x = np.cumsum(np.random.default_rng(0).normal(size=(600, 3)), axis=0)
    >>> fit = fit_local_ridge(x, np.arange(3)[:, None], lag=1, n_history=2, alpha="auto",
    ...                       chunk=256)
    >>> fit.coef.shape
    (3, 1, 2)
    """
    from .selection import DEFAULT_ALPHAS

    def build(n: int) -> Any:
        return local_normal_equations(
            frames,
            neighbors,
            lag=lag,
            n_history=n,
            mask=mask,
            tiles=tiles,
            chunk=chunk,
            progress=progress,
        )

    def build_split(n: int, split: int) -> HoldoutSplit:
        return local_normal_equations_split(
            frames,
            neighbors,
            lag=lag,
            n_history=n,
            split=split,
            mask=mask,
            tiles=tiles,
            chunk=chunk,
            progress=progress,
        )

    return _run(
        build,
        build_split,
        None,
        len(frames),
        n_features=int(np.shape(neighbors)[1]),
        n_systems=int(np.shape(neighbors)[0]),
        local=True,
        lag=lag,
        n_history=n_history,
        alpha=alpha,
        alpha_scale=alpha_scale,
        target=target,
        criterion=criterion,
        holdout=holdout,
        alphas=DEFAULT_ALPHAS if alphas is None else alphas,
        rank=None,
    )
