"""The record of what a PFC fit did."""

from __future__ import annotations

from dataclasses import dataclass, field

from .peaks import FitSummary

__all__ = ["PFCFitSummary"]


@dataclass(frozen=True)
class PFCFitSummary:
    """What :meth:`PFC.fit` did, in counts and seconds.

    Attributes
    ----------
    n_modes : int
        Modes fitted (one per conjugate pair for Screens).
    n_fitted : int
        Modes with at least one fitted PSD peak.
    n_dc_only : int
        Modes left with the DC model only (no usable peak, no wind layer term).
    n_wind_assigned : int
        Modes without a fitted peak that took their terms from the wind layers.
    n_wind_terms : int
        AR(1) terms taken from the wind layers over all modes (those of
        ``n_wind_assigned`` and the layers missing from other modes' fitted peaks).
    n_peaks : int
        Fitted PSD peaks over all modes.
    n_failed_fits : int
        Candidate peaks whose AR(1) fit failed (dropped, see
        :class:`lqgfourier.pfc.FitSummary`).
    n_layers_max : int
        Largest number of AR(1) terms of a mode (the DC term included).
    n_dare_fallback : int
        Modes whose DARE was solved one by one after the batched solver.
    n_direct : int
        Modes filtered with the direct update (ill-conditioned modal form).
    n_layer_model : int
        Modes below the layer cutoff whose filter uses the layer-only model
        (:func:`lqgfourier.pfc.layer_model_peaks`) instead of their PSD fit.
    layer_cutoff : float
        The cutoff used (chosen by ``layer_cutoff="auto"``), a fraction of Nyquist.
    cutoff_rms_nm : dict of float to float
        For ``"auto"``: mean pupil RMS (nm, piston removed) of the training residual at
        each cutoff of :data:`LAYER_CUTOFFS`; empty otherwise.
    noise_var_median : float
        Median measurement-noise variance over modes, in the coefficient unit squared.
    edge : str
        Edge handling (``"modes"`` for Modes data).
    grid_size : int
        Side of the periodic grid of the modes (0 for Modes data).
    peak_summary : lqgfourier.pfc.FitSummary
        The peak fitter's own counts.
    timings_s : dict of str to float
        Wall time of each stage.
    """

    n_modes: int
    n_fitted: int
    n_dc_only: int
    n_wind_assigned: int
    n_wind_terms: int
    n_peaks: int
    n_failed_fits: int
    n_layers_max: int
    n_dare_fallback: int
    n_direct: int
    n_layer_model: int
    layer_cutoff: float
    cutoff_rms_nm: dict[float, float]
    noise_var_median: float
    edge: str
    grid_size: int
    peak_summary: FitSummary
    timings_s: dict[str, float] = field(default_factory=dict)

    def __str__(self) -> str:
        total = sum(self.timings_s.values())
        return (
            f"PFC fit of {self.n_modes} modes ({self.edge}, grid {self.grid_size}): "
            f"{self.n_fitted} with fitted peaks, {self.n_wind_assigned} from the wind layers "
            f"only, {self.n_dc_only} DC only, {self.n_layer_model} on the layer-only model "
            f"(cutoff {self.layer_cutoff:.3g} of Nyquist); "
            f"{self.n_peaks} fitted peaks, "
            f"{self.n_wind_terms} wind-layer terms, {self.n_failed_fits} failed fits; up to "
            f"{self.n_layers_max} AR(1) terms per mode; "
            f"{self.n_dare_fallback} DARE fallbacks; {total:.1f} s"
        )
