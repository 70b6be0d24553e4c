"""The records of an EOF fit: the filter, and what ``"auto"`` measured and chose."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["RANK_LIMIT", "RANK_MAX", "RANK_TOLERANCE", "RidgeFit", "RidgeSelection", "rank_grid"]


RANK_TOLERANCE = 0.005


"""``rank="auto"`` keeps the smallest rank whose criterion RMS is within this fraction
of the dense filter's (0.5 %, chosen on validation seed 2; see the EOF guide)."""


RANK_MAX = 256


"""The largest rank ``rank="auto"`` scores: ``step`` costs ``rank (K + p)`` multiply-adds,
and at 256 on the study's pupil (K + p = 7216) that is 1.8 million, within the
benchmark's 500 us step budget with room for a shared machine."""


RANK_LIMIT = 0.02


"""When no rank up to :data:`RANK_MAX` is within :data:`RANK_TOLERANCE`, ``rank="auto"``
takes :data:`RANK_MAX` if its criterion RMS is within this fraction of the dense filter's
(the benchmark's allowance for the low-rank filter), else the dense filter."""


@dataclass(frozen=True, eq=False)
class RidgeSelection:
    """What ``alpha="auto"`` measured, and what it chose.

    Attributes
    ----------
    criterion : {"holdout", "gcv"}
        The time-blocked hold-out or generalised cross-validation.
    alphas : ndarray, shape (A,)
        The relative regularisations scored (fractions of the mean eigenvalue).
    curves : dict of str to ndarray, shape (A,)
        For each target form, the criterion: mean squared error per target and sample
        (the data's unit squared) of the full-rank filter.
    baseline : float
        The quasi-integrator's value of the same criterion (``x(t + lag) = x(t)``).
    alpha : float
        Chosen relative regularisation.
    target : {"absolute", "increment"}
        Chosen target form.
    ranks : ndarray of int, shape (R,), or None
        Ranks scored (global EOF with ``rank="auto"``).
    rank_curve : ndarray, shape (R,), or None
        The criterion of each rank, at the chosen ``alpha``, in the chosen form.
    rank : int or None
        Chosen rank; None for the dense filter.
    n_history : int
        History length of the filter.
    history_scores : dict of int to float
        Best criterion of each history length tried.
    n_fit, n_validation : int
        Samples the criterion was fitted and scored on (the same for GCV).
    split : int or None
        First frame of the validation block (hold-out).
    groups : ndarray of int, shape (m,), or None
        With an alpha per group of targets (``alpha_groups="edge"``): each target's
        group; None: one alpha for all.
    group_alphas : ndarray, shape (G,), or None
        Chosen relative regularisation of each group (``alpha`` is then the best single
        one, for comparison).
    group_curves : dict of str to ndarray, shape (A, G), or None
        For each target form, each group's share of ``curves`` (the columns sum to it).
    """

    criterion: str
    alphas: np.ndarray
    curves: dict[str, np.ndarray]
    baseline: float
    alpha: float
    target: str
    ranks: np.ndarray | None
    rank_curve: np.ndarray | None
    rank: int | None
    n_history: int
    history_scores: dict[int, float] = field(default_factory=dict)
    n_fit: int = 0
    n_validation: int = 0
    split: int | None = None
    groups: np.ndarray | None = None
    group_alphas: np.ndarray | None = None
    group_curves: dict[str, np.ndarray] | None = None

    @property
    def score(self) -> float:
        """The criterion of the chosen filter (unit squared per target and sample)."""
        if self.rank is not None and self.ranks is not None and self.rank_curve is not None:
            return float(self.rank_curve[list(self.ranks).index(self.rank)])
        return self.dense_score

    @property
    def dense_score(self) -> float:
        """The criterion of the dense filter at the chosen ``alpha`` (or group alphas)."""
        log_alphas = np.log(self.alphas)
        if self.group_curves is not None and self.group_alphas is not None:
            columns = self.group_curves[self.target].T
            return float(
                sum(
                    np.interp(np.log(a), log_alphas, c)
                    for a, c in zip(self.group_alphas, columns, strict=True)
                )
            )
        return float(np.interp(np.log(self.alpha), log_alphas, self.curves[self.target]))

    def summary(self) -> str:
        """One line: criterion, alpha, form, rank, history, gain over the integrator."""
        rank = "dense" if self.rank is None else f"rank {self.rank}"
        ratio = float(np.sqrt(self.score / self.baseline)) if self.baseline > 0 else np.nan
        alpha = f"alpha {self.alpha:.3g} (relative)"
        if self.group_alphas is not None:
            alpha = "alpha per group " + "/".join(f"{a:.2g}" for a in self.group_alphas)
            alpha += " (relative)"
        return (
            f"{self.criterion}: {alpha}, {self.target} target, "
            f"{rank}, n_history {self.n_history}; {ratio:.3f}x the quasi-integrator's RMS "
            "on the criterion"
        )


@dataclass(frozen=True, eq=False)
class RidgeFit:
    """A fitted history filter.

    Attributes
    ----------
    coef : ndarray, shape (S, m, K)
        The filter from the history to the absolute target ``x(t + lag)`` (the increment
        form's identity included): one system of ``p`` targets (global) or one per pixel.
    alpha : ndarray, shape (S,) or (m,)
        Absolute regularisation of each system (of each target, with an alpha per group
        of targets).
    target : {"absolute", "increment"}
        Form the filter was fitted in.
    n_history : int
        History length.
    n_samples : int
        Training samples.
    factors : (ndarray, ndarray) or None
        Low-rank global filter ``(U, W)``, shapes ``(p, r)`` and ``(r, K)``: the
        prediction is ``U (W h)``, plus ``x(t)`` in the increment form.
    selection : RidgeSelection or None
        The record of ``"auto"``.
    """

    coef: np.ndarray
    alpha: np.ndarray
    target: str
    n_history: int
    n_samples: int
    factors: tuple[np.ndarray, np.ndarray] | None = None
    selection: RidgeSelection | None = None


def rank_grid(n_features: int, n_targets: int) -> np.ndarray:
    """The ranks ``rank="auto"`` scores: 16, 23, 32, ... (steps of sqrt 2) up to
    :data:`RANK_MAX`, below the rank at which a low-rank filter costs as much as the dense
    one.

    Parameters
    ----------
    n_features, n_targets : int
        ``K`` and ``p`` of the dense ``(p, K)`` filter.

    Returns
    -------
    ndarray of int

    Examples
    --------
    >>> from lqgfourier.eof import rank_grid
    >>> rank_grid(300, 100).tolist()
    [16, 23, 32, 45, 64]
    """
    dense = n_features * n_targets / (n_features + n_targets)
    grid = np.unique(np.round(16 * 2 ** (np.arange(0, 40) / 2)).astype(int))
    return grid[(grid < dense) & (grid <= RANK_MAX)]
