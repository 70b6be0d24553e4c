"""Real telemetry: pseudo-open-loop reconstruction and the Keck tip/tilt data."""

from ..io.modes import load_modes
from .keck import (
    KECK_DIR_ENV,
    KECK_DT_S,
    KECK_NAMES,
    STUDY_KECK_FORMULA,
    keck_directory,
    load_keck,
    shipped_keck_directory,
)
from .reconstruction import pseudo_open_loop

__all__ = [
    "KECK_DIR_ENV",
    "KECK_DT_S",
    "KECK_NAMES",
    "STUDY_KECK_FORMULA",
    "keck_directory",
    "load_keck",
    "load_modes",
    "pseudo_open_loop",
    "shipped_keck_directory",
]
