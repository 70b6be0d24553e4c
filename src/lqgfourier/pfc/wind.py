"""Wind layers identified jointly from the fitted peaks of all modes.

A frozen-flow layer of velocity ``(vx, vy)`` puts the peak of mode ``(k, l)`` at
``nu = -(k vx + l vy) / D``, so each fitted peak constrains the velocity to a line in the
velocity plane; :func:`identify_layers` finds where the lines of many modes cross (see
the theory page, docs/theory.rst).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.validation import check_int, check_positive
from .peaks import Peak, PeakFit

__all__ = ["WindLayer", "identify_layers"]


@dataclass(frozen=True)
class WindLayer:
    """One frozen-flow layer identified from the modes' PSD peaks.

    Attributes
    ----------
    vx, vy : float
        Velocity in m/s; the turbulence moves towards +x/+y (see the conventions page,
        docs/conventions.rst).
    power_share : float
        Share of the variance of all fitted peaks that the layer's peaks carry, in [0, 1].
    n_modes : int
        Number of modes with a fitted peak within the tolerance of the layer's frequency.
    alpha_abs : float
        Median ``|a|`` of those peaks (used by :func:`layer_peaks`).
    rms_residual_hz : float
        RMS of ``nu_peak - nu_layer`` over those peaks, Hz.
    """

    vx: float
    vy: float
    power_share: float
    n_modes: int
    alpha_abs: float
    rms_residual_hz: float

    @property
    def speed(self) -> float:
        """Wind speed in m/s."""
        return math.hypot(self.vx, self.vy)

    @property
    def direction_deg(self) -> float:
        """Direction of motion in degrees, counter-clockwise from +x."""
        return math.degrees(math.atan2(self.vy, self.vx))

    def frequency_hz(self, k: Any, l: Any, diameter: float) -> np.ndarray:
        """The layer's frequency ``-(k vx + l vy) / diameter`` in mode(s) ``(k, l)``.

        Parameters
        ----------
        k, l : int or array_like of int
            Mode indices, broadcast together.
        diameter : float
            Side of the grid in metres.

        Returns
        -------
        ndarray
            Frequency in Hz.

        Examples
        --------
        >>> from lqgfourier.pfc import WindLayer
        >>> float(WindLayer(2.0, 13.5, 1.0, 1, 0.99, 0.0).frequency_hz(-19, -15, 8.0))
        30.0625
        """
        return -(np.asarray(k) * self.vx + np.asarray(l) * self.vy) / diameter


@dataclass(frozen=True)
class _PeakArrays:
    k: np.ndarray
    l: np.ndarray
    nu: np.ndarray
    variance: np.ndarray
    alpha_abs: np.ndarray
    mode: np.ndarray


def _flatten(peaks: PeakFit | Iterable[Any]) -> list[Peak]:
    if isinstance(peaks, PeakFit):
        return list(peaks.all_peaks())
    out: list[Peak] = []
    for item in peaks:
        if isinstance(item, Peak):
            out.append(item)
        else:
            for p in item:
                if not isinstance(p, Peak):
                    raise ValueError(
                        f"peaks must hold lqgfourier.pfc.Peak objects, got {type(p).__name__}"
                    )
                out.append(p)
    return out


def _fitted_arrays(peaks: PeakFit | Iterable[Any], n: int | None) -> _PeakArrays:
    flat = [p for p in _flatten(peaks) if p.kind == "fit"]
    if n is not None:
        # k or l = -n/2 is its own alias (+n/2): the sign of its wind frequency is ambiguous.
        flat = [p for p in flat if abs(p.k) < n / 2 and abs(p.l) < n / 2]
    modes: dict[tuple[int, int], int] = {}
    ids = [modes.setdefault((p.k, p.l), len(modes)) for p in flat]
    return _PeakArrays(
        k=np.array([p.k for p in flat], dtype=float),
        l=np.array([p.l for p in flat], dtype=float),
        nu=np.array([p.freq_hz for p in flat], dtype=float),
        variance=np.array([p.variance for p in flat], dtype=float),
        alpha_abs=np.array([p.alpha_abs for p in flat], dtype=float),
        mode=np.array(ids, dtype=int),
    )


def _accumulate(
    pa: _PeakArrays, active: np.ndarray, grid: np.ndarray, diameter: float, tol_hz: float
) -> np.ndarray:
    """Hough accumulator ``acc[i, j]``: active peaks within ``tol_hz`` of the frequency
    predicted at ``(vx, vy) = (grid[i], grid[j])``.

    Each peak's band ``|k vx + l vy + D nu| <= D tol`` is rasterised along the axis in
    which it is less steep (one interval per grid line of the other axis) with a
    difference array, so the cost is O(peaks x grid side), not O(peaks x grid cells).
    """
    n_v = grid.size
    step = grid[1] - grid[0]
    k, l, rhs = pa.k[active], pa.l[active], -diameter * pa.nu[active]
    width = diameter * tol_hz
    acc = np.zeros((n_v, n_v))
    for along_vy in (True, False):
        # along_vy: |l| >= |k|; for each vx line fill the vy interval of the band.
        sel = (np.abs(l) >= np.abs(k)) if along_vy else (np.abs(k) > np.abs(l))
        sel &= (k != 0) | (l != 0)
        if not sel.any():
            continue
        a = (l if along_vy else k)[sel][:, None]  # coefficient of the filled axis
        b = (k if along_vy else l)[sel][:, None]  # coefficient of the iterated axis
        r = rhs[sel][:, None]
        ends = np.stack([(r - b * grid - width) / a, (r - b * grid + width) / a])
        lo = np.ceil((ends.min(axis=0) - grid[0]) / step - 1e-9).astype(int)
        hi = np.floor((ends.max(axis=0) - grid[0]) / step + 1e-9).astype(int)
        lo, hi = np.clip(lo, 0, n_v), np.clip(hi, -1, n_v - 1)
        ok = hi >= lo
        line = np.broadcast_to(np.arange(n_v), lo.shape)
        size = n_v * (n_v + 1)
        diff = np.bincount((line * (n_v + 1) + lo)[ok], minlength=size) - np.bincount(
            (line * (n_v + 1) + hi + 1)[ok], minlength=size
        )
        counts = np.cumsum(diff.reshape(n_v, n_v + 1), axis=1)[:, :n_v]
        acc += counts if along_vy else counts.T
    return acc


def _refine(
    pa: _PeakArrays, active: np.ndarray, v0: tuple[float, float], diameter: float, tol_hz: float
) -> tuple[float, float, np.ndarray]:
    """Least-squares ``(vx, vy)`` over the active peaks within ``tol_hz`` of the layer."""
    vx, vy = v0
    members = np.zeros_like(active)
    for _ in range(5):
        resid = pa.nu + (pa.k * vx + pa.l * vy) / diameter
        new = active & (np.abs(resid) <= tol_hz)
        if new.sum() < 2:
            break
        design = np.stack([pa.k[new], pa.l[new]], axis=1)
        sol, *_ = np.linalg.lstsq(design, -diameter * pa.nu[new], rcond=None)
        vx, vy = float(sol[0]), float(sol[1])
        if np.array_equal(new, members):
            break
        members = new
    resid = pa.nu + (pa.k * vx + pa.l * vy) / diameter
    members = active & (np.abs(resid) <= tol_hz)
    return vx, vy, members


def identify_layers(
    peaks: PeakFit | Iterable[Any],
    *,
    diameter: float,
    n: int | None = None,
    max_layers: int = 10,
    tolerance_hz: float = 2.0,
    v_max: float = 50.0,
    v_step: float = 0.25,
    min_modes: int | None = None,
    min_fraction: float = 0.2,
) -> list[WindLayer]:
    r"""Identify frozen-flow layers jointly from the fitted peaks of all modes.

    Every fitted peak (``kind="fit"``) of mode ``(k, l)`` at ``nu`` votes for the band
    ``|nu + (k vx + l vy) / D| <= tolerance_hz`` of the velocity plane (a Hough transform,
    [Hough1962]_). The best-supported cell is refined by least squares,
    ``min sum (k vx + l vy + D nu)^2`` over the peaks within the tolerance (iterated until
    that set is stable); those peaks are removed and the vote repeated, until fewer than
    ``min_modes`` peaks support the best cell or ``max_layers`` layers are found.

    Parameters
    ----------
    peaks : PeakFit or iterable of Peak (or of sequences of Peak)
        Per-mode peaks, e.g. :attr:`PeakFit.peaks` of :func:`~lqgfourier.pfc.fit_peaks`.
    diameter : float
        ``D``, the side of the grid in metres.
    n : int, optional
        Grid side. When given, the modes with ``k`` or ``l = -n/2`` are ignored: their
        index is its own alias and the sign of their frequency is ambiguous.
    max_layers : int, optional
        At most this many layers.
    tolerance_hz : float, optional
        Frequency tolerance of a vote and of a layer's support (the study's 2 Hz).
    v_max : float, optional
        Half-width of the searched velocity square, m/s.
    v_step : float, optional
        Velocity grid step of the vote, m/s (the refinement is continuous).
    min_modes : int, optional
        Minimum number of modes supporting a layer; default the larger of 10 and
        ``min_fraction`` of the modes with fitted peaks.
    min_fraction : float, optional
        Fraction of the modes with fitted peaks that must support a layer, for the
        default ``min_modes`` (default 0.2: real layers are supported by many modes,
        spurious "layers", such as sidebands of hcipy's pixel-crossing interpolation
        artefacts near the Nyquist edge, by few).

    Returns
    -------
    list of WindLayer
        By decreasing support.

    Raises
    ------
    ValueError
        For bad options or peaks that are not :class:`~lqgfourier.pfc.Peak`.

    References
    ----------
    .. [Hough1962] P. V. C. Hough, "Method and means for recognizing complex patterns",
       US patent 3069654 (1962).

    Examples
    --------
    Peaks of one 10 m/s layer along +y on a 16 x 16 grid of side 8 m:

    >>> import lqgfourier as lf
    >>> from lqgfourier.pfc import Peak
    >>> peaks = [Peak(k, l, -(k * 0.0 + l * 10.0) / 8.0, 0.99, 1.0, "fit")
    ...          for k in range(-7, 8) for l in range(1, 8)]
    >>> layer = lf.pfc.identify_layers(peaks, diameter=8.0, n=16)[0]
    >>> round(layer.vx, 3), round(layer.vy, 3), layer.n_modes
    (0.0, 10.0, 105)
    """
    diameter = check_positive(diameter, "diameter")
    max_layers = check_int(max_layers, "max_layers", minimum=1)
    tolerance_hz = check_positive(tolerance_hz, "tolerance_hz")
    v_max = check_positive(v_max, "v_max")
    v_step = check_positive(v_step, "v_step")
    min_fraction = check_positive(min_fraction, "min_fraction", allow_zero=True)
    if v_step >= v_max:
        raise ValueError(f"v_step ({v_step}) must be smaller than v_max ({v_max})")
    if n is not None:
        n = check_int(n, "n", minimum=2)
    pa = _fitted_arrays(peaks, n)
    if pa.nu.size == 0:
        return []
    n_fit_modes = int(np.unique(pa.mode).size)
    if min_modes is None:
        min_modes = max(10, math.ceil(min_fraction * n_fit_modes))
    min_modes = check_int(min_modes, "min_modes", minimum=2)
    grid = np.arange(-v_max, v_max + v_step / 2, v_step)
    active = np.ones(pa.nu.size, dtype=bool)
    total_var = float(pa.variance.sum())
    layers: list[WindLayer] = []
    while len(layers) < max_layers and active.sum() >= min_modes:
        acc = _accumulate(pa, active, grid, diameter, tolerance_hz)
        best = np.unravel_index(int(np.argmax(acc)), acc.shape)
        if acc[best] < min_modes:
            break
        vx, vy, members = _refine(
            pa, active, (float(grid[best[0]]), float(grid[best[1]])), diameter, tolerance_hz
        )
        n_members = int(np.unique(pa.mode[members]).size)
        if n_members < min_modes:
            # The refined layer explains too few peaks: retire the cell's voters and go on.
            active &= ~members if members.any() else active
            if not members.any():
                break
            continue
        resid = pa.nu[members] + (pa.k[members] * vx + pa.l[members] * vy) / diameter
        layers.append(
            WindLayer(
                vx=vx,
                vy=vy,
                power_share=float(pa.variance[members].sum() / total_var) if total_var else 0.0,
                n_modes=n_members,
                alpha_abs=float(np.median(pa.alpha_abs[members])),
                rms_residual_hz=float(np.sqrt(np.mean(resid**2))),
            )
        )
        active &= ~members
    return sorted(layers, key=lambda layer: -layer.n_modes)
