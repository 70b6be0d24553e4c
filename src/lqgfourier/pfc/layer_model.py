"""Per-mode models of PFC from the wind layers: missing layers added, pruning, the
layer-only model.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..transforms.edge import EdgeTransform
from .layer_terms import layer_model_peaks, layer_peaks, layer_shares
from .peaks import Peak, PeakFit

__all__ = []


# Layers carrying less of the fitted peak power than this are not added to modes that
# miss them (the vote also returns weak spurious "layers"; the weakest real layer of the
# Maunakea profile measured 0.25 %, the strongest spurious one of single-14 0.19 %).
_MIN_LAYER_SHARE = 2e-3


def _layer_model(
    fit: PeakFit,
    layers: tuple[Any, ...],
    transform: EdgeTransform,
    candidates: np.ndarray,
    *,
    variance: np.ndarray,
    radius: float,
) -> tuple[np.ndarray, tuple[tuple[Peak, ...], ...]]:
    """Shares of ``layers`` and the layer-only terms of the modes ``candidates``.

    Layers below :data:`_MIN_LAYER_SHARE` of the vote's power are left out (share 0), as
    in :func:`_add_missing_layers`. No terms (an empty tuple) without a usable layer.
    """

    shares = np.zeros(len(layers))
    strong = [i for i, layer in enumerate(layers) if layer.power_share >= _MIN_LAYER_SHARE]
    if not strong or candidates.size == 0:
        return shares, ()
    diameter = transform.grid_diameter_m
    chosen = [layers[i] for i in strong]
    shares[strong] = layer_shares(fit, chosen, diameter=diameter, n=transform.size)
    model = layer_model_peaks(
        chosen,
        [fit.modes[i] for i in candidates],
        diameter=diameter,
        dt=fit.dt,
        shares=shares[strong],
        variance=np.asarray(variance)[candidates],
        radius=radius,
    )
    return shares, model


def _prune_to_layers(
    fit: PeakFit, layers: tuple[Any, ...], diameter: float, tolerance_hz: float
) -> PeakFit:
    """Keep only the fitted peaks within ``tolerance_hz`` of some layer's frequency."""
    peaks = []
    status = []
    for (k, l), mode_peaks in zip(fit.modes, fit.peaks, strict=True):
        nus = np.array([layer.frequency_hz(k, l, diameter) for layer in layers], dtype=float)
        kept = tuple(
            p
            for p in mode_peaks
            if p.kind != "fit" or np.min(np.abs(nus - p.freq_hz)) <= tolerance_hz
        )
        peaks.append(kept)
        status.append("fit" if any(p.kind == "fit" for p in kept) else "dc-only")
    return dataclasses.replace(fit, peaks=tuple(peaks), status=tuple(status))


def _add_missing_layers(
    fit: PeakFit,
    layers: tuple[Any, ...],
    diameter: float,
    *,
    variance: np.ndarray,
    min_share: float,
) -> PeakFit:
    """Add a layer term to every mode where no peak lies within the resolution of it.

    A mode's PSD often shows only some of the layers (peaks merged with others or with DC,
    or too weak to pass the prominence test). Each missing layer gets the term of
    :func:`lqgfourier.pfc.layer_peaks` (the layer's ``|a|`` and its share of the mode's
    variance).
    """

    strong = [layer for layer in layers if layer.power_share >= min_share]
    if not strong:
        return fit
    extra = layer_peaks(strong, list(fit.modes), diameter=diameter, dt=fit.dt, variance=variance)
    peaks = []
    for mode_peaks, candidates in zip(fit.peaks, extra, strict=True):
        have = np.array([p.freq_hz for p in mode_peaks if p.kind != "dc"])
        added = tuple(
            p
            for p in candidates
            if have.size == 0 or np.min(np.abs(have - p.freq_hz)) >= fit.resolution_hz
        )
        peaks.append(mode_peaks + added)
    return dataclasses.replace(fit, peaks=tuple(peaks))
