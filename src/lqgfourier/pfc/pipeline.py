"""The PFC fit as one pure function: screens or modes in, per-mode Kalman filters out.

Stages (Poyneer et al. 2007; the study's PFC with the deviations of docs/theory.rst):

1. **Modes.** Screens go through an :class:`~lqgfourier.transforms.EdgeTransform`
   (by default the pupil embedded in a 2x padded periodic grid and extended harmonically
   outside it; ``edge="masked"`` is the study's plain masked FFT). One mode of each
   conjugate pair is fitted; its partner gets the conjugate model. Modes data use each
   column as its own mode.
2. **PSDs and peaks**: a Welch PSD per mode, its peaks fitted as AR(1) terms plus the DC
   term (:func:`~lqgfourier.pfc.fit_peaks`).
3. **Wind layers** (Screens, ``wind=True``): layer velocities identified jointly from all
   modes' peaks (:func:`~lqgfourier.pfc.identify_layers`); modes that miss a layer take its
   term.
4. **Layer-only model** of the low-order modes below ``layer_cutoff``
   (:mod:`lqgfourier.pfc.cutoff`).
5. **Gains**: the steady-state Kalman gain of every mode from the DARE, all modes at once
   (:func:`~lqgfourier.kalman.steady_state_gains`), assembled into one
   :class:`~lqgfourier.kalman.FilterBank` over every coefficient cell.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.data import DataSet, Screens, require_frames
from ..kalman.bank import FilterBank, bank_from_gains
from ..kalman.gains import steady_state_gains
from ..transforms.edge import EdgeTransform, edge_transform
from .assembly import _all_cells, _noise_gain, _padded_layers
from .cutoff import _CUTOFF_SCORED, _CUTOFF_WARMUP, LAYER_CUTOFFS, _choose_cutoff, _replace_rows
from .layer_model import _MIN_LAYER_SHARE, _add_missing_layers, _layer_model, _prune_to_layers
from .layer_terms import fill_unresolved
from .noise_floor import estimate_noise_var
from .peak_fitting import fit_peaks
from .peaks import Peak, PeakFit
from .psd import mode_psd
from .summary import PFCFitSummary
from .wind import WindLayer, identify_layers

__all__ = ["PFCModel", "fit_pfc"]

# Frames per block when transforming training screens: bounds the temporaries.
_FRAME_BLOCK = 512


@dataclass(frozen=True, eq=False)
class PFCModel:
    """Everything a PFC fit produces (the fitted attributes of :class:`~lqgfourier.PFC`).

    Attributes
    ----------
    transform : EdgeTransform or None
        Screen-to-coefficient transform (Screens only).
    modes : tuple of (int, int)
        The fitted modes: one of each conjugate pair on the transform's grid, or
        ``(column, 0)`` for Modes.
    peak_fit : PeakFit
        The per-mode PSD fit, wind-layer terms included.
    terms : tuple of tuple of Peak
        Each fitted mode's filter model (the layer-only model below the cutoff).
    layers : tuple of WindLayer
        Identified wind layers.
    layer_shares : ndarray
        Each layer's share of the turbulence in the layer-only model.
    layer_cutoff : float
        The layer cutoff used, a fraction of the grid's Nyquist frequency.
    noise_var : ndarray
        Measurement-noise variance of each fitted mode.
    bank : FilterBank
        The steady-state filters of every coefficient cell.
    summary : PFCFitSummary
        Counts and timings.
    """

    transform: EdgeTransform | None
    modes: tuple[tuple[int, int], ...]
    peak_fit: PeakFit
    terms: tuple[tuple[Peak, ...], ...]
    layers: tuple[WindLayer, ...]
    layer_shares: np.ndarray
    layer_cutoff: float
    noise_var: np.ndarray
    bank: FilterBank
    summary: PFCFitSummary


def _coefficients(
    data: DataSet, *, edge: str, pad_factor: float, precision: str
) -> tuple[EdgeTransform | None, list[tuple[int, int]], np.ndarray]:
    """The transform, the fitted modes and their training coefficients ``(T, M)``."""
    if not isinstance(data, Screens):
        return None, [(m, 0) for m in range(data.n_modes)], np.asarray(data.values)
    transform = edge_transform(
        data.pupil,
        diameter=data.diameter,
        method=edge,  # type: ignore[arg-type]
        pad_factor=pad_factor,
        dtype=np.float32 if precision == "single" else np.float64,
    )
    unique = np.flatnonzero(transform.unique_cells())
    kk, ll = transform.mode_indices()
    modes = list(zip(kk.ravel()[unique].tolist(), ll.ravel()[unique].tolist(), strict=True))
    coeffs = np.empty((data.n_frames, unique.size), dtype=transform.complex_dtype)
    for start in range(0, data.n_frames, _FRAME_BLOCK):
        block = transform.forward(data.phase[start : start + _FRAME_BLOCK])
        coeffs[start : start + block.shape[0]] = block.reshape(block.shape[0], -1)[:, unique]
    return transform, modes, coeffs


def fit_pfc(
    data: DataSet,
    *,
    lag: int,
    nperseg: int,
    noise_var: float | str,
    edge: str,
    pad_factor: float,
    wind: bool,
    fit_dc: bool,
    dc_sigma2: str,
    max_peaks: int,
    prune: bool,
    prune_hz: float,
    layer_cutoff: float | str,
    layer_radius: float,
    precision: str,
    peak_options: Mapping[str, Any] | None,
    progress: bool,
) -> PFCModel:
    """Fit PFC's per-mode models and steady-state gains (the options of
    :class:`~lqgfourier.PFC`, validated there).

    Parameters
    ----------
    data : Screens or Modes
        Training data, at least ``nperseg`` frames.
    lag, nperseg, noise_var, edge, pad_factor, wind, fit_dc, dc_sigma2, max_peaks, prune, \
prune_hz, layer_cutoff, layer_radius, precision, peak_options, progress
        As for :class:`~lqgfourier.PFC`.

    Returns
    -------
    PFCModel

    Raises
    ------
    ValueError
        For fewer than ``nperseg`` frames.
    """
    require_frames(data, nperseg, what=f"PFC with nperseg={nperseg}")
    timings: dict[str, float] = {}

    clock = time.perf_counter()
    transform, modes, coeffs = _coefficients(
        data, edge=edge, pad_factor=pad_factor, precision=precision
    )
    timings["transform"] = time.perf_counter() - clock

    clock = time.perf_counter()
    psd = mode_psd(coeffs, dt=data.dt, nperseg=nperseg)
    # Modes that may take the layer-only model, and (for layer_cutoff="auto") the end of
    # the training series, on which the cutoff is chosen by the filters' residual.
    auto = layer_cutoff == "auto"
    max_cutoff = max(LAYER_CUTOFFS) if auto else float(layer_cutoff)
    radius = np.hypot(*np.array(modes, dtype=float).T)
    candidates = np.zeros(0, dtype=int)
    tail: np.ndarray | None = None
    if transform is not None and wind and max_cutoff > 0:
        candidates = np.flatnonzero(radius < max_cutoff * transform.size / 2)
        if auto:
            tail = np.array(coeffs[-(_CUTOFF_WARMUP + _CUTOFF_SCORED) :])
    del coeffs
    timings["psd"] = time.perf_counter() - clock

    clock = time.perf_counter()
    fit = fit_peaks(
        psd,
        modes=modes,
        max_peaks=max_peaks,
        fit_dc=fit_dc,
        dc_sigma2=dc_sigma2,  # type: ignore[arg-type]
        progress=progress,
        **dict(peak_options or {}),
    )
    timings["peaks"] = time.perf_counter() - clock

    clock = time.perf_counter()
    layers: tuple[Any, ...] = ()
    shares = np.zeros(0)
    model: tuple[tuple[Peak, ...], ...] = ()
    if transform is not None and wind:
        diameter = transform.grid_diameter_m
        layers = tuple(identify_layers(fit, diameter=diameter, n=transform.size))
        if prune and layers:
            fit = _prune_to_layers(fit, layers, diameter, prune_hz)
        fit = fill_unresolved(fit, layers, diameter=diameter, variance=psd.variance())
        fit = _add_missing_layers(
            fit, layers, diameter, variance=psd.variance(), min_share=_MIN_LAYER_SHARE
        )
        shares, model = _layer_model(
            fit, layers, transform, candidates, variance=psd.variance(), radius=layer_radius
        )
    timings["wind"] = time.perf_counter() - clock

    clock = time.perf_counter()
    if noise_var == "auto":
        noise = np.asarray(estimate_noise_var(psd), dtype=float)
    elif transform is not None:
        noise = float(noise_var) * _noise_gain(transform)
    else:
        noise = np.full(len(modes), float(noise_var))
    alpha, sigma2 = _padded_layers(fit.peaks)
    gains = steady_state_gains(alpha, sigma2, noise)
    gain = gains.gain
    n_fallback = gains.n_fallback
    cutoff = 0.0
    cutoff_rms: dict[float, float] = {}
    terms = fit.peaks
    n_layer_model = 0
    if model:
        assert transform is not None  # the layer model needs Screens (checked above)
        layer_alpha, layer_sigma2 = _padded_layers(model)
        layer_gains = steady_state_gains(layer_alpha, layer_sigma2, noise[candidates])
        n_fallback += layer_gains.n_fallback
        if tail is not None:
            timings["gains"] = time.perf_counter() - clock
            clock = time.perf_counter()
            cutoff, cutoff_rms = _choose_cutoff(
                transform,
                tail,
                (alpha, gain),
                (layer_alpha, layer_gains.gain),
                candidates,
                radius,
                lag=lag,
            )
            timings["layer_cutoff"] = time.perf_counter() - clock
            clock = time.perf_counter()
        else:
            cutoff = max_cutoff
        use = radius[candidates] < cutoff * transform.size / 2
        alpha, gain = _replace_rows(
            (alpha, gain), (layer_alpha[use], layer_gains.gain[use]), candidates[use]
        )
        replaced = list(terms)
        for i, mode_terms, chosen in zip(candidates, model, use, strict=True):
            if chosen:
                replaced[i] = mode_terms
        terms = tuple(replaced)
        n_layer_model = int(use.sum())
    del tail
    if transform is not None:
        alpha, gain = _all_cells(transform, alpha, gain)
    bank = bank_from_gains(alpha, gain, lag=lag)
    timings["gains"] = timings.get("gains", 0.0) + time.perf_counter() - clock

    summary = PFCFitSummary(
        n_modes=len(modes),
        n_fitted=sum(1 for st in fit.status if st == "fit"),
        n_dc_only=sum(1 for st in fit.status if st == "dc-only"),
        n_wind_assigned=sum(1 for st in fit.status if st == "wind"),
        n_wind_terms=len(fit.all_peaks("wind")),
        n_peaks=len(fit.all_peaks("fit")),
        n_failed_fits=fit.summary.n_failed,
        n_layers_max=int(bank.n_layers.max(initial=0)),
        n_dare_fallback=n_fallback,
        n_direct=bank.n_direct,
        n_layer_model=n_layer_model,
        layer_cutoff=cutoff,
        cutoff_rms_nm=cutoff_rms,
        noise_var_median=float(np.median(noise)),
        edge=edge if transform is not None else "modes",
        grid_size=transform.size if transform is not None else 0,
        peak_summary=fit.summary,
        timings_s=timings,
    )
    return PFCModel(
        transform=transform,
        modes=tuple(modes),
        peak_fit=fit,
        terms=terms,
        layers=layers,
        layer_shares=shares,
        layer_cutoff=cutoff,
        noise_var=noise,
        bank=bank,
        summary=summary,
    )
