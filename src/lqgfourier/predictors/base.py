"""The predictor protocol and the template every predictor of the package follows.

A predictor estimates the wavefront ``lag`` frames ahead of the newest measurement. The
causality rule (docs/conventions.rst): ``predict(data)[t]`` uses frames ``<= t - lag`` only
and is NaN where no estimate exists yet; ``step(frame)`` pushes the newest frame and
returns the estimate of the frame ``lag`` steps later.

:class:`BasePredictor` is a template: its public methods validate and then call the
hooks a subclass implements (``_fit``, ``_predict``, ``_step``, ``_reset``,
``_transfer_function`` and optionally ``_state_space``), so that every predictor checks
its input the same way and analysis code needs nothing but the protocol.
"""

from __future__ import annotations

import inspect
from typing import TYPE_CHECKING, Any, Protocol, Self, runtime_checkable

import numpy as np

from ..core.data import DataSet, Modes, Screens
from ..core.validation import check_int
from ..transforms.grid import GridName, ModeGrid

if TYPE_CHECKING:
    import control

__all__ = ["BasePredictor", "ModeLike", "NotFittedError", "Predictor"]

ModeLike = tuple[int, int] | int
"""A Fourier mode ``(k, l)`` for :class:`Screens`, a column index for :class:`Modes`."""


class NotFittedError(ValueError, AttributeError):
    """Raised when a predictor is used before :meth:`~BasePredictor.fit`."""


@runtime_checkable
class Predictor(Protocol):
    """What :func:`lqgfourier.replay` and the analysis functions need of a predictor."""

    lag: int

    def fit(self, data: DataSet) -> Self:
        """Learn from training data.

        Parameters
        ----------
        data : Screens or Modes
            Training data.

        Returns
        -------
        self
        """
        ...

    def predict(self, data: DataSet) -> np.ndarray:
        """Causal estimates, NaN in warm-up.

        Parameters
        ----------
        data : Screens or Modes
            Test data.

        Returns
        -------
        ndarray
            Shaped like ``data.array``.
        """
        ...

    def step(self, frame: np.ndarray) -> np.ndarray:
        """Push the newest frame; return the estimate ``lag`` frames ahead.

        Parameters
        ----------
        frame : ndarray
            One frame.

        Returns
        -------
        ndarray
            Shaped like ``frame``.
        """
        ...

    def reset(self) -> None:
        """Forget the online state of :meth:`step`."""
        ...

    def transfer_function(self, mode: ModeLike) -> control.TransferFunction:
        """Discrete filter from measurement to prediction on one mode.

        Parameters
        ----------
        mode : (k, l) or int
            A Fourier mode of the screen, or a column index for Modes.

        Returns
        -------
        control.TransferFunction
        """
        ...


class BasePredictor:
    """Template of the package's predictors.

    Subclasses store their keyword hyperparameters in ``__init__`` (nothing else) and
    implement the hooks:

    - ``_check_params()``: validate the hyperparameters (default: nothing to check);
    - ``_fit(data)``: learn; set fitted attributes (names ending in ``_``);
    - ``_predict(data)``: the causal predictions, shaped like ``data.array``;
    - ``_step(frame)`` and ``_reset()``: the online filter;
    - ``_transfer_function(mode)``: the filter of one mode of :attr:`mode_grid_`'s model
      grid (or one column of Modes data), a discrete ``control.TransferFunction``;
    - ``_state_space(mode)``, optional: the same filter as a ``control.StateSpace`` when
      the predictor has an exact realisation (analysis then prefers it).

    :meth:`fit` records the data layout (``kind_``, ``frame_shape_``, ``dt_``, and for
    Screens ``diameter_``, ``pupil_`` and :attr:`mode_grid_`, the screen grid unless
    ``_fit`` sets another); :meth:`predict`, :meth:`step` and :meth:`transfer_function`
    check their input against it before calling the hooks.

    Parameters
    ----------
    lag : int, optional
        Frames between the newest measurement and the corrected frame (default 2).
    """

    lag: int
    mode_grid_: ModeGrid | None

    def __init__(self, *, lag: int = 2) -> None:
        self.lag = lag

    # -- scikit-learn style parameters ---------------------------------------------------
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

    # -- the template ----------------------------------------------------------------------
    def fit(self, data: DataSet) -> Self:
        """Learn from training data.

        Parameters
        ----------
        data : Screens or Modes
            Training data.

        Returns
        -------
        self

        Raises
        ------
        ValueError
            For data that is neither Screens nor Modes, or bad hyperparameters.
        """
        self.__dict__.pop("fitted_", None)
        self._fit_metadata(data)
        self._check_params()
        self._fit(data)
        self.fitted_ = True
        self.reset()
        return self

    def predict(self, data: DataSet) -> np.ndarray:
        """Causal predictions: ``out[t]`` from frames ``<= t - lag``, NaN before.

        Parameters
        ----------
        data : Screens or Modes
            Test data of the training data's kind, frame shape and frame time.

        Returns
        -------
        ndarray
            Shaped like ``data.array``.

        Raises
        ------
        NotFittedError
            Before :meth:`fit`.
        ValueError
            For data that does not match the training data: another kind, frame shape,
            ``dt``, grid diameter or pupil (Screens), unit or mode names (Modes).
        """
        self._check_predict_data(data)
        return self._predict(data)

    def step(self, frame: np.ndarray) -> np.ndarray:
        """Push the newest frame; return the estimate of the frame ``lag`` steps later.

        Parameters
        ----------
        frame : ndarray
            One screen ``(n, n)`` in nm, or one row of mode values ``(n_modes,)``.

        Returns
        -------
        ndarray
            Shaped like ``frame``.

        Raises
        ------
        NotFittedError
            Before :meth:`fit`.
        ValueError
            For a frame of another shape or with non-finite values.
        """
        return self._step(self._check_frame(frame))

    def reset(self) -> None:
        """Restart the online filter of :meth:`step` from its initial state."""
        if getattr(self, "fitted_", False):
            self._reset()

    def replay_info(self) -> dict[str, Any]:
        """What :func:`lqgfourier.replay` reports of the last :meth:`predict`.

        Predictors that decide along the run (a supervisor's switches, an adaptive
        filter's handovers) override it; by default there is nothing to report.

        Returns
        -------
        dict
            Plain values for ``ReplayResult.info["decisions"]``; empty by default.
        """
        return {}

    def transfer_function(
        self, mode: ModeLike, *, grid: GridName = "screen"
    ) -> control.TransferFunction:
        """The discrete filter from measurement to prediction on one mode.

        Complex filters (Fourier modes) come in python-control's real 2x2 form
        ``[[Re H, -Im H], [Im H, Re H]]`` acting on ``(Re c, Im c)``, which
        :func:`lqgfourier.rejection` and the other analysis functions accept.

        Parameters
        ----------
        mode : (k, l) or int
            A Fourier mode of the screen (``grid="screen"``, default) or of the model's
            grid (``grid="model"``, see :attr:`mode_grid_`); a column index for Modes.
        grid : {"screen", "model"}, optional
            The grid that ``mode`` names.

        Returns
        -------
        control.TransferFunction
            Discrete with the training ``dt``.

        Raises
        ------
        NotFittedError
            Before :meth:`fit`.
        ValueError
            For a mode outside the grid.
        """
        return self._transfer_function(self._model_mode(mode, grid))

    def filter_system(
        self, mode: ModeLike, *, grid: GridName = "screen"
    ) -> control.TransferFunction | control.StateSpace:
        """One mode's filter in the most accurate form the predictor has.

        A ``control.StateSpace`` for predictors with an exact realisation (PFC), else
        :meth:`transfer_function`. The analysis functions evaluate this.

        Parameters
        ----------
        mode : (k, l) or int
            As for :meth:`transfer_function`.
        grid : {"screen", "model"}, optional
            As for :meth:`transfer_function`.

        Returns
        -------
        control.StateSpace or control.TransferFunction
        """
        model_mode = self._model_mode(mode, grid)
        system = self._state_space(model_mode)
        return self._transfer_function(model_mode) if system is None else system

    # -- hooks -----------------------------------------------------------------------------
    def _check_params(self) -> None:
        """Validate the hyperparameters (default: nothing beyond ``lag``)."""

    def _fit(self, data: DataSet) -> None:
        raise NotImplementedError

    def _predict(self, data: DataSet) -> np.ndarray:
        raise NotImplementedError

    def _step(self, frame: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _reset(self) -> None:
        """Reset the online state (default: there is none)."""

    def _transfer_function(self, mode: ModeLike) -> control.TransferFunction:
        raise NotImplementedError

    def _state_space(self, mode: ModeLike) -> control.StateSpace | None:
        """An exact state-space realisation of the mode's filter, or None (default)."""
        return None

    # -- checks ----------------------------------------------------------------------------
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
        self.mode_grid_ = None
        if isinstance(data, Screens):
            self.diameter_ = data.diameter
            self.pupil_ = data.pupil
            self.mode_grid_ = ModeGrid.identity(data.n, data.diameter)
        else:
            self.names_ = data.names
            self.unit_ = data.unit

    def _check_fitted(self) -> None:
        if not getattr(self, "fitted_", False):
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
        if isinstance(data, Screens):
            self._check_same_grid(data)
        else:
            self._check_same_modes(data)

    def _check_same_grid(self, data: Screens) -> None:
        # The same pixel count on another diameter is another set of spatial frequencies
        # (the wind moves by other fractions of the grid per frame).
        diameter = getattr(self, "diameter_", None)
        if diameter is not None and not np.isclose(data.diameter, diameter, rtol=1e-9, atol=0):
            raise ValueError(
                f"data has diameter={data.diameter:g} m but the predictor was fitted on "
                f"{diameter:g} m; refit on data of this grid"
            )
        pupil = getattr(self, "pupil_", None)
        if pupil is not None and not np.array_equal(data.pupil, pupil):
            differ = int(np.count_nonzero(data.pupil != pupil))
            raise ValueError(
                f"data has another pupil than the training data ({int(data.pupil.sum())} "
                f"pixels against {int(pupil.sum())}, {differ} pixels differ); refit on "
                "data with this pupil"
            )

    def _check_same_modes(self, data: Modes) -> None:
        unit = getattr(self, "unit_", None)
        if unit is not None and data.unit != unit:
            raise ValueError(
                f"data are in {data.unit!r} but the predictor was fitted on {unit!r}; "
                "convert them to the training unit"
            )
        names = getattr(self, "names_", None)
        if names is not None and tuple(data.names) != tuple(names):
            raise ValueError(
                f"data have modes {list(data.names)} but the predictor was fitted on "
                f"{list(names)}; pass the columns in the training order"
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

    def _model_mode(self, mode: ModeLike, grid: GridName) -> ModeLike:
        """Validate ``mode``; return it as a mode of the model grid (or a column index)."""
        self._check_fitted()
        if self.kind_ == "modes":
            if isinstance(mode, tuple):
                raise ValueError(f"mode must be a column index for Modes data, got {mode!r}")
            index = check_int(mode, "mode", minimum=0)
            if index >= self.frame_shape_[0]:
                raise ValueError(f"mode={index} is out of range for {self.frame_shape_[0]} modes")
            return index
        assert self.mode_grid_ is not None  # set for every Screens fit
        return self.mode_grid_.to_model(mode, grid=grid)

    def _nan_output(self, data: DataSet) -> np.ndarray:
        """An all-NaN prediction array shaped like ``data.array``."""
        dtype = np.result_type(data.array.dtype, np.float64)
        return np.full(data.array.shape, np.nan, dtype=dtype)

    def fit_predict(self, train: DataSet, test: DataSet) -> np.ndarray:
        """``fit(train)`` then ``predict(test)``.

        Parameters
        ----------
        train, test : Screens or Modes
            Training and test data.

        Returns
        -------
        ndarray
            ``predict(test)``.
        """
        return self.fit(train).predict(test)
