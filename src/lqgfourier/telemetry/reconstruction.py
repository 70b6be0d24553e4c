"""Pseudo-open-loop reconstruction of closed-loop telemetry."""

from __future__ import annotations

from typing import overload

import numpy as np

from ..core.data import Modes
from ..core.validation import check_int, check_positive

__all__ = ["pseudo_open_loop"]


@overload
def pseudo_open_loop(
    residuals: Modes,
    commands: Modes | np.ndarray,
    *,
    sign: int = ...,
    gain: float = ...,
    command_lag: int = ...,
) -> Modes: ...


@overload
def pseudo_open_loop(
    residuals: np.ndarray,
    commands: Modes | np.ndarray,
    *,
    sign: int = ...,
    gain: float = ...,
    command_lag: int = ...,
) -> np.ndarray: ...


def pseudo_open_loop(
    residuals: Modes | np.ndarray,
    commands: Modes | np.ndarray,
    *,
    sign: int = 1,
    gain: float = 1.0,
    command_lag: int = 1,
) -> Modes | np.ndarray:
    """Reconstruct the open-loop disturbance from closed-loop residuals and commands.

    ``open_loop[i] = residuals[i + command_lag] + sign * gain * commands[i]`` for
    ``i = 0 .. n_frames - command_lag - 1``: frame ``i`` of the output is residual frame
    ``i + command_lag``, so the first ``command_lag`` residual frames (whose commands
    were not recorded) are dropped.

    Parameters
    ----------
    residuals : Modes or array_like, shape (n_frames, n_modes) or (n_frames,)
        Closed-loop measurements (e.g. Keck's ``Centroid``), any unit.
    commands : Modes or array_like, same shape
        Commands sent by the loop, frame by frame (e.g. Keck's ``Commands``).
    sign : {1, -1}, optional
        Sign of the command term (default +1).
    gain : float, optional
        Factor converting command units into residual units, multiplying the commands
        only (default 1). It is the single-mode interaction matrix of the pseudo-open-
        loop formula ``s_ol = s_res + D u``: a factor on the whole sum would only change
        units, which no predictor comparison notices.
    command_lag : int, optional
        Frames between a command and the residual it first affects (default 1, >= 0).

    Returns
    -------
    Modes or ndarray
        ``Modes`` (``dt``, names and unit of ``residuals``) if ``residuals`` is a
        ``Modes``, else a float64 array shaped like ``residuals`` minus
        ``command_lag`` frames.

    Notes
    -----
    The shipped Keck n0088 file ``OpenLoop`` equals ``Centroid[1:] + Commands[:-1]``,
    i.e. the defaults ``sign=+1, gain=1, command_lag=1`` (to 1.5e-8 arcsec, the float32
    rounding of the stored sum). The sign also follows from the loop itself: regressing
    the command increments on the residuals gives ``c[t] - c[t-1] ~ +0.1 r[t]``, a
    positive integrator gain, and the loop is stable (the residual RMS is half the open
    loop's) only if the correction is ``+c``; ``c[t]`` uses ``r[t]``, so it acts from
    frame ``t + 1`` on (``command_lag=1``). The data cannot fix ``gain`` (any positive
    value keeps the loop stable); 1 is the convention of the shipped file. The reference
    study writes its Keck formula with ``sign=-1, gain=0.6``
    (:data:`STUDY_KECK_FORMULA`), for commands of the opposite sign and other units.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.telemetry import pseudo_open_loop
    >>> residuals = np.array([0.5, 0.25, 0.125, 0.0625])
    >>> commands = np.array([1.0, 2.0, 3.0, 4.0])
    >>> pseudo_open_loop(residuals, commands).tolist()
    [1.25, 2.125, 3.0625]
    >>> pseudo_open_loop(residuals, commands, sign=-1, gain=0.5, command_lag=2).tolist()
    [-0.375, -0.9375]
    """
    if sign not in (1, -1) or isinstance(sign, bool):
        raise ValueError(f"sign must be +1 or -1, got {sign!r}")
    gain = check_positive(gain, "gain")
    command_lag = check_int(command_lag, "command_lag", minimum=0)
    res = _modal_array(residuals, "residuals")
    com = _modal_array(commands, "commands")
    if res.shape != com.shape:
        raise ValueError(
            f"residuals and commands must have the same shape, got {res.shape} and "
            f"{com.shape}; trim them to the same frames"
        )
    if (
        isinstance(residuals, Modes)
        and isinstance(commands, Modes)
        and not np.isclose(residuals.dt, commands.dt, rtol=1e-9, atol=0.0)
    ):
        raise ValueError(
            f"residuals and commands have different dt ({residuals.dt} and "
            f"{commands.dt} s); they must be sampled together"
        )
    n_frames = res.shape[0]
    if n_frames <= command_lag:
        raise ValueError(
            f"pseudo_open_loop needs more than command_lag={command_lag} frames, got "
            f"{n_frames}; pass longer telemetry"
        )
    dtype = np.result_type(res.dtype, com.dtype, np.float64)
    applied = com[: n_frames - command_lag].astype(dtype)
    values = res[command_lag:].astype(dtype) + (sign * gain) * applied
    if isinstance(residuals, Modes):
        values.flags.writeable = False  # ours alone: Modes need not copy it
        return residuals.with_array(values)
    return values


def _modal_array(data: Modes | np.ndarray, name: str) -> np.ndarray:
    if isinstance(data, Modes):
        return data.values
    array = np.asarray(data)
    if array.ndim not in (1, 2):
        raise ValueError(
            f"{name} must be 1-D (n_frames,) or 2-D (n_frames, n_modes), got shape {array.shape}"
        )
    if not np.issubdtype(array.dtype, np.number) or array.dtype == bool:
        raise ValueError(f"{name} must be a numeric array, got dtype {array.dtype}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} contains NaN or infinite values; clean the telemetry first")
    return array
