"""One filter per kind of pixel for the local EOF (``lf.EOF(local_shared=True)``).

In stationary turbulence two pixels whose neighbourhoods have the same shape (the same
neighbours present, the same cut by the pupil's edge) see the same statistics, so their
per-pixel regressions estimate the same filter, each from its own samples alone. Summing
their normal equations fits that filter on all their samples at once: every interior pixel
of a 48 x 48 square shares one system, each edge row its own. Many times the samples for
the same unknowns, which matters where the per-pixel fits are short of independent samples
(WFS noise, slow decorrelation), and one system per kind instead of one per pixel, which
lets the patch and the history grow. The sums (not means) keep each pixel's share of the
hold-out criterion.
"""

from __future__ import annotations

import numpy as np

__all__ = ["PixelGroups", "pixel_groups"]


class PixelGroups:
    """Pixels labelled by the shape of their neighbourhood, and how to sum over each kind.

    Parameters
    ----------
    labels : ndarray of int, shape (p,)
        The kind of each pixel, ``0 .. n_groups - 1``.

    Attributes
    ----------
    labels : ndarray of int, shape (p,)
    n_groups : int
    first : ndarray of int, shape (n_groups,)
        One pixel of each kind (its lowest index).
    sizes : ndarray of int, shape (n_groups,)
        Pixels of each kind.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof.pooling import PixelGroups
    >>> groups = PixelGroups(np.array([1, 0, 1, 1]))
    >>> groups.sum(np.array([1.0, 2.0, 3.0, 4.0])).tolist(), groups.sizes.tolist()
    ([2.0, 8.0], [1, 3])
    """

    def __init__(self, labels: np.ndarray) -> None:
        labels = np.asarray(labels)
        if labels.ndim != 1 or not np.issubdtype(labels.dtype, np.integer) or labels.min() < 0:
            raise ValueError("labels must be one non-negative integer per pixel")
        self.labels = labels
        self.n_groups = int(labels.max()) + 1
        self._order = np.argsort(labels, kind="stable")
        self.sizes = np.bincount(labels, minlength=self.n_groups)
        if np.any(self.sizes == 0):
            raise ValueError("labels must use every value 0 .. max(labels)")
        self._starts = np.concatenate([[0], np.cumsum(self.sizes)[:-1]])
        self.first = self._order[self._starts]

    def sum(self, per_pixel: np.ndarray) -> np.ndarray:
        """Sums over the pixels of each kind, along the first axis.

        Parameters
        ----------
        per_pixel : ndarray, shape (p, ...)

        Returns
        -------
        ndarray, shape (n_groups, ...)
        """
        return np.add.reduceat(per_pixel[self._order], self._starts, axis=0)


def pixel_groups(neighbors: np.ndarray) -> PixelGroups:
    """The pixels grouped by which of their neighbours exist (``neighbors >= 0``).

    Parameters
    ----------
    neighbors : ndarray of int, shape (p, a)
        Feature index of each pixel's neighbours, -1 outside the pupil
        (:func:`lqgfourier.eof.neighbor_indices`).

    Returns
    -------
    PixelGroups

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.eof import neighbor_indices, pixel_groups
    >>> groups = pixel_groups(neighbor_indices(np.ones((6, 6), bool), 1))
    >>> groups.n_groups, int(groups.sizes.max())  # 3 x 3 kinds; 16 interior pixels
    (9, 16)
    """
    present = np.asarray(neighbors) >= 0
    _, labels = np.unique(present, axis=0, return_inverse=True)
    return PixelGroups(labels.reshape(-1))
