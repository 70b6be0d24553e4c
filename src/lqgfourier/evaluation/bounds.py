"""Prediction bounds: the smallest error any causal linear predictor can reach.

:func:`prediction_bound` evaluates Kolmogorov and Szego's formula, with the ``lag``-step
extension through the minimum-phase spectral factor, for a sampled PSD;
:func:`mode_prediction_bound` applies it to every mode of a test set, the floor of any
predictor that uses only each mode's own past. The formulas are on the theory page,
docs/theory.rst.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.signal import get_window, welch

from ..core.data import DataSet, Screens
from ..core.validation import check_int
from ..transforms.fourier import decompose
from .open_loop import ReplayResult

__all__ = [
    "ModeBound",
    "bound_columns",
    "mode_prediction_bound",
    "prediction_bound",
    "welch_log_bias",
]


# Modes per Welch call in mode_prediction_bound: bounds the complex128 copy of a chunk
# of coefficients (frames x modes) to ~0.5 GB on a 90 000-frame test set.
_MODE_CHUNK = 384


def _fft_order(freqs_hz: np.ndarray) -> tuple[np.ndarray, float]:
    """Permutation putting a two-sided uniform grid into FFT order, and ``dt``."""
    freqs = np.asarray(freqs_hz, dtype=float)
    if freqs.ndim != 1 or freqs.size < 2:
        raise ValueError(f"freqs_hz must be 1-D with >= 2 frequencies, got shape {freqs.shape}")
    if not np.all(np.isfinite(freqs)):
        raise ValueError("freqs_hz must be finite")
    n = freqs.size
    step = np.diff(np.sort(freqs))
    df = float(np.median(step))
    if df <= 0 or not np.allclose(step, df, rtol=1e-6, atol=0):
        raise ValueError("freqs_hz must be a uniform grid of distinct frequencies")
    keys = np.rint(freqs / df).astype(int)
    expected = np.rint(np.fft.fftfreq(n, d=1.0 / n)).astype(int)
    if not (np.allclose(freqs, keys * df, rtol=0, atol=1e-6 * df)) or sorted(keys) != sorted(
        expected
    ):
        raise ValueError(
            "freqs_hz must be the two-sided grid k * fs / n of a full period "
            "(scipy.signal.welch(..., return_onesided=False) gives it); "
            "a one-sided PSD does not determine the bound of a complex series"
        )
    order = np.argsort(np.mod(keys, n))
    return order, 1.0 / (n * df)


def _one_step_and_factor(
    p: np.ndarray, lag: int, differences: int = 0
) -> tuple[np.ndarray, np.ndarray]:  # p: (n, m) in FFT order, per-sample spectrum
    """One-step error ``exp(mean log p)`` and ``sum_{j<lag} |psi_j|^2`` per column.

    With ``differences = d``, ``p`` is the spectrum of the d-times differenced series
    ``y = (1 - z^-1)^d x``: ``(1 - z^-1)^d`` is monic with its zeros on the unit circle, so
    the mean of ``log |1 - e^{-iw}|^{2d}`` vanishes and ``x`` has the same one-step error;
    its spectral factor is ``psi_y`` summed ``d`` times (the causal inverse).
    """
    n = p.shape[0]
    with np.errstate(divide="ignore"):
        log_p = np.log(p)
    one_step = np.exp(np.mean(log_p, axis=0))
    # A spectrum that vanishes on a set of positive measure makes the series deterministic;
    # the cepstrum is undefined there and the bound is 0 at every lag.
    singular = ~np.all(np.isfinite(log_p), axis=0)
    log_p = np.where(singular, 0.0, log_p)
    cep = np.fft.ifft(log_p, axis=0)
    causal = np.zeros_like(cep)
    half = (n - 1) // 2
    causal[1 : half + 1] = cep[1 : half + 1]
    if n % 2 == 0:
        causal[n // 2] = 0.5 * cep[n // 2]  # the aliased +-n/2 term is half causal
    psi = np.fft.ifft(np.exp(np.fft.fft(causal, axis=0)), axis=0)[:lag]
    for _ in range(differences):
        psi = np.cumsum(psi, axis=0)
    growth = np.sum(np.abs(psi) ** 2, axis=0)
    return np.where(singular, 0.0, one_step), np.where(singular, 0.0, growth)


def prediction_bound(
    psd: np.ndarray, freqs_hz: np.ndarray, lag: int, *, axis: int = -1, differences: int = 0
) -> float | np.ndarray:
    """Minimum ``lag``-step prediction error variance for a stationary series with this PSD.

    Parameters
    ----------
    psd : ndarray
        Two-sided power spectral density per Hz (the data's unit squared per Hz) over
        ``freqs_hz``, as ``scipy.signal.welch(x, fs=1/dt, return_onesided=False)``
        returns it; other axes are independent series.
    freqs_hz : ndarray, shape (n_freq,)
        The uniform two-sided grid ``k / (n_freq dt)`` in any order (FFT order from
        Welch); it fixes ``dt``.
    lag : int
        Steps ahead (>= 1).
    axis : int, optional
        Frequency axis of ``psd`` (default -1, as in scipy).
    differences : int, optional
        ``psd`` is that of the series differenced this many times, ``(1 - z^-1)^d x``
        (default 0); the bound is that of ``x``. Differencing flattens steep spectra, whose
        Welch estimates are otherwise floored by the window's leakage, which biases the
        bound high (:func:`mode_prediction_bound`).

    Returns
    -------
    float or ndarray
        Error variance (the data's unit squared); an array over the other axes of
        ``psd``: ``exp(mean(log(psd / dt))) * sum_{j<lag} |psi_j|^2``, with ``psi`` the
        minimum-phase spectral factor from the cepstrum (the theory page,
        docs/theory.rst).

    Raises
    ------
    ValueError
        If ``freqs_hz`` is not a full two-sided uniform grid matching ``psd``, ``psd`` is
        negative or not finite, or ``lag`` is not in ``[1, n_freq)``.

    Notes
    -----
    A Welch estimate biases the bound: the mean of the log of an average of ``K``
    periodograms falls short of the log of the mean by about ``1/nu`` (``nu ~ 2K`` degrees
    of freedom), so the bound of an estimated PSD is low by about that
    (:func:`welch_log_bias` gives the factor, and :func:`mode_prediction_bound` divides by
    it); the window's leakage smooths sharp peaks, which raises it.

    References
    ----------
    .. [Kolmogorov1941] A. N. Kolmogorov, "Stationary sequences in Hilbert space", Bull.
       Moscow State Univ. Math. 2 (1941); G. Szego, Math. Z. 6, 167 (1920).
    .. [Oppenheim2010] A. V. Oppenheim, R. W. Schafer, *Discrete-Time Signal Processing*,
       3rd ed., Pearson (2010), ch. 13 (the complex cepstrum and minimum-phase sequences).

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> dt, a, s2 = 1e-3, 0.9, 2.0
    >>> f = np.fft.fftfreq(1024, d=dt)
    >>> psd = s2 * dt / np.abs(1 - a * np.exp(-2j * np.pi * f * dt)) ** 2  # AR(1)
    >>> round(float(lf.prediction_bound(psd, f, 2)), 9), s2 * (1 + a**2)
    (3.62, 3.62)
    """
    lag = check_int(lag, "lag", minimum=1)
    psd = np.asarray(psd, dtype=float)
    if psd.ndim == 0:
        raise ValueError("psd must be an array over frequencies")
    axis = check_int(axis, "axis", minimum=-psd.ndim)
    if axis >= psd.ndim:
        raise ValueError(f"axis={axis} is out of range for psd of shape {psd.shape}")
    order, dt = _fft_order(freqs_hz)
    moved = np.moveaxis(psd, axis, 0)
    if moved.shape[0] != order.size:
        raise ValueError(
            f"psd has {moved.shape[0]} values along axis {axis} but freqs_hz has {order.size}"
        )
    if lag >= order.size:
        raise ValueError(f"lag={lag} must be smaller than the number of frequencies {order.size}")
    if not np.all(np.isfinite(moved)) or np.any(moved < 0):
        raise ValueError("psd must be finite and >= 0 (a power spectral density)")
    rest = moved.shape[1:]
    differences = check_int(differences, "differences", minimum=0)
    p = moved[order].reshape(order.size, -1) / dt
    one_step, growth = _one_step_and_factor(p, lag, differences)
    out = (one_step * growth).reshape(rest)
    return float(out) if out.ndim == 0 else out


@dataclass(frozen=True, eq=False)
class ModeBound:
    """Per-mode prediction bound of a test set.

    Attributes
    ----------
    error : ndarray
        Minimum ``lag``-step error variance of each mode's coefficient (nm^2 for the
        pupil-masked Fourier coefficients of Screens, in the sum convention of
        :func:`lqgfourier.transforms.decompose`); shape ``(n, n)`` in FFT layout for Screens,
        ``(n_modes,)`` for Modes.
    variance : ndarray
        Each mode's mean square ``mean_t |c|^2``, same shape.
    lag : int
        Steps ahead.
    dt : float
        Frame time, seconds.
    nperseg : int
        Welch segment length.
    kind : {"screens", "modes"}
        Layout.
    n_pixels : int or None
        Pupil pixels of the Screens (for :attr:`rms_nm`).
    """

    error: np.ndarray
    variance: np.ndarray
    lag: int
    dt: float
    nperseg: int
    kind: str
    n_pixels: int | None

    @property
    def ratio(self) -> np.ndarray:
        """``error / variance`` per mode: the best achievable residual fraction."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.error / self.variance

    @property
    def rms_nm(self) -> float:
        """The summed floor as an RMS: over the pupil pixels for Screens (by Parseval,
        ``sqrt(sum error / (n**2 n_pixels))``, piston included), over modes for Modes.
        """
        if self.kind == "screens":
            n2 = self.error.size
            return math.sqrt(float(np.sum(self.error)) / (n2 * (self.n_pixels or 1)))
        return math.sqrt(float(np.mean(self.error)))


def welch_log_bias(n_frames: int, nperseg: int, window: str = "hamming") -> float:
    """Factor ``exp(E[log P_welch / P])`` by which a Welch PSD biases the bound low.

    A Welch estimate with ``K`` half-overlapping segments is distributed about as
    ``P chi2_nu / nu`` with Welch's equivalent degrees of freedom
    ``nu = 2 K / (1 + 2 (1 - 1/K) rho**2)``, ``rho`` the window's correlation with itself
    shifted by half a segment [Welch1967]_; then ``E[log(chi2_nu / nu)] =
    digamma(nu / 2) - log(nu / 2)``, and the one-step bound of the estimate is low by the
    exponential of that.

    Parameters
    ----------
    n_frames : int
        Length of the series.
    nperseg : int
        Welch segment length (overlap ``nperseg // 2``, scipy's default).
    window : str, optional
        Window name (default Hamming).

    Returns
    -------
    float
        The factor, below 1.

    Raises
    ------
    ValueError
        If ``n_frames < nperseg`` or ``nperseg < 2``.

    References
    ----------
    .. [Welch1967] P. D. Welch, "The use of fast Fourier transform for the estimation of
       power spectra", IEEE Trans. Audio Electroacoust. 15, 70 (1967).

    Examples
    --------
    >>> import lqgfourier as lf
    >>> round(lf.evaluation.welch_log_bias(4096, 256), 4)
    0.9822
    """
    from scipy.special import digamma

    n_frames = check_int(n_frames, "n_frames", minimum=1)
    nperseg = check_int(nperseg, "nperseg", minimum=2)
    if n_frames < nperseg:
        raise ValueError(f"n_frames={n_frames} must be >= nperseg={nperseg}")
    w = get_window(window, nperseg)
    step = nperseg - nperseg // 2
    n_seg = (n_frames - nperseg) // step + 1
    rho = float(np.sum(w[: nperseg - step] * w[step:]) / np.sum(w**2))
    nu = 2 * n_seg / (1 + 2 * (1 - 1 / n_seg) * rho**2)
    return float(np.exp(digamma(nu / 2) - np.log(nu / 2)))


def mode_prediction_bound(
    test: DataSet,
    lag: int,
    *,
    nperseg: int = 1024,
    window: str = "hamming",
    debias: bool = True,
    differences: int | Sequence[int] = (0, 1, 2),
) -> ModeBound:
    """Per-mode Kolmogorov-Szego bound of a test set, from Welch PSDs of every mode.

    It is the floor of any predictor that predicts each mode from that mode's own past,
    such as PFC without edge handling [Poyneer2007]_; predictors that combine modes (EOF,
    PFC's edge extension) are not bound by it.

    Parameters
    ----------
    test : Screens or Modes
        Test data; for Screens the modes are the Fourier coefficients of the screens
        masked by the pupil (:func:`lqgfourier.transforms.decompose`).
    lag : int
        Steps ahead (>= 1).
    nperseg : int, optional
        Welch segment length (default 1024); needs at least this many frames.
    window : str, optional
        Welch window (default Hamming, the reference study's).
    debias : bool, optional
        Divide by :func:`welch_log_bias`, the low bias of the log of a Welch estimate
        (default True). The window's leakage, which smooths sharp peaks, is not corrected.
    differences : int or sequence of int, optional
        Prewhiten by differencing this many times before the Welch estimate
        (:func:`prediction_bound` undoes it exactly); with several, each mode keeps the
        smallest of the bounds (default ``(0, 1, 2)``). The window's leakage convolves the
        PSD with a non-negative kernel, which by Jensen's inequality can only raise the
        mean of its log: every estimate is biased high by leakage, so the smallest is the
        least biased. Turbulence spectra fall by many decades, where leakage floors the
        plain estimate and differencing helps; flat spectra are best left as they are
        (differencing white noise raises its estimated bound).

    Returns
    -------
    ModeBound

    Raises
    ------
    ValueError
        If ``test`` has fewer than ``nperseg`` frames (plus the differences),
        ``differences`` is empty, or ``window`` is unknown.

    References
    ----------
    .. [Poyneer2007] L. Poyneer, B. Macintosh, J.-P. Veran, "Fourier transform wavefront
       control with adaptive prediction of the atmosphere", JOSA A 24, 2645 (2007).

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> rng = np.random.default_rng(0)
    >>> test = lf.Modes(rng.normal(size=(8192, 1)), dt=1e-3)  # white: bound = variance
    >>> b = lf.mode_prediction_bound(test, 2, nperseg=256)
    >>> round(float(b.error[0] / b.variance[0]), 2)
    1.0
    """
    lag = check_int(lag, "lag", minimum=1)
    nperseg = check_int(nperseg, "nperseg", minimum=max(8, lag + 1))
    orders = [differences] if isinstance(differences, int | np.integer) else list(differences)
    if not orders:
        raise ValueError("differences is empty; pass an int or a sequence such as (0, 1)")
    orders = [check_int(d, "differences", minimum=0) for d in orders]
    if test.n_frames - max(orders) < nperseg:
        raise ValueError(
            f"mode_prediction_bound with nperseg={nperseg} needs at least {nperseg} frames, "
            f"got {test.n_frames}; pass a longer test set or a smaller nperseg"
        )
    get_window(window, nperseg)  # fails early, with scipy's message, for a bad window name
    if isinstance(test, Screens):
        coeffs = np.empty((test.n_frames, test.n * test.n), dtype=np.complex64)
        for start in range(0, test.n_frames, 2048):
            block = decompose(test.phase[start : start + 2048], test.pupil, dtype=np.complex64)
            coeffs[start : start + 2048] = block.reshape(block.shape[0], -1)
        shape: tuple[int, ...] = (test.n, test.n)
        n_pixels: int | None = int(test.pupil.sum())
        kind = "screens"
    else:
        coeffs = np.asarray(test.values)
        shape = (test.n_modes,)
        n_pixels = None
        kind = "modes"
    error = np.full(coeffs.shape[1], np.inf)
    variance = np.empty(coeffs.shape[1])
    for chunk in _chunks(coeffs.shape[1], _MODE_CHUNK):
        x = np.asarray(coeffs[:, chunk], dtype=np.complex128)
        variance[chunk] = np.mean(np.abs(x) ** 2, axis=0)
        for d in orders:
            y = np.diff(x, n=d, axis=0) if d else x
            freqs, psd = welch(
                y,
                fs=1.0 / test.dt,
                window=window,
                nperseg=nperseg,
                detrend=False,
                return_onesided=False,
                scaling="density",
                axis=0,
            )
            bound = prediction_bound(psd, freqs, lag, axis=0, differences=d)
            if debias:
                bound = bound / welch_log_bias(test.n_frames - d, nperseg, window)
            error[chunk] = np.minimum(error[chunk], bound)
    return ModeBound(
        error.reshape(shape), variance.reshape(shape), lag, test.dt, nperseg, kind, n_pixels
    )


def _chunks(n: int, size: int) -> Iterable[slice]:
    for start in range(0, n, size):
        yield slice(start, min(n, start + size))


def bound_columns(
    result: ReplayResult, bound: ModeBound, *, pupil: np.ndarray | None = None
) -> dict[str, dict[str, float]]:
    """Table columns comparing each predictor's residual with the per-mode floor.

    Use as ``res.with_columns(bound_columns(res, bound))`` on a result replayed with
    ``keep_residuals=True`` over the same test set as ``bound``.

    Parameters
    ----------
    result : ReplayResult
        A replay with residuals kept.
    bound : ModeBound
        :func:`mode_prediction_bound` of the test set, at the predictors' lag.
    pupil : ndarray of bool, shape (n, n), optional
        Pupil of the test Screens (required for Screens).

    Returns
    -------
    dict
        ``"modal RMS (nm)"``: each predictor's residual as the floor measures it (the
        RMS over the pupil pixels, piston included, for Screens; over modes for Modes),
        over the result's scored frames; ``"per-mode floor (nm)"``: :attr:`ModeBound.rms_nm`;
        ``"gap to floor"``: their ratio. For Screens a predictor whose prediction is
        masked by the pupil, or that mixes modes, can go below the floor (ratio < 1).

    Raises
    ------
    ValueError
        If ``result`` has no residuals, or ``pupil`` is missing or of the wrong shape for
        Screens.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> data = lf.Modes(np.random.default_rng(0).normal(size=(4096, 1)), dt=1e-3)
    >>> train, test = data.split(2048)
    >>> res = lf.replay(lf.Integrator(lag=1).fit(train), test, keep_residuals=True)
    >>> bound = lf.mode_prediction_bound(test, 1, nperseg=256)
    >>> gap = lf.bound_columns(res, bound)["gap to floor"]["integrator"]
    >>> bool(1.3 < gap < 1.5)  # white noise: the integrator doubles the variance
    True
    """
    if result.residuals is None:
        raise ValueError("result has no residuals; replay with keep_residuals=True")
    if bound.kind == "screens" and pupil is None:
        raise ValueError("pupil is required for Screens: pass pupil=test.pupil")
    scored = result.scored_frames()
    modal: dict[str, float] = {}
    for name, residual in result.residuals.items():
        use = scored & np.isfinite(result.rms_nm[name])
        r = residual[use]
        if bound.kind == "screens":
            mask = np.asarray(pupil, dtype=bool)
            if mask.shape != r.shape[1:]:
                raise ValueError(f"pupil must have shape {r.shape[1:]}, got {mask.shape}")
            values = r[:, mask]
        else:
            values = r
        modal[name] = math.sqrt(float(np.mean(np.abs(values) ** 2))) if use.any() else math.nan
    floor = bound.rms_nm
    return {
        "modal RMS (nm)": modal,
        "per-mode floor (nm)": dict.fromkeys(modal, floor),
        "gap to floor": {name: value / floor for name, value in modal.items()},
    }
