"""Residual metrics: per-frame RMS over a pupil, modal RMS and the Marechal Strehl ratio."""

from __future__ import annotations

import numpy as np

from .validation import check_positive

__all__ = ["modal_rms", "residual_rms", "strehl"]


# Frames per block in residual_rms: bounds the float64 temporaries on long test sets.
_RMS_CHUNK = 4096


def strehl(wfe_nm: float | np.ndarray, wavelength_nm: float) -> float | np.ndarray:
    """Strehl ratio from the wavefront error by Marechal's approximation.

    .. math:: S = \\exp\\left[-\\left(2\\pi\\,\\sigma / \\lambda\\right)^2\\right]

    Parameters
    ----------
    wfe_nm : float or ndarray
        RMS wavefront error in nm of optical path.
    wavelength_nm : float
        Wavelength in nm.

    Returns
    -------
    float or ndarray
        Strehl ratio in [0, 1], shaped like ``wfe_nm``.

    Raises
    ------
    ValueError
        If ``wavelength_nm <= 0`` or a finite ``wfe_nm`` is negative.

    Notes
    -----
    The reference study's Strehl column [Fowler2022]_ used ``exp(-2 pi sigma / lambda)``,
    without the square; the theory page (docs/theory.rst) compares the two.

    References
    ----------
    .. [Fowler2022] J. Fowler, M. van Kooten, R. Jensen-Clem, "Battle of the predictive
       wavefront controls: a comparison of Fourier and empirical orthogonal function
       predictive control", Proc. SPIE 12185 (2022).

    Examples
    --------
    >>> import lqgfourier as lf
    >>> round(float(lf.strehl(6.45, 500.0)), 5)
    0.99345
    """
    wavelength_nm = check_positive(wavelength_nm, "wavelength_nm")
    wfe = np.asarray(wfe_nm, dtype=float)
    if np.any(wfe[np.isfinite(wfe)] < 0):
        raise ValueError("wfe_nm must be >= 0 (an RMS); got a negative value")
    with np.errstate(over="ignore"):  # a huge error overflows the square: exp(-inf) = 0
        out = np.exp(-((2 * np.pi * wfe / wavelength_nm) ** 2))
    return float(out) if out.ndim == 0 else out


def _plane_basis(mask: np.ndarray, *, tiptilt: bool) -> np.ndarray:
    """Orthonormal basis (n_pixels, 1 or 3) of piston (and tip/tilt) on the mask."""
    rows, cols = np.nonzero(mask)
    columns = [np.ones(rows.size)]
    if tiptilt:
        columns += [cols - cols.mean(), rows - rows.mean()]
    q, _ = np.linalg.qr(np.stack(columns, axis=1))
    return q


def residual_rms(
    residual: np.ndarray, mask: np.ndarray, *, remove_tiptilt: bool = False
) -> np.ndarray:
    """Per-frame RMS of residual screens inside a mask, piston removed.

    Parameters
    ----------
    residual : ndarray, shape (n_frames, n, n)
        Residual wavefront in nm; frames holding NaN (e.g. warm-up) give NaN.
    mask : ndarray of bool, shape (n, n)
        Pixels that count (e.g. the inner 7 m of the pupil).
    remove_tiptilt : bool, optional
        Also remove the least-squares tip/tilt plane over the mask.

    Returns
    -------
    rms : ndarray, shape (n_frames,)
        RMS in nm over the masked pixels, after removing the mean (and plane) over them;
        computed without overflow for any finite residual, ``inf`` for a frame holding
        infinity.

    Raises
    ------
    ValueError
        If ``residual`` is not ``(n_frames, n, n)`` matching ``mask``, or ``mask`` is empty.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> residual = np.ones((2, 4, 4)) + np.arange(4)  # a constant plus a tilt along x
    >>> lf.residual_rms(residual, np.ones((4, 4), bool)).round(6)  # the tilt is left
    array([1.118034, 1.118034])
    >>> lf.residual_rms(residual, np.ones((4, 4), bool), remove_tiptilt=True).round(6)
    array([0., 0.])
    """
    residual = np.asarray(residual)
    mask = np.asarray(mask, dtype=bool)
    if residual.ndim != 3 or residual.shape[1:] != mask.shape:
        raise ValueError(
            f"residual must be (n_frames, n, n) matching mask {mask.shape}, got {residual.shape}"
        )
    if not mask.any():
        raise ValueError("mask is empty; pass a mask with pixels set")
    basis = _plane_basis(mask, tiptilt=remove_tiptilt)
    out = np.empty(residual.shape[0])
    for start in range(0, residual.shape[0], _RMS_CHUNK):
        pixels = residual[start : start + _RMS_CHUNK][:, mask].astype(np.float64)
        scale = _row_scale(pixels)
        with np.errstate(invalid="ignore"):  # inf / inf, inf - inf in a frame holding inf
            pixels /= scale[:, None]
            pixels -= (pixels @ basis) @ basis.T
            rms = scale * np.sqrt(np.mean(pixels**2, axis=1))
        out[start : start + _RMS_CHUNK] = _with_infinities(rms, scale)
    return out


# Above this magnitude x**2 could overflow float64 (1.8e308) in a sum over many pixels.
_SAFE_MAGNITUDE = 1e150


def _row_scale(values: np.ndarray) -> np.ndarray:
    """Per-row divisor that keeps squares finite: 1 for ordinary rows (exact), else the
    row's largest magnitude; NaN for rows holding NaN, inf for rows holding infinity."""
    with np.errstate(invalid="ignore"):
        peak = np.max(np.abs(values), axis=1) if values.shape[1] else np.zeros(len(values))
    scale = np.ones(len(values))
    big = peak > _SAFE_MAGNITUDE  # False for NaN
    scale[big] = peak[big]
    scale[np.isnan(peak)] = np.nan
    return scale


def _with_infinities(rms: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """The RMS of a row holding infinity (and no NaN) is infinite."""
    rms[np.isinf(scale)] = np.inf
    return rms


def modal_rms(residual: np.ndarray) -> np.ndarray:
    """Per-frame RMS over modes, ``sqrt(mean_m |r[t, m]|**2)``.

    Parameters
    ----------
    residual : array_like, shape (n_frames, n_modes)
        Modal residuals, real or complex, in the data's unit.

    Returns
    -------
    rms : ndarray, shape (n_frames,)
        In float64, without overflow for any finite residual.

    Raises
    ------
    ValueError
        If ``residual`` is not 2-D.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> lf.modal_rms(np.array([[3.0, 4j]]))
    array([3.53553391])
    """
    residual = np.asarray(residual)
    if residual.ndim != 2:
        raise ValueError(f"residual must be (n_frames, n_modes), got shape {residual.shape}")
    # float64 before squaring: float32 squares overflow above 1.8e19.
    magnitude = np.abs(residual).astype(np.float64)
    scale = _row_scale(magnitude)
    with np.errstate(invalid="ignore"):
        rms = scale * np.sqrt(np.mean((magnitude / scale[:, None]) ** 2, axis=1))
    return _with_infinities(rms, scale)
