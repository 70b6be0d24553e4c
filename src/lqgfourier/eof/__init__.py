"""The numerical stages of the EOF predictor: lagged products, normal equations, ridge
solutions.
"""

from .cvxpy_form import CvxpyRidge
from .geometry import neighbor_indices, square_tiles
from .normal_equations import (
    LocalNormalEquations,
    NormalEquations,
    history_normal_equations,
    local_normal_equations,
)
from .products import grouped_lagged_products, lagged_products
from .ridge import regularisation, solve_ridge, solve_ridge_batched

__all__ = [
    "CvxpyRidge",
    "LocalNormalEquations",
    "NormalEquations",
    "grouped_lagged_products",
    "history_normal_equations",
    "lagged_products",
    "local_normal_equations",
    "neighbor_indices",
    "regularisation",
    "solve_ridge",
    "solve_ridge_batched",
    "square_tiles",
]
