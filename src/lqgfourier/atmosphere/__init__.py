"""Simulated turbulence: profiles, the von Karman structure function, hcipy screens and
their cache, boiling, non-stationary screens from the autoregressive Fourier method, and
the shift between two frames.
"""

from .boiling import BoilingModel, boiling_model, simulate_boiling
from .boiling_layer import BoilingLayer, EddyTurnover
from .boiling_presets import (
    BOILING_PRESETS,
    PRESET_BOILING,
    PRESET_TURN_DEG,
    boiling_profile,
    with_schedule,
)
from .cache import cache_dir
from .displacement import frame_shift
from .frozen_flow import simulate
from .profiles import MAUNAKEA, PRESETS, CacheWarning, Layer, profile
from .schedule import Schedule, StrengthChange, WindChange
from .structure import von_karman_structure_function

__all__ = [
    "BOILING_PRESETS",
    "MAUNAKEA",
    "PRESETS",
    "PRESET_BOILING",
    "PRESET_TURN_DEG",
    "BoilingLayer",
    "BoilingModel",
    "CacheWarning",
    "EddyTurnover",
    "Layer",
    "Schedule",
    "StrengthChange",
    "WindChange",
    "boiling_model",
    "boiling_profile",
    "cache_dir",
    "frame_shift",
    "profile",
    "simulate",
    "simulate_boiling",
    "von_karman_structure_function",
    "with_schedule",
]
