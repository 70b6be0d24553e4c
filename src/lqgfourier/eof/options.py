"""Validation of the EOF predictor's hyperparameters (``lf.EOF(...)``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.validation import check_int, check_positive
from .forgetting import forgetting_options
from .selection import check_history, check_selection

__all__ = ["checked_options"]


def checked_options(
    *,
    lag: int,
    n_history: Any,
    alpha: Any,
    alpha_scale: str,
    target: str,
    criterion: str,
    holdout: float,
    alphas: Any,
    rank: Any,
    alpha_groups: Any,
    local_radius: int | None,
    local_shared: Any,
    solver: str,
    l1: float,
    max_gain: float | None,
    dtype: Any,
    chunk: int,
    progress: bool,
    adapt: object,
) -> dict[str, Any]:
    """The checked hyperparameters of :class:`lqgfourier.EOF`.

    Parameters
    ----------
    lag, n_history, alpha, alpha_scale, target, criterion, holdout, alphas, rank
        As for :class:`lqgfourier.EOF` (``lag`` already checked).
    alpha_groups
        As for :class:`lqgfourier.EOF`.
    local_radius, local_shared, solver, l1, max_gain, dtype, chunk, progress, adapt
        As for :class:`lqgfourier.EOF`.

    Returns
    -------
    dict
        ``lag``, ``n_history``, ``alpha``, ``chunk``, ``l1``, ``adapt`` (a
        :class:`lqgfourier.eof.Forgetting` or None), ``max_gain`` and ``dtype``.

    Raises
    ------
    ValueError
        Naming the first bad argument.

    Examples
    --------
    >>> from lqgfourier.eof.options import checked_options
    >>> import lqgfourier as lf
    >>> checked_options(**{**lf.EOF().get_params(), "lag": 2})["alpha"]
    'auto'
    """
    del progress  # any truth value will do
    auto = isinstance(alpha, str) and alpha == "auto"
    out: dict[str, Any] = {
        "lag": lag,
        "n_history": check_history(n_history, auto=auto),
        "alpha": "auto" if auto else check_positive(alpha, "alpha", allow_zero=True),
        "chunk": check_int(chunk, "chunk", minimum=1),
        "l1": check_positive(l1, "l1", allow_zero=True),
        "adapt": forgetting_options(adapt),
    }
    for name, value, allowed in (
        ("alpha_scale", alpha_scale, ("absolute", "relative")),
        ("target", target, ("auto", "absolute", "increment")),
        ("criterion", criterion, ("auto", "holdout", "gcv")),
        ("solver", solver, ("cholesky", "cvxpy")),
        ("alpha_groups", alpha_groups, ("edge", None)),
    ):
        if value not in allowed:
            raise ValueError(
                f"{name} must be one of {', '.join(map(repr, allowed))}, got {value!r}"
            )
    check_selection(holdout, alphas)
    if rank not in (None, "auto"):
        check_int(rank, "rank", minimum=1)
        if local_radius is not None:
            raise ValueError("rank applies to the global EOF; use rank=None with local_radius")
    if local_radius is not None:
        check_int(local_radius, "local_radius", minimum=0)
    if local_shared not in (True, False):
        raise ValueError(f"local_shared must be True or False, got {local_shared!r}")
    if local_shared and local_radius is None:
        raise ValueError("local_shared needs a local EOF; pass local_radius, e.g. 2")
    if local_shared and (solver != "cholesky" or out["adapt"] is not None):
        raise ValueError(
            "local_shared=True is fitted in closed form and static; use solver='cholesky' "
            "and adapt=None, or local_shared=False"
        )
    if local_shared and criterion == "gcv":
        # GCV's degrees-of-freedom correction counts one pixel's samples, not a kind's.
        raise ValueError("local_shared=True takes the hold-out; use criterion='auto'")
    out["max_gain"] = None if max_gain is None else check_positive(max_gain, "max_gain")
    if solver == "cholesky" and (out["l1"] > 0 or out["max_gain"] is not None):
        raise ValueError("l1 and max_gain need solver='cvxpy'; the closed form has neither")
    if solver == "cvxpy" and out["adapt"] is not None:
        raise ValueError("adapt refits in closed form; use solver='cholesky'")
    if solver == "cvxpy" and (auto or target == "increment"):
        raise ValueError(
            "solver='cvxpy' takes a numeric alpha and the absolute target; pass e.g. "
            "alpha=1.0 and target='absolute', or use solver='cholesky'"
        )
    try:
        checked = np.dtype(dtype)
    except TypeError:
        checked = None
    if checked not in (np.dtype(np.float64), np.dtype(np.float32)):
        raise ValueError(f"dtype must be numpy.float64 or numpy.float32, got {dtype!r}")
    out["dtype"] = checked
    return out
