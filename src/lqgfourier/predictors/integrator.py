"""The quasi-integrator: the newest measurement is the prediction."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..core.data import DataSet
from .base import BasePredictor, ModeLike

if TYPE_CHECKING:
    import control

__all__ = ["Integrator"]


class Integrator(BasePredictor):
    """Quasi-integrator: ``prediction[t] = data[t - lag]``.

    The reference study's baseline [Fowler2022]_: a perfect integrator with unit gain
    that applies the newest pseudo-open-loop measurement ``lag`` frames later, i.e. the
    per-mode filter ``H(z) = 1``. Its rejection is ``1 - z**-lag``.

    Parameters
    ----------
    lag : int, optional
        Frames between the newest measurement and the corrected frame (default 2).

    Attributes
    ----------
    kind_ : {"screens", "modes"}
        Kind of the training data.
    frame_shape_ : tuple of int
        Shape of one frame of the training data.
    dt_ : float
        Frame time of the training data, seconds.

    References
    ----------
    .. [Fowler2022] J. Fowler, M. van Kooten, R. Jensen-Clem, "Battle of the predictive
       wavefront controls", Proc. SPIE 12185 (2022).

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> data = lf.Modes(np.arange(5.0)[:, None], dt=1e-3)
    >>> lf.Integrator(lag=2).fit(data).predict(data)[:, 0].tolist()
    [nan, nan, 0.0, 1.0, 2.0]
    """

    def __init__(self, *, lag: int = 2) -> None:
        self.lag = lag

    def _fit(self, data: DataSet) -> None:
        """The quasi-integrator has nothing to learn."""

    def _predict(self, data: DataSet) -> np.ndarray:
        out = self._nan_output(data)
        lag = self._validated_lag()
        if data.n_frames > lag:
            out[lag:] = data.array[:-lag]
        return out

    def _step(self, frame: np.ndarray) -> np.ndarray:
        # The estimate lag frames ahead is the newest frame itself.
        return np.array(frame, dtype=np.result_type(frame.dtype, np.float64))

    def _transfer_function(self, mode: ModeLike) -> control.TransferFunction:
        import control

        return control.tf([1.0], [1.0], self.dt_)
