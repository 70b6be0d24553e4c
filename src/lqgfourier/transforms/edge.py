"""Pupil-edge handling for PFC: embed the pupil in a padded periodic grid, extend the phase
outside it smoothly, and transform to Fourier coefficients and back.

The extension (discrete harmonic or biharmonic interpolant, solved exactly with a
precomputed boundary-band matrix) is derived on the theory page, docs/theory.rst.
Coefficients use numpy's ``rfft2`` layout ``coeffs[..., l % P, k]`` with ``k`` in
``[0, P/2]`` (see the conventions page, docs/conventions.rst); the screen occupies
``[0:n, 0:n]`` of the padded grid.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import scipy.fft

from ..core.validation import check_positive
from .grid import ModeGrid

__all__ = ["EDGE_METHODS", "EdgeTransform", "edge_transform", "extend"]


EdgeMethod = Literal["harmonic", "biharmonic", "masked"]


EDGE_METHODS: tuple[str, ...] = ("harmonic", "biharmonic", "masked")


"""Accepted values of ``method``."""


# Offsets of the 5-point Laplacian and its weights.
_LAPLACE = ((0, 0, -4.0), (1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0))


# OpenBLAS splits a matrix-vector product over its threads above a few 1e5 elements
# (measured: 2.6e5 stays on one thread, 7.2e5 does not), and the split stalls for
# milliseconds when the other core is busy; row blocks of this many elements do not split.
_MATVEC_ELEMENTS = 1 << 17


def _small_matvec(matrix: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """``matrix @ vector`` in row blocks that BLAS keeps on the calling thread."""
    rows = max(1, _MATVEC_ELEMENTS // max(1, matrix.shape[1]))
    if matrix.shape[0] <= rows:
        return matrix @ vector
    out = np.empty(matrix.shape[0], dtype=np.result_type(matrix, vector))
    for start in range(0, matrix.shape[0], rows):
        np.matmul(matrix[start : start + rows], vector, out=out[start : start + rows])
    return out


def add_stencil(
    flat: np.ndarray,
    inner: np.ndarray,
    term: np.ndarray,
    stencil: tuple[tuple[int, int, float], ...],
    *,
    n: int,
    lo: int,
) -> None:
    """``inner += L flat`` on the slice ``[lo, n^2 - lo)`` of flattened ``n x n`` frames.

    ``L`` is the stencil ``(dy, dx, weight)``; ``term`` is scratch shaped like ``inner``.
    Pixels at least ``lo`` from both ends keep every shifted slice in range; the ones
    that read wrapped rows are masked by the caller.
    """
    for dy, dx, w in stencil:
        shift = dy * n + dx
        shifted = flat[..., lo + shift : n * n - lo + shift]
        if w == 1.0:
            inner += shifted
        else:
            inner += np.multiply(shifted, w, out=term)


def _stencil(method: str) -> list[tuple[int, int, float]]:
    """Offsets ``(dy, dx, weight)`` of ``Delta`` or ``Delta^2`` (the Laplacian composed)."""
    if method == "harmonic":
        return list(_LAPLACE)
    weights: dict[tuple[int, int], float] = {}
    for y1, x1, w1 in _LAPLACE:
        for y2, x2, w2 in _LAPLACE:
            key = (y1 + y2, x1 + x2)
            weights[key] = weights.get(key, 0.0) + w1 * w2
    return [(dy, dx, w) for (dy, dx), w in sorted(weights.items()) if w != 0.0]


def _symbol(method: str, size: int) -> np.ndarray:
    """Periodic Fourier symbol of the stencil on a ``size x size`` grid, rfft2 layout."""
    ky = 2 * np.pi * np.fft.fftfreq(size)[:, None]
    kx = 2 * np.pi * np.fft.rfftfreq(size)[None, :]
    sigma = 2 * np.cos(kx) + 2 * np.cos(ky) - 4.0
    return sigma if method == "harmonic" else sigma**2


@dataclass(frozen=True, eq=False)
class EdgeTransform:
    """Screens to padded-grid Fourier coefficients and back (build with :func:`edge_transform`).

    Attributes
    ----------
    n : int
        Side of the screens in pixels.
    size : int
        Side ``P`` of the periodic grid of the modes (``n`` for ``"masked"``).
    method : {"harmonic", "biharmonic", "masked"}
        Edge handling.
    pupil : ndarray of bool, shape (n, n)
        Measured pixels.
    pixel_scale_m : float
        Pixel pitch in metres.
    dtype : numpy dtype
        Float type of the computation (float64 or float32).
    """

    n: int
    size: int
    method: str
    pupil: np.ndarray
    pixel_scale_m: float
    _pupil_flat: np.ndarray = field(repr=False)
    _band: np.ndarray = field(repr=False)  # flat indices of B
    dtype: np.dtype
    _ring: np.ndarray = field(repr=False)  # flat indices of R, the pixels W reads
    _weights: np.ndarray = field(repr=False)  # W on R less the mean's 1/P^2, (|B| + 1, |R|)
    _weights_t: np.ndarray = field(repr=False)  # W^T, C-contiguous (a transposed view is slow)
    _inv_symbol: np.ndarray = field(repr=False)  # 1 / sigma, 0 at DC, rfft2 layout
    _stencil: tuple[tuple[int, int, float], ...] = field(repr=False)
    _interior_mask: np.ndarray = field(repr=False)
    _reach: int = field(repr=False)

    @property
    def mode_grid(self) -> ModeGrid:
        """The coefficients' grid and the screens' (see :class:`ModeGrid`)."""
        return ModeGrid(
            n=self.n,
            diameter_m=self.n * self.pixel_scale_m,
            size=self.size,
            grid_diameter_m=self.grid_diameter_m,
        )

    @property
    def grid_diameter_m(self) -> float:
        """Side of the periodic grid in metres: the ``D`` of ``nu = -(k vx + l vy) / D``."""
        return self.size * self.pixel_scale_m

    @property
    def coeff_shape(self) -> tuple[int, int]:
        """Shape of one frame of coefficients, ``(P, P // 2 + 1)`` (rfft2 layout)."""
        return (self.size, self.size // 2 + 1)

    def mode_indices(self) -> tuple[np.ndarray, np.ndarray]:
        """Integer ``(k, l)`` of every coefficient cell, each shaped :attr:`coeff_shape`."""
        k = np.rint(np.fft.rfftfreq(self.size, 1.0 / self.size)).astype(int)
        l = np.rint(np.fft.fftfreq(self.size, 1.0 / self.size)).astype(int)
        return np.broadcast_to(k[None, :], self.coeff_shape), np.broadcast_to(
            l[:, None], self.coeff_shape
        )

    def unique_cells(self) -> np.ndarray:
        """Mask of the cells that are not the conjugate of another cell, :attr:`coeff_shape`.

        Columns ``k = 0`` and ``k = P/2`` hold both ``(k, l)`` and ``(k, -l)``; only the
        one with ``l >= 0`` (or ``l = -P/2``) is kept. The others are conjugates
        (:meth:`partner_cells`).
        """
        k, l = self.mode_indices()
        edge_column = (k == 0) | (2 * k == self.size)
        return ~(edge_column & (l < 0) & (2 * l != -self.size))

    def partner_cells(self) -> np.ndarray:
        """Flat index (in :attr:`coeff_shape`) of the conjugate partner of every cell.

        For a redundant cell (``~unique_cells()``) it is the unique cell whose coefficient
        is its complex conjugate; for a unique cell it is the cell itself.
        """
        rows, cols = np.indices(self.coeff_shape)
        partner_rows = np.where(self.unique_cells(), rows, (-rows) % self.size)
        return (partner_rows * self.coeff_shape[1] + cols).ravel()

    @property
    def complex_dtype(self) -> np.dtype:
        """Complex type of the coefficients (complex64 for a float32 transform)."""
        return np.result_type(self.dtype, np.complex64)

    @property
    def scale(self) -> np.ndarray:
        """Per-cell factor from ``forward(..., scaled=False)`` to the coefficients.

        ``1 / sigma`` (1 at DC) for the extensions, ones for ``"masked"``; shape
        :attr:`coeff_shape`.
        """
        out = self._inv_symbol.astype(np.float64)
        out[0, 0] = 1.0
        return out

    def _frames(self, phase: np.ndarray) -> tuple[np.ndarray, bool]:
        phase = np.asarray(phase)
        single = phase.ndim == 2
        if single:
            phase = phase[None]
        if phase.ndim != 3 or phase.shape[1:] != (self.n, self.n):
            raise ValueError(
                f"phase frames must have shape {(self.n, self.n)}, got {phase.shape[1:]}"
            )
        return phase.astype(self.dtype, copy=False), single

    def edge_sources(self, phase: np.ndarray) -> np.ndarray:
        """The unknowns of the extension, ``(rho_B, c) = W phi_S`` for every frame.

        ``W`` reads only the ring of pupil pixels within stencil reach of the band (and
        the pupil sum, for the mean). :meth:`forward` computes them itself; a caller
        transforming many frames in small chunks can compute them once for a large block
        (one matrix product) and pass them in: multi-threaded BLAS products stall under
        load, and large blocks amortise the stalls (single frames use row blocks that BLAS
        keeps on the calling thread).

        Parameters
        ----------
        phase : ndarray, shape (T, n, n) or (n, n)
            Screens in nm.

        Returns
        -------
        ndarray, shape ``(T, |B| + 1)`` or ``(|B| + 1,)``
            Band sources and mean of the extension, in the transform's float type.

        Raises
        ------
        ValueError
            If the frames are not ``(n, n)``.
        """
        phase, single = self._frames(phase)
        flat = phase.reshape(phase.shape[0], -1)
        total = flat[:, self._pupil_flat].sum(axis=1)
        if single:
            out = _small_matvec(self._weights, flat[0, self._ring])
            out[-1] += total[0] / self.size**2
            return out
        out = flat[:, self._ring] @ self._weights_t
        out[:, -1] += total / self.size**2
        return out

    def forward(
        self,
        phase: np.ndarray,
        *,
        scaled: bool = True,
        sources: np.ndarray | None = None,
        workers: int | None = None,
    ) -> np.ndarray:
        """Fourier coefficients of the extended screens.

        Parameters
        ----------
        phase : ndarray, shape (T, n, n) or (n, n)
            Screens in nm; pixels outside the pupil are ignored.
        scaled : bool, optional
            If False, skip the final division by the stencil symbol: the result times
            :attr:`scale` is the coefficients (lets a linear consumer fold the factor).
        sources : ndarray, shape ``(T, |B| + 1)``, optional
            :meth:`edge_sources` of ``phase``, if already computed.
        workers : int, optional
            Threads of :mod:`scipy.fft` (default 1).

        Returns
        -------
        coeffs : ndarray, shape (T, P, P // 2 + 1) or (P, P // 2 + 1)
            ``rfft2`` of the extended ``P x P`` screen (numpy's sign), in nm; complex128
            (complex64 for a float32 transform).

        Raises
        ------
        ValueError
            If the frames are not ``(n, n)``.
        """
        phase, single = self._frames(phase)
        if self.method == "masked":
            out = scipy.fft.rfft2(phase * self.pupil, workers=workers)
            return out[0] if single else out
        if sources is None:
            band_and_mean = self.edge_sources(phase[0] if single else phase)
        else:
            band_and_mean = np.asarray(sources)
        band_and_mean = band_and_mean.reshape(phase.shape[0], -1)
        n, reach = self.n, self._reach
        # Lop phi on the interior, on the flattened frames (contiguous slices are faster):
        # interior pixels lie at least `reach` pixels from the screen edge, so the shifted
        # slices stay in range and only pixels outside I (masked next) read wrapped rows.
        flat = phase.reshape(phase.shape[0], -1)
        rho = np.zeros_like(flat)
        lo = reach * n + reach
        inner = rho[:, lo : n * n - lo]
        add_stencil(flat, inner, np.empty_like(inner), self._stencil, n=n, lo=lo)
        rho *= self._interior_mask.reshape(-1)
        rho[:, self._band] = band_and_mean[:, :-1]
        rho = rho.reshape(phase.shape)
        # rho vanishes outside the n x n block: transform its n rows along x, then the
        # padded columns along y (half the row transforms of a padded rfft2).
        out = scipy.fft.rfft(rho, n=self.size, axis=-1, workers=workers)
        out = scipy.fft.fft(out, n=self.size, axis=-2, workers=workers, overwrite_x=True)
        if scaled:
            out *= self._inv_symbol
        out[:, 0, 0] = band_and_mean[:, -1] * self.size**2
        return out[0] if single else out

    def inverse(
        self, coeffs: np.ndarray, *, masked: bool = True, workers: int | None = None
    ) -> np.ndarray:
        """Screens from coefficients: inverse ``rfft2``, cropped to ``n x n``.

        Parameters
        ----------
        coeffs : ndarray, shape (T, P, P // 2 + 1) or (P, P // 2 + 1)
            Coefficients in the layout of :meth:`forward`.
        masked : bool, optional
            Set the pixels outside the pupil to zero (default).
        workers : int, optional
            Threads of :mod:`scipy.fft` (default 1).

        Returns
        -------
        phase : ndarray, shape (T, n, n) or (n, n)
            In the transform's float type.

        Raises
        ------
        ValueError
            If ``coeffs`` does not end in :attr:`coeff_shape`.
        """
        coeffs = np.asarray(coeffs)
        if coeffs.shape[-2:] != self.coeff_shape:
            raise ValueError(
                f"coeffs must end in {self.coeff_shape}, got {coeffs.shape}; use forward()"
            )
        coeffs = coeffs.astype(self.complex_dtype, copy=False)
        if self.method == "masked":
            phase = scipy.fft.irfft2(coeffs, s=(self.n, self.n), workers=workers)
        else:
            # Only rows and columns [0, n) of the padded grid are wanted.
            rows = scipy.fft.ifft(coeffs, axis=-2, workers=workers)[..., : self.n, :]
            phase = scipy.fft.irfft(rows, n=self.size, axis=-1, workers=workers)[..., : self.n]
        if masked:
            phase = phase * self.pupil
        return phase


def edge_transform(
    pupil: np.ndarray,
    *,
    diameter: float,
    method: EdgeMethod = "harmonic",
    pad_factor: float = 2.0,
    dtype: type | np.dtype = np.float64,
) -> EdgeTransform:
    """Build the screen-to-coefficient transform of PFC for one pupil.

    Parameters
    ----------
    pupil : ndarray of bool, shape (n, n)
        Measured pixels.
    diameter : float
        Side of the ``n x n`` screen in metres.
    method : {"harmonic", "biharmonic", "masked"}, optional
        Smooth extension outside the pupil (``Delta u = 0`` or ``Delta^2 u = 0`` outside
        it; see the theory page, docs/theory.rst), or the plain masked FFT on the
        ``n x n`` grid.
    pad_factor : float, optional
        Side of the periodic grid over ``n`` (default 2: 96 x 96 for 48 x 48 screens);
        ignored for ``"masked"``. Rounded to an even size.
    dtype : {numpy.float64, numpy.float32}, optional
        Float type of the per-frame computation. float32 halves the cost of the FFTs;
        its rounding (1e-7 relative) is far below any prediction error.

    Returns
    -------
    EdgeTransform

    Raises
    ------
    ValueError
        For an unknown ``method`` or ``dtype``, a pupil that is not square or is empty, a
        pupil without edge pixels (use ``"masked"``), or a ``pad_factor`` that leaves no
        room outside the screen.

    References
    ----------
    .. [Poyneer2005] L. A. Poyneer, J.-P. Veran, "Optimal modal Fourier-transform
       wavefront control", JOSA A 22, 1515 (2005) (the boundary problem of FT-based
       reconstruction).

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> pupil = lf.circular_mask(16, 2.0, grid_diameter_m=2.0)
    >>> tr = lf.transforms.edge_transform(pupil, diameter=2.0)
    >>> tr.size, tr.grid_diameter_m, tr.coeff_shape
    (32, 4.0, (32, 17))
    >>> phase = np.random.default_rng(0).normal(size=(3, 16, 16))
    >>> back = tr.inverse(tr.forward(phase))
    >>> bool(np.allclose(back, phase * pupil))
    True
    """
    if method not in EDGE_METHODS:
        raise ValueError(f"method must be one of {EDGE_METHODS}, got {method!r}")
    pupil = np.asarray(pupil)
    if pupil.ndim != 2 or pupil.shape[0] != pupil.shape[1]:
        raise ValueError(f"pupil must be a square 2-D mask, got shape {pupil.shape}")
    pupil = pupil.astype(bool)
    if not pupil.any():
        raise ValueError("pupil is empty; pass a mask with pixels set")
    n = pupil.shape[0]
    pixel = check_positive(diameter, "diameter") / n
    dtype = np.dtype(dtype)
    if dtype not in (np.float32, np.float64):
        raise ValueError(f"dtype must be float32 or float64, got {dtype}")
    pupil_flat = np.flatnonzero(pupil)
    if method == "masked":
        return EdgeTransform(
            n=n,
            size=n,
            method=method,
            pupil=pupil,
            pixel_scale_m=pixel,
            _pupil_flat=pupil_flat,
            _band=np.zeros(0, dtype=int),
            _ring=np.zeros(0, dtype=int),
            dtype=dtype,
            _weights=np.zeros((0, 0), dtype=dtype),
            _weights_t=np.zeros((0, 0), dtype=dtype),
            _inv_symbol=np.ones((n, n // 2 + 1), dtype=dtype),
            _stencil=(),
            _interior_mask=pupil.astype(dtype),
            _reach=0,
        )
    pad_factor = check_positive(pad_factor, "pad_factor")
    size = 2 * int(np.ceil(pad_factor * n / 2))
    stencil = _stencil(method)
    reach = max(max(abs(dy), abs(dx)) for dy, dx, _ in stencil)
    if size < n + 2 * reach:
        raise ValueError(
            f"pad_factor={pad_factor} leaves no room outside the screen; use pad_factor >= "
            f"{(n + 2 * reach) / n:.2f} (2 is the default)"
        )
    # Interior I: pupil pixels whose whole stencil lies in the pupil (and in the screen).
    padded = np.zeros((n + 2 * reach, n + 2 * reach), dtype=bool)
    padded[reach:-reach, reach:-reach] = pupil
    interior = pupil.copy()
    for dy, dx, _ in stencil:
        interior &= padded[reach + dy : reach + dy + n, reach + dx : reach + dx + n]
    band = pupil & ~interior
    if not band.any():
        raise ValueError("the pupil has no edge pixels; use method='masked' for a full grid")
    interior_flat = np.flatnonzero(interior)
    band_flat = np.flatnonzero(band)

    sigma = _symbol(method, size)
    inv_symbol = np.zeros_like(sigma)
    inv_symbol.flat[1:] = 1.0 / sigma.flat[1:]
    green = np.fft.irfft2(inv_symbol, s=(size, size))  # zero-mean periodic Green's function

    def green_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        ya, xa = np.divmod(a, n)
        yb, xb = np.divmod(b, n)
        return green[(ya[:, None] - yb[None, :]) % size, (xa[:, None] - xb[None, :]) % size]

    n_band = band_flat.size
    system = np.zeros((n_band + 1, n_band + 1))
    system[:n_band, :n_band] = green_between(band_flat, band_flat)
    system[:n_band, n_band] = 1.0
    system[n_band, :n_band] = 1.0

    # The band sources depend on the pupil values of the ring R alone (B and the pupil
    # pixels within stencil reach of it). For a pixel j outside R, every stencil
    # neighbour of j is interior, so column j of G_BI Lop_I is (Lop G)(b - j) = -1/P^2
    # (G is the zero-mean Green's function) and column j of the right-hand side below is
    # [1/P^2 ... ; 0], solved by [0 ... ; 1/P^2]: no source, a constant 1/P^2 on the
    # mean. So W keeps R's columns (N^2 instead of N^3 per frame, and the build no longer
    # needs the dense |I| x |S| stencil matrix), less that 1/P^2, which returns as the
    # pupil sum / P^2 in edge_sources.
    ring = band.copy()
    padded[reach:-reach, reach:-reach] = band
    for dy, dx, _ in stencil:
        ring |= padded[reach + dy : reach + dy + n, reach + dx : reach + dx + n]
    ring &= pupil
    ring_flat = np.flatnonzero(ring)
    # Right-hand side as a linear map of phi_R: [phi_B - G_BI Lop_I phi ; -1^T Lop_I phi],
    # where only the interior rows reaching R (I_R) are needed.
    position = np.full(n * n, -1)
    position[ring_flat] = np.arange(ring_flat.size)
    ys, xs = np.divmod(interior_flat, n)
    neighbours = np.stack([position[(ys + dy) * n + (xs + dx)] for dy, dx, _ in stencil])
    reaching = (neighbours >= 0).any(axis=0)
    rows_flat = interior_flat[reaching]
    lop = np.zeros((rows_flat.size, ring_flat.size))
    rows = np.arange(rows_flat.size)
    for (_, _, w), cols in zip(stencil, neighbours[:, reaching], strict=True):
        hit = cols >= 0
        lop[rows[hit], cols[hit]] += w
    rhs = np.zeros((n_band + 1, ring_flat.size))
    rhs[np.arange(n_band), position[band_flat]] = 1.0
    rhs[:n_band] -= green_between(band_flat, rows_flat) @ lop
    rhs[n_band] = -lop.sum(axis=0)
    weights = np.linalg.solve(system, rhs)
    weights[n_band] -= 1.0 / size**2
    return EdgeTransform(
        n=n,
        size=size,
        method=method,
        pupil=pupil,
        pixel_scale_m=pixel,
        _pupil_flat=pupil_flat,
        _band=band_flat,
        _ring=ring_flat,
        dtype=dtype,
        _weights=np.ascontiguousarray(weights, dtype=dtype),
        _weights_t=np.ascontiguousarray(weights.T, dtype=dtype),
        _inv_symbol=inv_symbol.astype(dtype),
        _stencil=tuple(stencil),
        _interior_mask=interior.astype(dtype),
        _reach=reach,
    )


def extend(phase: np.ndarray, transform: EdgeTransform) -> np.ndarray:
    """The extended ``P x P`` screens themselves (for plots and checks).

    Parameters
    ----------
    phase : ndarray, shape (T, n, n) or (n, n)
        Screens in nm.
    transform : EdgeTransform
        From :func:`edge_transform`.

    Returns
    -------
    ndarray, float64, shape (T, P, P) or (P, P)
        Equal to ``phase`` on the pupil (at ``[0:n, 0:n]``) and smooth elsewhere.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> pupil = lf.circular_mask(16, 2.0, grid_diameter_m=2.0)
    >>> tr = lf.transforms.edge_transform(pupil, diameter=2.0)
    >>> phase = np.random.default_rng(0).normal(size=(16, 16))
    >>> u = lf.transforms.extend(phase, tr)
    >>> u.shape, bool(np.allclose(u[:16, :16][pupil], phase[pupil]))
    ((32, 32), True)
    """
    coeffs = transform.forward(phase)
    return scipy.fft.irfft2(coeffs, s=(transform.size, transform.size))
