r"""The adaptive EOF: exponentially forgetting normal equations, refitted periodically.

With a forgetting factor ``lam`` per frame, the normal equations weigh the sample whose
target is ``s`` frames old by ``lam**s``:

.. math:: G_t = \lambda^{\Delta} G_{t - \Delta} + \sum_s \lambda^{t - s} h(s) h(s)^H,
          \qquad B_t = \lambda^{\Delta} B_{t - \Delta} + \sum_s \lambda^{t - s} y(s) h(s)^H,

and every ``period`` frames the filter is refitted, ``(G + alpha I) W = B`` with the
static fit's relative ``alpha`` and target form. With the guard (the default), each refit
first scores the static filter and the adaptive one (fitted before the newest period) on
the newest period's samples, which neither has fitted (:func:`filter_error`); the
refitted filter is used only while the adaptive filters' exponentially weighted error so
far is below the static filter's. The new samples of a period (or every ``stride``-th
of them) are added in one pass: each row scaled by the root of its weight, their
stacked histories give the global Gram in one product, and the local ones from one
product per tile of pixels (:func:`lqgfourier.eof.square_tiles`), gathered per pixel. A
refit at frame ``f`` uses the samples whose target is at most ``f``: the filter that
predicts frame ``f + lag`` has seen only measured frames. The runs (refits along the
frames, ``step``) are in :mod:`lqgfourier.eof.adaptive_run`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import scipy.linalg

from ..core.validation import check_int, check_positive, options_from
from .eigen import ridge_spectrum
from .products import DEFAULT_CHUNK
from .ridge import solve_ridge
from .selection import DEFAULT_ALPHAS, RidgeSystems, holdout_curves, increment_form
from .tile_systems import TilePlan, sampled_products, solve_systems

__all__ = [
    "DecayedEquations",
    "Forgetting",
    "decayed_normal_equations",
    "filter_error",
    "forgetting_options",
    "select_alpha",
    "solve_decayed",
]


@dataclass(frozen=True)
class Forgetting:
    """Options of the adaptive EOF (``lf.EOF(adapt=lf.eof.Forgetting(...))``).

    Parameters
    ----------
    factor : float, optional
        Forgetting factor per frame, in (0, 1] (default 0.999: a memory of about 1000
        frames, 0.5 s at 2 kHz); 1 forgets nothing.
    period : int, optional
        Frames between refits (default 500).
    alpha : float or None, optional
        Relative regularisation of the refits (a fraction of each Gram's mean
        eigenvalue); None (default): the static fit's, or with ``reselect`` the first
        refit's starting point.
    reselect : bool or None, optional
        At each refit, choose the relative alpha on the grid
        :data:`lqgfourier.eof.DEFAULT_ALPHAS` by a hold-out: the filters of the
        equations before the newest period, scored on its samples (one
        eigendecomposition per refit; :func:`select_alpha`). False keeps ``alpha``
        (one Cholesky per refit). None (default): True for the global EOF, whose
        memory holds fewer samples than it has features, False for the local EOF.
    guard : bool, optional
        At each refit, score the static filter and the adaptive filter in its last
        version (fitted before the newest period) on the newest period's samples, and
        predict each pixel of a local EOF (the whole global EOF: one choice) with the
        refitted filter only while the
        adaptive filters' error on it, summed over the periods with the weights of
        ``guard_memory``, is below ``1 - guard_margin`` times the static filter's, or
        the newest period's alone below ``guard_fast`` times it; otherwise with the
        static filter (default True). False: always the refitted filter.
    guard_memory : float or None, optional
        Memory of the guard's running errors, frames: a period's errors weigh
        ``exp(-age / guard_memory)`` (its samples among themselves as the forgetting
        weighs them). None (default): the forgetting's memory, ``1 / (1 - factor)``;
        ``math.inf`` forgets nothing.
    guard_margin : float, optional
        Relative margin by which the adaptive filters must beat the static one, in
        [0, 1) (default 0.05): on stationary data their scores differ by noise, which
        the margin keeps from swapping filters.
    guard_fast : float, optional
        A target also goes to the refitted filter when the newest period's error of the
        adaptive filter is below this fraction of the static filter's (default 0.5):
        after a change the running errors still remember the transient, the newest
        period does not. 0 disables this.
    stride : int, optional
        Use the samples whose target ``t`` (counted from the run's first frame) has
        ``(t + 1) % stride == 0``, each weighing ``factor**age``: the same memory in
        frames, ``stride`` times fewer samples (consecutive frames are nearly
        redundant) and less work per refit (default 8; 1: every sample).
    background : bool, optional
        In :meth:`~lqgfourier.EOF.step`, compute each refit in a worker thread while
        the next frames are stepped (default False).
    delay : int or None, optional
        The refit after frame ``f`` predicts from the history ending at ``f + delay``
        on, in ``predict`` and ``step`` alike (a background refit not done by then is
        waited for); in [0, period]. None (default): 0, or ``period`` in background.

    Raises
    ------
    ValueError
        For a factor outside (0, 1], a period or stride below 1, a negative alpha, a
        guard option out of range or a delay outside [0, period].

    Examples
    --------
    >>> import lqgfourier as lf
    >>> round(lf.eof.Forgetting(factor=0.998).memory_frames, 6)
    500.0
    """

    factor: float = 0.999
    period: int = 500
    alpha: float | None = None
    reselect: bool | None = None
    guard: bool = True
    guard_memory: float | None = None
    guard_margin: float = 0.05
    guard_fast: float = 0.5
    stride: int = 8
    background: bool = False
    delay: int | None = None

    def __post_init__(self) -> None:
        factor = check_positive(self.factor, "factor")
        if factor > 1:
            raise ValueError(f"factor must lie in (0, 1], got {factor}; e.g. factor=0.999")
        object.__setattr__(self, "factor", factor)
        object.__setattr__(self, "period", check_int(self.period, "period", minimum=1))
        if self.alpha is not None:
            object.__setattr__(self, "alpha", check_positive(self.alpha, "alpha", allow_zero=True))
        if self.reselect not in (None, True, False):
            raise ValueError(f"reselect must be None, True or False, got {self.reselect!r}")
        if self.guard not in (True, False):
            raise ValueError(f"guard must be True or False, got {self.guard!r}")
        if self.guard_memory is not None:
            memory = self.guard_memory
            if memory != math.inf:
                memory = check_positive(memory, "guard_memory")
            object.__setattr__(self, "guard_memory", float(memory))
        margin = check_positive(self.guard_margin, "guard_margin", allow_zero=True)
        if margin >= 1:
            raise ValueError(f"guard_margin must lie in [0, 1), got {margin}; e.g. 0.05")
        object.__setattr__(self, "guard_margin", margin)
        fast = check_positive(self.guard_fast, "guard_fast", allow_zero=True)
        if fast >= 1:
            raise ValueError(f"guard_fast must lie in [0, 1), got {fast}; e.g. 0.5")
        object.__setattr__(self, "guard_fast", fast)
        object.__setattr__(self, "stride", check_int(self.stride, "stride", minimum=1))
        if self.background not in (True, False):
            raise ValueError(f"background must be True or False, got {self.background!r}")
        if self.delay is not None:
            delay = check_int(self.delay, "delay", minimum=0)
            if delay > self.period:
                raise ValueError(
                    f"delay must lie in [0, period={self.period}], got {delay}; e.g. None"
                )
            object.__setattr__(self, "delay", delay)

    @property
    def handover_delay(self) -> int:
        """Frames from a refit to the use of its filter (``delay``, resolved)."""
        if self.delay is not None:
            return self.delay
        return self.period if self.background else 0

    @property
    def guard_factor(self) -> float:
        """The guard's forgetting factor per frame, ``exp(-1 / guard_memory)``."""
        memory = self.memory_frames if self.guard_memory is None else self.guard_memory
        return 1.0 if math.isinf(memory) else math.exp(-1.0 / memory)

    @property
    def memory_frames(self) -> float:
        """``1 / (1 - factor)``: the effective number of samples (inf for factor 1)."""
        return math.inf if self.factor == 1 else 1.0 / (1.0 - self.factor)


def forgetting_options(value: object) -> Forgetting | None:
    """The :class:`Forgetting` that EOF's ``adapt`` argument stands for.

    Parameters
    ----------
    value : None, bool, mapping or Forgetting
        None or False: static; True: the default options; a mapping: options by name.

    Returns
    -------
    Forgetting or None

    Raises
    ------
    ValueError
        For any other value, or bad options.

    Examples
    --------
    >>> import lqgfourier as lf
    >>> lf.eof.forgetting_options({"period": 250}).period
    250
    """
    return options_from(value, Forgetting, name="adapt", see="lf.eof.Forgetting")


@dataclass(frozen=True, eq=False)
class DecayedEquations:
    """Exponentially weighted normal equations as a batch of systems.

    Attributes
    ----------
    gram : ndarray, shape (S, K, K)
        ``sum_s w_s h(s) h(s)^H`` of each system (one global, or one per pixel).
    cross : ndarray, shape (S, m, K)
        ``sum_s w_s y(s) h(s)^H``.
    energy : ndarray, shape (S,)
        ``sum_s w_s ||y(s)||^2``.
    weight : float
        ``sum_s w_s``, the effective number of samples.
    target_energy : ndarray, shape (S, m)
        ``sum_s w_s |y_q(s)|^2`` of each target (``energy`` summed over them).
    """

    gram: np.ndarray
    cross: np.ndarray
    energy: np.ndarray
    weight: float
    target_energy: np.ndarray

    def decayed(self, factor: float, frames: int) -> DecayedEquations:
        """These equations ``frames`` frames later: every weight times ``factor**frames``.

        Parameters
        ----------
        factor : float
            Forgetting factor per frame.
        frames : int
            Frames elapsed.

        Returns
        -------
        DecayedEquations
        """
        scale = factor**frames
        return DecayedEquations(
            self.gram * scale,
            self.cross * scale,
            self.energy * scale,
            self.weight * scale,
            self.target_energy * scale,
        )

    def accumulate(self, new: DecayedEquations, factor: float, frames: int) -> DecayedEquations:
        """``self.decayed(factor, frames) + new``, written into ``new``'s arrays.

        Parameters
        ----------
        new : DecayedEquations
            The newer samples' equations; its arrays are overwritten (pass your own).
        factor : float
            Forgetting factor per frame.
        frames : int
            Frames elapsed since these equations.

        Returns
        -------
        DecayedEquations
            Holding ``new``'s arrays.
        """
        scale = factor**frames
        for mine, theirs in (
            (self.gram, new.gram),
            (self.cross, new.cross),
            (self.energy, new.energy),
            (self.target_energy, new.target_energy),
        ):
            if theirs is new.target_energy and np.shares_memory(theirs, new.energy):
                continue  # a view of ``energy`` (local systems): added with it
            if (
                theirs.flags.c_contiguous
                and mine.flags.c_contiguous
                and mine.dtype == theirs.dtype
            ):
                # In place, one pass and no temporary: the local Grams are large.
                axpy = scipy.linalg.blas.get_blas_funcs("axpy", (theirs,))
                axpy(mine.reshape(-1), theirs.reshape(-1), a=scale)
            else:
                theirs += scale * mine
        return replace(new, weight=new.weight + scale * self.weight)

    def __add__(self, other: DecayedEquations) -> DecayedEquations:
        return DecayedEquations(
            self.gram + other.gram,
            self.cross + other.cross,
            self.energy + other.energy,
            self.weight + other.weight,
            self.target_energy + other.target_energy,
        )


def decayed_normal_equations(
    frames: Any,
    *,
    lag: int,
    n_history: int,
    factor: float,
    neighbors: np.ndarray | None = None,
    tiles: np.ndarray | None = None,
    chunk: int = DEFAULT_CHUNK,
    stride: int = 1,
    offset: int = 0,
) -> DecayedEquations:
    r"""Normal equations whose sample ``s`` weighs ``factor**(s_max - s)``.

    Samples as in :func:`lqgfourier.eof.history_normal_equations` (history ending at
    ``s``, target ``s + lag``); ``s_max = n_frames - 1 - lag`` is the newest. With
    ``stride``, only the samples ``s = s_max - offset - k stride`` (``k >= 0``), with
    the same weights.

    Parameters
    ----------
    frames : ndarray, shape (n_frames, p)
        Features of the frames.
    lag, n_history : int
        The regression's geometry.
    factor : float
        Forgetting factor per frame, in (0, 1].
    neighbors : ndarray of int, shape (p, a), optional
        Local EOF: the neighbours of each target (one system per target); None: global.
    tiles : ndarray of int, shape (p,), optional
        Tiles of the local products (:func:`lqgfourier.eof.square_tiles`).
    chunk : int, optional
        Samples per chunk (at most, fewer if wide).
    stride : int, optional
        Every ``stride``-th sample only (default 1: all).
    offset : int, optional
        Samples between the newest one and the newest used, in [0, stride).

    Returns
    -------
    DecayedEquations
        One system (global) of shapes ``(1, n p, n p)`` and ``(1, p, n p)``, or ``p``
        (local) of ``(p, n a, n a)`` and ``(p, 1, n a)``.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import decayed_normal_equations
    >>> x = np.random.default_rng(0).normal(size=(30, 2))
    >>> eq = decayed_normal_equations(x, lag=1, n_history=1, factor=0.9)
    >>> w = 0.9 ** np.arange(28, -1, -1)  # samples s = 0 .. 28, the newest weighs 1
    >>> bool(np.allclose(eq.gram[0], (x[:29].T * w) @ x[:29]))
    True
    """
    stride = check_int(stride, "stride", minimum=1)
    if not 0 <= offset < stride:
        raise ValueError(f"offset must lie in [0, stride={stride}), got {offset}")
    plan = None if neighbors is None else TilePlan(neighbors, tiles, n_history)
    return _sampled_equations(
        np.asarray(frames), lag, n_history, factor, stride, offset, plan, chunk=chunk
    )


def _sampled_equations(
    x: np.ndarray,
    lag: int,
    n_history: int,
    factor: float,
    stride: int,
    offset: int,
    plan: TilePlan | None,
    out: DecayedEquations | None = None,
    chunk: int = DEFAULT_CHUNK,
) -> DecayedEquations:
    """:func:`decayed_normal_equations` with a plan made once (``out``: arrays to reuse)."""
    arrays = None if out is None else (out.gram, out.cross)
    options: dict[str, Any] = {
        "lag": lag,
        "n_history": n_history,
        "factor": factor,
        "stride": stride,
    }
    gram, cross, energy, weight = sampled_products(
        x, **options, offset=offset, plan=plan, chunk=chunk, out=arrays
    )
    if plan is None:
        return DecayedEquations(gram, cross, energy.sum(keepdims=True), weight, energy[None])
    return DecayedEquations(gram, cross, energy, weight, energy[:, None])


def _systems(eq: DecayedEquations, neighbors: np.ndarray | None, n_history: int) -> RidgeSystems:
    if neighbors is None:
        p = eq.cross.shape[1]
        self_index, valid = np.arange(p)[None], None
    else:
        self_index = np.full((eq.gram.shape[0], 1), neighbors.shape[1] // 2)
        valid = np.tile(neighbors >= 0, (1, n_history))
    return RidgeSystems(eq.gram, eq.cross, eq.energy, max(1, int(eq.weight)), self_index, valid)


def solve_decayed(
    eq: DecayedEquations,
    *,
    alpha: float,
    form: str,
    n_history: int,
    neighbors: np.ndarray | None = None,
) -> np.ndarray:
    """The ridge filter of weighted normal equations, in the absolute form.

    Parameters
    ----------
    eq : DecayedEquations
        From :func:`decayed_normal_equations` (and :meth:`DecayedEquations.decayed`).
    alpha : float
        Relative regularisation (a fraction of each Gram's mean eigenvalue).
    form : {"absolute", "increment"}
        Target of the regression; an increment filter is returned with its identity.
    n_history : int
        Frames in the history.
    neighbors : ndarray of int, shape (p, a), optional
        Local EOF; None: global.

    Returns
    -------
    ndarray
        Global: ``(p, n_history p)``. Local: ``(p, n_history, a)``.

    Raises
    ------
    ValueError
        If a regularised system is not positive definite (from the ridge solvers).

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import decayed_normal_equations, solve_decayed
    >>> x = np.zeros((300, 1))
    >>> x[:2, 0] = 1.0, 0.5
    >>> for t in range(2, 300):
    ...     x[t] = 1.6 * x[t - 1] - 0.8 * x[t - 2]
    >>> eq = decayed_normal_equations(x, lag=1, n_history=2, factor=0.99)
    >>> coef = solve_decayed(eq, alpha=0.0, form="absolute", n_history=2)
    >>> np.round(coef, 6).tolist()
    [[1.6, -0.8]]
    """
    systems = _systems(eq, neighbors, n_history)
    if form == "increment":
        systems = increment_form(systems)
    if neighbors is None:
        coef, _ = solve_ridge(
            systems.gram[0], systems.cross[0], alpha=alpha, alpha_scale="relative"
        )
        if form == "increment":
            p = coef.shape[0]
            coef[np.arange(p), np.arange(p)] += 1.0
        return coef
    many = solve_systems(
        systems.gram, systems.cross[:, 0], alpha=alpha, valid=np.asarray(systems.valid)
    )
    coef = many.reshape(many.shape[0], n_history, -1)
    if form == "increment":
        coef[:, 0, neighbors.shape[1] // 2] += 1.0
    return coef


def select_alpha(
    fit: DecayedEquations,
    validation: DecayedEquations,
    *,
    form: str,
    n_history: int,
    neighbors: np.ndarray | None = None,
    alphas: np.ndarray | tuple[float, ...] = DEFAULT_ALPHAS,
) -> float:
    """The relative alpha whose filter of ``fit`` best predicts ``validation``'s samples.

    One eigendecomposition of each ``fit`` Gram gives every ``alpha``
    (:func:`lqgfourier.eof.holdout_curves`); the errors are summed over the systems
    (one shared alpha for the pixels of a local EOF).

    Parameters
    ----------
    fit, validation : DecayedEquations
        Equations of disjoint samples (the older and the newest).
    form : {"absolute", "increment"}
        Target form.
    n_history : int
        Frames in the history.
    neighbors : ndarray of int, shape (p, a), optional
        Local EOF; None: global.
    alphas : sequence of float, optional
        Relative grid (default :data:`lqgfourier.eof.DEFAULT_ALPHAS`).

    Returns
    -------
    float

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import decayed_normal_equations, select_alpha
    >>> x = np.random.default_rng(0).normal(size=(400, 3))  # white: nothing to predict
    >>> old, new = (decayed_normal_equations(b, lag=1, n_history=2, factor=1.0)
    ...             for b in (x[:200], x[200:]))
    >>> select_alpha(old, new, form="absolute", n_history=2) > 1.0
    True
    """
    fits = _systems(fit, neighbors, n_history)
    vals = _systems(validation, neighbors, n_history)
    if form == "increment":
        fits, vals = increment_form(fits), increment_form(vals)
    spectrum = ridge_spectrum(fits.gram, valid=fits.valid)
    curve = holdout_curves(spectrum, [fits], [vals], np.asarray(alphas))[0]
    total = np.nansum(curve, axis=0)
    return float(np.asarray(alphas)[int(np.argmin(total))])


def filter_error(
    eq: DecayedEquations,
    coef: np.ndarray,
    *,
    n_history: int,
    neighbors: np.ndarray | None = None,
) -> np.ndarray:
    """The weighted squared error ``sum_s w_s |y_q(s) - f_q h(s)|^2`` of each target ``q``.

    From the normal equations alone (``E - 2 Re <f, b> + f G f^H`` per target), in the
    increment form: its smaller energy cancels less when the filter predicts well.

    Parameters
    ----------
    eq : DecayedEquations
        The samples to score on.
    coef : ndarray
        The filter in the absolute form, as :func:`solve_decayed` returns it: one row
        ``f_q`` per target.
    n_history : int
        Frames in the history.
    neighbors : ndarray of int, shape (p, a), optional
        Local EOF; None: global.

    Returns
    -------
    ndarray, shape (p,)
        The error of each target (frame unit squared, times the samples' weights).

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import decayed_normal_equations
    >>> from lqgfourier.eof.forgetting import filter_error
    >>> x = np.random.default_rng(0).normal(size=(50, 2))
    >>> eq = decayed_normal_equations(x, lag=1, n_history=1, factor=1.0)
    >>> err = filter_error(eq, np.eye(2), n_history=1)  # persistence: x(t + 1) = x(t)
    >>> bool(np.allclose(err, np.sum(np.diff(x, axis=0) ** 2, axis=0)))
    True
    """
    return _filter_errors(eq, [coef], n_history=n_history, neighbors=neighbors)[0]


def _filter_errors(
    eq: DecayedEquations,
    coefs: list[np.ndarray],
    *,
    n_history: int,
    neighbors: np.ndarray | None = None,
) -> np.ndarray:
    """:func:`filter_error` of several filters, ``(len(coefs), p)``, reading the Grams once."""
    systems = increment_form(_systems(eq, neighbors, n_history))
    dtype = np.result_type(*coefs, systems.gram)
    w = np.stack([np.array(c, dtype=dtype, copy=True) for c in coefs])
    n_coefs = w.shape[0]
    if neighbors is None:
        p = w.shape[1]
        w[:, np.arange(p), np.arange(p)] -= 1.0
        w = w.reshape(1, n_coefs * p, -1)
    else:
        w[:, :, 0, neighbors.shape[1] // 2] -= 1.0
        w = w.reshape(n_coefs, w.shape[1], -1).transpose(1, 0, 2)  # (S, filters, K)
    # The increments' energy per target: E_q - 2 Re B[q, self] + G[self, self].
    s_idx = np.arange(eq.gram.shape[0])[:, None]
    self_index = systems.self_index
    own = np.take_along_axis(eq.cross, self_index[:, :, None], axis=2)[:, :, 0].real
    energy = eq.target_energy - 2 * own + eq.gram[s_idx, self_index, self_index].real
    fitted = np.sum((w @ systems.gram) * w.conj(), axis=2).real
    tiles = (1, n_coefs, 1) if neighbors is None else (1, 1, 1)  # global: rows per filter
    mixed = np.sum(w * np.tile(systems.cross, tiles).conj(), axis=2).real
    total = np.tile(energy, tiles[:2]) - 2 * mixed + fitted  # (1, filters p) or (p, filters)
    return np.asarray(total.reshape(n_coefs, -1) if neighbors is None else total.T, dtype=float)
