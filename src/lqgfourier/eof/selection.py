r"""Choosing the EOF's regularisation from one eigendecomposition of the Gram.

With ``G = V diag(lam) V^H`` and ``C = B V``, the ridge filter for every ``alpha`` is
``F(alpha) = C diag(1 / (lam + alpha)) V^H`` (the theory page, docs/theory.rst), so one
decomposition gives the whole path and, in closed form, two criteria over it:

- generalised cross-validation (GCV) on the training samples, from ``lam`` and the column
  norms of ``C``;
- a time-blocked hold-out: the filter fitted on the early frames, scored on a later block
  through that block's normal equations (no frame shared), for every ``alpha`` from the
  eigenbasis of the early Gram.

Each works on a batch of systems (:class:`RidgeSystems`): one system with ``p`` targets
for the global EOF, one per pixel with one target for the local EOF. The target may be the
frame itself (``"absolute"``) or its change ``x(t + lag) - x(t)`` (``"increment"``), whose
ridge shrinks towards the quasi-integrator instead of towards zero.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np

from ..core.validation import check_int, check_positive
from .eigen import RidgeSpectrum, _h

__all__ = [
    "DEFAULT_ALPHAS",
    "RidgeSystems",
    "check_history",
    "check_selection",
    "gcv_curves",
    "holdout_curves",
    "increment_form",
    "ridge_systems",
    "spectral_coef",
]


TargetForm = Literal["absolute", "increment"]
FORMS: tuple[TargetForm, ...] = ("absolute", "increment")


DEFAULT_ALPHAS: tuple[float, ...] = tuple(float(a) for a in 10.0 ** np.arange(-10.0, 5.01, 0.25))


"""The relative ``alpha`` grid of ``alpha="auto"``: fractions of the mean eigenvalue of
the Gram, 1e-10 to 1e5 in steps of 10^0.25. The top reaches far above every eigenvalue
even when there are far fewer samples than features (the mean eigenvalue is then far
below the non-zero ones), where the increment form becomes the quasi-integrator."""


# Rows of the K x K products formed at a time (bounds the temporaries to a block of rows).
_ROW_BLOCK = 512


@dataclass(frozen=True, eq=False)
class RidgeSystems:
    """Normal equations as a batch of ``S`` ridge systems of ``K`` features.

    Attributes
    ----------
    gram : ndarray, shape (S, K, K)
        ``D D^H`` of each system.
    cross : ndarray, shape (S, m, K)
        ``P D^H``: ``m`` targets per system (``p`` for the global EOF, 1 per pixel for the
        local one).
    energy : ndarray, shape (S,)
        ``sum ||target||^2`` of each system.
    n_samples : int
        Samples behind the sums.
    self_index : ndarray of int, shape (S, m)
        The feature holding ``x(t)`` of each target (the newest frame of its history).
    valid : ndarray of bool, shape (S, K), or None
        Features that exist (local EOF); None: all.
    form : {"absolute", "increment"}
        The target: ``x(t + lag)``, or ``x(t + lag) - x(t)``.
    target_energy : ndarray, shape (S, m), or None
        ``energy`` per target (None: not known).
    """

    gram: np.ndarray
    cross: np.ndarray
    energy: np.ndarray
    n_samples: int
    self_index: np.ndarray
    valid: np.ndarray | None = None
    form: TargetForm = "absolute"
    target_energy: np.ndarray | None = None

    @property
    def n_targets(self) -> int:
        """Targets over all systems, ``S m``."""
        return int(self.cross.shape[0] * self.cross.shape[1])


def ridge_systems(ne: Any) -> RidgeSystems:
    """The batch view of global or local normal equations (absolute form).

    Parameters
    ----------
    ne : NormalEquations or LocalNormalEquations
        From :func:`lqgfourier.eof.history_normal_equations` or
        :func:`lqgfourier.eof.local_normal_equations` (or their ``_split`` versions).

    Returns
    -------
    RidgeSystems
        Views of the arrays of ``ne`` (not copies).

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import history_normal_equations, ridge_systems
    >>> ne = history_normal_equations(np.ones((10, 2)), lag=1, n_history=2)
    >>> ridge_systems(ne).cross.shape, ridge_systems(ne).self_index.tolist()
    ((1, 2, 4), [[0, 1]])
    """
    if getattr(ne, "neighbors", None) is None:
        p = ne.cross.shape[0]
        per_target = getattr(ne, "target_energies", None)
        return RidgeSystems(
            gram=ne.gram[None],
            cross=ne.cross[None],
            energy=np.array([ne.target_energy], dtype=float),
            n_samples=ne.n_samples,
            self_index=np.arange(p)[None],
            target_energy=None if per_target is None else np.asarray(per_target, float)[None],
        )
    a = ne.neighbors.shape[1]
    centre = a // 2  # the pixel itself, in the newest history frame (block 0)
    energy = np.asarray(ne.target_energy, dtype=float)
    return RidgeSystems(
        gram=ne.gram,
        cross=ne.cross[:, None, :],
        energy=energy,
        n_samples=ne.n_samples,
        self_index=np.full((ne.gram.shape[0], 1), centre),
        valid=ne.valid,
        target_energy=energy[:, None],
    )


def increment_form(systems: RidgeSystems) -> RidgeSystems:
    """The same regression with the target ``x(t + lag) - x(t)``.

    Since ``x(t)`` is a feature, ``sum (y - x) h^H = B - G[self]`` and ``sum |y - x|^2 =
    E - 2 Re tr B[:, self] + tr G[self, self]``: no pass over the frames. The absolute
    filter is the increment filter plus ``1`` at each target's own feature.

    Parameters
    ----------
    systems : RidgeSystems
        In the absolute form.

    Returns
    -------
    RidgeSystems
        ``form="increment"``; ``gram`` shared with ``systems``.

    Raises
    ------
    ValueError
        If ``systems`` is already in the increment form.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import history_normal_equations, increment_form, ridge_systems
    >>> x = np.cumsum(np.random.default_rng(0).normal(size=(40, 1)), axis=0)
    >>> inc = increment_form(ridge_systems(history_normal_equations(x, lag=1, n_history=1)))
    >>> bool(np.isclose(inc.energy[0], np.sum(np.diff(x[:, 0]) ** 2)))
    True
    """
    if systems.form != "absolute":
        raise ValueError("systems are already in the increment form; pass the absolute form")
    s_idx = np.arange(systems.gram.shape[0])[:, None]
    rows = systems.gram[s_idx, systems.self_index]  # (S, m, K)
    own = np.take_along_axis(systems.cross, systems.self_index[:, :, None], axis=2)[:, :, 0]
    diag = systems.gram[s_idx, systems.self_index, systems.self_index]
    shift = diag.real - 2 * own.real  # (S, m): what each target's energy changes by
    per_target = None if systems.target_energy is None else systems.target_energy + shift
    return replace(
        systems,
        cross=systems.cross - rows,
        energy=systems.energy + shift.sum(axis=1),
        form="increment",
        target_energy=per_target,
    )


def _weights(lam: np.ndarray, alphas: np.ndarray) -> np.ndarray:
    """``1 / (lam + alpha)``, shape (S, A, K), from ``alphas`` (S, A) absolute."""
    with np.errstate(divide="ignore"):
        return 1.0 / (lam[:, None, :] + alphas[:, :, None])


def _absolute_alphas(spectrum: RidgeSpectrum, alphas: Sequence[float] | np.ndarray) -> np.ndarray:
    rel = np.asarray(alphas, dtype=float)
    if rel.ndim != 1 or rel.size == 0 or not np.all(rel > 0) or not np.all(np.isfinite(rel)):
        raise ValueError("alphas must be a non-empty sequence of finite values > 0")
    return spectrum.scale[:, None] * rel[None, :]


def gcv_curves(
    spectrum: RidgeSpectrum,
    systems: RidgeSystems,
    alphas: Sequence[float] | np.ndarray,
    *,
    ranks: Sequence[int] | np.ndarray | None = None,
    projected: np.ndarray | None = None,
) -> np.ndarray:
    r"""Generalised cross-validation of every relative ``alpha``, per system.

    .. math:: \mathrm{GCV}(\alpha) = \frac{\lVert P - F(\alpha) D\rVert^2 / N}
              {(1 - \mathrm{df}(\alpha)/N)^2}, \qquad
              \mathrm{df} = \sum_k \frac{\lambda_k}{\lambda_k + \alpha},

    the residual from ``E - sum_k |c_k|^2 (2 w_k - lam_k w_k^2)`` with ``w = 1/(lam +
    alpha)``. It treats the samples as independent, which consecutive frames are not.

    Parameters
    ----------
    spectrum : RidgeSpectrum
        Of ``systems.gram``.
    systems : RidgeSystems
        The training normal equations (either form).
    alphas : sequence of float
        Relative regularisations (fractions of each system's mean eigenvalue).
    ranks : sequence of int, optional
        Also score the filters truncated to the leading ``r`` eigenvectors.
    projected : ndarray, shape (S, m, L), optional
        ``systems.cross @ spectrum.eigenvectors`` if already formed.

    Returns
    -------
    ndarray, shape (S, len(alphas)) or (S, len(alphas), len(ranks) + 1)
        The GCV estimate of the squared error per sample, summed over each system's
        targets; with ``ranks``, one column per rank and the last for the full filter.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import history_normal_equations, ridge_spectrum, ridge_systems
    >>> from lqgfourier.eof import gcv_curves
    >>> x = np.random.default_rng(0).normal(size=(200, 3))
    >>> sys = ridge_systems(history_normal_equations(x, lag=1, n_history=2))
    >>> gcv_curves(ridge_spectrum(sys.gram), sys, [1e-3, 1e3]).shape
    (1, 2)
    """
    if spectrum.residual is not None and np.any(spectrum.residual > 0):
        raise ValueError("GCV needs a complete spectrum (ridge_spectrum or sample_spectrum)")
    alpha_abs = _absolute_alphas(spectrum, alphas)
    lam = spectrum.eigenvalues
    c = systems.cross @ spectrum.eigenvectors if projected is None else projected
    c2 = np.sum(np.abs(c) ** 2, axis=1)  # (S, K)
    w = _weights(lam, alpha_abs)
    fitted = c2[:, None, :] * (2 * w - lam[:, None, :] * w**2)  # (S, A, K)
    dof = lam[:, None, :] * w
    if ranks is None:
        rss = systems.energy[:, None] - fitted.sum(-1)
        df = dof.sum(-1)
    else:
        # Suffix sums over the ascending eigenvalues: the leading r are the last r; the
        # last column is the full filter.
        idx = [min(max(int(r), 1), lam.shape[1]) - 1 for r in ranks] + [lam.shape[1] - 1]
        rss = systems.energy[:, None, None] - np.cumsum(fitted[:, :, ::-1], -1)[:, :, idx]
        df = np.cumsum(dof[:, :, ::-1], -1)[:, :, idx]
    n = float(systems.n_samples)
    with np.errstate(divide="ignore", invalid="ignore"):
        gcv = (np.maximum(rss, 0.0) / n) / (1.0 - df / n) ** 2
    return np.where(df < n, gcv, np.inf)


def holdout_curves(
    spectrum: RidgeSpectrum,
    fits: Sequence[RidgeSystems],
    validations: Sequence[RidgeSystems],
    alphas: Sequence[float] | np.ndarray,
    *,
    ranks: Sequence[int] | np.ndarray | None = None,
    margin: float = 100.0,
    groups: np.ndarray | None = None,
) -> list[np.ndarray]:
    r"""Validation error of the filters fitted on ``fits``, for every relative ``alpha``.

    With the fit Gram's eigenpairs ``(lam, U)``, ``C = B_fit U``, ``W = diag(1/(lam +
    alpha))`` and the rest of ``B_fit``, ``R = B_fit - C U^H`` (zero when ``U`` is
    complete), the filter is ``F = C W U^H + R / alpha``: the directions left out of a
    partial spectrum all get the weight ``1/alpha``. With the validation block's ``G_v``,
    ``B_v``, ``E_v``, the error ``||P_v - F D_v||^2`` is

    .. math:: E_v - 2 \operatorname{Re}\Big[\sum_k w_k \langle c_k, (B_v U)_k\rangle
              + \frac{\operatorname{tr} R B_v^H}{\alpha}\Big]
              + \sum_{kl} w_k w_l \operatorname{Re}\big[(U^H G_v U)_{kl}
              \overline{(C^H C)_{kl}}\big]
              + \frac{2}{\alpha} \sum_k w_k \operatorname{Re}
              \langle (R G_v U)_k, c_k\rangle
              + \frac{\operatorname{tr} R G_v R^H}{\alpha^2},

    every ``alpha`` at ``O(L^2)`` once the products are formed; ``U^H G_v U`` is shared
    by all the target forms scored.

    Parameters
    ----------
    spectrum : RidgeSpectrum
        Of the fit Gram (shared by every entry of ``fits``).
    fits, validations : sequence of RidgeSystems
        Normal equations of the two blocks, pairwise in the same form (e.g. the absolute
        and the increment form); every validation entry shares one Gram.
    alphas : sequence of float
        Relative regularisations (fractions of each fit system's mean eigenvalue).
    ranks : sequence of int, optional
        Also score the filters truncated to the leading ``r`` eigenvectors of the fit
        Gram (largest eigenvalues; at most ``L``), for each ``r``.
    margin : float, optional
        With a partial spectrum, ``alpha`` below ``margin * spectrum.residual`` is not
        scored (NaN): the curves there would be off by more than ``1 / margin``.
    groups : ndarray of int, shape (m,), optional
        A group ``0 .. G - 1`` for each target: the error of each group separately, so
        that each group's targets can take their own ``alpha`` (a row of the filter is
        the regression of its own target, the spectrum is shared). Needs a complete
        spectrum, no ``ranks`` and the validations' ``target_energy``.

    Returns
    -------
    list of ndarray, shape (S, A), (S, A, len(ranks) + 1) or (S, A, G)
        For each pair, the squared validation error per validation sample, summed over
        each system's targets, for each of the ``A`` alphas; with ``ranks``, one column
        per rank and the last for the full filter; with ``groups``, one column per group.

    Raises
    ------
    ValueError
        If a pair is in different forms, or ``groups`` is given with ``ranks``, a partial
        spectrum or validations without ``target_energy``.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import (history_normal_equations_split, holdout_curves,
    ...                             ridge_spectrum, ridge_systems)
    >>> x = np.random.default_rng(0).normal(size=(300, 2))
    >>> parts = history_normal_equations_split(x, lag=1, n_history=2, split=200)
    >>> fit, val = ridge_systems(parts.fit), ridge_systems(parts.validation)
    >>> holdout_curves(ridge_spectrum(fit.gram), [fit], [val], [1e-2, 1.0])[0].shape
    (1, 2)
    """
    for fit, validation in zip(fits, validations, strict=True):
        if fit.form != validation.form:
            raise ValueError(f"fit is in the {fit.form} form, validation in the {validation.form}")
    member = _group_matrix(groups, fits[0].cross.shape[1], spectrum, ranks, validations)
    alpha_abs = _absolute_alphas(spectrum, alphas)
    lam, vec = spectrum.eigenvalues, spectrum.eigenvectors
    n_sys, n_dir = lam.shape
    w = _weights(lam, alpha_abs)  # (S, A, L)
    wt = np.swapaxes(w, 1, 2)
    gram_v = validations[0].gram
    gv_u = gram_v @ vec  # (S, K, L)
    c_fit = [f.cross @ vec for f in fits]  # (S, m, L) each
    # <c_k, (B_v U)_k> summed over the targets of each group: (S, G, L).
    dots = [
        np.einsum("smk,smk->sk", c, (v.cross @ vec).conj()).real[:, None]
        if member is None
        else member @ (c * (v.cross @ vec).conj()).real
        for c, v in zip(c_fit, validations, strict=True)
    ]
    # The directions a partial spectrum leaves out: R = B - C U^H, weight 1 / alpha.
    rest = []
    if not spectrum.is_complete:
        for c, f, v in zip(c_fit, fits, validations, strict=True):
            r = f.cross - c @ _h(vec)
            r_gv = r @ gram_v
            rest.append(
                (
                    np.einsum("smk,smk->s", r, v.cross.conj()).real,  # tr R B_v^H
                    np.einsum("smk,smk->s", r_gv, r.conj()).real,  # tr R G_v R^H
                    np.einsum("smk,smk->sk", r_gv @ vec, c.conj()).real,  # <R G_v U, C>
                )
            )
            del r, r_gv
    # t_k = sum_{l > k} A_kl w_l + A_kk w_k / 2, so that the quadratic form over any
    # trailing set of components (the leading eigenvalues) is 2 sum_k w_k t_k.
    # Per group, the targets' C: the quadratic form pairs C^H C over a group's targets.
    members = [slice(None)] if member is None else [m > 0 for m in member]
    t = [[np.empty((n_sys, n_dir, w.shape[1])) for _ in members] for _ in fits]
    uh = _h(vec)
    cols = np.arange(n_dir)[None, :]
    for r0 in range(0, n_dir, _ROW_BLOCK):
        r1 = min(n_dir, r0 + _ROW_BLOCK)
        mv_rows = uh[:, r0:r1] @ gv_u  # (S, R, L): rows of U^H G_v U
        half = np.where(cols > np.arange(r0, r1)[:, None], 1.0, 0.0)
        half[np.arange(r1 - r0), np.arange(r0, r1)] = 0.5
        for c, outs in zip(c_fit, t, strict=True):
            for rows, out in zip(members, outs, strict=True):
                cg = c[:, rows]
                a_rows = (mv_rows * (_h(cg[:, :, r0:r1]) @ cg).conj()).real  # rows of C^H C
                a_rows *= half[None]
                out[:, r0:r1] = a_rows @ wt
    del gv_u
    inv = 1.0 / alpha_abs  # (S, A)
    residual = np.zeros(n_sys) if spectrum.residual is None else spectrum.residual
    unscored = alpha_abs < margin * residual[:, None]
    curves = []
    for i, (validation, d, tks) in enumerate(zip(validations, dots, t, strict=True)):
        if member is not None:
            assert validation.target_energy is not None
            energy = validation.target_energy @ member.T  # (S, G)
            per_group = [
                energy[:, g, None]
                + (2 * np.einsum("sak,ska->sak", w, tk) - 2 * w * d[:, g, None, :]).sum(-1)
                for g, tk in enumerate(tks)
            ]
            grouped = np.stack(per_group, axis=-1) / float(validation.n_samples)
            curves.append(np.maximum(grouped, 0.0))
            continue
        terms = 2 * np.einsum("sak,ska->sak", w, tks[0]) - 2 * w * d[:, 0, None, :]
        full = validation.energy[:, None] + terms.sum(-1)
        if rest:
            r_bv, r_gv_r, r_cross = rest[i]
            full += -2 * r_bv[:, None] * inv + r_gv_r[:, None] * inv**2
            full += 2 * inv * np.einsum("sak,sk->sa", w, r_cross)
        nv = float(validation.n_samples)
        # Rounding can take a near-perfect prediction's error below 0.
        full = np.where(unscored, np.nan, np.maximum(full, 0.0) / nv)
        if ranks is None:
            curves.append(full)
            continue
        # Suffix sums over the ascending eigenvalues: the leading r are the last r.
        suffix = np.cumsum(terms[:, :, ::-1], axis=-1)
        idx = [min(max(int(r), 1), n_dir) - 1 for r in ranks]
        truncated = np.maximum(validation.energy[:, None, None] + suffix[:, :, idx], 0.0) / nv
        curves.append(np.concatenate([truncated, full[:, :, None]], axis=-1))
    return curves


def _group_matrix(
    groups: np.ndarray | None,
    n_targets: int,
    spectrum: RidgeSpectrum,
    ranks: Any,
    validations: Sequence[RidgeSystems],
) -> np.ndarray | None:
    """The ``(G, m)`` 0/1 membership matrix of ``groups`` (None without groups)."""
    if groups is None:
        return None
    g = np.asarray(groups)
    if g.shape != (n_targets,) or not np.issubdtype(g.dtype, np.integer) or g.min() < 0:
        raise ValueError(
            f"groups must hold a non-negative integer per target ({n_targets}), got shape "
            f"{g.shape} and dtype {g.dtype}"
        )
    if ranks is not None or not spectrum.is_complete:
        raise ValueError("groups need a complete spectrum and no ranks; score ranks apart")
    if any(v.target_energy is None for v in validations):
        raise ValueError("groups need the validations' target_energy (per target)")
    member = np.zeros((int(g.max()) + 1, n_targets))
    member[g, np.arange(n_targets)] = 1.0
    return member


def spectral_coef(
    spectrum: RidgeSpectrum,
    systems: RidgeSystems,
    alpha: float | np.ndarray,
) -> np.ndarray:
    """The ridge filter ``C diag(1/(lam + alpha)) U^H + R / alpha`` from the spectrum.

    ``R = B - C U^H`` is what the directions of a partial spectrum leave of ``B``; it is
    zero for a complete one.

    Parameters
    ----------
    spectrum : RidgeSpectrum
        Of ``systems.gram``.
    systems : RidgeSystems
        Either form; the filter is of that form (the increment filter lacks the identity).
    alpha : float or ndarray, shape (S,)
        Absolute regularisation (per system).

    Returns
    -------
    ndarray, shape (S, m, K)

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import ridge_spectrum, spectral_coef, RidgeSystems
    >>> sys = RidgeSystems(np.eye(2)[None] * 3.0, np.array([[[2.0, 1.0]]]), np.ones(1), 10,
    ...                    np.zeros((1, 1), int))
    >>> spectral_coef(ridge_spectrum(sys.gram), sys, 1.0).tolist()
    [[[0.5, 0.25]]]
    """
    lam, vec = spectrum.eigenvalues, spectrum.eigenvectors
    a = np.broadcast_to(np.asarray(alpha, dtype=float), (lam.shape[0],))
    c = systems.cross @ vec
    coef = (c / (lam + a[:, None])[:, None, :]) @ _h(vec)
    if not spectrum.is_complete:
        coef += (systems.cross - c @ _h(vec)) / a[:, None, None]
    return coef


def check_history(n_history: Any, *, auto: bool) -> int | tuple[int, ...] | str:
    """``n_history`` checked: one length ``>= 1``, candidates or ``"auto"`` (those two
    with ``alpha="auto"`` only).

    Parameters
    ----------
    n_history : int, sequence of int or "auto"
        History length, candidates, or ``"auto"`` (:mod:`lqgfourier.eof.histories`).
    auto : bool
        Whether ``alpha="auto"`` (the criterion) is there to choose among candidates.

    Returns
    -------
    int, tuple of int or "auto"
        One length, the sorted distinct candidates, or ``"auto"``.

    Raises
    ------
    ValueError
        For a value below 1, an empty sequence, or candidates without ``auto``.
    """
    if isinstance(n_history, str):
        if n_history != "auto":
            raise ValueError(f"n_history must be an int, candidates or 'auto', got {n_history!r}")
        if not auto:
            raise ValueError("n_history='auto' needs alpha='auto' (the criterion chooses)")
        return n_history
    if isinstance(n_history, int | np.integer) and not isinstance(n_history, bool):
        return check_int(n_history, "n_history", minimum=1)
    values = tuple(sorted({check_int(n, "n_history", minimum=1) for n in n_history}))
    if not values:
        raise ValueError("n_history is an empty sequence; pass an int or candidates")
    if len(values) > 1 and not auto:
        raise ValueError(
            "several n_history candidates need alpha='auto' (the criterion chooses); pass "
            "one value or alpha='auto'"
        )
    return values if len(values) > 1 else values[0]


def check_selection(holdout: Any, alphas: Any) -> None:
    """Check the hold-out fraction and the relative ``alpha`` grid of ``"auto"``.

    Parameters
    ----------
    holdout : float
        Fraction of the frames in the validation block, in ``(0, 1)``.
    alphas : sequence of float or None
        Relative grid, finite values ``> 0``.

    Raises
    ------
    ValueError
        Naming the argument that is out of range.
    """
    value = check_positive(holdout, "holdout")
    if value >= 1:
        raise ValueError(f"holdout must be a fraction in (0, 1), got {holdout}")
    if alphas is not None:
        grid = np.asarray(alphas, dtype=float)
        if grid.ndim != 1 or grid.size == 0 or not np.all(np.isfinite(grid) & (grid > 0)):
            raise ValueError("alphas must be a non-empty sequence of finite values > 0")
