"""A reference per-mode Kalman predictor on filterpy (slow; for tests)."""

from __future__ import annotations

import numpy as np

from ..core.realform import real_form, real_vector
from .gains import model_gain
from .models import StateSpaceModel

__all__ = ["filterpy_predict"]


def filterpy_predict(
    model: StateSpaceModel, y: np.ndarray, *, method: str = "scipy"
) -> np.ndarray:
    """Reference: the steady-state filter run by :class:`filterpy.kalman.KalmanFilter`.

    The model goes to filterpy in real form (:func:`lqgfourier.core.real_form`; filterpy
    uses ``.T``, not the conjugate transpose, so it is only correct for real matrices),
    with the covariance started at the steady-state posterior so that every update uses
    the steady-state gain (the Riccati recursion stays at its fixed point). Reduced
    models only (no DM input).

    Parameters
    ----------
    model : StateSpaceModel
        A reduced model (:func:`lqgfourier.kalman.reduced_model`).
    y : ndarray, shape (T,)
        Complex measurements.
    method : {"scipy", "control"}, optional
        DARE solver for the initial covariance.

    Returns
    -------
    ndarray, complex, shape (T,)
        ``out[t] = phi(t + lag | t)``.

    Raises
    ------
    ValueError
        For a study model.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.kalman import filterpy_predict, layer_model, reduced_model
    >>> m = reduced_model(layer_model([0.9], [1.0], dt=1e-3), lag=1)
    >>> filterpy_predict(m, np.ones(2)).real.round(6).tolist()  # K = 1: 0.9 * y
    [0.9, 0.9]
    """
    from filterpy.kalman import KalmanFilter

    if model.formulation != "reduced":
        raise ValueError("filterpy_predict takes a reduced model (no DM input)")
    gain = model_gain(model, method=method)  # type: ignore[arg-type]
    n = model.n_states
    kf = KalmanFilter(dim_x=2 * n, dim_z=2)
    kf.F = real_form(model.A)
    kf.H = real_form(model.C)
    kf.Q = real_form(model.Q) / 2
    kf.R = real_form(np.array([[model.R]])) / 2
    kf.P = real_form(gain.posterior_cov) / 2
    kf.x = np.zeros((2 * n, 1))
    output = real_form(model.H)
    meas = real_vector(np.asarray(y, dtype=complex)[:, None])
    out = np.empty(meas.shape[0], dtype=complex)
    for t in range(meas.shape[0]):
        kf.predict()
        kf.update(meas[t][:, None])
        pred = output @ kf.x
        out[t] = pred[0, 0] + 1j * pred[1, 0]
    return out
