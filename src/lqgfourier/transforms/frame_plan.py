"""One frame through an :class:`~lqgfourier.transforms.EdgeTransform` and back, for ``step``.

:meth:`EdgeTransform.forward` and :meth:`~EdgeTransform.inverse` take blocks of frames and
allocate their intermediates each call. A real-time loop transforms one frame at a time,
where those allocations, casts and index gathers cost as much as the FFTs: a
:class:`FramePlan` owns its buffers, sums the pupil with a dot product, gathers the edge
ring with ``numpy.take`` into a buffer, and fuses the pupil mask with the cast of the
output. Its results equal the block methods' up to the order of floating-point sums.
"""

from __future__ import annotations

import numpy as np
import scipy.fft

from .edge import EdgeTransform, add_stencil

__all__ = ["FramePlan"]


class FramePlan:
    """Reusable buffers for transforming single frames with one :class:`EdgeTransform`.

    Parameters
    ----------
    transform : EdgeTransform
        The transform; its float type is the plan's.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> pupil = np.ones((8, 8), dtype=bool)
    >>> tr = lf.transforms.edge_transform(pupil, diameter=0.8)
    >>> frame = np.random.default_rng(0).standard_normal((8, 8))
    >>> plan = lf.transforms.FramePlan(tr)
    >>> bool(np.allclose(plan.forward(frame), tr.forward(frame, scaled=False)))
    True
    """

    def __init__(self, transform: EdgeTransform) -> None:
        tr = self.transform = transform
        n, dtype = tr.n, tr.dtype
        self._flat = np.empty(n * n, dtype=dtype)
        self._pupil_weights = tr.pupil.reshape(-1).astype(dtype)
        self._pupil64 = tr.pupil.astype(np.float64)
        if tr.method == "masked":
            return
        self._ring = np.empty(tr._ring.size, dtype=dtype)
        self._rho = np.zeros(n * n, dtype=dtype)
        self._lo = tr._reach * n + tr._reach
        self._term = np.empty(n * n - 2 * self._lo, dtype=dtype)
        self._interior = tr._interior_mask.reshape(-1).astype(dtype)

    def forward(self, frame: np.ndarray) -> np.ndarray:
        """``transform.forward(frame, scaled=False)`` of one ``(n, n)`` frame.

        Parameters
        ----------
        frame : ndarray, shape (n, n)
            A screen in nm; pixels outside the pupil are ignored.

        Returns
        -------
        ndarray, shape (P, P // 2 + 1)
            Unscaled coefficients (times :attr:`EdgeTransform.scale`: the coefficients).
        """
        tr, flat = self.transform, self._flat
        n = tr.n
        np.copyto(flat, frame.reshape(-1), casting="same_kind")
        if tr.method == "masked":
            np.multiply(flat, self._pupil_weights, out=flat)
            return scipy.fft.rfft2(flat.reshape(n, n))
        np.take(flat, tr._ring, out=self._ring)
        sources = tr._weights @ self._ring
        sources[-1] += (flat @ self._pupil_weights) / tr.size**2
        # The stencil on the interior, as in EdgeTransform.forward: rho outside
        # [lo, n^2 - lo) is never written, so it stays zero.
        lo, rho = self._lo, self._rho
        inner = rho[lo : n * n - lo]
        inner.fill(0.0)
        add_stencil(flat, inner, self._term, tr._stencil, n=n, lo=lo)
        rho *= self._interior
        rho[tr._band] = sources[:-1]
        out = scipy.fft.rfft(rho.reshape(n, n), n=tr.size, axis=-1)
        out = scipy.fft.fft(out, n=tr.size, axis=-2, overwrite_x=True)
        out[0, 0] = sources[-1] * tr.size**2
        return out

    def inverse(self, coeffs: np.ndarray) -> np.ndarray:
        """``transform.inverse(coeffs)`` of one frame, in float64, zero outside the pupil.

        Parameters
        ----------
        coeffs : ndarray, shape (P, P // 2 + 1)
            Coefficients in the layout of :meth:`forward` (scaled).

        Returns
        -------
        ndarray, shape (n, n), float64
            A new array.
        """
        tr = self.transform
        n = tr.n
        coeffs = coeffs.astype(tr.complex_dtype, copy=False)
        if tr.method == "masked":
            phase = scipy.fft.irfft2(coeffs, s=(n, n))
        else:
            rows = scipy.fft.ifft(coeffs, axis=-2, overwrite_x=False)[:n]
            phase = scipy.fft.irfft(rows, n=tr.size, axis=-1)[:, :n]
        return np.multiply(phase, self._pupil64)
