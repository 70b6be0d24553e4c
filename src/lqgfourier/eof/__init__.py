"""The numerical stages of the EOF predictor: lagged products, normal equations, ridge
solutions, the choice of the regularisation.
"""

from .adaptive_run import ForgettingLog, ForgettingRun, ForgettingStart, start_forgetting
from .cvxpy_form import CvxpyRidge, fit_cvxpy
from .eigen import RidgeSpectrum, partial_spectrum, ridge_spectrum, sample_spectrum
from .fitting import fit_global_ridge, fit_local_ridge
from .forgetting import (
    DecayedEquations,
    Forgetting,
    decayed_normal_equations,
    forgetting_options,
    select_alpha,
    solve_decayed,
)
from .geometry import EDGE_RINGS, edge_rings, neighbor_indices, square_tiles
from .low_rank import output_basis, reduced_rank_curve
from .normal_equations import (
    HoldoutSplit,
    LocalNormalEquations,
    NormalEquations,
    history_normal_equations,
    history_normal_equations_split,
    history_samples,
    local_normal_equations,
    local_normal_equations_split,
)
from .pooling import PixelGroups, pixel_groups
from .products import grouped_lagged_products, lagged_products
from .records import RANK_TOLERANCE, RidgeFit, RidgeSelection, rank_grid
from .ridge import regularisation, solve_ridge, solve_ridge_batched
from .selection import (
    DEFAULT_ALPHAS,
    RidgeSystems,
    gcv_curves,
    holdout_curves,
    increment_form,
    ridge_systems,
    spectral_coef,
)
from .stepping import HistoryStep, grid_filter

__all__ = [
    "DEFAULT_ALPHAS",
    "EDGE_RINGS",
    "RANK_TOLERANCE",
    "CvxpyRidge",
    "DecayedEquations",
    "Forgetting",
    "ForgettingLog",
    "ForgettingRun",
    "ForgettingStart",
    "HistoryStep",
    "HoldoutSplit",
    "LocalNormalEquations",
    "NormalEquations",
    "PixelGroups",
    "RidgeFit",
    "RidgeSelection",
    "RidgeSpectrum",
    "RidgeSystems",
    "decayed_normal_equations",
    "edge_rings",
    "fit_cvxpy",
    "fit_global_ridge",
    "fit_local_ridge",
    "forgetting_options",
    "gcv_curves",
    "grid_filter",
    "grouped_lagged_products",
    "history_normal_equations",
    "history_normal_equations_split",
    "history_samples",
    "holdout_curves",
    "increment_form",
    "lagged_products",
    "local_normal_equations",
    "local_normal_equations_split",
    "neighbor_indices",
    "output_basis",
    "partial_spectrum",
    "pixel_groups",
    "rank_grid",
    "reduced_rank_curve",
    "regularisation",
    "ridge_spectrum",
    "ridge_systems",
    "sample_spectrum",
    "select_alpha",
    "solve_decayed",
    "solve_ridge",
    "solve_ridge_batched",
    "spectral_coef",
    "square_tiles",
    "start_forgetting",
]
