"""Plots of computed results; the only modules that import matplotlib."""

from .maps import plot_margin_map, plot_rejection_map
from .movie import movie_frames, plot_residual_panels, write_residual_movie
from .realistic import plot_bound_bars, plot_running_ratio
from .responses import plot_bode, plot_nyquist
from .selection import plot_eof_ranks, plot_eof_selection
from .spectra import plot_psd_peaks
from .sweeps import plot_sweep, save_sweep_plot
from .time_domain import plot_contrast_curves, plot_rms_time
from .training import plot_training_curve

__all__ = [
    "movie_frames",
    "plot_bode",
    "plot_bound_bars",
    "plot_contrast_curves",
    "plot_eof_ranks",
    "plot_eof_selection",
    "plot_margin_map",
    "plot_nyquist",
    "plot_psd_peaks",
    "plot_rejection_map",
    "plot_residual_panels",
    "plot_rms_time",
    "plot_running_ratio",
    "plot_sweep",
    "plot_training_curve",
    "save_sweep_plot",
    "write_residual_movie",
]
