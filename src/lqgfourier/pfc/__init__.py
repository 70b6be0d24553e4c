"""The numerical stages of predictive Fourier control: PSDs, AR(1) peak fits, wind layers,
layer models.
"""

from .cutoff import LAYER_CUTOFFS
from .identification import IdentificationRow, PeakIdentification, peak_identification
from .layer_terms import fill_unresolved, layer_model_peaks, layer_peaks, layer_shares
from .noise_floor import estimate_noise_var
from .peak_fitting import fit_peaks
from .peak_model import ar1_welch_psd
from .peaks import FitSummary, Peak, PeakFit, mirror_peaks, screen_peak_fit
from .pipeline import PFCModel, fit_pfc
from .psd import ModePSD, ar1_psd, mode_psd, welch_dof
from .summary import PFCFitSummary
from .wind import WindLayer, identify_layers

__all__ = [
    "LAYER_CUTOFFS",
    "FitSummary",
    "IdentificationRow",
    "ModePSD",
    "PFCFitSummary",
    "PFCModel",
    "Peak",
    "PeakFit",
    "PeakIdentification",
    "WindLayer",
    "ar1_psd",
    "ar1_welch_psd",
    "estimate_noise_var",
    "fill_unresolved",
    "fit_peaks",
    "fit_pfc",
    "identify_layers",
    "layer_model_peaks",
    "layer_peaks",
    "layer_shares",
    "mirror_peaks",
    "mode_psd",
    "peak_identification",
    "screen_peak_fit",
    "welch_dof",
]
