"""Per-cell filter arrays of the padded grid: padding, conjugate partners, pixel noise."""

from __future__ import annotations

import numpy as np

from ..transforms.edge import EdgeTransform
from .peaks import Peak

__all__ = []


def _noise_gain(transform: EdgeTransform) -> np.ndarray:
    """Variance on each unique coefficient of unit white noise on every pupil pixel."""
    n = transform.n
    pupil = np.flatnonzero(transform.pupil)
    cells = np.flatnonzero(transform.unique_cells())
    total = np.zeros(cells.size)
    for start in range(0, pupil.size, 256):
        chunk = pupil[start : start + 256]
        impulses = np.zeros((chunk.size, n * n), dtype=transform.dtype)
        impulses[np.arange(chunk.size), chunk] = 1.0
        coeffs = transform.forward(impulses.reshape(-1, n, n)).reshape(chunk.size, -1)
        total += np.sum(np.abs(coeffs[:, cells].astype(complex)) ** 2, axis=0)
    return total


def _padded_layers(
    peaks: tuple[tuple[Peak, ...], ...],
) -> tuple[np.ndarray, np.ndarray]:
    """Per-mode AR(1) coefficients and variances, zero-padded to ``(M, L_max)``."""
    width = max(1, max((len(p) for p in peaks), default=1))
    alpha = np.zeros((len(peaks), width), dtype=complex)
    sigma2 = np.zeros((len(peaks), width))
    for m, layers in enumerate(peaks):
        for j, peak in enumerate(layers):
            alpha[m, j] = peak.alpha
            sigma2[m, j] = peak.sigma2
    return alpha, sigma2


def _all_cells(
    transform: EdgeTransform, alpha: np.ndarray, gain: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Expand the unique modes' filters to every rfft2 cell (partners conjugated)."""
    unique = transform.unique_cells().ravel()
    position = np.full(unique.size, -1)
    position[unique] = np.arange(int(unique.sum()))
    source = position[transform.partner_cells()]
    alpha, gain = alpha[source], gain[source]
    alpha[~unique] = np.conj(alpha[~unique])
    gain[~unique] = np.conj(gain[~unique])
    return alpha, gain
