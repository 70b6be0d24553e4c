"""AR(1) terms of identified wind layers, for modes whose PSD does not show them."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from ..core.validation import check_int, check_positive
from .peaks import Peak, PeakFit
from .wind import WindLayer

__all__ = ["fill_unresolved", "layer_model_peaks", "layer_peaks", "layer_shares"]


def layer_peaks(
    layers: Sequence[WindLayer],
    modes: Sequence[tuple[int, int]],
    *,
    diameter: float,
    dt: float,
    variance: np.ndarray | Sequence[float] | None = None,
    merge_hz: float = 0.0,
) -> tuple[tuple[Peak, ...], ...]:
    r"""AR(1) peaks of every mode from the global wind layers.

    Mode ``(k, l)`` gets one peak per layer at ``nu = -(k vx + l vy) / D`` with
    ``alpha = |a| exp(2 pi i nu dt)`` (``|a|`` the layer's :attr:`WindLayer.alpha_abs`) and
    the layer's share of the mode's variance: ``sigma2 = s_j var (1 - |a|^2)``, ``s_j`` the
    layers' power shares normalised to sum to 1, so that the peaks' variances add up to
    ``var``. This is the model of a mode whose own peak is unresolved (near 0 Hz) or was
    not found.

    Parameters
    ----------
    layers : sequence of WindLayer
        From :func:`identify_layers`.
    modes : sequence of (k, l)
        Modes to model.
    diameter : float
        ``D`` in metres.
    dt : float
        Frame time in seconds.
    variance : array_like, shape (n_modes,), optional
        Variance of each mode's coefficient to share between the layers (e.g. from
        :meth:`ModePSD.variance`); 1 by default.
    merge_hz : float, optional
        Layers closer than this in a mode are merged into one peak (power-weighted
        frequency, summed share, largest ``|a|``); 0 keeps them all.

    Returns
    -------
    tuple of tuple of Peak
        ``kind="wind"`` peaks per mode.

    Raises
    ------
    ValueError
        For a ``variance`` of the wrong shape or negative, a layer's ``alpha_abs``
        outside (0, 1), or a non-positive ``diameter`` or ``dt``.

    Examples
    --------
    >>> import lqgfourier as lf
    >>> layer = lf.pfc.WindLayer(2.0, 13.5, 1.0, 100, 0.995, 0.1)
    >>> (p,), = lf.pfc.layer_peaks([layer], [(-19, -15)], diameter=8.0, dt=5e-4)
    >>> p.freq_hz, round(p.variance, 6)
    (30.0625, 1.0)
    """
    diameter = check_positive(diameter, "diameter")
    dt = check_positive(dt, "dt")
    merge_hz = check_positive(merge_hz, "merge_hz", allow_zero=True)
    mode_list = [(int(k), int(l)) for k, l in modes]
    if variance is None:
        var = np.ones(len(mode_list))
    else:
        var = np.asarray(variance, dtype=float)
        if var.shape != (len(mode_list),):
            raise ValueError(
                f"variance must have one value per mode, shape ({len(mode_list)},), "
                f"got {var.shape}"
            )
        if np.any(~np.isfinite(var)) or np.any(var < 0):
            raise ValueError("variance must be finite and >= 0")
    if not layers:
        return tuple(() for _ in mode_list)
    shares = np.array([max(layer.power_share, 0.0) for layer in layers])
    shares = shares / shares.sum() if shares.sum() > 0 else np.full(len(layers), 1 / len(layers))
    radii = np.array([layer.alpha_abs for layer in layers])
    if np.any((radii <= 0) | (radii >= 1)):
        raise ValueError("every layer's alpha_abs must lie in (0, 1)")
    out: list[tuple[Peak, ...]] = []
    for (k, l), v in zip(mode_list, var, strict=True):
        nus = [layer.frequency_hz(k, l, diameter).item() for layer in layers]
        groups: list[list[int]] = []
        for j in np.argsort(nus):
            if groups and merge_hz > 0 and abs(nus[j] - nus[groups[-1][-1]]) < merge_hz:
                groups[-1].append(int(j))
            else:
                groups.append([int(j)])
        peaks = []
        for group in groups:
            share = float(shares[group].sum())
            nu = float(np.average([nus[j] for j in group], weights=shares[group] + 1e-300))
            r = float(radii[group].max())
            alpha = r * complex(np.exp(2j * np.pi * nu * dt))
            peaks.append(Peak(k, l, nu, alpha, share * float(v) * (1 - r**2), "wind"))
        out.append(tuple(peaks))
    return tuple(out)


def layer_shares(
    fit: PeakFit,
    layers: Sequence[WindLayer],
    *,
    diameter: float,
    n: int | None = None,
    min_separation: float = 2.0,
) -> np.ndarray:
    r"""Each layer's share of the turbulence, from the modes where all layers are resolved.

    Frozen-flow layers with one spatial spectrum shape (one outer scale) carry the same
    fraction of every Fourier mode's variance, their ``C_n^2`` weight. Per mode whose
    layer frequencies ``-(k vx + l vy) / D`` and 0 Hz are all at least
    ``min_separation`` resolutions apart, the fraction of the mode's fitted (non-DC) peak
    variance lying within one resolution of each layer's frequency is taken; the share is
    the median over those modes, normalised to sum to 1.

    :attr:`WindLayer.power_share` instead sums the peaks that the vote assigned to each
    layer over all modes, which the low-order modes dominate, where peaks merge with each
    other and with DC; the modes used here avoid that bias.

    Parameters
    ----------
    fit : PeakFit
        Per-mode fitted peaks (only ``kind="fit"`` peaks are used).
    layers : sequence of WindLayer
        From :func:`identify_layers`.
    diameter : float
        ``D``, the side of the grid in metres.
    n : int, optional
        Grid side; when given, modes with ``|k|`` or ``|l| >= n / 2`` are ignored (their
        frequency sign is ambiguous).
    min_separation : float, optional
        Required separation of the frequencies, in units of ``fit.resolution_hz``.

    Returns
    -------
    ndarray, shape (len(layers),)
        Shares summing to 1. If no mode qualifies (or the fractions are all zero), the
        normalised :attr:`WindLayer.power_share` values.

    Raises
    ------
    ValueError
        If ``fit`` is not a :class:`PeakFit`, or for a non-positive ``diameter``.

    Examples
    --------
    Two layers along x and y carrying 3/4 and 1/4 of every mode, on a 16 m grid:

    >>> import lqgfourier as lf
    >>> from lqgfourier.pfc import FitSummary, Peak, PeakFit
    >>> fast, slow = lf.pfc.WindLayer(20.0, 0.0, 0.5, 1, 0.99, 0.0), lf.pfc.WindLayer(
    ...     0.0, 8.0, 0.5, 1, 0.99, 0.0)
    >>> modes = [(k, l) for k in range(1, 6) for l in range(1, 6)]
    >>> peaks = tuple(
    ...     (Peak(k, l, -20.0 * k / 16, 0.99, 0.75 * 0.0199, "fit"),
    ...      Peak(k, l, -8.0 * l / 16, 0.99, 0.25 * 0.0199, "fit")) for k, l in modes)
    >>> fit = PeakFit(peaks, tuple(modes), ("fit",) * len(modes), FitSummary(*[0] * 11),
    ...               0.1, 5e-4)
    >>> lf.pfc.layer_shares(fit, [fast, slow], diameter=16.0).round(6).tolist()
    [0.75, 0.25]
    """
    if not isinstance(fit, PeakFit):
        raise ValueError(f"fit must be a PeakFit, got {type(fit).__name__}")
    diameter = check_positive(diameter, "diameter")
    min_separation = check_positive(min_separation, "min_separation", allow_zero=True)
    if n is not None:
        n = check_int(n, "n", minimum=2)
    layer_list = list(layers)
    if not layer_list:
        return np.zeros(0)
    fallback = np.array([max(layer.power_share, 0.0) for layer in layer_list])
    fallback = (
        fallback / fallback.sum()
        if fallback.sum() > 0
        else np.full(len(layer_list), 1.0 / len(layer_list))
    )
    vx = np.array([layer.vx for layer in layer_list])
    vy = np.array([layer.vy for layer in layer_list])
    resolution = fit.resolution_hz
    fractions = []
    for (k, l), mode_peaks in zip(fit.modes, fit.peaks, strict=True):
        if n is not None and (abs(k) >= n / 2 or abs(l) >= n / 2):
            continue
        fitted = [p for p in mode_peaks if p.kind == "fit"]
        total = sum(p.variance for p in fitted)
        if not fitted or total <= 0:
            continue
        nus = -(k * vx + l * vy) / diameter
        marks = np.sort(np.append(nus, 0.0))
        if np.min(np.diff(marks)) < min_separation * resolution:
            continue
        row = np.zeros(len(layer_list))
        for p in fitted:
            j = int(np.argmin(np.abs(nus - p.freq_hz)))
            if abs(nus[j] - p.freq_hz) < resolution:
                row[j] += p.variance
        fractions.append(row / total)
    if not fractions:
        return fallback
    share = np.median(np.array(fractions), axis=0)
    return share / share.sum() if share.sum() > 0 else fallback


def layer_model_peaks(
    layers: Sequence[WindLayer],
    modes: Sequence[tuple[int, int]],
    *,
    diameter: float,
    dt: float,
    shares: np.ndarray | Sequence[float],
    variance: np.ndarray | Sequence[float],
    radius: float = 1.0 - 1e-5,
) -> tuple[tuple[Peak, ...], ...]:
    r"""A layer-only model of each mode: one nearly undamped term per layer, no DC term.

    Mode ``(k, l)`` gets, for each layer ``j``, the term
    ``alpha_j = radius exp(2 pi i nu_j dt)`` at the layer's exact frequency
    ``nu_j = -(k vx_j + l vy_j) / D``, driven by the innovation that the layer's AR(1)
    fits give it, ``sigma2_j = s_j V (1 - |a_j|^2)`` (``s_j`` its share, ``V`` the mode's
    variance, ``|a_j|`` the layer's :attr:`WindLayer.alpha_abs`). With ``radius`` close to
    1 each term is a frozen-flow rotation whose amplitude drifts as a random walk.

    Why: at lag 2 the low-order modes evolve smoothly (a frozen-flow layer rotates the
    mode's coefficient by ``2 pi nu dt`` per frame), while an AR(1) term of ``|a| < 1`` and
    the study's quasi-static DC term model them as rough processes whose increments are
    white; the Kalman filter of such a model cannot extrapolate the rotation and acts like
    the integrator (:class:`lqgfourier.PFC`'s ``layer_cutoff`` chooses the modes that
    use this model). The frequencies come from the global layers, so the Welch
    resolution, which leaves the peaks of these modes merged with each other and with DC,
    is no limit.

    Parameters
    ----------
    layers : sequence of WindLayer
        From :func:`identify_layers`.
    modes : sequence of (k, l)
        Modes to model.
    diameter : float
        ``D`` in metres.
    dt : float
        Frame time in seconds.
    shares : array_like, shape (len(layers),)
        Each layer's share of a mode's variance (e.g. :func:`layer_shares`); normalised to
        sum to 1 here.
    variance : array_like, shape (len(modes),)
        Variance of each mode's coefficient.
    radius : float, optional
        ``|alpha|`` of every term, in (0, 1) (default ``1 - 1e-5``: close to 1, a
        nearly undamped rotation).

    Returns
    -------
    tuple of tuple of Peak
        ``kind="wind"`` terms per mode, one per layer by increasing frequency (layers of
        zero share omitted; layers at the same frequency in a mode merged into one term
        with the summed variance, which is exact).

    Raises
    ------
    ValueError
        For ``radius`` outside (0, 1), ``shares`` or ``variance`` of the wrong shape or
        negative, or a layer's ``alpha_abs`` outside (0, 1).

    Examples
    --------
    >>> import lqgfourier as lf
    >>> layer = lf.pfc.WindLayer(2.0, 13.5, 1.0, 100, 0.995, 0.1)
    >>> (term,), = lf.pfc.layer_model_peaks(
    ...     [layer], [(-19, -15)], diameter=8.0, dt=5e-4, shares=[1.0], variance=[2.0])
    >>> term.freq_hz, round(abs(term.alpha), 6), round(term.sigma2, 6)  # 2 (1 - 0.995^2)
    (30.0625, 0.99999, 0.01995)
    """
    diameter = check_positive(diameter, "diameter")
    dt = check_positive(dt, "dt")
    radius = check_positive(radius, "radius")
    if radius >= 1.0:
        raise ValueError(f"radius must lie in (0, 1), got {radius}")
    mode_list = [(int(k), int(l)) for k, l in modes]
    share = np.asarray(shares, dtype=float)
    if share.shape != (len(layers),) or np.any(~np.isfinite(share)) or np.any(share < 0):
        raise ValueError(
            f"shares must be {len(layers)} finite values >= 0 (one per layer), got {share!r}"
        )
    var = np.asarray(variance, dtype=float)
    if var.shape != (len(mode_list),) or np.any(~np.isfinite(var)) or np.any(var < 0):
        raise ValueError(
            f"variance must be finite values >= 0, shape ({len(mode_list)},), got {var.shape}"
        )
    if not layers or share.sum() <= 0:
        return tuple(() for _ in mode_list)
    share = share / share.sum()
    innovation = np.array([1.0 - layer.alpha_abs**2 for layer in layers])
    if np.any((innovation <= 0) | (innovation >= 1)):
        raise ValueError("every layer's alpha_abs must lie in (0, 1)")
    used = np.flatnonzero(share > 0)
    vx = np.array([layers[int(j)].vx for j in used])
    vy = np.array([layers[int(j)].vy for j in used])
    weight = share[used] * innovation[used]
    out: list[tuple[Peak, ...]] = []
    for (k, l), v in zip(mode_list, var, strict=True):
        nus = -(k * vx + l * vy) / diameter
        terms: list[Peak] = []
        # Layers at one frequency (all of them in mode (0, 0)) have one alpha: their sum is
        # exactly one term with the summed variance, which keeps the filter's F diagonalisable.
        for nu in np.unique(nus):
            same = nus == nu
            alpha = radius * complex(np.exp(2j * np.pi * nu * dt))
            sigma2 = float(v * weight[same].sum())
            terms.append(Peak(k, l, float(nu) + 0.0, alpha, sigma2, "wind"))
        out.append(tuple(terms))
    return tuple(out)


def fill_unresolved(
    fit: PeakFit,
    layers: Sequence[WindLayer],
    *,
    diameter: float,
    variance: np.ndarray | Sequence[float] | None = None,
    merge_hz: float | None = None,
) -> PeakFit:
    """Give the modes left with the DC layer only the layer peaks of the global layers.

    The modes of status ``"dc-only"`` keep their DC layer and get :func:`layer_peaks`
    (``kind="wind"``); the others are unchanged. The status of a filled mode becomes
    ``"wind"``.

    Parameters
    ----------
    fit : PeakFit
        From :func:`~lqgfourier.pfc.fit_peaks`.
    layers : sequence of WindLayer
        From :func:`identify_layers`.
    diameter : float
        ``D`` in metres.
    variance : array_like, shape (fit.n_modes,), optional
        Variance of each mode (e.g. :meth:`ModePSD.variance`), shared between the layers.
    merge_hz : float, optional
        Passed to :func:`layer_peaks`; default ``fit.resolution_hz``.

    Returns
    -------
    PeakFit

    Raises
    ------
    ValueError
        If ``fit`` is not a :class:`PeakFit`, or ``variance`` has the wrong shape.
    """
    if not isinstance(fit, PeakFit):
        raise ValueError(f"fit must be a PeakFit, got {type(fit).__name__}")
    todo = [m for m, s in enumerate(fit.status) if s == "dc-only"]
    if not todo or not layers:
        return fit
    var = None
    if variance is not None:
        full = np.asarray(variance, dtype=float)
        if full.shape != (fit.n_modes,):
            raise ValueError(f"variance must have shape ({fit.n_modes},), got {full.shape}")
        var = full[todo]
    extra = layer_peaks(
        layers,
        [fit.modes[m] for m in todo],
        diameter=diameter,
        dt=fit.dt,
        variance=var,
        merge_hz=fit.resolution_hz if merge_hz is None else merge_hz,
    )
    peaks = list(fit.peaks)
    status = list(fit.status)
    for m, new in zip(todo, extra, strict=True):
        peaks[m] = tuple(p for p in fit.peaks[m] if p.kind == "dc") + new
        status[m] = "wind"
    return replace(fit, peaks=tuple(peaks), status=tuple(status))
