"""Steady-state Kalman gains from the DARE, one mode or a batch of modes at once."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg

from ..core.realform import complex_form, real_form
from .models import StateSpaceModel

__all__ = [
    "BatchGains",
    "KalmanGain",
    "model_gain",
    "prediction_error_var",
    "steady_state_gain",
    "steady_state_gains",
]


@dataclass(frozen=True, eq=False)
class KalmanGain:
    """Steady-state Kalman filter of one model (:func:`steady_state_gain`).

    Attributes
    ----------
    gain : ndarray, complex, shape (n, 1)
        Measurement-update gain ``K = P C^H (C P C^H + R)^-1``.
    prior_cov : ndarray, complex, shape (n, n)
        ``P``, the DARE solution: covariance of ``x(t) - x(t|t-1)``.
    posterior_cov : ndarray, complex, shape (n, n)
        ``(I - K C) P``: covariance of ``x(t) - x(t|t)``.
    innovation_var : float
        ``C P C^H + R``.
    """

    gain: np.ndarray
    prior_cov: np.ndarray
    posterior_cov: np.ndarray
    innovation_var: float


def steady_state_gain(
    A: np.ndarray,
    C: np.ndarray,
    Q: np.ndarray,
    R: float | np.ndarray,
    *,
    method: Literal["scipy", "control"] = "scipy",
) -> KalmanGain:
    """Steady-state Kalman gain of ``x+ = A x + w``, ``y = C x + v`` from the DARE.

    Parameters
    ----------
    A : ndarray, complex, shape (n, n)
        Dynamics.
    C : ndarray, complex, shape (1, n)
        Measurement row (one complex output).
    Q : ndarray, complex, shape (n, n)
        Process-noise covariance ``E w w^H``.
    R : float
        Measurement-noise variance ``E|v|^2`` (0 is allowed when ``C P C^H > 0``).
    method : {"scipy", "control"}, optional
        ``"scipy"``: :func:`scipy.linalg.solve_discrete_are` on the complex matrices
        (``a = A^H``, ``b = C^H``, the filtering dual). ``"control"``:
        :func:`control.dlqe` on the real form (its predictor gain ``L = A K``); the
        two agree to rounding (tested).

    Returns
    -------
    KalmanGain

    Raises
    ------
    ValueError
        For mismatched shapes, or if the DARE has no stabilising solution (e.g. a
        ``|alpha| >= 1`` term with ``R = 0``).

    Examples
    --------
    One AR(1) term measured without noise: the filter trusts the measurement fully.

    >>> import numpy as np
    >>> from lqgfourier.kalman import steady_state_gain
    >>> g = steady_state_gain(np.array([[0.9]]), np.array([[1.0]]), np.array([[1.0]]), 0.0)
    >>> complex(g.gain[0, 0]), round(float(g.prior_cov[0, 0].real), 12)
    ((1+0j), 1.0)
    """
    a = np.atleast_2d(np.asarray(A, dtype=complex))
    c = np.atleast_2d(np.asarray(C, dtype=complex))
    q = np.atleast_2d(np.asarray(Q, dtype=complex))
    r = float(np.real(np.asarray(R)).ravel()[0]) if np.ndim(R) else float(R)
    n = a.shape[0]
    if a.shape != (n, n) or q.shape != (n, n) or c.shape != (1, n):
        raise ValueError(
            f"A must be (n, n), C (1, n) and Q (n, n); got {a.shape}, {c.shape}, {q.shape}"
        )
    if not np.isfinite(r) or r < 0:
        raise ValueError(f"R must be a finite variance >= 0, got {r}")
    # The DARE is homogeneous in (Q, R, P): solve at unit scale for conditioning.
    scale = max(float(np.abs(q).max()), r)
    if scale <= 0:
        raise ValueError("Q and R are both zero; the model has no noise to filter")
    if method == "scipy":
        try:
            p = scipy.linalg.solve_discrete_are(
                a.conj().T, c.conj().T, q / scale, np.array([[r / scale]])
            )
        except (np.linalg.LinAlgError, ValueError) as error:
            raise ValueError(f"the DARE has no stabilising solution: {error}") from error
        p = p * scale
    elif method == "control":
        import control

        try:
            _, p_real, _ = control.dlqe(
                real_form(a),
                np.eye(2 * n),
                real_form(c),
                real_form(q / scale) / 2,
                real_form(np.array([[r / scale]])) / 2,
            )
        except (np.linalg.LinAlgError, ValueError) as error:
            raise ValueError(f"the DARE has no stabilising solution: {error}") from error
        p = complex_form(np.asarray(p_real)) * (2 * scale)
    else:
        raise ValueError(f"method must be 'scipy' or 'control', got {method!r}")
    p = (p + p.conj().T) / 2
    innovation = float(np.real(c @ p @ c.conj().T)[0, 0]) + r
    if not innovation > 0:
        raise ValueError("the innovation variance C P C^H + R is zero; add measurement noise")
    k = p @ c.conj().T / innovation
    posterior = p - k @ c @ p
    return KalmanGain(
        gain=k,
        prior_cov=p,
        posterior_cov=(posterior + posterior.conj().T) / 2,
        innovation_var=innovation,
    )


def model_gain(
    model: StateSpaceModel, *, method: Literal["scipy", "control"] = "scipy"
) -> KalmanGain:
    """:func:`steady_state_gain` of a :class:`StateSpaceModel`.

    Parameters
    ----------
    model : StateSpaceModel
        The model (:func:`reduced_model` or :func:`study_model`).
    method : {"scipy", "control"}, optional
        DARE solver, as in :func:`steady_state_gain`.

    Returns
    -------
    KalmanGain

    Raises
    ------
    ValueError
        As :func:`steady_state_gain`.

    Examples
    --------
    >>> from lqgfourier.kalman import layer_model, model_gain, reduced_model
    >>> m = reduced_model(layer_model([0.9], [1.0], dt=1e-3))
    >>> complex(model_gain(m).gain[0, 0])  # no measurement noise: K = 1
    (1+0j)
    """
    return steady_state_gain(model.A, model.C, model.Q, model.R, method=method)


def prediction_error_var(model: StateSpaceModel, gain: KalmanGain) -> float:
    """Theoretical steady-state variance of the ``lag``-ahead prediction error.

    ``E|phi(t + lag) - H x(t|t)|^2``. For the reduced model the future driving noise
    adds ``sum_{j < lag} C A^j Q A^jH C^H`` to ``H P_post H^H``; the study model keeps the
    predicted phase in its state, so its posterior covariance holds the whole error.

    Parameters
    ----------
    model : StateSpaceModel
        The model.
    gain : KalmanGain
        From :func:`steady_state_gain` on ``model``.

    Returns
    -------
    float
        In the unit of ``sigma2``.

    Examples
    --------
    >>> from lqgfourier.kalman import layer_model, model_gain, prediction_error_var
    >>> from lqgfourier.kalman import reduced_model
    >>> m = reduced_model(layer_model([0.9], [1.0], dt=1e-3), lag=2)
    >>> round(prediction_error_var(m, model_gain(m)), 12)  # sigma2 (1 + a^2), noise-free
    1.81
    """
    err = float(np.real(model.H @ gain.posterior_cov @ model.H.conj().T)[0, 0])
    if model.formulation == "reduced":
        row = model.C.copy()
        for _ in range(model.lag):
            err += float(np.real(row @ model.Q @ row.conj().T)[0, 0])
            row = row @ model.A
    return err


@dataclass(frozen=True, eq=False)
class BatchGains:
    """Steady-state gains of many reduced models (:func:`steady_state_gains`).

    Attributes
    ----------
    gain : ndarray, complex, shape (M, L)
        Measurement-update gains ``K``, zero on padded layers.
    prior_cov : ndarray, complex, shape (M, L, L)
        DARE solutions ``P``.
    innovation_var : ndarray, shape (M,)
        ``C P C^H + R``.
    residual : ndarray, shape (M,)
        Relative DARE residual ``max|P - Ric(P)| / max|P|`` of each mode.
    n_iter : int
        Newton (Hewer) iterations used (by the slowest mode; each mode stops when its
        step or its Riccati residual falls below the tolerance).
    n_fallback : int
        Modes solved one by one with :func:`scipy.linalg.solve_discrete_are` because the
        batched iteration had not converged.
    """

    gain: np.ndarray
    prior_cov: np.ndarray
    innovation_var: np.ndarray
    residual: np.ndarray
    n_iter: int
    n_fallback: int


def _stein(f: np.ndarray, w: np.ndarray, *, tol: float = 1e-17, max_iter: int = 64) -> np.ndarray:
    """Solve ``X = F X F^H + W`` for a stack of stable ``F`` by squared Smith doubling."""
    x = w.copy()
    fk = f.copy()
    for _ in range(max_iter):
        x = x + fk @ x @ np.conj(np.swapaxes(fk, -1, -2))
        fk = fk @ fk
        if float(np.abs(fk).max(initial=0.0)) < tol:
            break
    return x


def _riccati_residual(
    a: np.ndarray, c: np.ndarray, q: np.ndarray, r: np.ndarray, p: np.ndarray
) -> np.ndarray:
    ap = a[:, :, None] * p  # A P for diagonal A
    apc = np.einsum("mij,mj->mi", ap, c)
    s = np.real(np.einsum("mi,mij,mj->m", c, p, c)) + r
    s = np.where(s > 0, s, 1.0)
    ric = (
        ap * np.conj(a)[:, None, :] - apc[:, :, None] * np.conj(apc)[:, None, :] / s[:, None, None]
    )
    ric = ric + q
    scale = np.abs(p).max(axis=(1, 2))
    return np.abs(p - ric).max(axis=(1, 2)) / np.where(scale > 0, scale, 1.0)


def steady_state_gains(
    alpha: np.ndarray,
    sigma2: np.ndarray,
    noise_var: float | np.ndarray = 0.0,
    *,
    tol: float = 1e-12,
    max_iter: int = 60,
) -> BatchGains:
    r"""Steady-state Kalman gains of many reduced models at once (vectorised DARE).

    For every mode ``m``: ``A = diag(alpha[m])``, ``C = (1, ..., 1)`` over its layers,
    ``Q = diag(sigma2[m])``, ``R = noise_var[m]`` (:func:`reduced_model`). The DARE is
    solved by Newton's method in Hewer's form, vectorised over modes: from the
    stabilising predictor gain ``L_0 = 0`` (``A`` is stable), each step solves the Stein
    equation ``P = F P F^H + Q + R L L^H`` of the closed loop ``F = A - L C`` (squared
    Smith doubling) and updates ``L = A P C^H / (C P C^H + R)``; Newton converges
    monotonically and quadratically. Modes that have not converged to ``tol`` after
    ``max_iter`` steps are solved with :func:`scipy.linalg.solve_discrete_are`.

    Parameters
    ----------
    alpha : ndarray, complex, shape (M, L)
        AR(1) coefficients; pad modes with fewer layers with zeros (and ``sigma2 = 0``).
    sigma2 : ndarray, shape (M, L)
        Driving-noise variances; a layer with ``alpha == 0`` and ``sigma2 == 0`` is padding.
    noise_var : float or ndarray of shape (M,), optional
        Measurement-noise variances (0 allowed). A mode with ``sigma2 == 0`` and
        ``noise_var == 0`` is identically zero and gets a zero gain.
    tol : float, optional
        Relative DARE residual accepted.
    max_iter : int, optional
        Newton steps before the per-mode fallback.

    Returns
    -------
    BatchGains

    Raises
    ------
    ValueError
        For shapes that do not match, a term with ``|alpha| >= 1``, negative variances,
        or a mode without any layer.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.kalman import steady_state_gains, steady_state_gain
    >>> alpha = np.array([[0.999, 0.99 * np.exp(0.2j)], [0.9, 0.0]])
    >>> sigma2 = np.array([[1.0, 2.0], [1.0, 0.0]])
    >>> batch = steady_state_gains(alpha, sigma2, 0.1)
    >>> one = steady_state_gain(np.diag(alpha[0]), np.ones((1, 2)), np.diag(sigma2[0]), 0.1)
    >>> bool(np.allclose(batch.gain[0], one.gain.ravel(), rtol=1e-10, atol=0))
    True
    >>> # One term: K = P / (P + R), P the positive root of P^2 + P (R (1 - a^2) - q) - q R.
    >>> b = 0.1 * (1 - 0.81) - 1.0
    >>> p = (-b + np.sqrt(b**2 + 0.4)) / 2
    >>> round(float(p / (p + 0.1)), 6), batch.gain[1].round(6).tolist()  # no gain on padding
    (0.914828, [(0.914828+0j), 0j])
    """
    a = np.asarray(alpha, dtype=complex)
    s2 = np.asarray(sigma2, dtype=float)
    if a.ndim != 2 or s2.shape != a.shape:
        raise ValueError(
            f"alpha and sigma2 must be (M, L) arrays of one shape, got {a.shape} and {s2.shape}"
        )
    n_modes, width = a.shape
    r = np.broadcast_to(np.asarray(noise_var, dtype=float), (n_modes,)).copy()
    if np.any(~np.isfinite(r)) or np.any(r < 0):
        raise ValueError("noise_var must be finite and >= 0")
    if np.any(np.abs(a) >= 1):
        raise ValueError("every |alpha| must be < 1 (stable AR(1) terms)")
    if np.any(s2 < 0) or not np.all(np.isfinite(s2)):
        raise ValueError("sigma2 must be finite and >= 0")
    valid = (a != 0) | (s2 > 0)
    if not np.all(valid.any(axis=1)):
        raise ValueError("every mode needs at least one layer (nonzero alpha or sigma2)")
    # Homogeneous in (Q, R, P): solve each mode at unit scale.
    scale = np.maximum(s2.max(axis=1), r)
    scale = np.where(scale > 0, scale, 1.0)
    s2n = s2 / scale[:, None]
    rn = r / scale
    c = valid.astype(complex)
    q = np.zeros((n_modes, width, width), dtype=complex)
    q[:, np.arange(width), np.arange(width)] = s2n
    # Open-loop covariance (gain 0) starts Newton's iteration.
    p = np.zeros_like(q)
    p[:, np.arange(width), np.arange(width)] = s2n / (1 - np.abs(a) ** 2)
    eye = np.eye(width)
    n_iter = 0
    # Only the modes that have not converged iterate on, and a mode also stops once its
    # Riccati residual is below tol (with poles close to the unit circle P is large and
    # its rounding keeps the step above tol): on PFC's models with nearly undamped layer
    # terms, iterating every mode until every step was below tol ran to the cap.
    active = np.arange(n_modes)
    for n_iter in range(1, max_iter + 1):  # noqa: B007
        pa, aa, ca, qa, ra = p[active], a[active], c[active], q[active], rn[active]
        pc = np.einsum("mij,mj->mi", pa, ca)
        s = np.real(np.einsum("mi,mi->m", np.conj(ca), pc)) + ra
        s = np.where(s > 0, s, 1.0)  # a silent mode (no noise at all) stays at P = 0
        lp = aa * pc / s[:, None]  # predictor gain A P C^H / S
        f = aa[:, :, None] * eye - lp[:, :, None] * ca[:, None, :]
        w = qa + ra[:, None, None] * lp[:, :, None] * np.conj(lp)[:, None, :]
        p_new = _stein(f, w)
        p_new = (p_new + np.conj(np.swapaxes(p_new, -1, -2))) / 2
        size = np.abs(p_new).max(axis=(1, 2))
        change = np.abs(p_new - pa).max(axis=(1, 2)) / np.where(size > 0, size, 1.0)
        p[active] = p_new
        done = change < tol
        if not np.all(done):
            done |= _riccati_residual(aa, ca, qa, ra, p_new) < tol
        active = active[~done]
        if active.size == 0:
            break
    residual = _riccati_residual(a, c, q, rn, p)
    bad = np.flatnonzero(~(residual < max(tol * 100, 1e-10)))
    for m in bad:
        sel = valid[m]
        one = steady_state_gain(
            np.diag(a[m, sel]), np.ones((1, int(sel.sum()))), np.diag(s2n[m, sel]), rn[m]
        )
        block = np.zeros((width, width), dtype=complex)
        block[np.ix_(sel, sel)] = one.prior_cov
        p[m] = block
    residual = _riccati_residual(a, c, q, rn, p)
    pc = np.einsum("mij,mj->mi", p, c)
    s = np.real(np.einsum("mi,mi->m", np.conj(c), pc)) + rn
    # A mode without any noise (sigma2 = 0 and R = 0) is identically zero: no gain.
    silent = ~(s > 0)
    gain = pc / np.where(silent, 1.0, s)[:, None]
    gain[silent] = 0.0
    return BatchGains(
        gain=gain,
        prior_cov=p * scale[:, None, None],
        innovation_var=s * scale,
        residual=residual,
        n_iter=n_iter,
        n_fallback=int(bad.size),
    )
