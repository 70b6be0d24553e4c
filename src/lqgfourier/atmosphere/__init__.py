"""Simulated turbulence: profiles, the von Karman structure function, hcipy screens and
their cache.
"""

from .cache import cache_dir
from .frozen_flow import simulate
from .profiles import MAUNAKEA, PRESETS, CacheWarning, Layer, profile
from .structure import von_karman_structure_function

__all__ = [
    "MAUNAKEA",
    "PRESETS",
    "CacheWarning",
    "Layer",
    "cache_dir",
    "profile",
    "simulate",
    "von_karman_structure_function",
]
