"""Closed-loop replay: run a predictor frame by frame in an AO loop with a DM gain error.

The open-loop replay (:func:`lqgfourier.replay`) feeds each predictor the true wavefront;
here the predictor sits in the loop, as on a real system, and sees the pseudo-open-loop
reconstruction of noisy residual measurements. The loop is defined on the theory page,
docs/theory.rst.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from ..core.data import DataSet, Screens
from ..core.validation import SeedLike, as_generator, check_positive
from ..predictors.base import Predictor
from .open_loop import ReplayResult, score

__all__ = ["replay_closed_loop"]


def replay_closed_loop(
    p: Predictor,
    test: DataSet,
    *,
    dm_gain: float = 1.0,
    noise_nm: float = 0.0,
    seed: SeedLike = None,
    name: str | None = None,
    eval_mask: np.ndarray | None = None,
    remove_tiptilt: bool = False,
    wavelength_nm: float = 500.0,
    keep_residuals: bool = False,
    divergence_factor: float = 1e3,
    progress: bool = True,
) -> ReplayResult:
    """Run a fitted predictor in closed loop over a test set and score the residual.

    Per frame ``t``: the DM applies the command issued ``lag`` frames earlier through its
    gain ``g``, ``dm[t] = g u[t - lag]``; the sensor measures ``m[t] = phi[t] - dm[t] +
    v[t]``; the controller reconstructs ``x[t] = m[t] + u[t - lag]`` with the nominal gain
    1; and ``u[t] = p.step(x[t])``. With ``g = 1`` and no noise, ``x = phi`` and the loop
    reproduces the open-loop replay to rounding (for PFC on Screens, use
    ``precision="double"``: single precision rounds :meth:`~lqgfourier.PFC.step` and
    :meth:`~lqgfourier.PFC.predict` differently); beyond the gain margins of
    :func:`lqgfourier.stability_margins` it diverges.

    Parameters
    ----------
    p : Predictor
        A fitted predictor; its online state is reset first and driven with
        :meth:`step`, one frame at a time.
    test : Screens or Modes
        The turbulence (true wavefront), shaped like the training data.
    dm_gain : float, optional
        DM (or WFS) gain ``g`` of the real system (default 1); the controller assumes 1.
    noise_nm : float, optional
        Standard deviation of the white measurement noise, in the data's unit (nm for
        Screens, added to the pupil pixels; complex modes get circular noise with
        ``E|v|^2 = noise_nm**2``). Default 0.
    seed : int, Generator or None, optional
        Seed of the noise.
    name : str, optional
        Name of the entry in the result (default: the class name in lower case).
    eval_mask, remove_tiptilt, wavelength_nm, keep_residuals
        As in :func:`lqgfourier.replay`.
    divergence_factor : float, optional
        The loop is declared diverged, and stopped, when the residual's largest absolute
        value exceeds this factor times the largest absolute value of the input so far
        (or of five noise standard deviations). Default 1000.
    progress : bool, optional
        Show a tqdm progress bar over frames (default True).

    Returns
    -------
    ReplayResult
        One entry, ``rms_nm[name]``: NaN where no command had reached the DM yet
        (warm-up: the first ``lag`` frames, and frames where ``step`` returned NaN) and
        ``inf`` from the frame where the loop diverged on. ``info["closed_loop"]`` records
        ``dm_gain``, ``noise_nm``, ``diverged_at_frame`` (None if the loop stayed bounded)
        and the predictor.

    Raises
    ------
    ValueError
        For ``dm_gain <= 0``, ``noise_nm < 0``, a ``divergence_factor <= 1``, an unfitted
        predictor, test data that do not match the training data, or a ``step`` output
        of another shape than the frame or complex for real data.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> rng = np.random.default_rng(0)
    >>> data = lf.Modes(np.cumsum(rng.normal(size=(600, 2)), axis=0), dt=1e-3)
    >>> train, test = data.split(300)
    >>> p = lf.LeakyIntegrator(gain=0.4, lag=2).fit(train)
    >>> ok = lf.replay_closed_loop(p, test, dm_gain=2.4, progress=False)  # margin 2.5
    >>> bad = lf.replay_closed_loop(p, test, dm_gain=3.0, progress=False)
    >>> ok.info["closed_loop"]["diverged_at_frame"] is None, bad["leakyintegrator"].mean_nm
    (True, inf)
    """
    dm_gain = check_positive(dm_gain, "dm_gain")
    noise_nm = check_positive(noise_nm, "noise_nm", allow_zero=True)
    divergence_factor = check_positive(divergence_factor, "divergence_factor")
    if divergence_factor <= 1.0:
        raise ValueError(f"divergence_factor must be > 1, got {divergence_factor}")
    if not isinstance(p, Predictor):
        raise ValueError(f"p must be a fitted predictor, got {type(p).__name__}")
    # predict() checks the test set against the training data without running the loop.
    check = getattr(p, "_check_predict_data", None)
    if check is not None:
        check(test)
    lag = p.lag
    name = name or type(p).__name__.lower()
    rng = as_generator(seed)

    frames = test.array
    is_complex = np.iscomplexobj(frames)
    dtype = np.complex128 if is_complex else np.float64
    noise_where = test.pupil if isinstance(test, Screens) else None
    applied = np.full(frames.shape, np.nan, dtype=dtype)
    pending: list[np.ndarray | None] = [None] * lag  # pending[t % lag] = u[t - lag]
    scale = 5.0 * noise_nm
    diverged_at: int | None = None

    from tqdm.auto import tqdm

    p.reset()
    for t in tqdm(range(test.n_frames), desc="closed loop", disable=not progress):
        phi = np.asarray(frames[t], dtype=dtype)
        command = pending[t % lag]
        # A predictor without an estimate yet (NaN) leaves the DM where it is.
        known = np.zeros_like(phi) if command is None else np.nan_to_num(command, nan=0.0)
        dm = dm_gain * known
        residual = phi - dm
        scale = max(scale, float(np.max(np.abs(phi))))
        peak = float(np.max(np.abs(residual)))
        if not math.isfinite(peak) or peak > divergence_factor * max(scale, 1e-300):
            diverged_at = t
            break
        measured = residual + _noise(rng, noise_nm, phi.shape, is_complex, noise_where)
        pending[t % lag] = _checked_command(p.step(measured + known), phi, t)
        if command is not None:
            applied[t] = np.where(np.isnan(command), np.nan, dm)

    loop_info: dict[str, Any] = {
        "dm_gain": dm_gain,
        "noise_nm": noise_nm,
        "seed": seed if seed is None or isinstance(seed, int) else "Generator",
        "diverged_at_frame": diverged_at,
        "predictor": repr(p),
    }
    result = score(
        test,
        {name: applied},
        eval_mask=eval_mask,
        remove_tiptilt=remove_tiptilt,
        baseline=None,
        wavelength_nm=wavelength_nm,
        keep_residuals=keep_residuals,
        info={"closed_loop": loop_info},
    )
    if diverged_at is None:
        return result
    rms = result.rms_nm[name].copy()
    rms[diverged_at:] = np.inf
    return dataclasses.replace(result, rms_nm={name: rms})


def _checked_command(command: Any, frame: np.ndarray, t: int) -> np.ndarray:
    """A step's output as a command for the DM: the frame's shape, real for real data."""
    out = np.asarray(command)
    if out.shape != frame.shape:
        # A scalar or a row would broadcast over the frame without a word.
        raise ValueError(
            f"step() returned shape {out.shape} at frame {t}, expected the frame's {frame.shape}"
        )
    if out.dtype == bool or not np.issubdtype(out.dtype, np.number):
        raise ValueError(f"step() returned dtype {out.dtype} at frame {t}; expected numbers")
    if np.iscomplexobj(out) and not np.iscomplexobj(frame):
        if np.any(out.imag != 0):
            raise ValueError(
                f"step() returned complex values at frame {t} but the test data are real: "
                "the predictor must return real values"
            )
        out = out.real
    return out


def _noise(
    rng: np.random.Generator,
    sigma: float,
    shape: tuple[int, ...],
    is_complex: bool,
    where: np.ndarray | None,
) -> np.ndarray | float:
    if sigma == 0.0:
        return 0.0
    if is_complex:
        v = (rng.normal(size=shape) + 1j * rng.normal(size=shape)) * (sigma / math.sqrt(2.0))
    else:
        v = rng.normal(scale=sigma, size=shape)
    return v * where if where is not None else v
