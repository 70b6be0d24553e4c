"""The AR(1) density seen through the Welch window, and its batched least-squares fit."""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.signal
import scipy.special
import scipy.stats
from scipy.optimize import OptimizeWarning, curve_fit

from ..core.validation import check_int, check_positive
from .psd import WindowLike

__all__ = ["ar1_welch_psd"]


def _window_mask(y: np.ndarray, valid: np.ndarray, half: int) -> np.ndarray:
    """Bins of each candidate's window that belong to its peak.

    ``y`` and ``valid`` have shape (n_cand, 2 half + 1), centre at ``half``. On each side
    the window follows the strictly decreasing run away from the maximum. Where the run
    ends because the PSD rises again, its last bin is a valley shared with the
    neighbouring feature and is dropped, unless it is the only bin on that side.
    """
    rows = np.arange(y.shape[0])
    mask = np.zeros_like(valid)
    mask[:, half] = valid[:, half]
    for side in (1, -1):
        offsets = half + side * np.arange(1, half + 1)
        decreasing = valid[:, offsets] & (y[:, offsets] < y[:, offsets - side])
        run = np.cumprod(decreasing, axis=1).astype(bool)
        length = run.sum(axis=1)
        last = offsets[np.maximum(length - 1, 0)]
        after = np.clip(last + side, 0, 2 * half)
        rises = (length < half) & valid[rows, after] & (y[rows, after] >= y[rows, last])
        drop = rises & (length >= 2)
        run[rows[drop], length[drop] - 1] = False
        mask[:, offsets] = run
    return mask


class _WelchKernel:
    r"""The expected Welch estimate of an AR(1) density, for one window and segment length.

    For a segment window ``h`` and ``g(m) = sum_t h_t h_{t+m}``, scipy's density scaling
    gives ``E[S_hat(nu)] = dt / sum(h^2) * sum_m g(m) R(m) exp(-i w m)`` with the AR(1)
    autocovariance ``R(m) = var a^m`` (``m >= 0``), i.e.
    ``dt var / sum(h^2) * (g(0) + 2 Re G(a exp(-i w)))``, ``G(z) = sum_{m=1}^{N-1} g(m) z^m``.
    For a cosine-sum window (Hamming, Hann, Blackman, boxcar)
    ``h_t = sum_q c_q exp(2 pi i q t / N)`` over a few ``q``, and ``G`` reduces to the
    geometric sums ``S1(w) = sum_{m=1}^{N-1} w^m`` and ``S2(w) = sum (N - m) w^m`` at
    ``w = z exp(2 pi i j / N)``; ``expm1`` keeps them accurate for ``|a|`` near 1.
    Other windows fall back to the direct sum over ``m``.
    """

    def __init__(self, window: WindowLike, nperseg: int) -> None:
        win = scipy.signal.get_window(window, nperseg)
        n = nperseg
        self.n = n
        self.energy = float(np.sum(win**2))
        self.g = np.correlate(win, win, "full")[n - 1 :]
        spectrum = np.fft.fft(win) / n
        index = np.rint(np.fft.fftfreq(n, 1.0 / n)).astype(int)
        support = np.abs(spectrum) > 1e-12 * np.abs(spectrum).max()
        self.closed = int(support.sum()) <= 9
        if not self.closed:
            return
        c = {int(q): complex(v) for q, v in zip(index[support], spectrum[support], strict=True)}
        shifts = sorted(set(c) | {-q for q in c})

        def beta(j: int) -> complex:
            return np.exp(2j * np.pi * j / n)

        coef_s2, coef_s1 = [], []
        for j in shifts:
            coef_s2.append(c.get(-j, 0.0) * c.get(j, 0.0))
            b = 0.0j
            if j in c:
                b += sum(c[q] * c[j] / (1 - beta(q + j)) for q in c if (q + j) % n)
            if -j in c:
                b -= sum(c[-j] * c[q] / (1 - beta(q - j)) for q in c if (q - j) % n)
            coef_s1.append(b)
        self.shift = 2j * np.pi * np.array(shifts, dtype=float)[:, None] / n
        self.beta = np.exp(self.shift)
        self.coef_s2 = np.array(coef_s2)[:, None]
        self.coef_s1 = np.array(coef_s1)[:, None]

    def shape(self, radius: np.ndarray | float, offset: np.ndarray) -> np.ndarray:
        """``K = g(0) + 2 Re G(r exp(-i offset))`` for offsets ``w - w0`` in rad/frame."""
        return self.shape_and_grad(radius, offset, grad=False)[0]

    def shape_and_grad(
        self, radius: np.ndarray | float, offset: np.ndarray, *, grad: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """``K``, and with ``grad`` its derivatives ``dK/dr`` and ``dK/d(offset)``."""
        offset = np.asarray(offset, dtype=float)
        log_z = np.log(radius) - 1j * offset
        shape = log_z.shape
        flat = log_z.ravel()
        n = self.n
        if not self.closed:
            m = np.arange(1, n)
            total = np.empty(flat.size, dtype=complex)
            dg = np.empty(flat.size, dtype=complex) if grad else None
            step = max(1, 2**22 // n)  # bounds the (points, N) table of powers
            for start in range(0, flat.size, step):
                part = flat[start : start + step]
                powers = np.exp(np.multiply.outer(part, m))  # z^m
                total[start : start + step] = powers @ self.g[1:]
                if dg is not None:  # dG/dz = sum m g(m) z^(m - 1)
                    dg[start : start + step] = (powers @ (m * self.g[1:])) / np.exp(part)
        else:
            log_w = flat[None, :] + self.shift
            w = np.exp(log_w)
            one_minus = -np.expm1(log_w)
            w_n1_minus_1 = np.expm1((n - 1) * log_w)
            s1 = w * w_n1_minus_1 / -one_minus
            rest = (n - 1) - s1
            s2 = w * rest / one_minus
            total = np.sum(self.coef_s2 * s2 + self.coef_s1 * s1, axis=0)
            dg = None
            if grad:
                w_n1 = w_n1_minus_1 + 1
                ds1 = (1 - n * w_n1 + (n - 1) * w_n1 * w) / one_minus**2
                ds2 = (rest - w * ds1 + s2) / one_minus
                # dG/dz = sum_j beta_j (A_j S2'(z beta_j) + B_j S1'(z beta_j))
                dg = np.sum(self.beta * (self.coef_s2 * ds2 + self.coef_s1 * ds1), axis=0)
        k_val = (self.g[0] + 2 * np.real(total)).reshape(shape)
        if not grad or dg is None:
            return k_val, None, None
        z = np.exp(flat)
        radius_arr = np.abs(z)
        d_r = (2 * np.real(dg * z / radius_arr)).reshape(shape)
        d_off = (2 * np.real(dg * (-1j) * z)).reshape(shape)
        return k_val, d_r, d_off


@functools.lru_cache(maxsize=16)
def _kernel(window: WindowLike, nperseg: int) -> _WelchKernel:
    return _WelchKernel(window, nperseg)


def ar1_welch_psd(
    freqs_hz: np.ndarray | float,
    alpha: complex,
    sigma2: float,
    *,
    dt: float,
    nperseg: int,
    window: WindowLike = "hamming",
) -> np.ndarray:
    r"""Expected Welch estimate (per Hz) of the AR(1) density :func:`ar1_psd`.

    The AR(1) density seen through the segment window: what :func:`mode_psd` returns on
    average for an AR(1) series. It is the true density convolved with the window's
    spectral kernel, so it integrates to the same variance ``sigma2 / (1 - |alpha|^2)``,
    but a line narrower than ``fs / nperseg`` takes the window's shape.
    :func:`fit_peaks` fits this model, so that its ``|a|`` describes the process and not
    the window.

    Parameters
    ----------
    freqs_hz : float or ndarray
        Frequencies in Hz.
    alpha : complex
        AR(1) coefficient, ``|alpha| < 1``.
    sigma2 : float
        Driving-noise variance per frame.
    dt : float
        Frame time in seconds.
    nperseg : int
        Welch segment length.
    window : str, optional
        Window name (:func:`scipy.signal.get_window`), ``"hamming"`` by default.

    Returns
    -------
    ndarray
        Expected density per Hz, shaped like ``freqs_hz``.

    Raises
    ------
    ValueError
        If ``|alpha|`` is not in (0, 1), ``dt <= 0`` or ``nperseg < 8``.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> dt, a = 1e-3, 0.9999 * np.exp(2j * np.pi * 100.0 * 1e-3)
    >>> f = np.fft.fftfreq(256, d=dt)
    >>> welch = lf.pfc.ar1_welch_psd(f, a, 1.0, dt=dt, nperseg=256)
    >>> round(float(welch.sum() * (f[1] - f[0])), 3), round(1 / (1 - float(abs(a)) ** 2), 3)
    (5000.25, 5000.25)
    """
    dt = check_positive(dt, "dt")
    nperseg = check_int(nperseg, "nperseg", minimum=8)
    radius = abs(complex(alpha))
    if not 0 < radius < 1:
        raise ValueError(f"alpha must satisfy 0 < |alpha| < 1, got {alpha}")
    kernel = _kernel(window, nperseg)
    offset = 2 * np.pi * np.asarray(freqs_hz, dtype=float) * dt - np.angle(alpha)
    variance = float(sigma2) / (1 - radius**2)
    return dt * variance / kernel.energy * kernel.shape(radius, offset)


def _closed_form(
    x_bins: np.ndarray, y: np.ndarray, mask: np.ndarray, nperseg: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    r"""Vectorised linearised fit of the plain AR(1) density to each candidate window.

    ``1/S = c0 + c1 (1 - cos d) + c2 sin d`` is linear in ``c`` (``d`` the offset from the
    window centre in rad/frame), with ``c0 = (1 + r^2 - 2 r cos d0) / A``,
    ``c1 = 2 r cos d0 / A``, ``c2 = -2 r sin d0 / A``; weighted by ``S`` its residuals are
    relative errors. Exact for a noise-free AR(1) density; a start point for the fit of
    the windowed model. Returns the centre offset ``d0`` in bins, ``r = |a|``, the per-Hz
    amplitude ``A = dt sigma2`` and a validity flag.
    """
    d = 2 * np.pi * x_bins / nperseg
    basis = np.stack([np.ones_like(d), 1 - np.cos(d), np.sin(d)], axis=-1)
    scale = np.array([1.0, 1.0 / (1 - np.cos(d[-1])), 1.0 / np.sin(d[-1])])
    weight = np.where(mask, y, 0.0)
    design = basis[None] * scale * weight[..., None]
    target = mask.astype(float)  # weight * (1 / y)
    normal = np.einsum("cij,cik->cjk", design, design)
    rhs = np.einsum("cij,ci->cj", design, target)
    ok = mask.sum(axis=1) >= 3
    with np.errstate(all="ignore"):
        ok &= np.abs(np.linalg.det(normal)) > 1e-300
        normal[~ok] = np.eye(3)
        coef = np.linalg.solve(normal, rhs[..., None])[..., 0] * scale
        c0, c1, c2 = coef[:, 0], coef[:, 1], coef[:, 2]
        d0 = np.arctan2(-c2, c1)
        rho = np.hypot(c1, c2) / 2
        g = c0 / rho + 2 * np.cos(d0)
        r = (g - np.sqrt(g**2 - 4)) / 2
        amp = r / rho
        ok &= (rho > 0) & (g > 2) & np.isfinite(r) & np.isfinite(amp) & (amp > 0)
    return d0 * nperseg / (2 * np.pi), r, amp, ok


class _PeakModel:
    """Log of the windowed AR(1) density on bin offsets, for ``curve_fit``.

    Parameters ``(d0, u, log_amp)``: centre offset in bins, ``|a| = lo + (hi - lo)
    sigmoid(u)`` (kept inside ``alpha_range``), and ``log(dt sigma2)``.
    """

    def __init__(self, kernel: _WelchKernel, lo: float, hi: float) -> None:
        self.kernel, self.lo, self.hi = kernel, lo, hi

    def radius(self, u: float) -> float:
        if u == math.inf:
            return self.hi
        return self.lo + (self.hi - self.lo) / (1.0 + math.exp(-min(max(u, -700.0), 700.0)))

    def u_of(self, radius: float) -> float:
        frac = min(max((radius - self.lo) / (self.hi - self.lo), 1e-6), 1 - 1e-6)
        return math.log(frac / (1 - frac))

    def __call__(self, x: np.ndarray, d0: float, u: float, log_amp: float) -> np.ndarray:
        r = self.radius(u)
        offset = 2 * np.pi * (x - d0) / self.kernel.n
        shape = self.kernel.shape(r, offset)
        return log_amp - math.log((1 - r**2) * self.kernel.energy) + np.log(shape)

    def radii(self, u: np.ndarray) -> np.ndarray:
        """:meth:`radius` for an array of ``u`` (``u = inf`` gives ``hi``)."""
        return self.lo + (self.hi - self.lo) / (1.0 + np.exp(-np.clip(u, -700.0, 700.0)))

    def value_and_jacobian(
        self, x: np.ndarray, d0: Any, u: Any, log_amp: Any
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`__call__` and :meth:`jacobian` from one kernel evaluation.

        ``x`` has shape (..., n_points); the parameters are scalars or arrays of shape
        (...), one per row. Returns the values (..., n_points) and the derivatives by
        ``(d0, u, log_amp)``, (..., n_points, 3).
        """
        d0, u, log_amp = (np.asarray(v, dtype=float)[..., None] for v in (d0, u, log_amp))
        r = self.radii(u)
        offset = 2 * np.pi * (x - d0) / self.kernel.n
        k_val, d_r, d_off = self.kernel.shape_and_grad(r, offset)
        assert d_r is not None and d_off is not None
        value = log_amp - np.log((1 - r**2) * self.kernel.energy) + np.log(k_val)
        sig = (r - self.lo) / (self.hi - self.lo)
        dr_du = (self.hi - self.lo) * sig * (1 - sig)
        out = np.empty((*value.shape, 3))
        out[..., 0] = d_off / k_val * (-2 * np.pi / self.kernel.n)
        out[..., 1] = (2 * r / (1 - r**2) + d_r / k_val) * dr_du
        out[..., 2] = 1.0
        return value, out

    def fit(
        self,
        x: np.ndarray,
        y: np.ndarray,
        p0: tuple[float, float, float],
        *,
        fixed_d0: bool = False,
        fixed_radius: float | None = None,
    ) -> tuple[float, float, float] | None:
        """``curve_fit`` on log densities; ``(d0, |a|, dt sigma2)`` or None on failure.

        ``fixed_d0`` holds the centre at 0 (the DC layer); ``fixed_radius`` holds ``|a|``
        at ``hi`` (a peak with only two bins in its core: narrower than the resolution).
        """
        free = [not fixed_d0, fixed_radius is None, True]

        def full(p: Sequence[float]) -> tuple[float, float, float]:
            it = iter(p)
            d0 = next(it) if free[0] else 0.0
            u = next(it) if free[1] else math.inf
            return d0, u, next(it)

        cache: dict[tuple[float, ...], tuple[np.ndarray, np.ndarray]] = {}

        def evaluate(p: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
            # curve_fit asks for the model and the Jacobian at the same point: compute both.
            key = tuple(p)
            if key not in cache:
                cache.clear()
                d0, u, log_amp = full(p)
                value, jacobian = self.value_and_jacobian(x, d0, min(u, 700.0), log_amp)
                cache[key] = (value, jacobian[:, free])
            return cache[key]

        def model(xx: np.ndarray, *p: float) -> np.ndarray:
            return evaluate(p)[0]

        def jac(xx: np.ndarray, *p: float) -> np.ndarray:
            return evaluate(p)[1]

        start = [v for v, keep in zip(p0, free, strict=True) if keep]
        try:
            with warnings.catch_warnings():
                # An exactly determined fit has no covariance estimate: not a failure.
                warnings.simplefilter("ignore", OptimizeWarning)
                with np.errstate(all="ignore"):
                    popt, _ = curve_fit(
                        model, x, np.log(y), p0=start, jac=jac, method="lm", maxfev=600
                    )
        except (RuntimeError, ValueError, np.linalg.LinAlgError):
            return None
        values = [float(v) for v in popt]
        if not all(math.isfinite(v) for v in values):
            return None
        d0, u, log_amp = full(values)
        return d0, self.radius(u), math.exp(log_amp)

    def fit_pair(
        self, x: np.ndarray, y: np.ndarray, centre: float, p0: tuple[float, ...]
    ) -> tuple[float, float, float] | None:
        """Joint fit of a DC layer (centre 0) and a layer near ``centre`` (bins).

        ``p0 = (d, u, log_amp, u_dc, log_amp_dc)``, the layer at ``centre + d``. The model
        is the sum of the two windowed densities, fitted on its log. Returns the layer's
        ``(centre + d, |a|, dt sigma2)`` or None on failure.
        """

        cache: dict[tuple[float, ...], tuple[np.ndarray, np.ndarray]] = {}
        centres = np.array([centre])

        def evaluate(p: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
            # curve_fit asks for the model and the Jacobian at the same point: compute both.
            key = tuple(p)
            if key not in cache:
                cache.clear()
                value, jac = _pair_value_and_jacobian(self, x[None], centres, np.array([p]))
                cache[key] = (value[0], jac[0])
            return cache[key]

        def model(xx: np.ndarray, *p: float) -> np.ndarray:
            return evaluate(p)[0]

        def jac(xx: np.ndarray, *p: float) -> np.ndarray:
            return evaluate(p)[1]

        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", OptimizeWarning)
                with np.errstate(all="ignore"):
                    popt, _ = curve_fit(
                        model, x, np.log(y), p0=list(p0), jac=jac, method="lm", maxfev=200
                    )
        except (RuntimeError, ValueError, np.linalg.LinAlgError):
            return None
        values = [float(v) for v in popt]
        if not all(math.isfinite(v) for v in values):
            return None
        return centre + values[0], self.radius(values[1]), math.exp(values[2])


def _pair_value_and_jacobian(
    model: _PeakModel, x: np.ndarray, centre: np.ndarray, q: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Log of a layer at ``centre + q[:, 0]`` plus a DC layer, and its Jacobian by
    ``(d, u, log_amp, u_dc, log_amp_dc)``; rows are independent problems."""
    f_layer, j_layer = model.value_and_jacobian(x, centre + q[:, 0], q[:, 1], q[:, 2])
    f_dc, j_dc = model.value_and_jacobian(x, 0.0, q[:, 3], q[:, 4])
    top = np.maximum(f_layer, f_dc)
    w_layer, w_dc = np.exp(f_layer - top), np.exp(f_dc - top)
    total = w_layer + w_dc
    jac = np.concatenate(
        [j_layer * (w_layer / total)[..., None], j_dc[..., 1:] * (w_dc / total)[..., None]],
        axis=-1,
    )
    return top + np.log(total), jac


def _batch_lm(
    evaluate: Any,
    p0: np.ndarray,
    target: np.ndarray,
    weight: np.ndarray,
    frozen: np.ndarray,
    *,
    n_iter: int = 40,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Levenberg-Marquardt for many small independent least-squares problems at once.

    Minimises ``sum(weight * (f(p) - target)^2)`` row by row; ``evaluate(p, rows)``
    returns the values (len(rows), points) and the Jacobian (len(rows), points, params)
    for the parameters ``p`` (len(rows), params) of those rows; ``frozen`` (rows, params)
    marks parameters held at their start. Rows that have converged (an accepted step
    smaller than 1e-6 or decreasing the cost by less than 1e-8 of itself, or a damping
    beyond 1e6) drop out. Returns the parameters and a flag of the rows that ended finite.
    """
    p = np.array(p0, dtype=float)
    rows, n_par = p.shape
    free = ~frozen
    eye = np.eye(n_par)

    def cost_and_parts(
        q: np.ndarray, idx: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        with np.errstate(all="ignore"):
            value, jac = evaluate(q, idx)
            w = weight[idx]
            resid = np.where(w > 0, value - target[idx], 0.0)
            cost = np.sum(w * resid**2, axis=1)
        cost = np.where(np.isfinite(cost), cost, np.inf)
        return cost, resid, jac * (w[..., None] > 0) * free[idx, None, :]

    every = np.arange(rows)
    converged = np.zeros(rows, dtype=bool)
    cost, resid, jac = cost_and_parts(p, every)
    lam = np.full(rows, 1e-3)
    active = np.flatnonzero(np.isfinite(cost))
    for _ in range(n_iter):
        if not active.size:
            break
        j, r = jac[active], resid[active]
        with np.errstate(all="ignore"):
            normal = np.einsum("rpi,rpj->rij", j, j)
            grad = np.einsum("rpi,rp->ri", j, r)
            diag = np.einsum("rii->ri", normal)
            damped = normal + lam[active, None, None] * diag[:, :, None] * eye
            # Frozen (all-zero) columns get a unit diagonal: their step is 0.
            damped += eye * (diag <= 0)[:, :, None]
            damped[~np.isfinite(damped).all(axis=(1, 2))] = eye
            try:
                step = -np.linalg.solve(damped, grad[..., None])[..., 0]
            except np.linalg.LinAlgError:  # one singular row fails all: least-norm steps
                step = -(np.linalg.pinv(damped) @ grad[..., None])[..., 0]
        trial = p[active] + np.where(np.isfinite(step), step, 0.0)
        new_cost, new_resid, new_jac = cost_and_parts(trial, active)
        better = new_cost < cost[active]
        gain = np.where(better, (cost[active] - new_cost) / np.maximum(cost[active], 1e-300), 0)
        win = active[better]
        p[win], resid[win], jac[win] = trial[better], new_resid[better], new_jac[better]
        cost[win] = new_cost[better]
        lam[active] = np.where(better, lam[active] / 3, lam[active] * 4)
        small = np.max(np.abs(np.where(np.isfinite(step), step, 0.0)), axis=1) < 1e-6
        done = (better & ((gain < 1e-8) | small)) | (lam[active] > 1e6)
        converged[active[done]] = True
        active = active[~done]
    return p, np.isfinite(p).all(axis=1) & np.isfinite(cost), converged


def _peak_starts(
    model: _PeakModel,
    x: np.ndarray,
    y: np.ndarray,
    mask: np.ndarray,
    lin: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> np.ndarray:
    """Start points ``(d0, u, log_amp)`` of every candidate, (n_cand, 3).

    The closed-form plain fit's centre and ``|a|`` where valid, else the vertex of a
    parabola through the log of the three central bins and ``|a| = 0.999``; ``u`` kept
    within +-4 (off the flat ends of the sigmoid); the amplitude matches the windowed
    model to the central bin.
    """
    d0_lin, r_lin, _, ok_lin = lin
    half = (x.size - 1) // 2
    ly = np.log(y)
    with np.errstate(all="ignore"):
        curv = ly[:, half - 1] + ly[:, half + 1] - 2 * ly[:, half]
        vertex = np.clip((ly[:, half - 1] - ly[:, half + 1]) / (2 * curv), -0.5, 0.5)
    both = mask[:, half - 1] & mask[:, half + 1] & (curv < 0)
    d0 = np.where(ok_lin, d0_lin, np.where(both, vertex, 0.0))
    r = np.where(ok_lin, r_lin, 0.999)
    frac = np.clip((r - model.lo) / (model.hi - model.lo), 1e-6, 1 - 1e-6)
    u = np.clip(np.log(frac / (1 - frac)), -4.0, 4.0)
    centre = model.value_and_jacobian(np.zeros((y.shape[0], 1)), d0, u, 0.0)[0]
    log_amp = ly[:, half] - centre[:, 0]
    return np.stack([d0, u, log_amp], axis=1)


def _pair_starts(
    model: _PeakModel,
    first: np.ndarray,
    excess: np.ndarray,
    centre: np.ndarray,
    level_at_dc: np.ndarray,
) -> np.ndarray:
    """Start points ``(d, u, log_amp, u_dc, log_amp_dc)`` of joint shoulder fits, (n, 5).

    The layer at ``centre + d`` bins from the fit ``first`` (n, 3) of its excess over the
    mirror image where finite (``u`` kept within +-4), else at ``centre`` with
    ``|a| = 0.999`` and its height the central ``excess``; the DC layer has
    ``|a| = 0.999`` and makes up the rest of the density ``level_at_dc`` at 0 Hz (at
    least a tenth of it).
    """
    n = centre.size
    have = np.isfinite(first[:, 0])
    u999 = model.u_of(0.999)
    d_s = np.where(have, first[:, 0], 0.0)
    u_s = np.where(have, np.clip(first[:, 1], -4.0, 4.0), u999)
    unit = model.value_and_jacobian(np.zeros((n, 1)), 0.0, u_s, 0.0)[0][:, 0]
    la_s = np.where(have, first[:, 2], np.log(excess) - unit)
    at_dc = np.exp(model.value_and_jacobian(np.zeros((n, 1)), centre + d_s, u_s, la_s)[0][:, 0])
    level = np.maximum(level_at_dc - at_dc, 0.1 * level_at_dc)
    unit_dc = model.value_and_jacobian(np.zeros((1, 1)), 0.0, u999, 0.0)[0][0, 0]
    return np.stack([d_s, u_s, la_s, np.full(n, u999), np.log(level) - unit_dc], axis=1)


def _fit_dc_layers(
    model: _PeakModel,
    data: np.ndarray,
    dc: int,
    *,
    half: int,
    core_dex: float,
    dc_alpha: float,
    polish: bool,
    unbias: float,
) -> np.ndarray:
    """The DC layer of every mode of ``data`` (0 Hz at bin ``dc``), fitted.

    A real windowed AR(1) centred at 0 Hz is fitted to the core (within ``half`` bins and
    ``core_dex`` decades of the top) of the symmetric part ``min(S(nu), S(-nu))`` of each
    DC peak, all modes at once by :func:`_batch_lm` and then by ``curve_fit`` where that
    did not converge (always with ``polish``); the level is multiplied by ``unbias``.
    Returns ``(|a|, dt sigma2)`` per mode, NaN where the fit failed.
    """
    dc_fit = np.full((data.shape[0], 2), np.nan)
    lags = np.arange(half + 1)
    sym = np.minimum(data[:, dc + lags], data[:, dc - lags])
    good = (sym > 0) & (sym >= sym[:, :1] * 10.0 ** (-core_dex))
    good = np.cumprod(good, axis=1).astype(bool)
    x_sym = np.concatenate([-lags[:0:-1], lags]).astype(float)
    y_sym = np.concatenate([sym[:, :0:-1], sym], axis=1)
    w_sym = np.concatenate([good[:, :0:-1], good], axis=1)
    rows = np.flatnonzero(good.sum(axis=1) >= 2)
    if not rows.size:
        return dc_fit
    grid = np.broadcast_to(x_sym, (rows.size, x_sym.size))
    u999 = model.u_of(dc_alpha if model.lo < dc_alpha < model.hi else 0.999)
    unit = model.value_and_jacobian(np.zeros((1, 1)), 0.0, u999, 0.0)[0][0, 0]
    start = np.stack(
        [np.zeros(rows.size), np.full(rows.size, u999), np.log(sym[rows, 0]) - unit], axis=1
    )
    frozen = np.zeros((rows.size, 3), dtype=bool)
    frozen[:, 0] = True
    params, ok, conv = _batch_lm(
        lambda q, idx: model.value_and_jacobian(grid[idx], 0.0, q[:, 1], q[:, 2]),
        start,
        np.log(np.where(w_sym[rows], y_sym[rows], 1.0)),
        w_sym[rows].astype(float),
        frozen,
    )
    for i in np.flatnonzero(ok).tolist():
        row = int(rows[i])
        u, log_amp = float(params[i, 1]), float(params[i, 2])
        res: tuple[float, float, float] | None = (0.0, model.radius(u), math.exp(log_amp))
        if polish or not conv[i]:
            sel = w_sym[row]
            refined = model.fit(x_sym[sel], y_sym[row, sel], (0.0, u, log_amp), fixed_d0=True)
            res = refined if refined is not None else res
        assert res is not None
        dc_fit[row] = (res[1], res[2] * unbias)
    return dc_fit
