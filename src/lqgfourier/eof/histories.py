"""The history lengths the EOF's criterion chooses among (``n_history="auto"``).

Each candidate costs one fit: streaming its normal equations, decomposing its Gram and
scoring every ``alpha``. ``"auto"`` tries :data:`HISTORY_CANDIDATES` in increasing order,
up to the largest whose Gram stays within :data:`HISTORY_MAX_ENTRIES` entries, and stops
at the first that scores no better than the best so far (the criterion falls with the
history while the noise still has frames to be averaged over, then rises as the features
outgrow the samples).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from .selection import check_history

__all__ = ["HISTORY_CANDIDATES", "HISTORY_MAX_ENTRIES", "history_candidates", "search_histories"]


HISTORY_CANDIDATES: tuple[int, ...] = (3, 5, 8, 12, 16, 24)


"""The history lengths ``n_history="auto"`` tries, in this order."""


HISTORY_MAX_ENTRIES = 120_000_000


"""The cost cap of ``"auto"``: a candidate whose Gram (``S K^2`` entries over ``S``
systems of ``K`` features) exceeds it is not tried, 0.96 GB in float64 (the hold-out
holds three such Grams). A local EOF of radius 2 reaches 8 frames on 48 x 48 pixels, 12
on 32 x 32 and 16 on 24 x 24; the first candidate is always tried."""


def history_candidates(
    n_history: Any, *, n_systems: int, frame_features: int, n_frames: int, lag: int
) -> tuple[list[int], bool]:
    """The history lengths to try, and whether to stop at the first that does not help.

    Parameters
    ----------
    n_history : int, sequence of int or "auto"
        One length, explicit candidates (each tried), or ``"auto"``
        (:data:`HISTORY_CANDIDATES` within :data:`HISTORY_MAX_ENTRIES`).
    n_systems : int
        Systems solved per candidate (1 for the global EOF, one per pixel for the local).
    frame_features : int
        Features each history frame adds to a system (the pixels of the global EOF, the
        neighbourhood of the local one).
    n_frames, lag : int
        Training frames and lag: ``"auto"`` keeps the candidates whose hold-out has
        ``lag + n_history`` frames on each side of its split.

    Returns
    -------
    candidates : list of int
        Increasing.
    greedy : bool
        True for ``"auto"``: stop at the first candidate that scores no better.

    Examples
    --------
    >>> from lqgfourier.eof.histories import history_candidates
    >>> history_candidates("auto", n_systems=2304, frame_features=25, n_frames=6000, lag=2)
    ([3, 5, 8], True)
    >>> history_candidates((5, 3), n_systems=1, frame_features=4, n_frames=100, lag=1)
    ([3, 5], False)
    """
    checked = check_history(n_history, auto=True)
    if isinstance(checked, int):
        return [checked], False
    if isinstance(checked, tuple):
        return list(checked), False
    first, *rest = HISTORY_CANDIDATES
    kept = [first] + [
        n
        for n in rest
        if n_systems * (n * frame_features) ** 2 <= HISTORY_MAX_ENTRIES
        and n_frames >= 2 * (lag + n)
    ]
    return kept, True


Scored = TypeVar("Scored")


def search_histories(
    evaluate: Callable[[int], Scored],
    score: Callable[[Scored], float],
    candidates: Sequence[int],
    *,
    greedy: bool,
) -> tuple[Scored, dict[int, float]]:
    """The candidate of smallest score, and the score of every candidate evaluated.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(n)``: the fit of history length ``n``.
    score : callable
        Its criterion, smaller is better.
    candidates : sequence of int
        Increasing history lengths.
    greedy : bool
        Stop at the first candidate that scores no better than the best so far.

    Returns
    -------
    best : object
        What ``evaluate`` returned for the best candidate.
    scores : dict of int to float
        By history length, in the order evaluated.

    Examples
    --------
    >>> from lqgfourier.eof.histories import search_histories
    >>> curve = {3: 5.0, 5: 4.0, 8: 4.5, 12: 1.0}
    >>> search_histories(curve.get, float, [3, 5, 8, 12], greedy=True)
    (4.0, {3: 5.0, 5: 4.0, 8: 4.5})
    """
    best: Scored | None = None
    best_score = float("inf")
    scores: dict[int, float] = {}
    for n in candidates:
        fitted = evaluate(n)
        scores[n] = value = float(score(fitted))
        if best is None or value < best_score:
            best, best_score = fitted, value
        elif greedy:
            break
    assert best is not None
    return best, scores
