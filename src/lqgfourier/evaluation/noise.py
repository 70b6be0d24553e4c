r"""Wavefront-sensor noise: white Gaussian noise on the measurements, never on the truth.

A real wavefront sensor reports the wavefront plus noise. To study predictors under noise
the package keeps two data sets side by side: the *truth* (what the residual is scored
against) and the *measurements* (what the predictors are fitted on and see in replay).
:func:`add_wfs_noise` makes the measurements from the truth; :func:`lqgfourier.replay`
takes them through its ``measurements=`` argument::

    noisy_train = add_wfs_noise(train, noise_nm=5.0, seed=1)
    noisy_test = add_wfs_noise(test, noise_nm=5.0, seed=2)
    p.fit(noisy_train)
    lf.replay({"pfc": p}, test, measurements=noisy_test)   # scored against the truth

In closed loop the noise enters inside the loop, so :func:`lqgfourier.replay_closed_loop`
draws it itself (``noise_nm=``); :func:`noise_sigma` converts a signal-to-noise ratio into
that standard deviation.

The noise level is given either as a standard deviation in nm (per pupil pixel for
:class:`~lqgfourier.Screens`, per mode for :class:`~lqgfourier.Modes`) or as a
signal-to-noise ratio, defined in :func:`signal_rms`.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.data import Modes, Screens
from ..core.validation import SeedLike, as_generator, check_positive

__all__ = ["add_wfs_noise", "noise_sigma", "signal_rms"]


# Frames per block when reading or drawing: bounds the float64 temporaries on long sets.
_CHUNK = 2048


def _where(data: Screens | Modes) -> np.ndarray | None:
    """Pixels that are measured: the pupil for screens, every mode for modal data."""
    return data.pupil if isinstance(data, Screens) else None


def signal_rms(data: Screens | Modes) -> float:
    r"""RMS of the frame-to-frame change of the signal, the reference of an SNR.

    .. math::
        s = \sqrt{\left\langle |x_p(t) - x_p(t - 1)|^2 \right\rangle_{t,\,p}}

    over frames ``t >= 1`` and the measured points ``p`` (the pupil pixels of
    :class:`~lqgfourier.Screens`, every mode of :class:`~lqgfourier.Modes`).

    Why the change and not the signal itself: the piston-free RMS of a turbulent
    screen is dominated by the largest scales,
    which every predictor, even the quasi-integrator, follows easily; what a predictor
    has to find in each new measurement is how the wavefront moved since the last one,
    and that is what noise hides. So ``snr = 1`` means noise as large as one frame's
    change, whatever the turbulence strength, wind speed or frame rate, and the
    quasi-integrator's lag-1 residual is ``s * sqrt(1 + 1 / snr**2)`` (noise and change
    are independent).

    Parameters
    ----------
    data : Screens or Modes
        The noiseless signal, at least two frames.

    Returns
    -------
    float
        ``s`` in the data's unit (nm for screens).

    Raises
    ------
    ValueError
        If ``data`` is not Screens or Modes, or has fewer than two frames.

    Examples
    --------
    A random walk with unit steps has a frame-to-frame change of RMS 1:

    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> rng = np.random.default_rng(0)
    >>> walk = lf.Modes(np.cumsum(rng.normal(size=(20_000, 2)), axis=0), dt=1e-3)
    >>> round(lf.evaluation.signal_rms(walk), 2)
    1.0
    """
    if not isinstance(data, Screens | Modes):
        raise ValueError(f"data must be lf.Screens or lf.Modes, got {type(data).__name__}")
    if data.n_frames < 2:
        raise ValueError(
            f"the SNR reference needs at least 2 frames (a frame-to-frame change), got "
            f"{data.n_frames}; pass a longer data set or give noise_nm instead of snr"
        )
    where = _where(data)
    total = 0.0
    count = 0
    # Blocks overlap by one frame so that every difference is counted exactly once.
    for start in range(0, data.n_frames - 1, _CHUNK):
        block = np.asarray(data.array[start : start + _CHUNK + 1])
        if where is not None:
            block = block[:, where]
        diff = np.diff(
            block.astype(np.complex128 if np.iscomplexobj(block) else np.float64), axis=0
        )
        total += float(np.sum(np.abs(diff) ** 2))
        count += diff.size
    return math.sqrt(total / count)


def noise_sigma(
    data: Screens | Modes, *, noise_nm: float | None = None, snr: float | None = None
) -> float:
    """Standard deviation of the noise for a level given in nm or as an SNR.

    Parameters
    ----------
    data : Screens or Modes
        The noiseless signal (used only with ``snr``).
    noise_nm : float, optional
        Noise standard deviation ``>= 0`` in the data's unit, returned as it is.
    snr : float, optional
        Signal-to-noise ratio ``> 0`` (or ``inf`` for no noise):
        ``sigma = signal_rms(data) / snr`` (see :func:`signal_rms`).

    Returns
    -------
    float
        The noise standard deviation, in the data's unit.

    Raises
    ------
    ValueError
        Unless exactly one of ``noise_nm`` and ``snr`` is given, or for a negative level.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> steps = lf.Modes(np.arange(10.0)[:, None], dt=1e-3)   # change of exactly 1 per frame
    >>> lf.evaluation.noise_sigma(steps, snr=4.0), lf.evaluation.noise_sigma(steps, noise_nm=0.5)
    (0.25, 0.5)
    """
    if (noise_nm is None) == (snr is None):
        raise ValueError(
            "give exactly one of noise_nm (standard deviation in nm) and snr "
            f"(signal-to-noise ratio), got noise_nm={noise_nm!r}, snr={snr!r}"
        )
    if noise_nm is not None:
        return check_positive(noise_nm, "noise_nm", allow_zero=True)
    if isinstance(snr, int | float) and not isinstance(snr, bool) and snr == math.inf:
        return 0.0
    snr = check_positive(snr, "snr")
    return signal_rms(data) / snr


def add_wfs_noise(
    data: Screens | Modes,
    *,
    noise_nm: float | None = None,
    snr: float | None = None,
    seed: SeedLike = None,
) -> Screens | Modes:
    """Measurements: the data plus white Gaussian wavefront-sensor noise.

    Every measured point of every frame gets an independent draw: the pupil pixels of
    :class:`~lqgfourier.Screens` (pixels outside the pupil are not measured and stay as
    they are), every mode of :class:`~lqgfourier.Modes`. Complex modes get circular
    noise, ``E|v|^2 = sigma**2`` (as :func:`lqgfourier.replay_closed_loop` does). The
    input is not modified: the truth stays noiseless for scoring.

    Parameters
    ----------
    data : Screens or Modes
        The noiseless truth.
    noise_nm : float, optional
        Standard deviation of the noise ``>= 0``, in nm per pupil pixel per frame for
        screens (the unit of ``PFC(noise_var=noise_nm**2)``), in the data's unit per mode
        for modal data.
    snr : float, optional
        Signal-to-noise ratio instead: ``sigma = signal_rms(data) / snr``, the RMS of the
        frame-to-frame change of the signal over the noise RMS (:func:`signal_rms` says
        why). Exactly one of ``noise_nm`` and ``snr``.
    seed : int, Generator or None
        Seed of the noise draws.

    Returns
    -------
    Screens or Modes
        Same kind, shape, ``dt``, pupil (or names and unit) as ``data``; frames in
        memory, in the data's dtype (float32 screens stay float32).

    Raises
    ------
    ValueError
        For a level given twice or not at all, a negative level, or an SNR on fewer than
        two frames.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> truth = lf.Screens(np.zeros((2000, 16, 16)), dt=5e-4, diameter=8.0,
    ...                    pupil=lf.circular_mask(16, 8.0, grid_diameter_m=8.0))
    >>> noisy = lf.evaluation.add_wfs_noise(truth, noise_nm=3.0, seed=0)
    >>> round(float(noisy.phase[:, truth.pupil].std()), 2), float(abs(truth.phase).max())
    (3.0, 0.0)
    >>> float(abs(noisy.phase[:, ~truth.pupil]).max())   # outside the pupil: not measured
    0.0
    """
    if not isinstance(data, Screens | Modes):
        raise ValueError(f"data must be lf.Screens or lf.Modes, got {type(data).__name__}")
    sigma = noise_sigma(data, noise_nm=noise_nm, snr=snr)
    rng = as_generator(seed)
    frames = data.array
    out = np.array(frames, copy=True)
    if sigma == 0.0:
        out.flags.writeable = False  # ours alone: the data set need not copy it again
        return data.with_array(out)
    where = _where(data)
    is_complex = np.iscomplexobj(out)
    real_dtype = np.float32 if out.dtype in (np.float32, np.complex64) else np.float64
    n_points = int(where.sum()) if where is not None else int(np.prod(data.frame_shape))
    for start in range(0, data.n_frames, _CHUNK):
        count = min(_CHUNK, data.n_frames - start)
        shape = (count, n_points)
        if is_complex:
            scale = sigma / math.sqrt(2.0)
            draw = rng.standard_normal(shape, dtype=real_dtype) + 1j * rng.standard_normal(
                shape, dtype=real_dtype
            )
            draw *= scale
        else:
            draw = rng.standard_normal(shape, dtype=real_dtype)
            draw *= sigma
        block = out[start : start + count]
        if where is not None:
            block[:, where] += draw.astype(out.dtype, copy=False)
        else:
            block += draw.reshape(block.shape).astype(out.dtype, copy=False)
    out.flags.writeable = False  # ours alone: the data set need not copy it again
    return data.with_array(out)
