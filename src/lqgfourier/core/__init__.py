"""The data model and the checks and metrics every layer uses (layer 0: imports nothing of
the package).
"""

from .data import DataSet, Modes, Screens, circular_mask, require_frames
from .metrics import modal_rms, residual_rms, strehl
from .realform import complex_form, real_form, real_transfer_function, real_vector
from .validation import (
    SeedLike,
    as_generator,
    check_finite_array,
    check_int,
    check_mask,
    check_positive,
)

__all__ = [
    "DataSet",
    "Modes",
    "Screens",
    "SeedLike",
    "as_generator",
    "check_finite_array",
    "check_int",
    "check_mask",
    "check_positive",
    "circular_mask",
    "complex_form",
    "modal_rms",
    "real_form",
    "real_transfer_function",
    "real_vector",
    "require_frames",
    "residual_rms",
    "strehl",
]
