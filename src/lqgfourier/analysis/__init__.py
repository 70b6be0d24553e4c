"""Frequency-domain analysis: rejection, noise transfer, closed loop and stability margins,
per mode.
"""

from .filters import FilterPrecisionError
from .loop import ClosedLoop, closed_loop
from .maps import MarginMap, RejectionMap, margin_map, rejection_map, wind_rejection_map
from .margins import StabilityMargins, stability_margins
from .responses import FrequencyResponse, frequency_response, noise_transfer, rejection

__all__ = [
    "ClosedLoop",
    "FilterPrecisionError",
    "FrequencyResponse",
    "MarginMap",
    "RejectionMap",
    "StabilityMargins",
    "closed_loop",
    "frequency_response",
    "margin_map",
    "noise_transfer",
    "rejection",
    "rejection_map",
    "stability_margins",
    "wind_rejection_map",
]
