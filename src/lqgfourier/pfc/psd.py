"""Welch power spectral densities of modal coefficients, and the AR(1) density.

Densities are two-sided, per Hz, with numpy's transform sign (a tone
``exp(+2 pi i nu0 t)`` lands at ``+nu0``), so that a frozen-flow layer puts the peak of
mode ``(k, l)`` at ``nu = -(k vx + l vy) / D``; the sign and unit derivations are on the
theory page, docs/theory.rst.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import scipy.signal
import scipy.special
import scipy.stats

from ..core.validation import check_int, check_positive

__all__ = ["ModePSD", "ar1_psd", "mode_psd", "welch_dof"]


WindowLike = str | tuple[Any, ...]


"""A window for :func:`scipy.signal.get_window`: a name or a (name, parameter) tuple."""


# Bytes of welch temporaries per chunk of modes (segments, windowed copies, FFT output):
# 10 000 frames x 2304 complex modes in one call would need ~2 GB.
_PSD_CHUNK_BYTES = 8 * 2**20


@dataclass(frozen=True, eq=False)
class ModePSD:
    """Two-sided Welch PSDs of many modes on one frequency grid.

    Attributes
    ----------
    freqs_hz : ndarray, shape (n_freq,)
        Frequencies in Hz, ascending (fftshifted), from ``-fs/2`` to ``fs/2 - fs/nperseg``.
    psd : ndarray, shape (n_modes, n_freq)
        Density per Hz of each mode's (complex) coefficient, in the coefficient's unit
        squared per Hz; ``psd.sum(-1) * df_hz`` is the variance of each coefficient.
    dt : float
        Frame time in seconds (``fs = 1 / dt``).
    nperseg : int
        Welch segment length in frames (``n_freq == nperseg``).
    noverlap : int or None
        Overlap of consecutive segments in frames (None: unknown).
    n_frames : int or None
        Length of the analysed series in frames (None: unknown).
    window : str
        Window name given to :func:`scipy.signal.get_window`.
    """

    freqs_hz: np.ndarray
    psd: np.ndarray
    dt: float
    nperseg: int
    noverlap: int | None = None
    n_frames: int | None = None
    window: WindowLike = "hamming"

    @property
    def fs_hz(self) -> float:
        """Sampling frequency ``1 / dt`` in Hz."""
        return 1.0 / self.dt

    @property
    def df_hz(self) -> float:
        """Spacing of the frequency grid, ``fs / nperseg``, in Hz."""
        return self.fs_hz / self.nperseg

    @property
    def resolution_hz(self) -> float:
        """The frequency resolution ``nu_min = fs / nperseg`` in Hz (one bin)."""
        return self.df_hz

    @property
    def n_modes(self) -> int:
        """Number of modes (rows of :attr:`psd`)."""
        return int(self.psd.shape[0])

    @property
    def dc_index(self) -> int:
        """Index of the 0 Hz bin in :attr:`freqs_hz`."""
        return int(np.argmin(np.abs(self.freqs_hz)))

    def variance(self) -> np.ndarray:
        """Variance of each mode's coefficient, the PSD integrated over Hz, shape (n_modes,)."""
        return self.psd.sum(axis=-1) * self.df_hz

    def per_cycle(self) -> np.ndarray:
        """The density per cycle per frame, ``P(omega) = psd / dt``, shape (n_modes, n_freq).

        The unit of the AR(1) formula ``sigma2 / |1 - a exp(-i omega)|^2``; it integrates
        over ``omega / 2 pi`` in ``[-1/2, 1/2)`` to the variance.
        """
        return self.psd / self.dt

    @property
    def dof(self) -> float | None:
        """Equivalent degrees of freedom of each Welch estimate ([Percival1993]_), or None.

        A bin's estimate is distributed as ``S * chi2(dof) / dof`` for Gaussian data.
        """
        if self.n_frames is None or self.noverlap is None:
            return None
        return welch_dof(self.window, self.nperseg, self.noverlap, self.n_frames)


def welch_dof(window: WindowLike, nperseg: int, noverlap: int, n_frames: int) -> float:
    """Equivalent degrees of freedom of a Welch estimate of a complex Gaussian series.

    ``nu = 2 K / (1 + 2 sum_{m=1}^{K-1} (1 - m/K) rho_m^2)`` with ``K`` segments and
    ``rho_m`` the overlap correlation of the window at a shift of ``m`` segment steps
    ([Percival1993]_, eq. 292b).

    Parameters
    ----------
    window : str or tuple
        Window for :func:`scipy.signal.get_window`.
    nperseg : int
        Segment length in frames.
    noverlap : int
        Overlap of consecutive segments in frames.
    n_frames : int
        Length of the series in frames.

    Returns
    -------
    float
        ``nu``.

    Examples
    --------
    Segments that do not overlap are independent: two degrees of freedom each.

    >>> from lqgfourier.pfc import welch_dof
    >>> welch_dof("hamming", 256, 0, 4096)
    32.0
    """
    win = scipy.signal.get_window(window, nperseg)
    step = nperseg - noverlap
    n_seg = 1 + (n_frames - nperseg) // step
    energy = float(np.sum(win**2))
    total = 0.0
    for m in range(1, n_seg):
        shift = m * step
        if shift >= nperseg:
            break
        rho = float(np.sum(win[: nperseg - shift] * win[shift:])) / energy
        total += (1 - m / n_seg) * rho**2
    return 2.0 * n_seg / (1.0 + 2.0 * total)


def mode_psd(
    coeffs: np.ndarray,
    *,
    dt: float,
    nperseg: int = 1024,
    noverlap: int | None = None,
    window: WindowLike = "hamming",
    detrend: Literal["constant", "linear"] | bool = False,
) -> ModePSD:
    """Two-sided Welch PSD of every mode's coefficient, vectorised over modes.

    One :func:`scipy.signal.welch` call per chunk of modes (Hamming window from
    :func:`scipy.signal.get_window`, ``return_onesided=False``, ``fs = 1/dt``, density
    scaling); chunks only bound the memory of welch's temporaries.

    Parameters
    ----------
    coeffs : ndarray, shape (n_frames, n_modes)
        Coefficient time series, real or complex, e.g. ``decompose(phase, pupil)``
        reshaped to ``(n_frames, n * n)``.
    dt : float
        Frame time in seconds.
    nperseg : int, optional
        Segment length in frames (study: 1024 or 2048).
    noverlap : int, optional
        Overlap in frames; ``nperseg // 2`` by default.
    window : str, optional
        Window name for :func:`scipy.signal.get_window` (default ``"hamming"``).
    detrend : {False, "constant", "linear"}, optional
        Per-segment detrending. Off by default: the slow (DC) part of each mode is a layer
        of the PFC model, and removing each segment's mean would bias the bins near 0 Hz.

    Returns
    -------
    ModePSD
        ``psd[m]`` is the density per Hz of mode ``m`` on the ascending grid ``freqs_hz``.

    Raises
    ------
    ValueError
        For ``coeffs`` that is not 2-D, is not numeric, holds NaN, or has fewer than
        ``nperseg`` frames; bad ``dt``, ``nperseg`` or ``noverlap``.

    References
    ----------
    .. [Welch1967] P. D. Welch, "The use of fast Fourier transform for the estimation of
       power spectra", IEEE Trans. Audio Electroacoust. 15, 70 (1967).

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> rng = np.random.default_rng(0)
    >>> white = rng.normal(size=(4096, 3)) + 1j * rng.normal(size=(4096, 3))  # variance 2
    >>> p = lf.pfc.mode_psd(white, dt=1e-3, nperseg=256)
    >>> p.psd.shape, float(p.freqs_hz[0]), float(p.freqs_hz[128])
    ((3, 256), -500.0, 0.0)
    >>> bool(np.allclose(p.variance(), 2.0, rtol=0.1))  # the PSD integrates to the variance
    True
    """
    array = np.asarray(coeffs)
    if array.ndim != 2:
        raise ValueError(
            f"coeffs must be 2-D (n_frames, n_modes), got shape {array.shape}; "
            "reshape Fourier coefficients to (n_frames, n * n)"
        )
    if array.dtype == bool or not np.issubdtype(array.dtype, np.number):
        raise ValueError(f"coeffs must be a real or complex array, got dtype {array.dtype}")
    dt = check_positive(dt, "dt")
    nperseg = check_int(nperseg, "nperseg", minimum=8)
    n_frames, n_modes = array.shape
    if n_frames < nperseg:
        raise ValueError(
            f"coeffs has {n_frames} frames, fewer than nperseg={nperseg}; pass at least "
            "nperseg frames or choose a smaller nperseg"
        )
    if n_modes < 1:
        raise ValueError("coeffs has no modes (second axis of length 0)")
    noverlap = nperseg // 2 if noverlap is None else check_int(noverlap, "noverlap", minimum=0)
    if noverlap >= nperseg:
        raise ValueError(f"noverlap must be < nperseg={nperseg}, got {noverlap}")
    if detrend not in (False, "constant", "linear"):
        raise ValueError(f"detrend must be False, 'constant' or 'linear', got {detrend!r}")
    win = scipy.signal.get_window(window, nperseg)
    is_complex = np.iscomplexobj(array)
    work = np.complex128 if is_complex else np.float64
    n_seg = 1 + (n_frames - nperseg) // (nperseg - noverlap)
    per_mode = 16 * (n_frames + 3 * n_seg * nperseg)
    chunk = max(1, min(n_modes, _PSD_CHUNK_BYTES // per_mode))
    psd = np.empty((n_modes, nperseg))
    freqs = np.zeros(nperseg)
    for start in range(0, n_modes, chunk):
        # Mode-major contiguous float64 copies: welch along the last axis of a C-ordered
        # array runs several times faster than along axis 0 (or in complex64).
        block = np.ascontiguousarray(array[:, start : start + chunk].T, dtype=work)
        if not np.all(np.isfinite(block)):
            raise ValueError("coeffs contains NaN or infinite values; remove those frames")
        freqs, density = scipy.signal.welch(
            block,
            fs=1.0 / dt,
            window=win,
            nperseg=nperseg,
            noverlap=noverlap,
            detrend=detrend,
            return_onesided=False,
            scaling="density",
            axis=-1,
        )
        psd[start : start + chunk] = np.fft.fftshift(density, axes=-1)
    return ModePSD(
        freqs_hz=np.fft.fftshift(freqs),
        psd=psd,
        dt=dt,
        nperseg=nperseg,
        noverlap=noverlap,
        n_frames=n_frames,
        window=window,
    )


def ar1_psd(
    freqs_hz: np.ndarray | float,
    alpha: complex | np.ndarray,
    sigma2: float | np.ndarray,
    *,
    dt: float,
) -> np.ndarray:
    """Two-sided density per Hz of the AR(1) process ``x(t+1) = alpha x(t) + w``.

    ``S(nu) = dt * sigma2 / |1 - alpha exp(-2 pi i nu dt)|^2``; it integrates over
    ``[-fs/2, fs/2)`` Hz to the variance ``sigma2 / (1 - |alpha|^2)``.

    Parameters
    ----------
    freqs_hz : float or ndarray
        Frequencies in Hz.
    alpha : complex or ndarray
        AR(1) coefficient(s), ``|alpha| < 1``; broadcast against ``freqs_hz``.
    sigma2 : float or ndarray
        Driving-noise variance per frame, broadcast likewise.
    dt : float
        Frame time in seconds.

    Returns
    -------
    ndarray
        Density per Hz, the broadcast shape.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> dt = 1e-3
    >>> f = np.fft.fftfreq(100_000, d=dt)
    >>> s = lf.pfc.ar1_psd(f, 0.9 * np.exp(2j * np.pi * 50 * dt), 1.0, dt=dt)
    >>> round(float(s.mean() / dt), 6), round(1 / (1 - 0.81), 6)  # integral = variance
    (5.263158, 5.263158)
    >>> float(f[np.argmax(s)])
    50.0
    """
    dt = check_positive(dt, "dt")
    omega = 2 * np.pi * np.asarray(freqs_hz, dtype=float) * dt
    alpha = np.asarray(alpha)
    radius = np.abs(alpha)
    phase = np.angle(alpha)
    # (1 - r)^2 + 4 r sin^2((w - w0)/2) == |1 - a e^{-iw}|^2, without cancellation near r=1.
    denom = (1 - radius) ** 2 + 4 * radius * np.sin((omega - phase) / 2) ** 2
    return dt * np.asarray(sigma2, dtype=float) / denom
