"""Gain, phase, modulus and delay margins, vectorised over modes."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.validation import check_int
from ..predictors.base import ModeLike, Predictor
from .filters import _Bank, _check_gain, _filter_of, _lag_of, _loop_poles

__all__ = ["StabilityMargins", "stability_margins"]


# Bisection steps when refining a crossing bracketed on the grid: a bracket of at most
# 2 pi / n_grid shrinks by 2**-48, to machine precision in frequency.
_BISECT_STEPS = 48


# |1 - z^-lag H| below this at a phase crossing means the crossing is a pole of L (the
# Nyquist curve passing through infinity), not a finite gain limit.
_POLE_TOL = 1e-9


# --------------------------------------------------------------------------------------
# Stability margins, vectorised over modes
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class StabilityMargins:
    """Stability margins of ``L = g z**-lag K`` on one mode.

    Attributes
    ----------
    gain_margin : float
        Critical gain factor at a crossing of the negative real axis by ``L``, chosen as
        :func:`control.stability_margins` does: the one closest to 1 on a log scale
        (``inf`` without a crossing). For a stable loop with only upper limits it is
        :attr:`gain_margin_upper`: the DM gain may grow by this factor.
    phase_margin_deg : float
        The smallest phase lag (degrees) that takes ``L`` through -1 at a gain crossover:
        ``180 + arg L`` at a crossover at positive frequency, ``180 - arg L`` at one at
        negative frequency (where a delay raises the phase), taken in [0, 360) and
        reported in (-180, 180]; ``inf`` if ``|L|`` never crosses 1. For stable SISO
        loops it is python-control's phase margin (which takes the crossover of smallest
        ``|180 + arg L|``; the two differ only for unstable or unusual loops).
    modulus_margin : float
        ``min |1 + L| = 1 / max |S|`` over the unit circle.
    gain_crossover_hz : float
        Frequency (Hz) of the phase margin; NaN without a crossover.
    phase_crossover_hz : float
        Frequency (Hz) of the gain margin; NaN without a crossing.
    stable : bool
        Closed-loop poles strictly inside the unit circle (from the poles).
    gain_margin_upper : float
        Smallest critical gain factor above 1 (``inf`` if none): a nominally stable
        loop stays stable for DM gains up to ``dm_gain * gain_margin_upper``.
    gain_margin_lower : float
        Largest critical gain factor below 1 (0 if none).
    modulus_crossover_hz : float
        Frequency (Hz) where ``|1 + L|`` is smallest.
    spectral_radius : float
        Largest closed-loop pole modulus.
    delay_margin_frames : float
        Extra delay, in frames, that takes the loop to the stability limit: the smallest
        ``phase lag / |w|`` over the gain crossovers (``inf`` without one).
    dm_gain : float
        The DM gain ``g`` the margins refer to.

    Frequencies are signed for complex filters and in ``[0, 1/(2 dt)]`` for real ones.
    """

    gain_margin: float
    phase_margin_deg: float
    modulus_margin: float
    gain_crossover_hz: float
    phase_crossover_hz: float
    stable: bool
    gain_margin_upper: float
    gain_margin_lower: float
    modulus_crossover_hz: float
    spectral_radius: float
    delay_margin_frames: float
    dm_gain: float


def _grid(
    roots: np.ndarray, n_grid: int
) -> np.ndarray:  # (B, R) roots -> (B, F) sorted angles in [-pi, pi)
    base = np.linspace(-np.pi, np.pi, n_grid, endpoint=False)
    # Points around the angle of every root near the unit circle, at offsets scaled by its
    # distance to the circle: the response varies on that scale there, so crossings that
    # the uniform grid would straddle are resolved.
    offsets = np.array([0.0, 0.1, 0.3, 0.6, 1.0, 1.6, 2.5, 4.0, 7.0, 12.0, 20.0, 35.0, 60.0])
    offsets = np.concatenate([offsets, -offsets[1:]])
    radius = np.abs(roots)
    dist = np.abs(1.0 - radius)
    # Farther roots shape the response on scales the uniform grid already resolves.
    near = np.isfinite(radius) & (dist < 20 * np.pi / n_grid)
    dist = np.maximum(dist, 1e-9)
    angles = np.angle(roots)[..., None] + dist[..., None] * offsets
    angles = np.where(near[..., None], angles, 0.0).reshape(roots.shape[0], -1)
    grid = np.concatenate([np.broadcast_to(base, (roots.shape[0], n_grid)), angles], axis=1)
    grid = np.mod(grid + np.pi, 2 * np.pi) - np.pi
    return np.sort(grid, axis=1)


def _wrapped(omega: np.ndarray) -> np.ndarray:
    return np.mod(omega + np.pi, 2 * np.pi) - np.pi


def _rounded(values: np.ndarray) -> np.ndarray:
    """Values rounded to 9 significant digits, so that ties of rounding noise stay ties."""
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = 10.0 ** np.floor(np.log10(np.abs(values)))
        out = np.round(values / scale, 8) * scale
    return np.where(np.isfinite(out), out, values)


def _distinct_neighbours(omega: np.ndarray, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest grid angles strictly below and above ``omega[b, index[b]]``, circularly.

    The grid holds exact duplicates (clusters of coinciding roots), which would otherwise
    give an empty bracket.
    """
    n_rows, n_f = omega.shape
    rows = np.arange(n_rows)
    # Rows live in [-pi, pi): offsetting row b by 8 b keeps the flattened array sorted.
    flat = (omega + 8.0 * rows[:, None]).ravel()
    centre = omega[rows, index]
    key = centre + 8.0 * rows
    below = np.searchsorted(flat, key, side="left") - 1 - rows * n_f
    above = np.searchsorted(flat, key, side="right") - rows * n_f
    lo = np.where(below >= 0, omega[rows, np.clip(below, 0, n_f - 1)], omega[:, -1] - 2 * np.pi)
    hi = np.where(above < n_f, omega[rows, np.clip(above, 0, n_f - 1)], omega[:, 0] + 2 * np.pi)
    return lo, hi


def _bisect(
    fun: Any, rows: np.ndarray, lo: np.ndarray, hi: np.ndarray, steps: int = _BISECT_STEPS
) -> np.ndarray:
    """Zero of ``fun(rows, omega)`` in each ``[lo, hi]`` with a sign change (vectorised)."""
    f_lo = np.sign(fun(rows, lo))
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        f_mid = np.sign(fun(rows, mid))
        left = f_mid == f_lo
        lo = np.where(left, mid, lo)
        hi = np.where(left, hi, mid)
    return 0.5 * (lo + hi)


def _golden(fun: Any, rows: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Minimiser of ``fun(rows, omega)`` in each ``[lo, hi]`` by golden sections."""
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = lo.copy(), hi.copy()
    c, d = b - ratio * (b - a), a + ratio * (b - a)
    fc, fd = fun(rows, c), fun(rows, d)
    for _ in range(60):
        left = fc < fd
        b = np.where(left, d, b)
        a = np.where(left, a, c)
        c_new = b - ratio * (b - a)
        d_new = a + ratio * (b - a)
        c, d = c_new, d_new
        fc, fd = fun(rows, c), fun(rows, d)
    return 0.5 * (a + b)


def _margins_batch(bank: _Bank, lag: int, dm_gain: float, n_grid: int) -> dict[str, np.ndarray]:
    """Margins of every filter of ``bank`` at once.

    Crossings are bracketed on a dense grid (uniform, plus points clustered at the angles
    of the roots near the unit circle) and refined by bisection on the exact response;
    the modulus margin by golden sections (the theory page, docs/theory.rst).
    """
    n_modes = len(bank)
    dt, is_complex = bank.dt, bank.is_complex
    ss = bank.state_space()
    char_roots = _loop_poles(bank, lag, 1.0 - dm_gain)
    radius = np.max(np.abs(char_roots), axis=1, initial=0.0)
    # H's poles, L's poles and the closed-loop poles shape the responses near the circle.
    h_poles = np.linalg.eigvals(ss[0]) if ss[0].shape[1] else np.zeros((n_modes, 0))
    roots = np.concatenate([h_poles, _loop_poles(bank, lag, 1.0), char_roots], axis=1)

    def x_of(rows: np.ndarray, omega: np.ndarray) -> np.ndarray:
        # x = z^-lag H(z), the open-loop prediction's response: L = g x / (1 - x).
        w = np.exp(-1j * omega)
        return w**lag * bank.evaluate(rows, w)

    omega = _grid(roots, n_grid)
    all_rows = np.arange(n_modes)
    x = x_of(all_rows, omega)
    # The grid is circular: close it so that a crossing between -pi and the last point counts.
    omega_c = np.concatenate([omega, omega[:, :1] + 2 * np.pi], axis=1)
    x_c = np.concatenate([x, x[:, :1]], axis=1)

    def brackets(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = np.sign(values)
        change = (s[:, :-1] != s[:, 1:]) & np.isfinite(values[:, :-1]) & np.isfinite(values[:, 1:])
        change &= omega_c[:, 1:] > omega_c[:, :-1]
        rows, cols = np.nonzero(change)
        return rows, cols

    # -- phase crossings: L real and negative <=> Im x = 0 and Re x < |x|^2 -------------
    rows, cols = brackets(x_c.imag)
    w180 = _bisect(
        lambda r, om: x_of(r, om).imag, rows, omega_c[rows, cols], omega_c[rows, cols + 1]
    )
    x180 = x_of(rows, w180)
    with np.errstate(divide="ignore", invalid="ignore"):
        critical = np.abs(1.0 - x180) / (dm_gain * np.abs(x180))  # gain factor k: kL = -1
    keep = (x180.real < np.abs(x180) ** 2) & (np.abs(1.0 - x180) > _POLE_TOL)
    keep &= np.isfinite(critical)
    rows, w180, critical = rows[keep], w180[keep], critical[keep]

    gm = np.full(n_modes, np.inf)
    w_gm = np.full(n_modes, np.nan)
    upper = np.full(n_modes, np.inf)
    lower = np.zeros(n_modes)
    with np.errstate(divide="ignore"):
        dist_log = np.abs(np.log(critical))
    # Per mode, the crossing closest to 1 first; among equal ones (to rounding) the lowest
    # |frequency|, as python-control does.
    order = np.lexsort((np.abs(_wrapped(w180)), _rounded(dist_log), rows))
    first = np.ones(order.size, dtype=bool)
    first[1:] = rows[order][1:] != rows[order][:-1]
    best = order[first]
    gm[rows[best]] = critical[best]
    w_gm[rows[best]] = w180[best]
    above = critical > 1.0
    np.minimum.at(upper, rows[above], critical[above])
    np.maximum.at(lower, rows[~above], critical[~above])

    # -- gain crossovers: |g x| = |1 - x| -------------------------------------------------
    def mag(r: np.ndarray, om: np.ndarray) -> np.ndarray:
        xx = x_of(r, om)
        return (dm_gain * np.abs(xx)) ** 2 - np.abs(1.0 - xx) ** 2

    values = (dm_gain * np.abs(x_c)) ** 2 - np.abs(1.0 - x_c) ** 2
    rows, cols = brackets(values)
    wc = _bisect(mag, rows, omega_c[rows, cols], omega_c[rows, cols + 1])
    xc = x_of(rows, wc)
    with np.errstate(divide="ignore", invalid="ignore"):
        loop = dm_gain * xc / (1.0 - xc)
    # The phase lag that takes L(e^{iw}) to -1, in [0, 360) degrees. A delay lowers the
    # phase at positive frequencies and raises it at negative ones (where a complex mode may
    # cross over), so the lag is measured in the delay's direction.
    direction = np.where(_wrapped(wc) < 0, -1.0, 1.0)
    lag_deg = np.remainder(direction * np.angle(loop, deg=True) + 180.0, 360.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        delay = np.where(lag_deg > 0, np.radians(lag_deg) / np.abs(_wrapped(wc)), 0.0)
    pm = np.full(n_modes, np.inf)
    w_pm = np.full(n_modes, np.nan)
    order = np.lexsort((np.abs(_wrapped(wc)), _rounded(lag_deg), rows))
    first = np.ones(order.size, dtype=bool)
    first[1:] = rows[order][1:] != rows[order][:-1]
    best = order[first]
    pm[rows[best]] = np.where(lag_deg[best] > 180.0, lag_deg[best] - 360.0, lag_deg[best])
    w_pm[rows[best]] = wc[best]
    delay_margin = np.full(n_modes, np.inf)
    np.minimum.at(delay_margin, rows, np.where(np.isfinite(delay), delay, np.inf))

    # -- modulus margin: min |1 + L| = min |1 - x + g x| / |1 - x| --------------------------
    def dist(r: np.ndarray, om: np.ndarray) -> np.ndarray:
        xx = x_of(r, om)
        with np.errstate(divide="ignore", invalid="ignore"):
            d = np.abs(1.0 - xx + dm_gain * xx) / np.abs(1.0 - xx)
        return np.where(np.isfinite(d), d, np.inf)

    with np.errstate(divide="ignore", invalid="ignore"):
        d_grid = np.abs(1.0 - x + dm_gain * x) / np.abs(1.0 - x)
    d_grid = np.where(np.isfinite(d_grid), d_grid, np.inf)
    i_min = np.argmin(d_grid, axis=1)
    lo, hi = _distinct_neighbours(omega, i_min)
    w_mm = _golden(dist, all_rows, lo, hi)
    mm = np.minimum(dist(all_rows, w_mm), d_grid[all_rows, i_min])
    w_mm = np.where(mm < d_grid[all_rows, i_min], w_mm, omega[all_rows, i_min])

    def hz(om: np.ndarray) -> np.ndarray:
        f = _wrapped(om) / (2 * np.pi * dt)
        return np.where(is_complex, f, np.abs(f))

    return {
        "gain_margin": gm,
        "phase_margin_deg": pm,
        "modulus_margin": mm,
        "gain_crossover_hz": hz(w_pm),
        "phase_crossover_hz": hz(w_gm),
        "stable": radius < 1.0,
        "gain_margin_upper": upper,
        "gain_margin_lower": lower,
        "modulus_crossover_hz": hz(w_mm),
        "spectral_radius": radius,
        "delay_margin_frames": delay_margin,
    }


def stability_margins(
    p: Predictor, *, mode: ModeLike, dm_gain: float = 1.0, n_grid: int = 2048
) -> StabilityMargins:
    """Gain, phase and modulus margins of a fitted predictor's loop on one mode.

    Parameters
    ----------
    p : Predictor
        A fitted predictor.
    mode : (k, l) or int
        Fourier mode for Screens, column index for Modes.
    dm_gain : float, optional
        DM/WFS gain ``g`` of the plant (default 1).
    n_grid : int, optional
        Uniform frequency points over the circle before the refinement (default 2048).

    Returns
    -------
    StabilityMargins

    Raises
    ------
    ValueError
        For a ``dm_gain`` that is not positive or ``n_grid < 16``.

    References
    ----------
    .. [Skogestad2005] S. Skogestad, I. Postlethwaite, *Multivariable Feedback Control*,
       2nd ed., Wiley (2005), ch. 2.4 (gain, phase and modulus margins).

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> p = lf.LeakyIntegrator(gain=0.4, lag=2).fit(lf.Modes(np.zeros((4, 1)), dt=5e-4))
    >>> m = lf.stability_margins(p, mode=0)
    >>> round(m.gain_margin, 9), round(m.phase_crossover_hz, 6), m.stable  # z^2 - z + 0.4
    (2.5, 333.333333, True)
    """
    dm_gain = _check_gain(dm_gain)
    n_grid = check_int(n_grid, "n_grid", minimum=16)
    filt = _filter_of(p, mode)
    out = _margins_batch(_Bank.of([filt]), _lag_of(p), dm_gain, n_grid)
    values = {k: v[0].item() for k, v in out.items()}
    return StabilityMargins(**values, dm_gain=dm_gain)
