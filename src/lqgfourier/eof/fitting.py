"""The EOF fit as functions: frames in, the filter and the record of its selection out.

:func:`fit_global_ridge` and :func:`fit_local_ridge` stream the normal equations, choose
what ``"auto"`` leaves open (the regularisation, the target form, the rank, the history
length) by a validated criterion (:mod:`lqgfourier.eof.selection`), and refit on every
training frame. The predictor :class:`lqgfourier.EOF` is a thin layer over them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from functools import partial
from typing import Any

import numpy as np

from .choice import Candidate, Criterion, _in_form, _reduce, _with_identity, select_filter
from .histories import history_candidates, search_histories
from .normal_equations import (
    HoldoutSplit,
    history_normal_equations,
    history_normal_equations_split,
    history_samples,
    local_normal_equations,
    local_normal_equations_split,
)
from .pooling import pixel_groups
from .products import AlphaScale, _Frames
from .records import RidgeFit
from .ridge import regularisation, solve_ridge, solve_ridge_batched
from .selection import (
    RidgeSystems,
    ridge_systems,
)

__all__ = ["fit_global_ridge", "fit_local_ridge"]


def _criterion(criterion: str) -> Criterion:
    """The criterion ``"auto"`` stands for: the time-blocked hold-out. GCV treats
    neighbouring frames as independent samples, and on slow frozen flow it can choose a
    filter far worse than the quasi-integrator at any number of samples per feature
    (the EOF guide); the hold-out scores frames that its filter has not seen."""
    return "holdout" if criterion == "auto" else criterion  # type: ignore[return-value]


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
    groups: np.ndarray | None = None,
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

    def evaluate(n: int) -> Candidate:
        chosen_criterion = _criterion(criterion)
        if chosen_criterion == "holdout":
            split = build_split(n, _split_frame(n_frames, holdout, lag + n))
            full = ridge_systems(split.full)
        else:
            split, full = None, ridge_systems(build(n))
        return select_filter(
            full,
            split,
            criterion=chosen_criterion,
            alphas=grid,
            target=target,
            rank=rank,
            n_history=n,
            split_frame=None if split is None else split.split,
            samples=None if build_samples is None else partial(build_samples, n),
            groups=groups,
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
    groups: np.ndarray | None = None,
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
    groups : ndarray of int, shape (p,), optional
        A group per target (e.g. :func:`lqgfourier.eof.edge_rings`): with
        ``alpha="auto"`` and the hold-out, each group's targets take the ``alpha`` that
        minimises their own validation error. None: one ``alpha`` for all.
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
        groups=groups,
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
    shared: bool = False,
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
    shared : bool, optional
        One filter per kind of pixel (the same neighbours present), fitted on the summed
        equations of its pixels (:mod:`lqgfourier.eof.pooling`); default False: one per
        pixel.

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

    pool = pixel_groups(neighbors) if shared else None

    def build(n: int) -> Any:
        ne = local_normal_equations(
            frames,
            neighbors,
            lag=lag,
            n_history=n,
            mask=mask,
            tiles=tiles,
            chunk=chunk,
            progress=progress,
            pool=pool,
        )
        if pool is None or alpha == "auto":
            return ne
        # A numeric alpha regularises each pixel's share: the mean of its kind's equations
        # (the sums keep each pixel's weight in the criterion of alpha="auto").
        size = pool.sizes.astype(float)
        return replace(
            ne,
            gram=ne.gram / size[:, None, None],
            cross=ne.cross / size[:, None],
            target_energy=np.asarray(ne.target_energy) / size,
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
            pool=pool,
        )

    fit = _run(
        build,
        build_split,
        None,
        len(frames),
        n_features=int(np.shape(neighbors)[1]),
        n_systems=int(np.shape(neighbors)[0]) if pool is None else pool.n_groups,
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
    if pool is None:
        return fit
    per_pixel = fit.alpha if fit.alpha.size == 1 else fit.alpha[pool.labels]
    return replace(fit, coef=fit.coef[pool.labels], alpha=per_pixel)
