"""The numerical stages of predictive Fourier control: PSDs, AR(1) peak fits, wind layers,
layer models, and the refits and handovers of the adaptive PFC.
"""

from .adaptive import Adaptation, LayerSet, Proposal, adaptation
from .cutoff import LAYER_CUTOFFS
from .handover import AdaptationLog, AdaptiveRun
from .identification import IdentificationRow, PeakIdentification, peak_identification
from .layer_terms import fill_unresolved, layer_model_peaks, layer_peaks, layer_shares
from .noise_floor import estimate_noise_var
from .peak_fitting import fit_peaks
from .peak_model import ar1_welch_psd
from .peaks import FitSummary, Peak, PeakFit, mirror_peaks, screen_peak_fit
from .pipeline import PFCModel, fit_pfc
from .psd import ModePSD, ar1_psd, mode_psd, welch_dof
from .refits import ModeRefit, ScreenRefit
from .summary import PFCFitSummary
from .wind import WindLayer, identify_layers
from .window_layers import (
    explained_fraction,
    fit_shares,
    identification_modes,
    identify_velocities,
    lag_covariances,
    lag_design,
    lags_up_to,
    layer_filters,
)

__all__ = [
    "LAYER_CUTOFFS",
    "Adaptation",
    "AdaptationLog",
    "AdaptiveRun",
    "FitSummary",
    "IdentificationRow",
    "LayerSet",
    "ModePSD",
    "ModeRefit",
    "PFCFitSummary",
    "PFCModel",
    "Peak",
    "PeakFit",
    "PeakIdentification",
    "Proposal",
    "ScreenRefit",
    "WindLayer",
    "adaptation",
    "ar1_psd",
    "ar1_welch_psd",
    "estimate_noise_var",
    "explained_fraction",
    "fill_unresolved",
    "fit_peaks",
    "fit_pfc",
    "fit_shares",
    "identification_modes",
    "identify_layers",
    "identify_velocities",
    "lag_covariances",
    "lag_design",
    "lags_up_to",
    "layer_filters",
    "layer_model_peaks",
    "layer_peaks",
    "layer_shares",
    "mirror_peaks",
    "mode_psd",
    "peak_identification",
    "screen_peak_fit",
    "welch_dof",
]
