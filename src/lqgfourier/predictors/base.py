"""The predictor protocol shared by the integrators, PFC and EOF.

A predictor estimates the wavefront ``lag`` frames ahead of the newest measurement.
DESIGN.md's causality rule: ``predict(data)[t]`` uses frames ``<= t - lag`` only and is
NaN where no estimate exists yet (warm-up); ``step(frame)`` pushes the newest frame and
returns the estimate of the frame ``lag`` steps later.

:class:`BasePredictor` holds what every implementation repeats: the scikit-learn estimator
rules (hyperparameters stored by ``__init__``, fitted state ending in ``_``, a clear error
when used unfitted) and the checks that the data fed to ``predict`` matches the data seen
by ``fit``.
"""

from __future__ import annotations

import inspect
from typing import TYPE_CHECKING, Any, Protocol, Self, runtime_checkable

import numpy as np

from ..core.data import DataSet, Modes, Screens
from ..core.validation import check_int

if TYPE_CHECKING:
    import control

__all__ = ["BasePredictor", "ModeLike", "NotFittedError", "Predictor"]


ModeLike = tuple[int, int] | int


"""A Fourier mode ``(k, l)`` for :class:`Screens`, a column index for :class:`Modes`."""


class NotFittedError(ValueError, AttributeError):
    """Raised when a predictor is used before :meth:`fit`."""


@runtime_checkable
class Predictor(Protocol):
    """What :func:`lqgfourier.replay` and the analysis functions need of a predictor."""

    lag: int

    def fit(self, data: DataSet) -> Self:
        """Learn from training data; return ``self``."""
        ...

    def predict(self, data: DataSet) -> np.ndarray:
        """Causal estimates shaped like ``data.array``, NaN in warm-up."""
        ...

    def step(self, frame: np.ndarray) -> np.ndarray:
        """Push the newest frame; return the estimate ``lag`` frames ahead."""
        ...

    def reset(self) -> None:
        """Forget the online state of :meth:`step`."""
        ...

    def transfer_function(self, mode: ModeLike) -> control.TransferFunction:
        """Discrete filter from measurement to prediction on one mode."""
        ...


class BasePredictor:
    """Common machinery for predictors; subclasses implement the numerical parts.

    Subclasses call :meth:`_fit_metadata` in ``fit`` and :meth:`_check_predict_data`
    in ``predict``.
    """

    lag: int

    def __init__(self, *, lag: int = 2) -> None:
        self.lag = lag

    # -- scikit-learn style parameter handling -------------------------------------
    @classmethod
    def _param_names(cls) -> list[str]:
        signature = inspect.signature(cls.__init__)
        return [
            name
            for name, p in signature.parameters.items()
            if name != "self" and p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)
        ]

    def get_params(self) -> dict[str, Any]:
        """Hyperparameters given to ``__init__``, by name."""
        return {name: getattr(self, name) for name in self._param_names()}

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({params})"

    # -- fitted-state bookkeeping ------------------------------------------------------
    def _validated_lag(self) -> int:
        return check_int(self.lag, "lag", minimum=1)

    def _fit_metadata(self, data: DataSet) -> None:
        """Record what ``predict`` and ``transfer_function`` must match later."""
        if not isinstance(data, Screens | Modes):
            raise ValueError(
                f"data must be lf.Screens or lf.Modes, got {type(data).__name__}; "
                "wrap arrays with lf.Screens(phase, dt=..., diameter=...) or "
                "lf.Modes(values, dt=...)"
            )
        self._validated_lag()
        self.kind_ = "screens" if isinstance(data, Screens) else "modes"
        self.frame_shape_ = data.frame_shape
        self.dt_ = data.dt
        if isinstance(data, Screens):
            self.diameter_ = data.diameter
            self.pupil_ = data.pupil

    def _check_fitted(self) -> None:
        if not hasattr(self, "dt_"):
            raise NotFittedError(
                f"this {type(self).__name__} is not fitted yet; call fit(train) first"
            )

    def _check_predict_data(self, data: DataSet) -> None:
        self._check_fitted()
        expected = Screens if self.kind_ == "screens" else Modes
        if not isinstance(data, expected):
            raise ValueError(
                f"{type(self).__name__} was fitted on {expected.__name__}, "
                f"got {type(data).__name__}; predict on the same kind of data"
            )
        if data.frame_shape != self.frame_shape_:
            raise ValueError(
                f"data frames have shape {data.frame_shape} but the predictor was fitted "
                f"on {self.frame_shape_}; refit on data of this shape"
            )
        if not np.isclose(data.dt, self.dt_, rtol=1e-9, atol=0.0):
            raise ValueError(
                f"data has dt={data.dt:g} s but the predictor was fitted with "
                f"dt={self.dt_:g} s; refit on data at this frame rate"
            )

    def _check_frame(self, frame: np.ndarray) -> np.ndarray:
        self._check_fitted()
        frame = np.asarray(frame)
        if frame.shape != self.frame_shape_:
            raise ValueError(
                f"frame must have shape {self.frame_shape_}, got {frame.shape}; "
                "step() takes one frame at a time"
            )
        if not np.all(np.isfinite(frame)):
            raise ValueError("frame contains NaN or infinite values")
        return frame

    def _check_mode(self, mode: ModeLike) -> ModeLike:
        """Validate a mode against the fitted data kind."""
        self._check_fitted()
        if self.kind_ == "modes":
            if isinstance(mode, tuple):
                raise ValueError(f"mode must be a column index for Modes data, got {mode!r}")
            index = check_int(mode, "mode", minimum=0)
            if index >= self.frame_shape_[0]:
                raise ValueError(f"mode={index} is out of range for {self.frame_shape_[0]} modes")
            return index
        if not (isinstance(mode, tuple) and len(mode) == 2):
            raise ValueError(f"mode must be a Fourier mode (k, l) for Screens data, got {mode!r}")
        from ..transforms.fourier import fft_position

        fft_position(mode[0], mode[1], self.frame_shape_[0])
        return (int(mode[0]), int(mode[1]))

    def _nan_output(self, data: DataSet) -> np.ndarray:
        """An all-NaN prediction array shaped like ``data.array``."""
        dtype = np.result_type(data.array.dtype, np.float64)
        return np.full(data.array.shape, np.nan, dtype=dtype)

    def fit_predict(self, train: DataSet, test: DataSet) -> np.ndarray:
        """``fit(train)`` then ``predict(test)``."""
        return self.fit(train).predict(test)  # type: ignore[attr-defined]
