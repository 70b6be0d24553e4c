"""Screens to Fourier coefficients and back: the FFT convention and pupil-edge handling."""

from .edge import EDGE_METHODS, EdgeTransform, edge_transform, extend
from .fourier import (
    conjugate_mode,
    decompose,
    fft_position,
    fourier_modes,
    hermitian_half,
    mode_grid,
    mode_index,
    reconstruct,
    wind_frequency_hz,
)
from .frame_plan import FramePlan
from .grid import GridName, ModeGrid

__all__ = [
    "EDGE_METHODS",
    "EdgeTransform",
    "FramePlan",
    "GridName",
    "ModeGrid",
    "conjugate_mode",
    "decompose",
    "edge_transform",
    "extend",
    "fft_position",
    "fourier_modes",
    "hermitian_half",
    "mode_grid",
    "mode_index",
    "reconstruct",
    "wind_frequency_hz",
]
