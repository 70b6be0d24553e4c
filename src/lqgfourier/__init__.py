"""lqgfourier: predictive wavefront control for adaptive optics.

Predictive Fourier control (PFC) and empirical orthogonal functions (EOF) side by side,
with integrators as baselines, replayed causally on simulated turbulence or telemetry and
analysed in the frequency domain. The conventions (units, axes, wind sign, Fourier sign,
lag and causality) are in ``docs/conventions.rst``; the layout is in
``docs/organisation.rst``.
"""

from importlib.metadata import PackageNotFoundError, version
from typing import Any

from . import (
    analysis,
    atmosphere,
    core,
    eof,
    evaluation,
    experiments,
    io,
    kalman,
    pfc,
    plotting,
    predictors,
    reporting,
    telemetry,
    transforms,
)
from ._compat import install as _install_aliases
from .analysis import (
    ClosedLoop,
    FrequencyResponse,
    MarginMap,
    RejectionMap,
    StabilityMargins,
    closed_loop,
    frequency_response,
    margin_map,
    noise_transfer,
    rejection,
    rejection_map,
    stability_margins,
    wind_rejection_map,
)
from .core.data import DataSet, Modes, Screens, circular_mask, require_frames
from .core.metrics import modal_rms, residual_rms, strehl
from .evaluation.bounds import ModeBound, bound_columns, mode_prediction_bound, prediction_bound
from .evaluation.closed_loop import replay_closed_loop
from .evaluation.contrast import (
    ContrastCurve,
    CoronagraphImage,
    contrast_curve,
    contrast_curves,
    coronagraph_image,
)
from .evaluation.noise import add_wfs_noise
from .evaluation.open_loop import ReplayResult, ReplaySummary, replay, score
from .experiments.learning_curve import TrainingCurve, eof_training_curve
from .pfc.summary import PFCFitSummary
from .plotting.selection import plot_eof_ranks, plot_eof_selection
from .plotting.training import plot_training_curve
from .predictors import (
    EOF,
    PFC,
    BasePredictor,
    Integrator,
    LeakyIntegrator,
    NotFittedError,
    Predictor,
    Supervised,
)
from .reporting.report import Report, ReportPaths

try:
    __version__ = version("lqgfourier")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0+unknown"

_ALIASES = _install_aliases(__name__)


def __getattr__(name: str) -> Any:
    # Old flat module paths (lf.spectra, lf.fourier, ...) for one release: their
    # attributes warn with the new location (see _compat).
    if name in _ALIASES:
        return _ALIASES[name]
    raise AttributeError(f"module 'lqgfourier' has no attribute {name!r}")


__all__ = [
    "EOF",
    "PFC",
    "BasePredictor",
    "ClosedLoop",
    "ContrastCurve",
    "CoronagraphImage",
    "DataSet",
    "FrequencyResponse",
    "Integrator",
    "LeakyIntegrator",
    "MarginMap",
    "ModeBound",
    "Modes",
    "NotFittedError",
    "PFCFitSummary",
    "Predictor",
    "RejectionMap",
    "ReplayResult",
    "ReplaySummary",
    "Report",
    "ReportPaths",
    "Screens",
    "StabilityMargins",
    "Supervised",
    "TrainingCurve",
    "__version__",
    "add_wfs_noise",
    "analysis",
    "atmosphere",
    "bound_columns",
    "circular_mask",
    "closed_loop",
    "contrast_curve",
    "contrast_curves",
    "core",
    "coronagraph_image",
    "eof",
    "eof_training_curve",
    "evaluation",
    "experiments",
    "frequency_response",
    "io",
    "kalman",
    "margin_map",
    "modal_rms",
    "mode_prediction_bound",
    "noise_transfer",
    "pfc",
    "plot_eof_ranks",
    "plot_eof_selection",
    "plot_training_curve",
    "plotting",
    "prediction_bound",
    "predictors",
    "rejection",
    "rejection_map",
    "replay",
    "replay_closed_loop",
    "reporting",
    "require_frames",
    "residual_rms",
    "score",
    "stability_margins",
    "strehl",
    "telemetry",
    "transforms",
    "wind_rejection_map",
]
