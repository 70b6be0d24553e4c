"""How far the turbulence moved between two frames, by normalised cross-correlation."""

from __future__ import annotations

import math

import numpy as np

from ..core.validation import check_int

__all__ = ["frame_shift"]


def frame_shift(a: np.ndarray, b: np.ndarray, *, max_shift: int) -> tuple[float, float]:
    """Sub-pixel shift ``(sy, sx)`` of frame ``b`` against frame ``a``.

    The integer shift maximising the normalised correlation of ``b[y, x]`` with
    ``a[y - sy, x - sx]`` over their overlap, refined by a parabola through the maximum and
    its two neighbours along each axis. Divided by the frames' time apart and multiplied
    by the pixel scale, it is the velocity of frozen-flow turbulence (the convention's
    wind sign: turbulence moves towards ``+v``).

    Parameters
    ----------
    a, b : numpy.ndarray
        Two square frames ``[y, x]`` of the same shape.
    max_shift : int
        Largest shift searched along each axis, in pixels (below half the side).

    Returns
    -------
    tuple of float
        ``(sy, sx)`` in pixels.

    Raises
    ------
    ValueError
        If the frames are not square and alike, or ``max_shift`` does not fit in them.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> a = rng.standard_normal((32, 32))
    >>> b = np.roll(a, (2, -1), axis=(0, 1))
    >>> [round(s) for s in frame_shift(a, b, max_shift=4)]
    [2, -1]
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.ndim != 2 or a.shape[0] != a.shape[1] or a.shape != b.shape:
        raise ValueError(
            f"a and b must be square frames of one shape, got {a.shape} and {b.shape}"
        )
    n = a.shape[0]
    max_shift = check_int(max_shift, "max_shift", minimum=1)
    if 2 * max_shift >= n:
        raise ValueError(f"max_shift must be below half the frame side {n}, got {max_shift}")
    size = 2 * max_shift + 1
    corr = np.empty((size, size))
    for sy in range(-max_shift, max_shift + 1):
        for sx in range(-max_shift, max_shift + 1):
            pa = a[max(0, -sy) : n - max(0, sy), max(0, -sx) : n - max(0, sx)]
            pb = b[max(0, sy) : n - max(0, -sy), max(0, sx) : n - max(0, -sx)]
            pa, pb = pa - pa.mean(), pb - pb.mean()
            corr[sy + max_shift, sx + max_shift] = np.sum(pa * pb) / math.sqrt(
                np.sum(pa**2) * np.sum(pb**2)
            )
    peak_y, peak_x = np.unravel_index(int(np.argmax(corr)), corr.shape)
    # Keep the parabola's three points inside the searched window.
    iy, ix = int(np.clip(peak_y, 1, size - 2)), int(np.clip(peak_x, 1, size - 2))

    def vertex(lo: float, mid: float, hi: float) -> float:
        return 0.5 * (lo - hi) / (lo - 2 * mid + hi)

    dy = vertex(corr[iy - 1, ix], corr[iy, ix], corr[iy + 1, ix])
    dx = vertex(corr[iy, ix - 1], corr[iy, ix], corr[iy, ix + 1])
    return iy - max_shift + dy, ix - max_shift + dx
