"""Raw contrast behind an ideal coronagraph, from residual wavefronts.

The residual screens a predictor leaves (nm of optical path on the pupil grid) set the
speckle halo a coronagraph cannot remove. :func:`coronagraph_image` turns them into a
long-exposure image behind an ideal coronagraph [Cavarroc2006]_ (the projection of the
pupil field on the pupil removed), :func:`azimuthal_average` into raw contrast versus
separation in ``lambda / D``; the model is on the theory page, docs/theory.rst. Frames
holding NaN inside the pupil (the predictors' warm-up) are skipped, and by default at most
``max_frames`` evenly spaced frames are used.

References
----------
.. [Cavarroc2006] C. Cavarroc, A. Boccaletti, P. Baudoz, T. Fusco, D. Rouan,
   "Fundamental limitations on Earth-like planet detection with extremely large
   telescopes", A&A 447, 397-403 (2006).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import scipy.fft

from ..core.validation import check_int, check_mask, check_positive

__all__ = [
    "ContrastCurve",
    "CoronagraphImage",
    "azimuthal_average",
    "contrast_curve",
    "contrast_curves",
    "coronagraph_image",
]


@dataclass(frozen=True, eq=False)
class CoronagraphImage:
    """Long-exposure focal-plane image behind an ideal coronagraph.

    Attributes
    ----------
    coronagraphic : ndarray, shape (m, m)
        Mean coronagraphic intensity over the frames used, divided by the peak of the
        unaberrated non-coronagraphic PSF (raw contrast per pixel). Centred: the optical
        axis is pixel ``(m // 2, m // 2)``; ``x`` along the last axis.
    direct : ndarray, shape (m, m), or None
        The same without the coronagraph (the long-exposure PSF, peak = Strehl), when
        asked for with ``direct=True``.
    pixel_lod : float
        Focal-plane pixel size in ``lambda / D``.
    wavelength_nm : float
        Wavelength of the image.
    strehl : float
        Long-exposure on-axis intensity without the coronagraph over the unaberrated
        peak, ``mean |<E>|^2`` (exact, not Marechal's approximation).
    n_frames_used : int
        Frames averaged.
    frame_step : int
        Every ``frame_step``-th frame was used.
    pupil_diameter_px : float
        The ``D`` of ``lambda / D``, in pupil pixels.
    name : str
        Label (the predictor's name), or ``""``.
    """

    coronagraphic: np.ndarray
    direct: np.ndarray | None
    pixel_lod: float
    wavelength_nm: float
    strehl: float
    n_frames_used: int
    frame_step: int
    pupil_diameter_px: float
    name: str = ""

    @property
    def size(self) -> int:
        """Side ``m`` of the image in pixels."""
        return int(self.coronagraphic.shape[0])

    def coordinates_lod(self) -> np.ndarray:
        """Pixel coordinates along either axis in ``lambda / D``, shape (m,)."""
        return (np.arange(self.size) - self.size // 2) * self.pixel_lod

    def separation_lod(self) -> np.ndarray:
        """Distance of every pixel from the optical axis in ``lambda / D``, shape (m, m)."""
        c = self.coordinates_lod()
        return np.hypot(c[None, :], c[:, None])


@dataclass(frozen=True, eq=False)
class ContrastCurve:
    """Azimuthally averaged raw contrast versus separation.

    Attributes
    ----------
    separation_lod : ndarray, shape (n_bins,)
        Centres of the annuli in ``lambda / D``.
    contrast : ndarray, shape (n_bins,)
        Mean coronagraphic intensity in each annulus over the unaberrated PSF peak.
    psf : ndarray, shape (n_bins,), or None
        The same for the long-exposure PSF without coronagraph (with ``direct=True``).
    bin_width_lod : float
        Width of the annuli in ``lambda / D``; annulus ``i`` holds the pixels with
        ``|r - separation_lod[i]| < bin_width_lod / 2`` (half-open at the top).
    wavelength_nm : float
        Wavelength.
    strehl : float
        Long-exposure on-axis Strehl ratio (see :class:`CoronagraphImage`).
    n_frames_used, frame_step : int
        Frames averaged, and the subsampling step.
    pixel_lod : float
        Focal-plane sampling in ``lambda / D``.
    name : str
        Label (the predictor's name), or ``""``.
    """

    separation_lod: np.ndarray
    contrast: np.ndarray
    psf: np.ndarray | None
    bin_width_lod: float
    wavelength_nm: float
    strehl: float
    n_frames_used: int
    frame_step: int
    pixel_lod: float
    name: str = ""

    def at(self, separation_lod: float) -> float:
        """Contrast of the annulus nearest a separation.

        Parameters
        ----------
        separation_lod : float
            Separation in ``lambda / D``.

        Returns
        -------
        float
        """
        i = int(np.argmin(np.abs(self.separation_lod - separation_lod)))
        return float(self.contrast[i])


def _as_pupil(pupil: Any, shape: tuple[int, int]) -> np.ndarray:
    return check_mask(pupil, "pupil", shape, hint="pass screens.pupil of the residuals' test set")


def _pupil_width_px(pupil: np.ndarray) -> float:
    rows = np.flatnonzero(pupil.any(axis=1))
    cols = np.flatnonzero(pupil.any(axis=0))
    return float(max(rows[-1] - rows[0] + 1, cols[-1] - cols[0] + 1))


def _frame_step(n_frames: int, frame_step: int | None, max_frames: int) -> int:
    if frame_step is not None:
        return check_int(frame_step, "frame_step", minimum=1)
    max_frames = check_int(max_frames, "max_frames", minimum=1)
    return max(1, math.ceil(n_frames / max_frames))


def coronagraph_image(
    residuals_nm: Any,
    pupil: Any,
    *,
    wavelength_nm: float,
    oversampling: float = 4.0,
    frame_step: int | None = None,
    max_frames: int = 1000,
    direct: bool = False,
    pupil_diameter_px: float | None = None,
    chunk_frames: int = 32,
    precision: Literal["single", "double"] = "single",
    workers: int = 1,
    name: str = "",
) -> CoronagraphImage:
    """Long-exposure image behind an ideal coronagraph, normalised to the PSF peak.

    Parameters
    ----------
    residuals_nm : array_like, shape (n_frames, n, n)
        Residual optical path difference ``phase[t, y, x]`` in nm, e.g.
        ``ReplayResult.residuals[name]`` (a memmap is read chunk by chunk). A single
        frame may be passed as ``(n, n)``. Values outside the pupil are ignored.
    pupil : ndarray of bool, shape (n, n)
        The telescope pupil (e.g. ``test.pupil``).
    wavelength_nm : float
        Imaging wavelength in nm (the study: 500 nm in simulation, 1633 nm for Keck).
    oversampling : float, optional
        Focal-plane samples per ``lambda / D`` (default 4). The FFT size is
        ``round(oversampling * D)`` pixels, at least ``n``.
    frame_step : int, optional
        Use every ``frame_step``-th frame, starting at frame 0. Default: the smallest
        step that uses at most ``max_frames`` frames.
    max_frames : int, optional
        Frame budget of the default ``frame_step`` (default 1000).
    direct : bool, optional
        Also accumulate the image without the coronagraph (costs extra time).
    pupil_diameter_px : float, optional
        The ``D`` of ``lambda / D`` in pixels. Default: the pupil's width, the larger of
        its extents along x and y (48 for the study's 8 m pupil on 48 pixels).
    chunk_frames : int, optional
        Frames per batched FFT (default 32); bounds the work arrays.
    precision : {"single", "double"}, optional
        FFT precision (default single: the coronagraph subtraction is done before the
        FFT, so rounding is relative to the residual field, not to the PSF peak).
        Intensities are accumulated in float64 either way.
    workers : int, optional
        Threads of :func:`scipy.fft.fft` (default 1; the machine is shared).
    name : str, optional
        Label stored in the result.

    Returns
    -------
    CoronagraphImage

    Raises
    ------
    ValueError
        For residuals that are not ``(n_frames, n, n)``, a pupil of another shape or
        empty, a non-positive wavelength, an oversampling too small for the grid, or no
        frame free of NaN inside the pupil.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> from lqgfourier.evaluation import coronagraph_image
    >>> pupil = lf.circular_mask(32, 8.0, grid_diameter_m=8.0)
    >>> flat = np.zeros((4, 32, 32))
    >>> img = coronagraph_image(flat, pupil, wavelength_nm=500.0, direct=True)
    >>> float(img.coronagraphic.max()), round(float(img.direct.max()), 12), img.pixel_lod
    (0.0, 1.0, 0.25)
    """
    wavelength_nm = check_positive(wavelength_nm, "wavelength_nm")
    oversampling = check_positive(oversampling, "oversampling")
    chunk_frames = check_int(chunk_frames, "chunk_frames", minimum=1)
    workers = check_int(workers, "workers", minimum=1)
    if precision not in ("single", "double"):
        raise ValueError(f"precision must be 'single' or 'double', got {precision!r}")
    residuals = residuals_nm if hasattr(residuals_nm, "ndim") else np.asarray(residuals_nm)
    if residuals.ndim == 2:
        residuals = residuals[None]
    if residuals.ndim != 3 or residuals.shape[1] != residuals.shape[2]:
        raise ValueError(f"residuals_nm must be (n_frames, n, n) nm, got shape {residuals.shape}")
    if residuals.shape[0] == 0:
        raise ValueError("residuals_nm has no frames; pass at least one frame")
    n = int(residuals.shape[1])
    pupil = _as_pupil(pupil, (n, n))
    if pupil_diameter_px is None:
        diameter_px = _pupil_width_px(pupil)
    else:
        diameter_px = check_positive(pupil_diameter_px, "pupil_diameter_px")
    m = round(oversampling * diameter_px)
    if m < n:
        raise ValueError(
            f"oversampling={oversampling:g} gives an FFT of {m} pixels, smaller than the "
            f"{n}-pixel grid; use oversampling >= {n / diameter_px:.3g}"
        )
    step = _frame_step(residuals.shape[0], frame_step, max_frames)
    real = np.float32 if precision == "single" else np.float64
    n_pupil = int(pupil.sum())
    rows = np.flatnonzero(pupil.any(axis=1))
    # Only the rows holding pupil pixels are transformed along x: the zero rows of the
    # padding contribute nothing, which saves about a third of the FFT work.
    r0, r1 = int(rows[0]), int(rows[-1]) + 1
    p = pupil[r0:r1].astype(real)
    to_rad = 2.0 * np.pi / wavelength_nm

    if direct:
        # Same placement as the frames' fields below (rows r0:r1 moved to the top), so
        # the two transforms share one phase reference and add.
        pupil_focal = scipy.fft.fft(scipy.fft.fft(p, n=m, axis=1), n=m, axis=0)

    coro = np.zeros((m, m))
    dir_sum = np.zeros((m, m)) if direct else None
    strehl_sum = 0.0
    used = 0
    frames = range(0, residuals.shape[0], step)
    for start in range(0, len(frames), chunk_frames):
        index = frames[start : start + chunk_frames]
        block: np.ndarray = np.asarray(
            residuals[index.start : index.stop : step, r0:r1], dtype=real
        )
        finite = np.isfinite(np.where(p > 0, block, 0.0)).all(axis=(1, 2))
        if not finite.all():
            block = block[finite]
        if block.shape[0] == 0:
            continue
        theta = np.where(p > 0, block * to_rad, 0.0)  # stays float32 in single precision
        # E - P = P (exp(i theta) - 1), exactly, without cancellation for small theta.
        field = (-2.0 * np.sin(0.5 * theta) ** 2 + 1j * np.sin(theta)) * p
        mean = field.sum(axis=(1, 2)) / n_pupil  # <E> - 1, per frame
        strehl_sum += float(np.sum(np.abs(1.0 + mean.astype(np.complex128)) ** 2))
        # E_c = E - <E> P = (E - P) - (<E> - 1) P: the projection on the pupil removed.
        field -= mean[:, None, None] * p
        focal = scipy.fft.fft(field, n=m, axis=2, workers=workers)
        focal = scipy.fft.fft(focal, n=m, axis=1, workers=workers)
        coro += np.einsum("tyx,tyx->yx", focal.real, focal.real, dtype=np.float64)
        coro += np.einsum("tyx,tyx->yx", focal.imag, focal.imag, dtype=np.float64)
        if dir_sum is not None:
            # FFT(E) = FFT(E_c) + <E> FFT(P): the direct image costs no second FFT.
            full = focal + (1.0 + mean)[:, None, None] * pupil_focal.astype(focal.dtype)
            dir_sum += np.einsum("tyx,tyx->yx", full.real, full.real, dtype=np.float64)
            dir_sum += np.einsum("tyx,tyx->yx", full.imag, full.imag, dtype=np.float64)
        used += block.shape[0]
    if used == 0:
        raise ValueError(
            "residuals_nm has no frame without NaN inside the pupil (all frames are "
            "warm-up?); pass residuals that include scored frames"
        )
    norm = 1.0 / (used * float(n_pupil) ** 2)
    return CoronagraphImage(
        coronagraphic=np.fft.fftshift(coro * norm),
        direct=None if dir_sum is None else np.fft.fftshift(dir_sum * norm),
        pixel_lod=diameter_px / m,
        wavelength_nm=wavelength_nm,
        strehl=strehl_sum / used,
        n_frames_used=used,
        frame_step=step,
        pupil_diameter_px=diameter_px,
        name=name,
    )


def azimuthal_average(
    image: CoronagraphImage,
    *,
    separation_range_lod: tuple[float, float] = (1.0, 20.0),
    bin_width_lod: float = 0.5,
) -> ContrastCurve:
    """Azimuthal mean of a coronagraphic image in annuli, versus separation.

    Parameters
    ----------
    image : CoronagraphImage
        From :func:`coronagraph_image`.
    separation_range_lod : (float, float), optional
        First and last annulus centres in ``lambda / D`` (default 1 to 20). The last
        annulus must fit in the image: at most half the pupil width in pixels (24 for
        48 pixels across the pupil), the edge of the field the pupil sampling allows.
    bin_width_lod : float, optional
        Width of the annuli in ``lambda / D`` (default 0.5); centres are spaced by it.

    Returns
    -------
    ContrastCurve

    Raises
    ------
    ValueError
        For a range that is not ``0 <= first <= last``, reaches beyond the image, or bins
        that hold no pixel.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> from lqgfourier.evaluation import azimuthal_average, coronagraph_image
    >>> pupil = lf.circular_mask(32, 8.0, grid_diameter_m=8.0)
    >>> img = coronagraph_image(np.zeros((1, 32, 32)), pupil, wavelength_nm=500.0)
    >>> azimuthal_average(img, separation_range_lod=(1.0, 3.0)).separation_lod.tolist()
    [1.0, 1.5, 2.0, 2.5, 3.0]
    """
    bin_width_lod = check_positive(bin_width_lod, "bin_width_lod")
    try:
        lo, hi = (float(v) for v in separation_range_lod)
    except (TypeError, ValueError):
        raise ValueError(
            f"separation_range_lod must be two numbers (first, last), got {separation_range_lod!r}"
        ) from None
    if not (0 <= lo <= hi):
        raise ValueError(f"separation_range_lod must satisfy 0 <= first <= last, got {lo, hi}")
    edge = (image.size // 2) * image.pixel_lod
    if hi + bin_width_lod / 2 > edge + 1e-9:
        raise ValueError(
            f"separation_range_lod reaches {hi + bin_width_lod / 2:g} lambda/D but the "
            f"image ends at {edge:g} lambda/D; lower the last separation"
        )
    centres = lo + bin_width_lod * np.arange(math.floor((hi - lo) / bin_width_lod + 1e-9) + 1)
    r = image.separation_lod().ravel()
    which = np.floor((r - (lo - bin_width_lod / 2)) / bin_width_lod).astype(np.int64)
    keep = (which >= 0) & (which < centres.size)
    counts = np.bincount(which[keep], minlength=centres.size)
    if np.any(counts == 0):
        raise ValueError(
            f"bin_width_lod={bin_width_lod:g} is finer than the image sampling "
            f"({image.pixel_lod:g} lambda/D per pixel): some annuli hold no pixel; widen "
            "the bins or raise oversampling"
        )

    def profile(values: np.ndarray) -> np.ndarray:
        sums = np.bincount(which[keep], weights=values.ravel()[keep], minlength=centres.size)
        return sums / counts

    return ContrastCurve(
        separation_lod=centres,
        contrast=profile(image.coronagraphic),
        psf=None if image.direct is None else profile(image.direct),
        bin_width_lod=bin_width_lod,
        wavelength_nm=image.wavelength_nm,
        strehl=image.strehl,
        n_frames_used=image.n_frames_used,
        frame_step=image.frame_step,
        pixel_lod=image.pixel_lod,
        name=image.name,
    )


def contrast_curve(
    residuals_nm: Any,
    pupil: Any,
    *,
    wavelength_nm: float,
    separation_range_lod: tuple[float, float] = (1.0, 20.0),
    bin_width_lod: float = 0.5,
    oversampling: float = 4.0,
    frame_step: int | None = None,
    max_frames: int = 1000,
    direct: bool = False,
    pupil_diameter_px: float | None = None,
    chunk_frames: int = 32,
    precision: Literal["single", "double"] = "single",
    name: str = "",
) -> ContrastCurve:
    """Raw contrast versus separation behind an ideal coronagraph, from residuals.

    :func:`coronagraph_image` followed by :func:`azimuthal_average`. The contrast is the
    long-exposure coronagraphic intensity, averaged over annuli of ``bin_width_lod``,
    divided by the peak of the unaberrated PSF.

    Parameters
    ----------
    residuals_nm : array_like, shape (n_frames, n, n)
        Residual OPD in nm (``ReplayResult.residuals[name]``); NaN frames are skipped.
    pupil : ndarray of bool, shape (n, n)
        The pupil.
    wavelength_nm : float
        Imaging wavelength in nm.
    separation_range_lod, bin_width_lod
        The annuli, as in :func:`azimuthal_average`.
    oversampling, frame_step, max_frames, direct, pupil_diameter_px, chunk_frames, precision
        The image, as in :func:`coronagraph_image`.
    name : str, optional
        Label stored in the result.

    Returns
    -------
    ContrastCurve

    Raises
    ------
    ValueError
        As :func:`coronagraph_image` and :func:`azimuthal_average`.

    Examples
    --------
    A ripple of 1 nm at 8 cycles per pupil seen at 500 nm puts speckles of contrast
    ``(pi a / lambda)^2 = 3.9e-5`` at 8 lambda/D (spread over the annulus here):

    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> n = 48
    >>> x = np.arange(n)
    >>> ripple = np.broadcast_to(np.cos(2 * np.pi * 8 * x / n), (1, n, n))
    >>> curve = lf.contrast_curve(ripple, np.ones((n, n), bool), wavelength_nm=500.0)
    >>> float(curve.separation_lod[np.argmax(curve.contrast)])
    8.0
    """
    image = coronagraph_image(
        residuals_nm,
        pupil,
        wavelength_nm=wavelength_nm,
        oversampling=oversampling,
        frame_step=frame_step,
        max_frames=max_frames,
        direct=direct,
        pupil_diameter_px=pupil_diameter_px,
        chunk_frames=chunk_frames,
        precision=precision,
        name=name,
    )
    return azimuthal_average(
        image, separation_range_lod=separation_range_lod, bin_width_lod=bin_width_lod
    )


def contrast_curves(
    residuals: Mapping[str, Any], pupil: Any, *, wavelength_nm: float, **options: Any
) -> dict[str, ContrastCurve]:
    """:func:`contrast_curve` of every predictor's residuals, by name.

    Parameters
    ----------
    residuals : mapping of str to array, each (n_frames, n, n) nm
        E.g. ``ReplayResult.residuals`` (from ``lf.replay(..., keep_residuals=True)``).
    pupil : ndarray of bool, shape (n, n)
        The pupil.
    wavelength_nm : float
        Imaging wavelength in nm.
    **options
        Passed to :func:`contrast_curve` (``frame_step``, ``oversampling``, ...).

    Returns
    -------
    dict of str to ContrastCurve
        In the order of ``residuals``, each named after its key.

    Raises
    ------
    ValueError
        If ``residuals`` is not a non-empty mapping, or as :func:`contrast_curve`.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> pupil = lf.circular_mask(48, 8.0, grid_diameter_m=8.0)
    >>> flat = {"flat": np.zeros((2, 48, 48))}
    >>> curves = lf.contrast_curves(flat, pupil, wavelength_nm=500.0)
    >>> list(curves), float(curves["flat"].contrast.max())
    (['flat'], 0.0)
    """
    if residuals is None or not isinstance(residuals, Mapping):
        raise ValueError(
            "residuals must be a mapping of name to residual array; replay with "
            "keep_residuals=True and pass result.residuals"
        )
    if not residuals:
        raise ValueError("residuals is empty; pass at least one named residual array")
    return {
        name: contrast_curve(values, pupil, wavelength_nm=wavelength_nm, name=str(name), **options)
        for name, values in residuals.items()
    }
