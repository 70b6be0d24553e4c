"""Time-domain evaluation: open- and closed-loop replay, prediction bounds, WFS noise, contrast."""

from .bounds import (
    ModeBound,
    bound_columns,
    mode_prediction_bound,
    prediction_bound,
    welch_log_bias,
)
from .closed_loop import replay_closed_loop
from .contrast import (
    ContrastCurve,
    CoronagraphImage,
    azimuthal_average,
    contrast_curve,
    contrast_curves,
    coronagraph_image,
)
from .noise import add_wfs_noise, noise_sigma, signal_rms
from .open_loop import ReplayResult, ReplaySummary, replay, score
from .optimum import ModeOptimum, exact_optimum, local_filter_optimum, optimum_screens

__all__ = [
    "ContrastCurve",
    "CoronagraphImage",
    "ModeBound",
    "ModeOptimum",
    "ReplayResult",
    "ReplaySummary",
    "add_wfs_noise",
    "azimuthal_average",
    "bound_columns",
    "contrast_curve",
    "contrast_curves",
    "coronagraph_image",
    "exact_optimum",
    "local_filter_optimum",
    "mode_prediction_bound",
    "noise_sigma",
    "optimum_screens",
    "prediction_bound",
    "replay",
    "replay_closed_loop",
    "score",
    "signal_rms",
    "welch_log_bias",
]
