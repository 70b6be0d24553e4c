"""Find the peaks of every mode's PSD and fit each with an AR(1) density.

:func:`fit_peaks` checks its options and runs the stages below, each a function of arrays.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from typing import Literal, NamedTuple

import numpy as np
import scipy.signal
import scipy.special
from tqdm.auto import tqdm

from ..core.validation import check_int, check_positive
from .peak_candidates import _Candidates, _modes_list, _search, _Spectra, _windows
from .peak_model import (
    _batch_lm,
    _closed_form,
    _fit_dc_layers,
    _kernel,
    _pair_starts,
    _pair_value_and_jacobian,
    _peak_starts,
    _PeakModel,
)
from .peaks import FitSummary, Peak, PeakFit
from .psd import ModePSD

__all__ = ["fit_peaks"]

# A candidate's fit: centre offset from its bin (in bins), |a| and dt sigma2.
_Result = tuple[float, float, float]


class _LinearFit(NamedTuple):
    """Closed-form fits (``d0`` in bins, ``|a|``, ``dt sigma2``), ``ok`` where valid and
    ``usable`` where also centred inside the window."""

    d0: np.ndarray
    radius: np.ndarray
    amp: np.ndarray
    ok: np.ndarray
    usable: np.ndarray


class _Fits(NamedTuple):
    """Batched fits, a row of ``params`` per candidate (NaN: none), ``settled`` where
    converged, on the bin offsets ``x`` and densities ``y`` (a row per candidate)."""

    params: np.ndarray
    settled: np.ndarray
    x: np.ndarray
    y: np.ndarray


def _linear_fit(cand: _Candidates, nperseg: int) -> _LinearFit:
    """:func:`_closed_form` on every window; ``usable`` where its centre is within half a
    bin of the window. Returns the :class:`_LinearFit`."""
    d0, radius, amp, ok = _closed_form(cand.x, cand.y, cand.mask, nperseg)
    half = (cand.x.size - 1) // 2
    return _LinearFit(d0, radius, amp, ok, ok & (np.abs(d0) <= half + 0.5))


def _unbias(dof: float | None) -> float:
    """The factor on a level fitted to log Welch densities (1 without ``dof``): the log
    is biased by the mean of ``log(chi2(dof) / dof)``, ``digamma(dof/2) - log(dof/2)``."""
    log_bias = 0.0 if dof is None else float(scipy.special.digamma(dof / 2) - math.log(dof / 2))
    return math.exp(-log_bias)


def _too_weak(cand: _Candidates, lin: _LinearFit, n_modes: int, ratio: float) -> np.ndarray:
    """Candidates not worth a fit: with a closed-form variance below a tenth of ``ratio``
    (``min_power_ratio``) times their mode's strongest. Returns a flag per candidate."""
    var_lin = np.where(lin.ok, lin.amp / np.maximum(1 - lin.radius**2, 1e-12), np.nan)
    skip = np.zeros(cand.mode.size, dtype=bool)
    if ratio > 0 and cand.mode.size:
        strongest = np.full(n_modes, np.nan)
        valid = np.isfinite(var_lin)
        np.fmax.at(strongest, cand.mode[valid], var_lin[valid])
        skip = valid & (var_lin < 0.1 * ratio * strongest[cand.mode])
    return skip


def _fit_windows(model: _PeakModel, cand: _Candidates, lin: _LinearFit, rows: np.ndarray) -> _Fits:
    """The batched fit (:func:`_batch_lm`) of the windowed model to the log density of
    the candidates ``rows`` from :func:`_peak_starts`, ``|a|`` held at its maximum for a
    two-bin core. Returns ``(d0, u, log_amp)`` per candidate, NaN if off the window."""
    half = (cand.x.size - 1) // 2
    n_cand = cand.mode.size
    out = _Fits(np.full((n_cand, 3), np.nan), np.zeros(n_cand, dtype=bool), cand.x, cand.y)
    if rows.size:
        lin_rows = (lin.d0[rows], lin.radius[rows], lin.amp[rows], lin.usable[rows])
        starts = _peak_starts(model, cand.x, cand.y[rows], cand.mask[rows], lin_rows)
        frozen = np.zeros((rows.size, 3), dtype=bool)
        frozen[:, 1] = cand.n_pts[rows] == 2  # narrower than the resolution
        starts[frozen[:, 1], 1] = 700.0
        grid = np.broadcast_to(cand.x, (rows.size, cand.x.size))
        params, ok, conv = _batch_lm(
            lambda q, idx: model.value_and_jacobian(grid[idx], q[:, 0], q[:, 1], q[:, 2]),
            starts,
            np.log(cand.y[rows]),
            cand.mask[rows].astype(float),
            frozen,
        )
        ok &= np.abs(params[:, 0]) <= half + 0.5
        out.params[rows[ok]] = params[ok]
        out.settled[rows[ok & conv]] = True
    return out


def _fit_shoulders(
    model: _PeakModel,
    spec: _Spectra,
    cand: _Candidates,
    first: _Fits,
    rows: np.ndarray,
    *,
    near: int,
) -> _Fits:
    """Joint batched fits of the shoulders ``rows`` with the DC peak (two windowed
    densities) on the bins within ``near + 2`` of 0 Hz, from :func:`_pair_starts`. Returns
    ``(d, u, log_amp, u_dc, log_amp_dc)`` per candidate, NaN if off or vanished."""
    reach, dc, half = near + 2, spec.dc, (cand.x.size - 1) // 2
    if dc - reach < 0 or dc + reach >= spec.nperseg:
        rows = rows[:0]
    x_dc = np.arange(-reach, reach + 1, dtype=float)
    out = _Fits(
        np.full((cand.mode.size, 5), np.nan),
        np.zeros(cand.mode.size, dtype=bool),
        x_dc,
        np.full((cand.mode.size, x_dc.size), np.nan),
    )
    if rows.size:
        y_dc = spec.data[cand.mode[rows, None], dc + np.arange(-reach, reach + 1)]
        good = np.all(y_dc > 0, axis=1)
        rows, y_dc = rows[good], y_dc[good]
        out.y[rows] = y_dc
    if rows.size:
        centre = (cand.bins[rows] - dc).astype(float)
        excess = np.maximum(cand.y[rows, half], 1e-300)
        start = _pair_starts(model, first.params[rows], excess, centre, y_dc[:, reach])
        grid = np.broadcast_to(x_dc, (rows.size, x_dc.size))
        params, ok, conv = _batch_lm(
            lambda q, idx: _pair_value_and_jacobian(model, grid[idx], centre[idx], q),
            start,
            np.log(y_dc),
            np.ones_like(y_dc),
            np.zeros((rows.size, 5), dtype=bool),
        )
        # A vanishing layer means the joint fit explained the asymmetry away.
        ok &= (np.abs(params[:, 0]) <= near) & (params[:, 2] >= start[:, 2] - math.log(10))
        out.params[rows[ok]] = params[ok]
        out.settled[rows[ok & conv]] = True
    return out


def _window_result(
    model: _PeakModel,
    cand: _Candidates,
    lin: _LinearFit,
    fits: _Fits,
    c: int,
    *,
    how: str,
    unbias: float,
) -> tuple[_Result | None, int]:
    """Candidate ``c`` on its window: the batched fit, polished by curve_fit where it did
    not converge (always with ``how="curve_fit"``), else the closed form if usable.
    Returns the :data:`_Result` (None: failed) and 1 if a fit failed, else 0."""
    half = (cand.x.size - 1) // 2
    use_fit = how != "none"
    result: _Result | None = None
    failed = 0
    if use_fit and np.isfinite(fits.params[c, 0]):
        d0, u, log_amp = (float(v) for v in fits.params[c])
        result = (d0, model.radius(u), math.exp(log_amp) * unbias)
        if how == "curve_fit" or not fits.settled[c]:
            sel = cand.mask[c]
            fixed = model.hi if cand.n_pts[c] == 2 else None
            refined = model.fit(cand.x[sel], cand.y[c, sel], (d0, u, log_amp), fixed_radius=fixed)
            if refined is not None and abs(refined[0]) <= half + 0.5:
                result = (refined[0], refined[1], refined[2] * unbias)
            else:
                failed = 1
    elif use_fit and cand.n_pts[c] >= 2 and lin.usable[c]:
        failed = 1
    if result is None and lin.usable[c]:
        radius = min(max(float(lin.radius[c]), model.lo), model.hi)
        result = (float(lin.d0[c]), radius, float(lin.amp[c]))
    return result, failed


def _shoulder_result(
    model: _PeakModel, pairs: _Fits, centre: int, c: int, *, how: str, near: int, unbias: float
) -> _Result:
    """Shoulder ``c`` (``centre`` bins from 0 Hz) from its joint fit, polished by
    :meth:`_PeakModel.fit_pair` as in :func:`_window_result`. Returns its result."""
    q = pairs.params[c]
    shoulder = (float(q[0]), model.radius(float(q[1])), math.exp(float(q[2])))
    if how == "curve_fit" or not pairs.settled[c]:
        start = tuple(float(v) for v in q)
        refined = model.fit_pair(pairs.x, pairs.y[c], float(centre), start)
        if refined is not None and abs(refined[0] - centre) <= near:
            shoulder = (refined[0] - centre, refined[1], refined[2])
    return (shoulder[0], shoulder[1], shoulder[2] * unbias)


def _refine(
    model: _PeakModel,
    spec: _Spectra,
    cand: _Candidates,
    lin: _LinearFit,
    fits: _Fits,
    pairs: _Fits,
    skip: np.ndarray,
    *,
    how: str,
    near: int,
    unbias: float,
    freqs: np.ndarray,
    df: float,
    resolution: float,
    progress: bool,
) -> tuple[list[list[tuple[float, float, float]]], Counter[str]]:
    """Each mode's fitted peaks ``(freq_hz, |a|, dt sigma2)`` (a tqdm bar with ``progress``):
    a fitted shoulder's joint fit, else :func:`_window_result`; without the skipped, the
    failed and those within ``resolution`` of 0 Hz. Returns them and the counts."""
    n_modes = spec.data.shape[0]
    fitted: list[list[tuple[float, float, float]]] = [[] for _ in range(n_modes)]
    counts: Counter[str] = Counter()
    by_mode = np.searchsorted(cand.mode, np.arange(n_modes + 1))
    for m in tqdm(range(n_modes), desc="AR(1) peak fits", disable=not progress, leave=False):
        for c in range(by_mode[m], by_mode[m + 1]):
            if skip[c]:
                counts["rejected_weak"] += 1
                continue
            result, failed = _window_result(model, cand, lin, fits, c, how=how, unbias=unbias)
            counts["refine_failed"] += failed
            if np.isfinite(pairs.params[c, 0]):
                centre = cand.bins[c] - spec.dc
                result = _shoulder_result(
                    model, pairs, centre, c, how=how, near=near, unbias=unbias
                )
            if result is None:
                counts["failed"] += 1
                continue
            d0, r, amp = result
            freq = float(freqs[cand.bins[c]] + d0 * df)
            if abs(freq) < resolution:
                counts["rejected_dc"] += 1
            else:
                fitted[m].append((freq, r, amp))
    return fitted, counts


def _accepted(
    fitted: list[tuple[float, float, float]],
    k: int,
    l: int,
    *,
    dt: float,
    resolution: float,
    min_power_ratio: float,
) -> tuple[list[Peak], Counter[str]]:
    """One mode's fitted peaks as :class:`Peak`, strongest first, without those within
    ``resolution`` of a stronger one (the same feature seen twice, or unresolvable from
    it) or weaker than ``min_power_ratio`` times the strongest; also the rejection counts."""
    layers: list[Peak] = []
    counts: Counter[str] = Counter()
    ranked = sorted(fitted, key=lambda e: -e[2] / (1 - e[1] ** 2))
    for freq, r, amp in ranked:
        if any(abs(freq - p.freq_hz) < resolution for p in layers):
            counts["rejected_close"] += 1
        elif amp / (1 - r**2) < min_power_ratio * ranked[0][2] / (1 - ranked[0][1] ** 2):
            counts["rejected_weak"] += 1
        else:
            alpha = r * complex(np.exp(2j * np.pi * freq * dt))
            layers.append(Peak(k, l, freq, alpha, amp / dt, "fit"))
    return layers, counts


def _dc_layer(
    row: np.ndarray,
    dc: int,
    fitted: np.ndarray,
    k: int,
    l: int,
    *,
    dt: float,
    fit_dc: bool,
    dc_alpha: float,
    dc_sigma2: str,
) -> tuple[Peak, int]:
    """One mode's DC layer: the ``fitted`` ``(|a|, dt sigma2)`` with ``fit_dc`` where
    finite, else ``a0 = dc_alpha`` with the ``dc_sigma2`` rule on the mode's density
    ``row``. Returns the :class:`Peak` and 1 if the DC fit failed, else 0."""
    if fit_dc and np.isfinite(fitted[0]):
        return Peak(k, l, 0.0, complex(fitted[0]), fitted[1] / dt, "dc"), 0
    # "matched": the model's height at 0 Hz is the data's.
    s2 = float(row.max()) / dt if dc_sigma2 == "max" else float(row[dc]) / dt * (1 - dc_alpha) ** 2
    return Peak(k, l, 0.0, complex(dc_alpha), s2, "dc"), int(fit_dc)


def fit_peaks(
    psd: ModePSD,
    *,
    modes: Sequence[tuple[int, int]] | None = None,
    max_peaks: int = 8,
    min_prominence_dex: float = 0.5,
    min_height_ratio: float = 1e-5,
    resolution_hz: float | None = None,
    half_width_bins: int = 3,
    core_dex: float = 2.0,
    near_dc_bins: int = 4,
    shoulder_dex: float = 0.3,
    prominence_bins: int = 16,
    min_power_ratio: float = 1e-3,
    alpha_range: tuple[float, float] = (0.9, 0.9999),
    refine: bool | Literal["curve_fit", "batch", "none"] = "batch",
    include_dc: bool = True,
    fit_dc: bool = False,
    dc_alpha: float = 0.999,
    dc_sigma2: Literal["max", "matched"] = "matched",
    progress: bool = False,
) -> PeakFit:
    r"""Find the peaks of every mode's PSD and fit each with an AR(1) density.

    For each mode:

    1. **Candidates**: :func:`scipy.signal.find_peaks` on ``log10(psd)`` (not at 0 Hz)
       and the shoulders of the DC peak (local maxima of ``S(nu) - S(-nu)``).
    2. **Start points**: a closed-form linearised fit of ``1/S`` to the AR(1) density;
       candidates far too weak to pass ``min_power_ratio`` stop here.
    3. **Fit** of ``(w0, |a|, sigma2)`` to the log density on the core of each peak: the
       AR(1) density (:func:`ar1_psd`, ``a = |a| exp(i w0)``) seen through the Welch
       window (:func:`ar1_welch_psd`), by a batched Levenberg-Marquardt and then
       :func:`scipy.optimize.curve_fit` where that did not converge; a shoulder jointly
       with the DC peak. The log's Welch bias is removed from ``sigma2``.
    4. **Rejection** of peaks closer than ``resolution_hz`` to 0 Hz or to a stronger
       one, or weaker than ``min_power_ratio`` times the strongest. Failed fits are
       counted in the summary, never raised.

    Every mode also gets a DC layer (``kind="dc"``, 0 Hz, real ``a``) as in [Fowler2022]_.

    Parameters
    ----------
    psd : ModePSD
        From :func:`mode_psd`.
    modes : sequence of (k, l), optional
        The Fourier mode of each PSD row; default ``(m, 0)`` for row ``m`` (Modes data).
    max_peaks : int, optional
        At most this many fitted peaks per mode (the highest candidates).
    min_prominence_dex : float, optional
        Minimum prominence of a candidate, in decades of the PSD.
    min_height_ratio : float, optional
        Minimum candidate height relative to the mode's maximum.
    resolution_hz : float, optional
        ``nu_min`` for the rejections; default ``psd.resolution_hz`` (``fs / nperseg``).
    half_width_bins : int, optional
        Largest half-width of a fitting window in bins (at least 1).
    core_dex : float, optional
        Fit only the bins within this many decades of a peak's top (its wings need not be
        Lorentzian: a masked-FFT wind peak falls off like the pupil's transform).
    near_dc_bins : int, optional
        Search shoulders of the DC peak up to this many bins from 0 Hz (0 disables).
    shoulder_dex : float, optional
        Minimum excess of a shoulder bin over its mirror bin, in decades; at least twice
        the Welch scatter of the difference of two ``log10`` bins if ``psd.dof`` is known.
    prominence_bins : int, optional
        Measure prominence within this many bins either side (``find_peaks``'s ``wlen``),
        so that noise maxima gain none from a far minimum of a long noisy floor.
    min_power_ratio : float, optional
        Drop fitted peaks with less than this fraction of the variance of the mode's
        strongest: noise maxima of the floor, and layers that would only add states.
    alpha_range : (float, float), optional
        Range of the fitted ``|a|``.
    refine : {"batch", "curve_fit", True, "none", False}, optional
        ``"batch"``: curve_fit where the batched fit did not converge; ``"curve_fit"`` /
        ``True``: curve_fit on every peak (slower); ``"none"`` / ``False``: the
        closed-form start points, an approximation.
    include_dc : bool, optional
        Put the DC layer first in every mode's list.
    fit_dc : bool, optional
        Fit the DC layer's ``|a0|`` and ``sigma2`` to the DC peak's symmetric part
        ``min(S(nu), S(-nu))``; where that fails, use ``dc_sigma2``.
    dc_alpha : float, optional
        The study's fixed DC coefficient ``a0``.
    dc_sigma2 : {"matched", "max"}, optional
        The rule for a DC layer not fitted, with ``P = psd / dt``: ``"matched"``,
        ``sigma2 = P(0) (1 - a0)^2`` (the model's height at 0 Hz is the data's); ``"max"``,
        the study's ``sigma2 = max P``.
    progress : bool, optional
        Show a tqdm progress bar over the per-mode fits.

    Returns
    -------
    PeakFit
        Per-mode peaks, status and a :class:`FitSummary`.

    Raises
    ------
    ValueError
        For bad options or a ``modes`` list of the wrong length.

    References
    ----------
    .. [Poyneer2007] L. A. Poyneer, B. A. Macintosh, J.-P. Veran, "Fourier transform
       wavefront control with adaptive prediction of the atmosphere", J. Opt. Soc. Am. A
       24, 2645 (2007).
    .. [Fowler2022] J. Fowler, M. van Kooten, R. Jensen-Clem, "Battle of the predictive
       wavefront controls", Proc. SPIE 12185 (2022).

    Examples
    --------
    A complex AR(1) series with a known peak at +40 Hz:

    >>> import numpy as np
    >>> import scipy.signal
    >>> import lqgfourier as lf
    >>> dt, a = 5e-4, 0.995 * np.exp(2j * np.pi * 40.0 * 5e-4)
    >>> rng = np.random.default_rng(1)
    >>> w = rng.normal(size=20_000) + 1j * rng.normal(size=20_000)
    >>> x = scipy.signal.lfilter([1.0], [1.0, -a], w)
    >>> fit = lf.pfc.fit_peaks(lf.pfc.mode_psd(x[:, None], dt=dt), include_dc=False)
    >>> peak = fit.peaks[0][0]
    >>> round(peak.freq_hz), round(abs(peak.alpha), 3), round(peak.sigma2)  # sigma2 = 2
    (40, 0.995, 2)
    """
    if not isinstance(psd, ModePSD):
        raise ValueError(f"psd must be a ModePSD from mode_psd, got {type(psd).__name__}")
    mode_list = _modes_list(modes, psd.n_modes)
    how = "curve_fit" if refine is True else "none" if refine is False else str(refine)
    if how not in ("curve_fit", "batch", "none"):
        raise ValueError(
            f"refine must be True, False, 'curve_fit', 'batch' or 'none', got {refine!r}"
        )
    max_peaks = check_int(max_peaks, "max_peaks", minimum=0)
    half = check_int(half_width_bins, "half_width_bins", minimum=1)
    near = check_int(near_dc_bins, "near_dc_bins", minimum=0)
    shoulder_dex = check_positive(shoulder_dex, "shoulder_dex")
    if psd.dof is not None:
        # Twice the scatter of the difference of two log10 Welch bins.
        shoulder_dex = max(
            shoulder_dex, 2 * math.sqrt(2) * math.log10(math.e) * math.sqrt(2 / psd.dof)
        )
    wlen = 2 * check_int(prominence_bins, "prominence_bins", minimum=1) + 1
    core_dex = check_positive(core_dex, "core_dex")
    min_prominence_dex = check_positive(min_prominence_dex, "min_prominence_dex")
    min_height_ratio = check_positive(min_height_ratio, "min_height_ratio", allow_zero=True)
    min_power_ratio = check_positive(min_power_ratio, "min_power_ratio", allow_zero=True)
    resolution = psd.resolution_hz
    if resolution_hz is not None:
        resolution = check_positive(resolution_hz, "resolution_hz", allow_zero=True)
    lo_alpha, hi_alpha = (float(v) for v in alpha_range)
    if not 0 < lo_alpha < hi_alpha < 1:
        raise ValueError(f"alpha_range must satisfy 0 < low < high < 1, got {alpha_range}")
    dc_alpha = float(dc_alpha)
    if not 0 < dc_alpha < 1:
        raise ValueError(f"dc_alpha must lie in (0, 1), got {dc_alpha}")
    if dc_sigma2 not in ("max", "matched"):
        raise ValueError(f"dc_sigma2 must be 'max' or 'matched', got {dc_sigma2!r}")

    dt, n_modes, dc, nperseg = psd.dt, psd.n_modes, psd.dc_index, psd.nperseg
    # Bin dc + j mirrors dc - j; the lowest bin, -fs/2, has no mirror.
    mirror = np.clip(2 * dc - np.arange(nperseg), 0, nperseg - 1)
    spec = _Spectra(np.asarray(psd.psd, dtype=float), dc, nperseg, mirror)
    model = _PeakModel(_kernel(psd.window, nperseg), lo_alpha, hi_alpha)
    unbias = _unbias(psd.dof)
    found = _search(
        spec,
        max_peaks=max_peaks,
        near=near,
        shoulder_dex=shoulder_dex,
        wlen=wlen,
        prominence=min_prominence_dex,
        min_height_ratio=min_height_ratio,
    )
    cand = _windows(spec, *found, half=half, core_dex=core_dex)
    lin = _linear_fit(cand, nperseg)
    skip = _too_weak(cand, lin, n_modes, min_power_ratio)
    use_fit = how != "none"
    none = np.zeros(0, dtype=int)
    fits = _fit_windows(
        model, cand, lin, np.flatnonzero((cand.n_pts >= 2) & ~skip) if use_fit else none
    )
    shoulders = np.flatnonzero(cand.shoulder & ~skip) if use_fit else none
    pairs = _fit_shoulders(model, spec, cand, fits, shoulders, near=near)
    fitted, counts = _refine(
        model,
        spec,
        cand,
        lin,
        fits,
        pairs,
        skip,
        how=how,
        near=near,
        unbias=unbias,
        freqs=psd.freqs_hz,
        df=psd.df_hz,
        resolution=resolution,
        progress=progress,
    )
    dc_fit = np.full((n_modes, 2), np.nan)
    if include_dc and fit_dc:
        dc_fit = _fit_dc_layers(
            model,
            spec.data,
            dc,
            half=half,
            core_dex=core_dex,
            dc_alpha=dc_alpha,
            polish=how == "curve_fit",
            unbias=unbias,
        )

    peaks_out: list[tuple[Peak, ...]] = []
    status: list[str] = []
    for m, (k, l) in enumerate(mode_list):
        layers, rejected = _accepted(
            fitted[m], k, l, dt=dt, resolution=resolution, min_power_ratio=min_power_ratio
        )
        counts += rejected
        status.append("fit" if layers else "dc-only")
        if include_dc:
            dc_peak, failed = _dc_layer(
                spec.data[m],
                dc,
                dc_fit[m],
                k,
                l,
                dt=dt,
                fit_dc=fit_dc,
                dc_alpha=dc_alpha,
                dc_sigma2=dc_sigma2,
            )
            counts["dc_failed"] += failed
            layers.insert(0, dc_peak)
        peaks_out.append(tuple(layers))

    summary = FitSummary(
        n_modes=n_modes,
        n_fitted_modes=status.count("fit"),
        n_dc_only=status.count("dc-only"),
        n_candidates=int(cand.mode.size),
        n_peaks=sum(1 for mode in peaks_out for p in mode if p.kind == "fit"),
        n_failed=counts["failed"],
        n_refine_failed=counts["refine_failed"],
        n_rejected_dc=counts["rejected_dc"],
        n_rejected_close=counts["rejected_close"],
        n_rejected_weak=counts["rejected_weak"],
        n_dc_failed=counts["dc_failed"],
    )
    return PeakFit(
        peaks=tuple(peaks_out),
        modes=tuple(mode_list),
        status=tuple(status),
        summary=summary,
        resolution_hz=float(resolution),
        dt=dt,
    )
