"""Find the peaks of every mode's PSD and fit each with an AR(1) density."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np
import scipy.signal
import scipy.special
import scipy.stats
from tqdm.auto import tqdm

from ..core.validation import check_int, check_positive
from .peak_model import (
    _batch_lm,
    _closed_form,
    _kernel,
    _pair_value_and_jacobian,
    _peak_starts,
    _PeakModel,
    _window_mask,
)
from .peaks import FitSummary, Peak, PeakFit
from .psd import ModePSD

__all__ = ["fit_peaks"]


def _modes_list(modes: Sequence[tuple[int, int]] | None, n_modes: int) -> list[tuple[int, int]]:
    if modes is None:
        return [(m, 0) for m in range(n_modes)]
    out = [(int(k), int(l)) for k, l in modes]
    if len(out) != n_modes:
        raise ValueError(
            f"modes must give one (k, l) per PSD row ({n_modes}), got {len(out)}; "
            "pass the modes in the order of the columns given to mode_psd"
        )
    return out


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

    1. **Candidates.** :func:`scipy.signal.find_peaks` on ``log10(psd)`` (prominence at
       least ``min_prominence_dex`` decades within ``prominence_bins``, height at least
       ``min_height_ratio`` times the mode's maximum, the 0 Hz bin excluded). A layer
       within a few bins of 0 Hz often shows only as a shoulder of the DC peak: within
       ``near_dc_bins`` of 0 Hz the local maxima of the excess of each bin over its mirror
       image, ``S(nu) - S(-nu)``, at least ``shoulder_dex`` above the mirror, are
       candidates as well. The ``max_peaks`` highest are kept.
    2. **Start points**, for all candidates at once: a closed-form linearised fit of
       ``1/S`` to the plain AR(1) density (exact for a noise-free density). Candidates whose
       closed-form variance is below a tenth of ``min_power_ratio`` times the mode's
       strongest are dropped here.
    3. **Fit** of ``(w0, |a|, sigma2)`` to the log density on the core of the peak (the
       bins within ``core_dex`` decades of its top, at most ``half_width_bins`` either
       side, following the PSD down to the valley towards a neighbour). The model is the
       AR(1) density ``S(nu) = dt sigma2 / |1 - a exp(-i w)|^2``, ``a = |a| exp(i w0)``,
       ``w = 2 pi nu dt`` (the module docstring derives the sign) *as seen through the
       Welch window* (:func:`ar1_welch_psd`, closed form), so that a line narrower than the
       resolution is fitted by the window's shape and ``|a|`` stays the process's; the log
       weights the bins by their relative (chi-squared) Welch error, and its bias
       ``digamma(dof/2) - log(dof/2)`` is removed from ``sigma2``. All candidates are first
       solved together by a batched Levenberg-Marquardt (numpy, analytic Jacobian), and
       by :func:`scipy.optimize.curve_fit` from that point where it did not converge, or
       for every peak with ``refine="curve_fit"``. A shoulder
       is fitted together with the DC peak (two windowed AR(1) densities) on the bins
       around 0 Hz, starting from the fit of its excess.
    4. **Rejection.** Fitted peaks closer than ``resolution_hz`` to 0 Hz, or to a stronger
       fitted peak, or weaker than ``min_power_ratio`` times the strongest, are rejected.
       A failed fit (non-finite values or a centre outside the window in both the batched
       fit and the closed form) is counted and dropped, never raised.

    Every mode also gets a DC layer (``kind="dc"``, 0 Hz, real ``a``), as in the study
    [Fowler2022]_, with ``a0 = dc_alpha`` (0.999). ``dc_sigma2="max"`` is the study's rule
    ``sigma2 = max P`` (``P = psd / dt``, the density per cycle per frame, its maximum over
    frequency): it gives the DC layer a variance ``max P / (1 - a0^2) = 500 max P``, some
    10^5 times the mode's (Keck tip: 2.1e3 arcsec^2 for a measured 9e-3), and measured
    with lf.PFC (single-14, lag 2, inner 7 m) it turns PFC into the quasi-integrator (RMS
    1.01x the integrator's, against 0.28x with ``"matched"``, plain masked FFT).
    ``"matched"`` (default) keeps ``a0`` and scales ``sigma2 = P(0) (1 - a0)^2`` so that
    the DC model's height at 0 Hz equals the data's. With ``fit_dc=True`` ``|a0|`` and
    ``sigma2`` are fitted (windowed model, centre fixed at 0 Hz) to the symmetric part
    ``min(S(nu), S(-nu))`` of the DC peak; the ``dc_sigma2`` layer is kept, and counted,
    where that fit fails.

    Parameters
    ----------
    psd : ModePSD
        From :func:`mode_psd`.
    modes : sequence of (k, l), optional
        The Fourier mode of each PSD row; default ``(m, 0)`` for row ``m`` (Modes data).
    max_peaks : int, optional
        At most this many fitted peaks per mode (the highest candidates).
    min_prominence_dex : float, optional
        Minimum prominence of a candidate in decades of the PSD (default 0.5, a factor
        3.2; Welch noise with ~33 degrees of freedom scatters ``log10`` bins by ~0.1).
    min_height_ratio : float, optional
        Minimum candidate height relative to the mode's maximum.
    resolution_hz : float, optional
        ``nu_min`` for the rejections; default ``psd.resolution_hz`` (``fs / nperseg``).
    half_width_bins : int, optional
        Largest half-width of a fitting window in bins (at least 1).
    core_dex : float, optional
        Fit only the bins within this many decades of the peak's top (default 2): the
        core of a peak, whose wings need not be Lorentzian (a masked-FFT wind peak falls
        off like the pupil's transform).
    near_dc_bins : int, optional
        Search shoulders of the DC peak up to this many bins from 0 Hz (0 disables).
    shoulder_dex : float, optional
        Minimum excess of a shoulder bin over its mirror bin, in decades: at least 0.3 and
        at least twice the Welch scatter of the difference of two ``log10`` bins (0.30 dex
        at ~33 degrees of freedom, 10 000 frames with nperseg 1024).
    min_power_ratio : float, optional
        Fitted peaks with less than this fraction of the variance of the mode's strongest
        fitted peak are dropped (default 1e-3): noise maxima of the floor, and layers that
        would only add states to the Kalman filter.
    prominence_bins : int, optional
        A candidate's prominence is measured within this many bins either side
        (:func:`scipy.signal.find_peaks`'s ``wlen``): over a long noisy floor the deepest
        minimum grows with the range, and noise maxima would gain prominence from it.
    alpha_range : (float, float), optional
        Range of the fitted ``|a|`` (the fit is constrained to it).
    refine : {"batch", "curve_fit", True, "none", False}, optional
        ``"batch"`` (default): every candidate is fitted at once by a batched
        Levenberg-Marquardt (numpy, analytic Jacobian, the same objective as curve_fit),
        and :func:`scipy.optimize.curve_fit` takes over from there for the candidates on
        which it did not converge. ``"curve_fit"`` / ``True``: curve_fit polishes every
        candidate from the batched solution (the same optimum, to ~1e-7 Hz in the median
        and 1e-3 Hz at the 99th percentile over 8500 peaks at 48x48; 3-4 times slower).
        ``"none"`` / ``False``: the closed-form start points (plain AR(1) density, no
        window), an approximation.
    include_dc : bool, optional
        Put the DC layer first in every mode's list (default True).
    fit_dc : bool, optional
        Fit the DC layer's ``|a0|`` and ``sigma2`` instead of the study's fixed values.
    dc_alpha : float, optional
        The study's fixed DC coefficient ``a0``.
    dc_sigma2 : {"matched", "max"}, optional
        The DC driving-noise rule when ``fit_dc`` is False (see above); ``"max"`` is the
        study's.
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
        # Twice the scatter of the difference of two log10 Welch bins, sqrt(2) * 0.434 *
        # sqrt(2 / dof): 0.30 dex at 10 000 frames (dof ~33), 0.46 at 4096 (dof ~14).
        shoulder_dex = max(
            shoulder_dex, 2 * math.sqrt(2) * math.log10(math.e) * math.sqrt(2 / psd.dof)
        )
    wlen = 2 * check_int(prominence_bins, "prominence_bins", minimum=1) + 1
    core_dex = check_positive(core_dex, "core_dex")
    min_prominence_dex = check_positive(min_prominence_dex, "min_prominence_dex")
    min_height_ratio = check_positive(min_height_ratio, "min_height_ratio", allow_zero=True)
    min_power_ratio = check_positive(min_power_ratio, "min_power_ratio", allow_zero=True)
    resolution = (
        psd.resolution_hz
        if resolution_hz is None
        else check_positive(resolution_hz, "resolution_hz", allow_zero=True)
    )
    lo_alpha, hi_alpha = (float(v) for v in alpha_range)
    if not 0 < lo_alpha < hi_alpha < 1:
        raise ValueError(f"alpha_range must satisfy 0 < low < high < 1, got {alpha_range}")
    dc_alpha = float(dc_alpha)
    if not 0 < dc_alpha < 1:
        raise ValueError(f"dc_alpha must lie in (0, 1), got {dc_alpha}")
    if dc_sigma2 not in ("max", "matched"):
        raise ValueError(f"dc_sigma2 must be 'max' or 'matched', got {dc_sigma2!r}")

    dt, nperseg, df = psd.dt, psd.nperseg, psd.df_hz
    freqs = psd.freqs_hz
    dc = psd.dc_index
    data = np.asarray(psd.psd, dtype=float)
    tiny = np.finfo(float).tiny
    n_modes = psd.n_modes
    kernel = _kernel(psd.window, nperseg)
    model = _PeakModel(kernel, lo_alpha, hi_alpha)
    # The DC peak's symmetric part: each bin's mirror image about 0 Hz (fftshifted grid:
    # bin dc + j <-> dc - j; the lowest bin, -fs/2, has no mirror).
    mirror_cols = np.clip(2 * dc - np.arange(nperseg), 0, nperseg - 1)

    # 1. Candidates per mode: (mode, bin, from the DC excess?).
    cand_m: list[int] = []
    cand_b: list[int] = []
    cand_x: list[bool] = []
    log_floor = math.log10(max(min_height_ratio, tiny))
    for m in range(n_modes):
        logp = np.log10(np.maximum(data[m], tiny))
        height = float(logp.max()) + log_floor
        idx, props = scipy.signal.find_peaks(
            logp, prominence=min_prominence_dex, height=height, wlen=wlen
        )
        keep = idx != dc
        found = list(zip(props["peak_heights"][keep].tolist(), idx[keep].tolist(), strict=True))
        flags = [False] * len(found)
        if near >= 1:
            lo, hi = max(dc - near - 1, 1), min(dc + near + 2, nperseg)
            # A shoulder: a local maximum of the excess over the mirror bin, at least
            # shoulder_dex above the mirror.
            ratio = logp[lo:hi] - logp[mirror_cols[lo:hi]]
            excess = data[m, lo:hi] - data[m, mirror_cols[lo:hi]]
            for j in range(1, near + 1):
                for b in (dc - j, dc + j):
                    if not lo < b < hi - 1:
                        continue
                    i = b - lo
                    if (
                        ratio[i] >= shoulder_dex
                        and excess[i] >= excess[i - 1]
                        and excess[i] >= excess[i + 1]
                        and logp[b] >= height
                        and all(abs(b - fb) > 1 for _, fb in found)
                    ):
                        found.append((float(logp[b]), b))
                        flags.append(True)
        order = sorted(range(len(found)), key=lambda i: -found[i][0])[:max_peaks]
        for i in order:
            cand_m.append(m)
            cand_b.append(found[i][1])
            cand_x.append(flags[i])
    cm = np.asarray(cand_m, dtype=int)
    cb = np.asarray(cand_b, dtype=int)
    cx = np.asarray(cand_x, dtype=bool)
    n_cand = cm.size

    # 2. Windows (DC excess for shoulder candidates) and closed-form start points.
    offsets = np.arange(-half, half + 1)
    cols = cb[:, None] + offsets
    in_range = (cols >= 0) & (cols < nperseg) & (cols != dc)
    cols = np.clip(cols, 0, nperseg - 1)
    y = data[cm[:, None], cols]
    if cx.any():
        shoulder = y[cx] - data[cm[cx, None], mirror_cols[cols[cx]]]
        y[cx] = shoulder
    in_range &= y > 0
    y = np.where(in_range, y, 1.0)
    in_range &= y >= y[:, half : half + 1] * 10.0 ** (-core_dex)
    mask = _window_mask(y, in_range, half)
    d0_lin, r_lin, amp_lin, ok_lin = _closed_form(offsets.astype(float), y, mask, nperseg)

    # A least-squares fit of log densities underestimates the level by the mean of
    # log(chi2(dof) / dof) = digamma(dof / 2) - log(dof / 2) ~ -1 / dof (Welch bins).
    dof = psd.dof
    log_bias = 0.0 if dof is None else float(scipy.special.digamma(dof / 2) - math.log(dof / 2))
    unbias = math.exp(-log_bias)

    # Candidates far too weak to pass min_power_ratio (by their closed-form variance,
    # with a 10x margin) are not worth a fit.
    var_lin = np.where(ok_lin, amp_lin / np.maximum(1 - r_lin**2, 1e-12), np.nan)
    skip = np.zeros(n_cand, dtype=bool)
    if min_power_ratio > 0 and n_cand:
        strongest = np.full(n_modes, np.nan)
        valid = np.isfinite(var_lin)
        np.fmax.at(strongest, cm[valid], var_lin[valid])
        skip = valid & (var_lin < 0.1 * min_power_ratio * strongest[cm])

    # 3. Fits. All candidates at once by a batched Levenberg-Marquardt on the same objective
    # as curve_fit, from vectorised start points; then curve_fit per peak from there (a few
    # iterations). Results (centre offset in bins, |a|, amplitude dt sigma2) or NaN.
    xs = offsets.astype(float)
    n_pts = mask.sum(axis=1)
    lin_ok = ok_lin & (np.abs(d0_lin) <= half + 0.5)
    use_fit = how != "none"
    polish = how == "curve_fit"
    batch = np.full((n_cand, 3), np.nan)  # (d0, u, log_amp)
    settled = np.zeros(n_cand, dtype=bool)  # the batched fit converged
    fittable = np.flatnonzero((n_pts >= 2) & ~skip) if use_fit else np.zeros(0, dtype=int)
    if fittable.size:
        starts = _peak_starts(
            model, xs, y[fittable], mask[fittable],
            (d0_lin[fittable], r_lin[fittable], amp_lin[fittable], lin_ok[fittable]),
        )  # fmt: skip
        frozen = np.zeros((fittable.size, 3), dtype=bool)
        # Two bins only: a line narrower than the resolution, |a| held at its maximum.
        frozen[:, 1] = n_pts[fittable] == 2
        starts[frozen[:, 1], 1] = 700.0
        grid = np.broadcast_to(xs, (fittable.size, xs.size))
        params, ok, conv = _batch_lm(
            lambda q, idx: model.value_and_jacobian(grid[idx], q[:, 0], q[:, 1], q[:, 2]),
            starts,
            np.log(y[fittable]),
            mask[fittable].astype(float),
            frozen,
        )
        ok &= np.abs(params[:, 0]) <= half + 0.5
        batch[fittable[ok]] = params[ok]
        settled[fittable[ok & conv]] = True

    # Shoulders of the DC peak: the layer and the DC peak fitted together on the bins
    # around 0 Hz (batched likewise), from the fit of the excess over the mirror image.
    reach = near + 2
    shoulders = np.flatnonzero(cx & ~skip) if use_fit else np.zeros(0, dtype=int)
    if dc - reach < 0 or dc + reach >= nperseg:
        shoulders = shoulders[:0]
    pair = np.full((n_cand, 5), np.nan)
    pair_settled = np.zeros(n_cand, dtype=bool)
    x_dc = np.arange(-reach, reach + 1, dtype=float)
    y_dc = np.zeros((0, x_dc.size))
    if shoulders.size:
        y_dc = data[cm[shoulders, None], dc + np.arange(-reach, reach + 1)]
        good = np.all(y_dc > 0, axis=1)
        shoulders, y_dc = shoulders[good], y_dc[good]
    pair_start = np.zeros((shoulders.size, 5))
    if shoulders.size:
        centre = (cb[shoulders] - dc).astype(float)
        first = batch[shoulders]
        have = np.isfinite(first[:, 0])
        u999 = model.u_of(0.999)
        d_s = np.where(have, first[:, 0], 0.0)
        u_s = np.where(have, np.clip(first[:, 1], -4.0, 4.0), u999)
        excess = np.maximum(y[shoulders, half], 1e-300)
        unit = model.value_and_jacobian(np.zeros((shoulders.size, 1)), 0.0, u_s, 0.0)[0][:, 0]
        la_s = np.where(have, first[:, 2], np.log(excess) - unit)
        at_dc = np.exp(
            model.value_and_jacobian(np.zeros((shoulders.size, 1)), centre + d_s, u_s, la_s)[0][
                :, 0
            ]
        )
        level = np.maximum(y_dc[:, reach] - at_dc, 0.1 * y_dc[:, reach])
        unit_dc = model.value_and_jacobian(np.zeros((1, 1)), 0.0, u999, 0.0)[0][0, 0]
        pair_start = np.stack(
            [d_s, u_s, la_s, np.full(shoulders.size, u999), np.log(level) - unit_dc], axis=1
        )
        grid_dc = np.broadcast_to(x_dc, (shoulders.size, x_dc.size))

        def evaluate_pair(q: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return _pair_value_and_jacobian(model, grid_dc[idx], centre[idx], q)

        params, ok, conv = _batch_lm(
            evaluate_pair,
            pair_start,
            np.log(y_dc),
            np.ones_like(y_dc),
            np.zeros((shoulders.size, 5), dtype=bool),
        )
        # A vanishing layer means the joint fit explained the asymmetry away.
        ok &= (np.abs(params[:, 0]) <= near) & (params[:, 2] >= pair_start[:, 2] - math.log(10))
        pair[shoulders[ok]] = params[ok]
        pair_settled[shoulders[ok & conv]] = True
    pair_rows = {int(c): i for i, c in enumerate(shoulders)}

    fitted: list[list[tuple[float, float, float]]] = [[] for _ in range(n_modes)]
    n_failed = n_refine_failed = n_rej_dc = n_rej_close = n_rej_weak = 0
    by_mode = np.searchsorted(cm, np.arange(n_modes + 1))
    for m in tqdm(range(n_modes), desc="AR(1) peak fits", disable=not progress, leave=False):
        for c in range(by_mode[m], by_mode[m + 1]):
            if skip[c]:
                n_rej_weak += 1
                continue
            result: tuple[float, float, float] | None = None
            if use_fit and np.isfinite(batch[c, 0]):
                d0, u, log_amp = (float(v) for v in batch[c])
                result = (d0, model.radius(u), math.exp(log_amp) * unbias)
                if polish or not settled[c]:
                    sel = mask[c]
                    fixed = hi_alpha if n_pts[c] == 2 else None
                    refined = model.fit(xs[sel], y[c, sel], (d0, u, log_amp), fixed_radius=fixed)
                    if refined is not None and abs(refined[0]) <= half + 0.5:
                        result = (refined[0], refined[1], refined[2] * unbias)
                    else:
                        n_refine_failed += 1
            elif use_fit and n_pts[c] >= 2 and lin_ok[c]:
                n_refine_failed += 1
            if result is None and lin_ok[c]:
                result = (float(d0_lin[c]), min(max(float(r_lin[c]), lo_alpha), hi_alpha),
                          float(amp_lin[c]))  # fmt: skip
            if np.isfinite(pair[c, 0]):
                q = pair[c]
                shoulder = (float(q[0]), model.radius(float(q[1])), math.exp(float(q[2])))
                if polish or not pair_settled[c]:
                    i = pair_rows[c]
                    refined = model.fit_pair(
                        x_dc, y_dc[i], float(cb[c] - dc), tuple(float(v) for v in q)
                    )
                    if refined is not None and abs(refined[0] - (cb[c] - dc)) <= near:
                        shoulder = (refined[0] - (cb[c] - dc), refined[1], refined[2])
                result = (shoulder[0], shoulder[1], shoulder[2] * unbias)
            if result is None:
                n_failed += 1
                continue
            d0, r, amp = result
            freq = float(freqs[cb[c]] + d0 * df)
            if abs(freq) < resolution:
                n_rej_dc += 1
                continue
            fitted[m].append((freq, r, amp))

    # The fitted DC layers (fit_dc): a real AR(1) centred at 0 Hz on the symmetric part
    # min(S(nu), S(-nu)) of the DC peak, all modes at once, then curve_fit.
    dc_fit = np.full((n_modes, 2), np.nan)  # (|a|, amplitude)
    if include_dc and fit_dc:
        lags = np.arange(half + 1)
        sym = np.minimum(data[:, dc + lags], data[:, dc - lags])
        good = (sym > 0) & (sym >= sym[:, :1] * 10.0 ** (-core_dex))
        good = np.cumprod(good, axis=1).astype(bool)
        x_sym = np.concatenate([-lags[:0:-1], lags]).astype(float)
        y_sym = np.concatenate([sym[:, :0:-1], sym], axis=1)
        w_sym = np.concatenate([good[:, :0:-1], good], axis=1)
        rows = np.flatnonzero(good.sum(axis=1) >= 2)
        if rows.size:
            grid_sym = np.broadcast_to(x_sym, (rows.size, x_sym.size))
            u999 = model.u_of(dc_alpha if lo_alpha < dc_alpha < hi_alpha else 0.999)
            unit = model.value_and_jacobian(np.zeros((1, 1)), 0.0, u999, 0.0)[0][0, 0]
            start = np.stack(
                [np.zeros(rows.size), np.full(rows.size, u999), np.log(sym[rows, 0]) - unit],
                axis=1,
            )
            frozen = np.zeros((rows.size, 3), dtype=bool)
            frozen[:, 0] = True
            params, ok, conv = _batch_lm(
                lambda q, idx: model.value_and_jacobian(grid_sym[idx], 0.0, q[:, 1], q[:, 2]),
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
                    refined = model.fit(
                        x_sym[sel], y_sym[row, sel], (0.0, u, log_amp), fixed_d0=True
                    )
                    res = refined if refined is not None else res
                assert res is not None
                dc_fit[row] = (res[1], res[2] * unbias)

    # 4. Assembly: strongest first; a peak closer than the resolution to a stronger one is
    # the same feature seen twice (or unresolvable from it). Then the DC layer.
    peaks_out: list[tuple[Peak, ...]] = []
    status: list[str] = []
    n_dc_failed = 0
    for m, (k, l) in enumerate(mode_list):
        layers: list[Peak] = []
        ranked = sorted(fitted[m], key=lambda e: -e[2] / (1 - e[1] ** 2))
        for freq, r, amp in ranked:
            if any(abs(freq - p.freq_hz) < resolution for p in layers):
                n_rej_close += 1
                continue
            if amp / (1 - r**2) < min_power_ratio * ranked[0][2] / (1 - ranked[0][1] ** 2):
                n_rej_weak += 1
                continue
            alpha = r * complex(np.exp(2j * np.pi * freq * dt))
            layers.append(Peak(k, l, freq, alpha, amp / dt, "fit"))
        status.append("fit" if layers else "dc-only")
        if include_dc:
            dc_peak: Peak | None = None
            if fit_dc:
                if np.isfinite(dc_fit[m, 0]):
                    dc_peak = Peak(k, l, 0.0, complex(dc_fit[m, 0]), dc_fit[m, 1] / dt, "dc")
                else:
                    n_dc_failed += 1
            if dc_peak is None:
                if dc_sigma2 == "max":
                    s2 = float(data[m].max()) / dt
                else:
                    s2 = float(data[m, dc]) / dt * (1 - dc_alpha) ** 2
                dc_peak = Peak(k, l, 0.0, complex(dc_alpha), s2, "dc")
            layers.insert(0, dc_peak)
        peaks_out.append(tuple(layers))

    n_peaks = sum(1 for mode in peaks_out for p in mode if p.kind == "fit")
    summary = FitSummary(
        n_modes=n_modes,
        n_fitted_modes=status.count("fit"),
        n_dc_only=status.count("dc-only"),
        n_candidates=int(n_cand),
        n_peaks=n_peaks,
        n_failed=n_failed,
        n_refine_failed=n_refine_failed,
        n_rejected_dc=n_rej_dc,
        n_rejected_close=n_rej_close,
        n_rejected_weak=n_rej_weak,
        n_dc_failed=n_dc_failed,
    )
    return PeakFit(
        peaks=tuple(peaks_out),
        modes=tuple(mode_list),
        status=tuple(status),
        summary=summary,
        resolution_hz=float(resolution),
        dt=dt,
    )
