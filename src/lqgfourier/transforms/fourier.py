"""Spatial Fourier modes of phase screens, with numpy's ``fft2`` sign (see the conventions
page, docs/conventions.rst).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from ..core.data import Modes, Screens
from ..core.validation import check_int, check_positive

__all__ = [
    "conjugate_mode",
    "decompose",
    "fft_position",
    "fourier_modes",
    "hermitian_half",
    "mode_grid",
    "mode_index",
    "reconstruct",
    "wind_frequency_hz",
]


def mode_index(n: int) -> np.ndarray:
    """Integer mode indices in numpy's FFT order, ``[0, 1, ..., N/2 - 1, -N/2, ..., -1]``.

    Parameters
    ----------
    n : int
        Side of the grid in pixels.

    Returns
    -------
    index : ndarray of int, shape (n,)

    Raises
    ------
    ValueError
        If ``n < 1``.

    Examples
    --------
    >>> import lqgfourier as lf
    >>> lf.transforms.mode_index(4).tolist()
    [0, 1, -2, -1]
    """
    n = check_int(n, "n", minimum=1)
    return np.rint(np.fft.fftfreq(n, d=1.0 / n)).astype(int)


def mode_grid(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Mode indices ``(k, l)`` of every FFT cell, each of shape ``(n, n)``.

    Parameters
    ----------
    n : int
        Side of the grid in pixels.

    Returns
    -------
    k, l : ndarray of int, shape (n, n)
        ``k[row, col]`` is the x frequency and ``l[row, col]`` the y frequency of
        ``coeffs[..., row, col]``, in cycles across the grid.

    Examples
    --------
    >>> import lqgfourier as lf
    >>> k, l = lf.transforms.mode_grid(4)
    >>> int(k[0, 3]), int(l[3, 0])
    (-1, -1)
    """
    index = mode_index(n)
    k, l = np.meshgrid(index, index, indexing="xy")
    return k, l


def fft_position(k: int, l: int, n: int) -> tuple[int, int]:
    """Array position ``(row, col) = (l % n, k % n)`` of mode ``(k, l)``.

    Parameters
    ----------
    k, l : int
        Mode indices in ``[-n/2, n/2)`` (x and y frequency).
    n : int
        Side of the grid in pixels.

    Returns
    -------
    row, col : int

    Raises
    ------
    ValueError
        If ``k`` or ``l`` lies outside ``[-n/2, n/2)``.

    Examples
    --------
    >>> import lqgfourier as lf
    >>> lf.transforms.fft_position(3, -5, 48)
    (43, 3)
    """
    n = check_int(n, "n", minimum=1)
    lo, hi = -(n // 2), (n + 1) // 2
    for name, value in (("k", k), ("l", l)):
        check_int(value, name)
        if not lo <= value < hi:
            raise ValueError(f"mode index {name}={value} must lie in [{lo}, {hi}) for n={n}")
    return int(l) % n, int(k) % n


def conjugate_mode(k: int, l: int, n: int) -> tuple[int, int]:
    """The mode ``(-k, -l)`` wrapped into ``[-n/2, n/2)``; its coefficient is ``conj(c[k, l])``.

    Parameters
    ----------
    k, l : int
        Mode indices in ``[-n/2, n/2)``.
    n : int
        Side of the grid in pixels.

    Returns
    -------
    k, l : int
        The conjugate partner.

    Raises
    ------
    ValueError
        If ``k`` or ``l`` lies outside ``[-n/2, n/2)``.

    Examples
    --------
    >>> import lqgfourier as lf
    >>> lf.transforms.conjugate_mode(3, -8, 16)  # -(-8) = 8 wraps to -8
    (-3, -8)
    """
    fft_position(k, l, n)
    index = mode_index(n)
    return int(index[-k % n]), int(index[-l % n])


def hermitian_half(n: int) -> np.ndarray:
    """Mask of one mode from each conjugate pair ``(k, l)``, ``(-k, -l)``, in FFT layout.

    Self-conjugate modes (``k`` and ``l`` each 0 or ``-n/2``) are included once, so the
    mask has ``n**2 // 2 + 2`` cells for even ``n`` (``(n**2 + 1) // 2`` for odd ``n``).

    Parameters
    ----------
    n : int
        Side of the grid in pixels.

    Returns
    -------
    mask : ndarray of bool, shape (n, n)

    Examples
    --------
    >>> import lqgfourier as lf
    >>> int(lf.transforms.hermitian_half(48).sum())
    1154
    """
    n = check_int(n, "n", minimum=1)
    flat = np.arange(n * n).reshape(n, n)
    rows, cols = np.indices((n, n))
    partner = flat[(-rows) % n, (-cols) % n]
    return flat <= partner


def decompose(
    phase: np.ndarray, pupil: np.ndarray | None = None, *, dtype: type = np.complex128
) -> np.ndarray:
    """Fourier coefficients of (masked) screens.

    Parameters
    ----------
    phase : ndarray, shape (..., n, n)
        Screens ``phase[..., y, x]`` in nm.
    pupil : ndarray of bool, shape (n, n), optional
        Pixels outside the pupil are set to zero before the transform.
    dtype : numpy dtype, optional
        Complex output type; ``complex128`` by default (``complex64`` halves memory).

    Returns
    -------
    coeffs : ndarray, shape (..., n, n), complex
        ``coeffs[..., l % n, k % n] = sum phi exp(-2 pi i (k x + l y) / n)`` in nm.

    Raises
    ------
    ValueError
        If the frames are not square or ``pupil`` has another shape.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> n = 8
    >>> y, x = np.indices((n, n))
    >>> c = lf.transforms.decompose(np.cos(2 * np.pi * (2 * x + 1 * y) / n))
    >>> row, col = lf.transforms.fft_position(2, 1, n)
    >>> round(float(abs(c[row, col])), 6)  # half of n**2 in each of (2, 1) and (-2, -1)
    32.0
    """
    phase = np.asarray(phase)
    if phase.ndim < 2 or phase.shape[-1] != phase.shape[-2]:
        raise ValueError(f"phase must end in a square (n, n) frame, got shape {phase.shape}")
    if pupil is not None:
        pupil = np.asarray(pupil, dtype=bool)
        if pupil.shape != phase.shape[-2:]:
            raise ValueError(f"pupil must have shape {phase.shape[-2:]}, got {pupil.shape}")
        phase = phase * pupil
    real = np.float32 if np.dtype(dtype) == np.complex64 else np.float64
    return np.fft.fft2(phase.astype(real, copy=False)).astype(dtype, copy=False)


def reconstruct(coeffs: np.ndarray, pupil: np.ndarray | None = None) -> np.ndarray:
    """Screens from Fourier coefficients: the real part of the inverse FFT, masked.

    Inverse of :func:`decompose`: ``reconstruct(decompose(phi, pupil), pupil)`` equals
    ``phi * pupil`` to rounding error.

    Parameters
    ----------
    coeffs : ndarray, shape (..., n, n), complex
        Coefficients in FFT layout (see :func:`decompose`).
    pupil : ndarray of bool, shape (n, n), optional
        Pixels outside it are set to zero.

    Returns
    -------
    phase : ndarray, shape (..., n, n), float
        Screens in nm.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> phi = np.random.default_rng(0).normal(size=(8, 8))
    >>> bool(np.allclose(lf.transforms.reconstruct(lf.transforms.decompose(phi)), phi))
    True
    """
    phase = np.fft.ifft2(coeffs).real
    if pupil is not None:
        phase = phase * np.asarray(pupil, dtype=bool)
    return phase


def wind_frequency_hz(
    k: int | np.ndarray, l: int | np.ndarray, vx: float, vy: float, diameter: float
) -> np.ndarray:
    """Temporal frequency in Hz at which a layer ``(vx, vy)`` m/s puts mode ``(k, l)``.

    ``nu = -(k vx + l vy) / diameter``, with the wind sign (the layer moves the turbulence
    towards +x/+y) and the numpy FFT sign of :func:`decompose` (see the conventions page,
    docs/conventions.rst).

    Parameters
    ----------
    k, l : int or ndarray of int
        Mode indices (x and y frequency), broadcast together.
    vx, vy : float
        Layer velocity in m/s.
    diameter : float
        Side of the grid in metres.

    Returns
    -------
    nu : ndarray
        Frequency in Hz, shaped like ``k`` and ``l`` broadcast.

    Raises
    ------
    ValueError
        If ``diameter <= 0``.

    Examples
    --------
    >>> import lqgfourier as lf
    >>> float(lf.transforms.wind_frequency_hz(-19, -15, 2.0, 13.5, 8.0))
    30.0625
    """
    diameter = check_positive(diameter, "diameter")
    return -(np.asarray(k) * vx + np.asarray(l) * vy) / diameter


def fourier_modes(
    screens: Screens,
    modes: Sequence[tuple[int, int]] | Iterable[tuple[int, int]],
    *,
    masked: bool = True,
) -> Modes:
    """Time series of selected Fourier coefficients as :class:`~lqgfourier.Modes`.

    Parameters
    ----------
    screens : Screens
        Source screens.
    modes : sequence of (k, l)
        Modes to extract.
    masked : bool, optional
        Multiply by the pupil before the transform (default True).

    Returns
    -------
    Modes
        Complex ``values[t, j] = c[k_j, l_j](t)`` in nm, named ``"(k, l)"``.

    Raises
    ------
    ValueError
        If ``modes`` is empty or holds a mode outside the grid.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> s = lf.Screens(np.zeros((10, 8, 8)), dt=1e-3, diameter=8.0)
    >>> lf.transforms.fourier_modes(s, [(1, 0), (0, -2)]).names
    ('(1, 0)', '(0, -2)')
    """
    modes = [(int(k), int(l)) for k, l in modes]
    if not modes:
        raise ValueError("modes is empty; pass at least one (k, l) pair")
    positions = [fft_position(k, l, screens.n) for k, l in modes]
    rows = np.array([p[0] for p in positions])
    cols = np.array([p[1] for p in positions])
    values = np.empty((screens.n_frames, len(modes)), dtype=np.complex128)
    chunk = 2048  # bounds the (chunk, n, n) complex temporary on long memmaps
    pupil = screens.pupil if masked else None
    for start in range(0, screens.n_frames, chunk):
        coeffs = decompose(screens.phase[start : start + chunk], pupil)
        values[start : start + chunk] = coeffs[:, rows, cols]
    return Modes(values, dt=screens.dt, names=tuple(f"({k}, {l})" for k, l in modes))
