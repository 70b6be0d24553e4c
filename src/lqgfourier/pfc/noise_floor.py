"""Measurement-noise variance from the floor of a mode's PSD."""

from __future__ import annotations

from typing import Literal

import numpy as np
import scipy.signal
import scipy.special
import scipy.stats

from .psd import ModePSD

__all__ = ["estimate_noise_var"]


def estimate_noise_var(
    psd: ModePSD,
    *,
    band: tuple[float, float] = (0.5, 1.0),
    statistic: Literal["median", "mean"] = "median",
) -> np.ndarray:
    r"""Measurement-noise variance per frame from each mode's PSD floor.

    White noise of variance ``r`` per frame has the flat density ``S = r dt`` per Hz, so
    ``r = S_floor / dt``. The floor is the median (or mean) of the PSD over the band
    ``band[0] * fs/2 <= |nu| <= band[1] * fs/2`` (by default the upper half of the band,
    above the wind peaks: ``|nu| <= 24 * 14 / 8 = 42`` Hz at 48x48, 14 m/s). The median of a
    Welch estimate of a flat density is ``S chi2.median(nu) / nu`` (``nu`` the equivalent
    degrees of freedom, :attr:`ModePSD.dof`); it is divided out, so that the estimate is
    unbiased for white noise and robust to a few peaks in the band.

    Parameters
    ----------
    psd : ModePSD
        From :func:`mode_psd`.
    band : (float, float), optional
        Band as fractions of the Nyquist frequency, ``0 <= low < high <= 1``.
    statistic : {"median", "mean"}, optional
        How the band is summarised.

    Returns
    -------
    ndarray, shape (n_modes,)
        Noise variance per frame of each mode, the coefficient's unit squared. An upper
        bound where signal reaches into the band.

    Raises
    ------
    ValueError
        If ``psd`` is not a :class:`ModePSD`, ``band`` is not ``0 <= low < high <= 1`` or
        holds no bin, or ``statistic`` is unknown.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> rng = np.random.default_rng(2)
    >>> noise = 3.0 * (rng.normal(size=(8192, 2)) + 1j * rng.normal(size=(8192, 2)))
    >>> r = lf.pfc.estimate_noise_var(lf.pfc.mode_psd(noise, dt=1e-3, nperseg=256))
    >>> np.round(r / 18.0, 1).tolist()  # true variance per frame: 2 * 3**2 = 18
    [1.0, 1.0]
    """
    if not isinstance(psd, ModePSD):
        raise ValueError(f"psd must be a ModePSD from mode_psd, got {type(psd).__name__}")
    low, high = (float(v) for v in band)
    if not 0 <= low < high <= 1:
        raise ValueError(
            f"band must satisfy 0 <= low < high <= 1 (fractions of Nyquist), got {band}"
        )
    if statistic not in ("median", "mean"):
        raise ValueError(f"statistic must be 'median' or 'mean', got {statistic!r}")
    nyquist = psd.fs_hz / 2
    absf = np.abs(psd.freqs_hz)
    sel = (absf >= low * nyquist - 1e-9) & (absf <= high * nyquist + 1e-9)
    if not sel.any():
        raise ValueError(f"band {band} holds no frequency bin; widen it")
    values = psd.psd[:, sel]
    if statistic == "mean":
        floor = values.mean(axis=1)
    else:
        floor = np.median(values, axis=1)
        dof = psd.dof
        if dof is not None:
            floor = floor / (scipy.stats.chi2.median(dof) / dof)
    return floor / psd.dt
