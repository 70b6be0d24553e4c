"""Kalman filtering of AR(1) layers: models, steady-state gains, the vectorised filter
bank, transfer functions.
"""

from .bank import FilterBank, FilterRun, bank_from_gains, filter_bank, run_model
from .filterpy_reference import filterpy_predict
from .gains import (
    BatchGains,
    KalmanGain,
    model_gain,
    prediction_error_var,
    steady_state_gain,
    steady_state_gains,
)
from .models import LayerModel, StateSpaceModel, layer_model, reduced_model, study_model
from .transfer import filter_polynomials, mode_state_space, mode_transfer_function

__all__ = [
    "BatchGains",
    "FilterBank",
    "FilterRun",
    "KalmanGain",
    "LayerModel",
    "StateSpaceModel",
    "bank_from_gains",
    "filter_bank",
    "filter_polynomials",
    "filterpy_predict",
    "layer_model",
    "mode_state_space",
    "mode_transfer_function",
    "model_gain",
    "prediction_error_var",
    "reduced_model",
    "run_model",
    "steady_state_gain",
    "steady_state_gains",
    "study_model",
]
