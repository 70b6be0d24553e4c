"""EOF geometry: each pixel's neighbourhood inside the pupil, and its depth in it."""

from __future__ import annotations

import numpy as np

from ..core.validation import check_int

__all__ = ["EDGE_RINGS", "edge_rings", "neighbor_indices", "square_tiles"]


EDGE_RINGS = 9


"""Rings of :func:`edge_rings` by default: depths (0, 1], (1, 2], ..., (7, 8] pixels and
the rest of the pupil."""


def neighbor_indices(mask: np.ndarray, radius: int) -> np.ndarray:
    """Neighbours of every mask pixel within ``radius`` pixels along each axis.

    Parameters
    ----------
    mask : ndarray of bool, shape (n, n)
        The pupil; features are its set pixels in C order.
    radius : int
        Half-width of the square neighbourhood, pixels: ``(2 radius + 1)**2`` offsets.

    Returns
    -------
    ndarray of int, shape (n_pixels, (2 radius + 1)**2)
        ``out[q, m]`` is the feature index of the pixel at offset ``m`` (row-major over
        ``dy, dx`` in ``[-radius, radius]``) from pixel ``q``, or -1 outside the mask.
        The centre offset ``m = a // 2`` is the pixel itself.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import neighbor_indices
    >>> neighbor_indices(np.ones((2, 2), bool), 1).tolist()[0]
    [-1, -1, -1, -1, 0, 1, -1, 2, 3]
    """
    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 2:
        raise ValueError(f"mask must be 2-D (n, n), got shape {mask.shape}")
    radius = check_int(radius, "local_radius", minimum=0)
    index = np.full(mask.shape, -1, dtype=np.int64)
    index[mask] = np.arange(int(mask.sum()))
    padded = np.pad(index, radius, constant_values=-1)
    rows, cols = np.nonzero(mask)
    offsets = np.arange(-radius, radius + 1)
    dy, dx = np.meshgrid(offsets, offsets, indexing="ij")
    return padded[rows[:, None] + radius + dy.ravel(), cols[:, None] + radius + dx.ravel()]


def square_tiles(mask: np.ndarray, radius: int) -> np.ndarray:
    """Group the mask pixels into square tiles for :func:`local_normal_equations`.

    The tile side (4, 8, 16, 32 pixels, or one tile for everything) minimises the
    multiply-adds of the per-tile products, ``sum over tiles of (t + 2r)^4``, plus a
    per-tile overhead equivalent to a 128 x 128 product.

    Parameters
    ----------
    mask : ndarray of bool, shape (n, n)
        The pupil.
    radius : int
        The local EOF's radius, pixels.

    Returns
    -------
    ndarray of int, shape (n_pixels,)
        Tile label of every mask pixel (C order), consecutive from 0.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import square_tiles
    >>> int(square_tiles(np.ones((48, 48), bool), 2).max()) + 1  # 8x8 tiles
    36
    """
    mask = np.asarray(mask, dtype=bool)
    radius = check_int(radius, "local_radius", minimum=0)
    rows, cols = np.nonzero(mask)
    overhead = 128**2
    best: tuple[float, np.ndarray] | None = None
    for side in (4, 8, 16, 32, max(mask.shape)):
        n_x = -(-mask.shape[1] // side)
        labels = (rows // side) * n_x + cols // side
        _, labels = np.unique(labels, return_inverse=True)
        reach = (min(side, mask.shape[0]) + 2 * radius) * (min(side, mask.shape[1]) + 2 * radius)
        cost = (labels.max() + 1) * (min(reach, rows.size) ** 2 + overhead)
        if best is None or cost < best[0]:
            best = (cost, labels)
    assert best is not None
    return best[1]


def edge_rings(mask: np.ndarray, n_rings: int = EDGE_RINGS) -> np.ndarray:
    """The ring of every mask pixel by its distance to the pupil's edge.

    Ring ``i`` (0-based) holds the pixels whose Euclidean distance to the nearest pixel
    outside the mask (the grid's surround counts as outside) lies in ``(i, i + 1]``
    pixels; the last ring, ``n_rings - 1``, holds every deeper pixel too. Turbulence
    that enters the pupil is unseen near the edge, so those targets want a stronger
    regularisation than the interior (``lf.EOF(alpha_groups="edge")``).

    Parameters
    ----------
    mask : ndarray of bool, shape (n, n)
        The pupil; features are its set pixels in C order.
    n_rings : int, optional
        Number of rings, at least 1 (default :data:`EDGE_RINGS`).

    Returns
    -------
    ndarray of int, shape (n_pixels,)
        Ring of every mask pixel, in ``0 .. n_rings - 1``; empty rings are left out of
        the numbering (the labels are consecutive).

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import edge_rings
    >>> edge_rings(np.ones((5, 5), bool), 3).reshape(5, 5)[2].tolist()
    [0, 1, 2, 1, 0]
    """
    from scipy.ndimage import distance_transform_edt

    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 2:
        raise ValueError(f"mask must be 2-D (n, n), got shape {mask.shape}")
    n_rings = check_int(n_rings, "n_rings", minimum=1)
    depth = distance_transform_edt(np.pad(mask, 1))[1:-1, 1:-1][mask]
    rings = np.minimum(np.ceil(depth).astype(np.int64), n_rings) - 1
    return np.unique(rings, return_inverse=True)[1].astype(np.int64)
