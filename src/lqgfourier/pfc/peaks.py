"""Fitted PSD peaks: :class:`Peak` (one AR(1) term) and :class:`PeakFit` (all modes)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..core.validation import check_int
from ..transforms.grid import ModeGrid
from .psd import ar1_psd

__all__ = ["FitSummary", "Peak", "PeakFit", "mirror_peaks", "screen_peak_fit"]


@dataclass(frozen=True)
class Peak:
    """One AR(1) layer of one mode, fitted from its PSD or assigned from a wind layer.

    Attributes
    ----------
    k, l : int
        The Fourier mode (see the conventions page, docs/conventions.rst); for
        :class:`~lqgfourier.Modes` data ``k`` is the column index and ``l = 0``.
    freq_hz : float
        Peak frequency in Hz, signed: a layer ``(vx, vy)`` puts mode ``(k, l)`` at
        ``-(k vx + l vy) / D``.
    alpha : complex
        AR(1) coefficient ``|a| exp(2 pi i freq_hz dt)``.
    sigma2 : float
        Driving-noise variance per frame, the coefficient's unit squared.
    kind : {"dc", "fit", "wind"}
        ``"dc"``: the 0 Hz layer; ``"fit"``: fitted to a PSD peak; ``"wind"``: frequency
        assigned from the global wind layers (:func:`lqgfourier.pfc.layer_peaks`).
    """

    k: int
    l: int
    freq_hz: float
    alpha: complex
    sigma2: float
    kind: str

    @property
    def alpha_abs(self) -> float:
        """``|alpha|``: the per-frame decay of the layer's correlation."""
        return abs(self.alpha)

    @property
    def variance(self) -> float:
        """Variance of the AR(1) process, ``sigma2 / (1 - |alpha|^2)``."""
        return self.sigma2 / (1.0 - abs(self.alpha) ** 2)

    def psd(self, freqs_hz: np.ndarray, *, dt: float) -> np.ndarray:
        """The layer's density per Hz (see :func:`ar1_psd`).

        Parameters
        ----------
        freqs_hz : array_like
            Frequencies in Hz.
        dt : float
            Frame time in seconds.

        Returns
        -------
        ndarray
            Shaped like ``freqs_hz``, in the coefficient's unit squared per Hz.

        Examples
        --------
        >>> from lqgfourier.pfc import Peak
        >>> float(Peak(1, 0, 0.0, 0.5, 1.0, "fit").psd(0.0, dt=1e-3))  # dt / (1 - 0.5)**2
        0.004
        """
        return ar1_psd(freqs_hz, self.alpha, self.sigma2, dt=dt)

    def conjugate(self, n: int | None = None) -> Peak:
        """The same layer seen in mode ``(-k, -l)``, whose coefficient is ``conj(c[k, l])``.

        ``conj(x)`` follows ``conj(x)(t+1) = conj(a) conj(x)(t) + conj(w)``: frequency
        ``-freq_hz``, coefficient ``conj(alpha)``, the same ``sigma2``.

        Parameters
        ----------
        n : int, optional
            Grid side: wrap the mode indices into ``[-n/2, n/2)``.

        Returns
        -------
        Peak

        Examples
        --------
        >>> from lqgfourier.pfc import Peak
        >>> p = Peak(3, -8, 30.0, 0.9j, 1.0, "fit").conjugate(16)
        >>> (p.k, p.l), p.freq_hz, p.alpha
        ((-3, -8), -30.0, -0.9j)
        """
        k, l = -self.k, -self.l
        if n is not None:
            k = (k + n // 2) % n - n // 2
            l = (l + n // 2) % n - n // 2
        return Peak(k, l, -self.freq_hz, complex(np.conj(self.alpha)), self.sigma2, self.kind)


@dataclass(frozen=True)
class FitSummary:
    """Counts from :func:`fit_peaks`.

    Attributes
    ----------
    n_modes : int
        Modes analysed.
    n_fitted_modes : int
        Modes with at least one accepted fitted peak (status ``"fit"``).
    n_dc_only : int
        Modes left with the DC layer only (status ``"dc-only"``: no resolvable peak, or
        every fit failed or was rejected).
    n_candidates : int
        Peaks found by :func:`scipy.signal.find_peaks` away from the 0 Hz bin.
    n_peaks : int
        Accepted fitted peaks over all modes.
    n_failed : int
        Candidates dropped because neither the fit nor the closed-form estimate gave
        finite values with a centre inside the fitted window.
    n_refine_failed : int
        Candidates whose ``curve_fit`` polish failed (the batched fit was kept) or whose
        batched fit failed (the closed-form estimate was kept).
    n_rejected_dc : int
        Fitted peaks closer than the resolution to 0 Hz.
    n_rejected_close : int
        Weaker peaks of pairs closer than the resolution.
    n_rejected_weak : int
        Fitted peaks whose variance is below ``min_power_ratio`` times that of the mode's
        strongest fitted peak.
    n_dc_failed : int
        With ``fit_dc=True``: modes whose DC fit failed and that kept the study's DC layer.
    """

    n_modes: int
    n_fitted_modes: int
    n_dc_only: int
    n_candidates: int
    n_peaks: int
    n_failed: int
    n_refine_failed: int
    n_rejected_dc: int
    n_rejected_close: int
    n_rejected_weak: int
    n_dc_failed: int

    def __str__(self) -> str:
        return (
            f"{self.n_modes} modes: {self.n_fitted_modes} with fitted peaks, "
            f"{self.n_dc_only} DC only; {self.n_peaks} peaks accepted of "
            f"{self.n_candidates} candidates ({self.n_failed} failed fits, "
            f"{self.n_refine_failed} curve_fit fallbacks, {self.n_rejected_dc} too close "
            f"to DC, {self.n_rejected_close} too close to another peak, "
            f"{self.n_rejected_weak} too weak); "
            f"{self.n_dc_failed} DC fits failed"
        )


@dataclass(frozen=True, eq=False)
class PeakFit:
    """Per-mode AR(1) layers from :func:`fit_peaks`.

    Attributes
    ----------
    peaks : tuple of tuple of Peak
        ``peaks[m]``: the layers of mode ``modes[m]``, the DC layer first (when included),
        then the fitted peaks by decreasing variance.
    modes : tuple of (int, int)
        Mode ``(k, l)`` of each row.
    status : tuple of str
        ``"fit"`` (at least one fitted peak) or ``"dc-only"`` per mode.
    summary : FitSummary
        Counts of candidates, failures and rejections.
    resolution_hz : float
        The resolution ``nu_min`` used for rejections, Hz.
    dt : float
        Frame time in seconds.
    """

    peaks: tuple[tuple[Peak, ...], ...]
    modes: tuple[tuple[int, int], ...]
    status: tuple[str, ...]
    summary: FitSummary
    resolution_hz: float
    dt: float

    @property
    def n_modes(self) -> int:
        """Number of modes."""
        return len(self.modes)

    def all_peaks(self, kind: str | None = None) -> tuple[Peak, ...]:
        """Every peak of every mode, flattened.

        Parameters
        ----------
        kind : {"dc", "fit", "wind"}, optional
            Only the peaks of this kind.

        Returns
        -------
        tuple of Peak
        """
        return tuple(p for mode in self.peaks for p in mode if kind is None or p.kind == kind)

    def model_psd(self, freqs_hz: np.ndarray, *, include_dc: bool = True) -> np.ndarray:
        """Sum of each mode's AR(1) densities per Hz.

        Parameters
        ----------
        freqs_hz : array_like, shape (n_freq,)
            Frequencies in Hz.
        include_dc : bool, optional
            Include the DC layers.

        Returns
        -------
        ndarray, shape (n_modes, n_freq)
        """
        freqs_hz = np.asarray(freqs_hz, dtype=float)
        out = np.zeros((self.n_modes, freqs_hz.size))
        for m, layers in enumerate(self.peaks):
            for p in layers:
                if include_dc or p.kind != "dc":
                    out[m] += p.psd(freqs_hz, dt=self.dt)
        return out


def mirror_peaks(fit: PeakFit, n: int) -> PeakFit:
    """Complete a fit of one mode per conjugate pair to all ``n * n`` Fourier modes.

    Real screens give ``c[-k, -l] = conj(c[k, l])``: the partner's PSD is the mirror image
    ``S_{-k,-l}(nu) = S_{k,l}(-nu)`` (exactly, also for the Welch estimate with a real
    window), so its layers are the conjugates (:meth:`Peak.conjugate`). Fitting the
    Hermitian half (:func:`lqgfourier.transforms.hermitian_half`) and mirroring halves the
    fitting time and gives the same models.

    Parameters
    ----------
    fit : PeakFit
        Fit over modes that contain at least one of each conjugate pair.
    n : int
        Grid side.

    Returns
    -------
    PeakFit
        Over all ``n * n`` modes in FFT layout order: row ``i`` is mode
        ``mode_grid(n)[.][i // n, i % n]``, i.e. ``coeffs.reshape(n_frames, n * n)[:, i]``.
        Mode and peak counts of the summary are recomputed; the fit-attempt counts
        (candidates, failures, rejections) are those of ``fit``.

    Raises
    ------
    ValueError
        If neither mode of some conjugate pair is in ``fit``.
    """
    n = check_int(n, "n", minimum=1)
    from ..transforms.fourier import mode_grid

    index = {mode: m for m, mode in enumerate(fit.modes)}
    kk, ll = mode_grid(n)
    peaks: list[tuple[Peak, ...]] = []
    status: list[str] = []
    modes: list[tuple[int, int]] = []
    for k, l in zip(kk.ravel().tolist(), ll.ravel().tolist(), strict=True):
        modes.append((k, l))
        if (k, l) in index:
            m = index[(k, l)]
            peaks.append(fit.peaks[m])
            status.append(fit.status[m])
            continue
        partner = ((-k + n // 2) % n - n // 2, (-l + n // 2) % n - n // 2)
        if partner not in index:
            raise ValueError(
                f"fit has neither mode {(k, l)} nor its conjugate {partner}; fit at least "
                "the Hermitian half (lf.transforms.hermitian_half)"
            )
        m = index[partner]
        peaks.append(tuple(p.conjugate(n) for p in fit.peaks[m]))
        status.append(fit.status[m])
    n_peaks = sum(1 for mode in peaks for p in mode if p.kind == "fit")
    summary = FitSummary(
        **{
            **fit.summary.__dict__,
            "n_modes": len(modes),
            "n_fitted_modes": status.count("fit"),
            "n_dc_only": status.count("dc-only"),
            "n_peaks": n_peaks,
        }
    )
    return PeakFit(
        peaks=tuple(peaks),
        modes=tuple(modes),
        status=tuple(status),
        summary=summary,
        resolution_hz=fit.resolution_hz,
        dt=fit.dt,
    )


def screen_peak_fit(fit: PeakFit, grid: ModeGrid) -> PeakFit:
    """A model-grid fit relabelled on the screen's modes, conjugate partners included.

    The screen's mode ``(k, l)`` is the model's ``grid.to_model((k, l))``; a mode whose
    model mode is not a row of ``fit`` takes its partner's peaks, conjugated
    (:meth:`Peak.conjugate`). Frequencies are unchanged: both grids give a layer the
    frequency ``-(k vx + l vy) / D``.

    Parameters
    ----------
    fit : PeakFit
        A fit of one mode of each conjugate pair of the model grid.
    grid : ModeGrid
        The model grid and the screen's.

    Returns
    -------
    PeakFit
        One row per screen mode, in numpy's FFT layout order (:meth:`ModeGrid.modes`);
        the summary is ``fit``'s.

    Raises
    ------
    ValueError
        If neither mode of some conjugate pair is in ``fit``, or the model grid is not a
        multiple of the screen's.
    """
    size = grid.size

    def wrap(v: int) -> int:  # into [-size/2, size/2): rfft2 labels k = size/2 as +size/2
        return (v + size // 2) % size - size // 2

    index = {(wrap(k), wrap(l)): m for m, (k, l) in enumerate(fit.modes)}
    peaks: list[tuple[Peak, ...]] = []
    status: list[str] = []
    modes = grid.modes()
    for k, l in modes:
        km, lm = grid.to_model((k, l))
        conjugate = (km, lm) not in index
        if conjugate:
            km, lm = wrap(-km), wrap(-lm)
        if (km, lm) not in index:
            raise ValueError(f"fit has neither mode of the conjugate pair of screen mode {(k, l)}")
        m = index[(km, lm)]
        peaks.append(
            tuple(
                dataclasses.replace(p.conjugate() if conjugate else p, k=k, l=l)
                for p in fit.peaks[m]
            )
        )
        status.append(fit.status[m])
    return dataclasses.replace(fit, peaks=tuple(peaks), modes=tuple(modes), status=tuple(status))
