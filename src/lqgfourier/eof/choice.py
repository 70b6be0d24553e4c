"""One history length's choice: ``alpha``, target form and rank by the criterion, then
the refit on every training sample.

:func:`select_filter` scores the ridge path of one set of normal equations (hold-out or
GCV, :mod:`lqgfourier.eof.selection`), takes the minimum (per group of targets with
``groups``), scores the reduced ranks at it, and refits; :mod:`lqgfourier.eof.fitting`
calls it for each history length it tries.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np

from .eigen import (
    RidgeSpectrum,
    _h,
    _projections,
    _spectral_filter,
    _spectral_rank_curve,
    ridge_spectrum,
    sample_spectrum,
)
from .low_rank import output_basis, reduced_rank_curve
from .normal_equations import HoldoutSplit
from .records import RANK_LIMIT, RANK_TOLERANCE, RidgeFit, RidgeSelection, rank_grid
from .ridge import solve_ridge, solve_ridge_batched
from .selection import (
    FORMS,
    RidgeSystems,
    gcv_curves,
    holdout_curves,
    increment_form,
    ridge_systems,
    spectral_coef,
)

__all__ = ["Candidate", "Criterion", "select_filter"]


Criterion = Literal["auto", "holdout", "gcv"]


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
    if full.gram.shape[0] == 1:  # one global system: every row at the same alpha
        rows = np.full(full.cross.shape[1], alpha_rel)
        coef, alpha = _refit_rows(full, form, rows, keep_gram=keep_gram)
        return coef, alpha[:1]
    target = _in_form(full, form)
    coef, alphas = solve_ridge_batched(
        full.gram, target.cross[:, 0], alpha=alpha_rel, alpha_scale="relative", valid=full.valid
    )
    return coef[:, None, :], alphas


def _refit_rows(
    full: RidgeSystems, form: str, alpha_rel: np.ndarray, *, keep_gram: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Cholesky refits of a global filter whose targets have their own relative alpha:
    one factorisation per distinct value; ``full.gram`` is overwritten unless ``keep_gram``."""
    target = _in_form(full, form)
    coef = np.empty(target.cross.shape, dtype=np.result_type(target.cross, full.gram))
    alpha_abs = np.empty(alpha_rel.shape)
    values = np.unique(alpha_rel)
    for i, value in enumerate(values):
        rows = alpha_rel == value
        last = i == values.size - 1
        coef[0, rows], alpha_abs[rows] = solve_ridge(
            full.gram[0],
            target.cross[0, rows],
            alpha=float(value),
            alpha_scale="relative",
            overwrite=last and not keep_gram,
        )
    return coef, alpha_abs


def _rows_coef(
    spectrum: RidgeSpectrum, systems: RidgeSystems, alpha_abs: np.ndarray
) -> np.ndarray:
    """The spectral filter (one system) with an absolute alpha per target row."""
    out = np.empty(systems.cross.shape[1:], dtype=np.result_type(systems.cross, float))
    for value in np.unique(alpha_abs):
        rows = alpha_abs == value
        subset = replace(systems, cross=systems.cross[:, rows])
        out[rows] = spectral_coef(spectrum, subset, value)[0]
    return out


# -- the criterion, one history length -----------------------------------------------------
@dataclass
class Candidate:
    """A fitted filter and its criterion (what the history search compares).

    Attributes
    ----------
    fit : RidgeFit
        The filter, refitted on every training sample.
    score : float
        Its criterion (:attr:`lqgfourier.eof.RidgeSelection.score`).
    """

    fit: RidgeFit
    score: float


def select_filter(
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
    groups: np.ndarray | None = None,
) -> Candidate:
    """Choose ``alpha``, the target form and the rank of one history length, and refit.

    Parameters
    ----------
    full : RidgeSystems
        Normal equations of every training sample (absolute form; may be overwritten).
    split : HoldoutSplit or None
        The hold-out's blocks (``criterion="holdout"``), else None.
    criterion : {"holdout", "gcv"}
        What is minimised.
    alphas : ndarray
        Relative grid.
    target : {"auto", "absolute", "increment"}
        Target form, or ``"auto"``: the better of the two.
    rank : int, "auto" or None
        Low-rank global filter (:func:`lqgfourier.eof.fit_global_ridge`).
    n_history : int
        History length (recorded).
    split_frame : int or None
        First validation frame (recorded).
    samples : callable, optional
        ``samples(stop)``: the history vectors before ``stop``, for a thin decomposition
        when there are fewer samples than features.
    groups : ndarray of int, shape (m,), optional
        With the hold-out on one system: an ``alpha`` per group of targets.

    Returns
    -------
    Candidate

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import DEFAULT_ALPHAS, history_normal_equations, ridge_systems
    >>> from lqgfourier.eof.choice import select_filter
    >>> x = np.cumsum(np.random.default_rng(0).normal(size=(300, 2)), axis=0)
    >>> full = ridge_systems(history_normal_equations(x, lag=1, n_history=2))
    >>> best = select_filter(full, None, criterion="gcv", alphas=np.array(DEFAULT_ALPHAS),
    ...                      target="auto", rank=None, n_history=2, split_frame=None)
    >>> best.fit.coef.shape
    (1, 2, 4)
    """
    forms = _forms(target)
    n_sys, n_targets, k_dim = full.cross.shape
    low_rank = n_sys == 1 and rank is not None
    grouped = criterion == "holdout" and groups is not None and n_sys == 1
    if criterion == "holdout":
        assert split is not None
        fit_sys, val_sys = ridge_systems(split.fit), ridge_systems(split.validation)
        fits = [_in_form(fit_sys, f) for f in forms]
        vals = [_in_form(val_sys, f) for f in forms]
        # The complete spectrum: a partial one scores only the larger alphas, and the
        # criterion need not be unimodal (on Maunakea the best lay below a bump above
        # the quasi-integrator, which a partial spectrum took for the optimum).
        if samples is not None and fit_sys.n_samples < k_dim:
            spectrum = sample_spectrum(samples(split.split))
        else:
            # The reduced-rank step needs the fit Gram after the decomposition.
            spectrum = ridge_spectrum(fit_sys.gram, valid=fit_sys.valid, overwrite=not low_rank)
        scores = holdout_curves(spectrum, fits, vals, alphas, groups=groups if grouped else None)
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
    group_curves: dict[str, np.ndarray] | None = None
    group_alphas: np.ndarray | None = None
    target_rel: np.ndarray | None = None  # relative alpha per target, with groups
    if grouped:
        assert groups is not None
        group_curves = {f: c[0] / total for f, c in zip(forms, scores, strict=True)}
        curves = {f: g.sum(axis=-1) for f, g in group_curves.items()}
        columns = np.arange(next(iter(group_curves.values())).shape[1])
        best = {f: np.nanargmin(g, axis=0) for f, g in group_curves.items()}
        form = min(forms, key=lambda f: float(group_curves[f][best[f], columns].sum()))
        i_alpha = int(np.nanargmin(curves[form]))
        group_alphas = np.asarray(alphas, dtype=float)[best[form]]
        target_rel = group_alphas[groups]
    else:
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
                if target_rel is None:
                    f_fit = spectral_coef(spectrum, on, alpha_rel * spectrum.scale)[0]
                    dense = float(curves[form][i_alpha])
                else:
                    assert group_curves is not None
                    f_fit = _rows_coef(spectrum, on, target_rel * float(spectrum.scale[0]))
                    dense = float(group_curves[form][best[form], columns].sum())
                basis = output_basis(f_fit, fit_sys.gram[0])[1]
                per_rank = reduced_rank_curve(f_fit, basis, scored_on, ranks) / total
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
        if target_rel is None:
            coef, alpha_abs = _refit_dense(full, form, alpha_rel, keep_gram=chosen is not None)
        else:
            coef, alpha_abs = _refit_rows(full, form, target_rel, keep_gram=chosen is not None)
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
        groups=groups if grouped else None,
        group_alphas=group_alphas,
        group_curves=group_curves,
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
    return Candidate(fitted, selection.score)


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
