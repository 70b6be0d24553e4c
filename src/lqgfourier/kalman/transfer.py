"""One mode's steady-state predictor as a python-control transfer function or state space."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..core.realform import real_form
from ..core.validation import check_int

if TYPE_CHECKING:
    import control
from ..core.realform import real_transfer_function

__all__ = ["filter_polynomials", "mode_state_space", "mode_transfer_function"]


def filter_polynomials(
    alpha: np.ndarray, gain: np.ndarray, *, lag: int
) -> tuple[np.ndarray, np.ndarray]:
    r"""Numerator and denominator of one mode's steady-state predictor ``H(z) = N / D``.

    ``x(t|t) = F x(t-1|t-1) + K y(t)`` with ``F = (I - K C) A`` and the prediction
    ``G x(t|t)``, ``G = C A^lag``, give ``H(z) = z G (zI - F)^{-1} K``. With the
    determinant identity ``det(zI - F + K G) = det(zI - F) (1 + G (zI - F)^{-1} K)``,

    .. math:: D(z) = \det(zI - F), \qquad N(z) = z\,[\det(zI - F + K G) - D(z)],

    both from eigenvalues (no eigenvectors, so defective ``F`` are fine).

    Parameters
    ----------
    alpha : ndarray, complex, shape (L,)
        The mode's AR(1) coefficients.
    gain : ndarray, complex, shape (L,)
        Its measurement-update gains ``K``.
    lag : int
        Prediction horizon in frames.

    Returns
    -------
    num, den : ndarray, complex, shape (L + 1,)
        Coefficients in descending powers of ``z`` (``den[0] == 1``).

    Examples
    --------
    One AR(1) term measured without noise (``K = 1``): ``H = a^lag``.

    >>> import numpy as np
    >>> from lqgfourier.kalman import filter_polynomials
    >>> num, den = filter_polynomials(np.array([0.9]), np.array([1.0]), lag=2)
    >>> num.real.round(12).tolist(), den.real.round(12).tolist()
    ([0.81, 0.0], [1.0, 0.0])
    """
    alpha = np.asarray(alpha, dtype=complex).ravel()
    gain = np.asarray(gain, dtype=complex).ravel()
    width = alpha.size
    f = (np.eye(width) - gain[:, None] @ np.ones((1, width))) * alpha[None, :]
    g = (alpha**lag)[None, :]
    den = np.poly(f) if width else np.ones(1)
    closed = np.poly(f - gain[:, None] @ g) if width else np.ones(1)
    num = np.concatenate([(closed - den)[1:], [0.0]])
    return num.astype(complex), den.astype(complex)


def mode_transfer_function(
    alpha: np.ndarray, gain: np.ndarray, *, lag: int, dt: float, real_input: bool = False
) -> control.TransferFunction:
    """One mode's steady-state predictor as a discrete :class:`control.TransferFunction`.

    python-control keeps only real coefficients. A filter with real coefficients is
    returned as SISO ``N / D``; a complex one as its 2x2 real form
    ``[[Re H, -Im H], [Im H, Re H]]`` on ``(Re c, Im c)``, whose entries share the real
    denominator ``D conj(D)`` (``Re H = (N conj(D) + conj(N) D) / (2 D conj(D))``). With
    ``real_input`` (a real signal, the prediction taken as the real part) the SISO
    ``Re H`` is returned.

    Accuracy: the polynomial form of ``D conj(D)`` doubles the poles, and poles close to
    ``z = 1`` (the DC term's ``a0 = 0.999``) make its value near 0 Hz sensitive to
    rounding of the coefficients: measured relative errors of ~1e-6 at 0 Hz (1e-11 at
    25 Hz, 1e-15 at 300 Hz) against the exact filter for a mode with poles at 0.999.

    Parameters
    ----------
    alpha, gain : ndarray, complex, shape (L,)
        See :func:`filter_polynomials`.
    lag : int
        Prediction horizon in frames.
    dt : float
        Frame time in seconds.
    real_input : bool, optional
        Return ``Re H`` as SISO (for real data).

    Returns
    -------
    control.TransferFunction
    """
    import control

    num, den = filter_polynomials(alpha, gain, lag=lag)
    if _real_polynomials(num, den):
        return control.tf(num.real, den.real, dt)
    if real_input:
        # (N conj(D) + conj(N) D) / 2 = Re(N conj(D)), over D conj(D).
        both = np.convolve(den, np.conj(den)).real
        return control.tf(np.convolve(num, np.conj(den)).real, both, dt)
    return real_transfer_function(num, den, dt)


def mode_state_space(
    alpha: np.ndarray, gain: np.ndarray, *, lag: int, dt: float, real_input: bool = False
) -> control.StateSpace:
    r"""One mode's steady-state predictor as an exact discrete :class:`control.StateSpace`.

    The filter ``x(t|t) = F x(t-1|t-1) + K y(t)``, ``F = (I - K C) A`` (``A = diag(alpha)``,
    ``C = (1, ..., 1)``), with the prediction ``G x(t|t)``, ``G = C A^lag``, is realised
    with the state ``s(t) = x(t-1|t-1)``:

    .. math:: s(t+1) = F s(t) + K y(t), \qquad \hat\phi(t + \text{lag}) = G F s(t) + G K y(t),

    so ``H(z) = G F (zI - F)^{-1} K + G K = z G (zI - F)^{-1} K``, the same filter as
    :func:`filter_polynomials` without forming polynomial coefficients (which lose
    precision when several poles cluster near the unit circle: the state matrix locates
    them to machine precision).

    python-control keeps only real matrices. A filter with real ``alpha`` and ``gain``
    is returned as a SISO system on ``L`` states; a complex one in the real form
    (:func:`lqgfourier.core.real_form`) on ``2 L`` states, inputs and outputs the
    interleaved ``(Re, Im)`` of the measurement and of the prediction, i.e. the 2x2 block
    ``[[Re H, -Im H], [Im H, Re H]]``. With ``real_input`` (a real signal, the prediction
    taken as the real part) only the first input column and the first output row are
    kept: the SISO filter ``Re H`` (impulse response ``Re h``). The same SISO cut is
    returned when ``H`` has real coefficients although its terms are complex (conjugate
    pairs, e.g. the self-conjugate Fourier mode ``(0, 0)``), since ``Re H = H`` there;
    :func:`mode_transfer_function` makes the same choice between SISO and 2x2.

    Parameters
    ----------
    alpha : ndarray, complex, shape (L,)
        The mode's AR(1) coefficients.
    gain : ndarray, complex, shape (L,)
        Its measurement-update gains ``K``.
    lag : int
        Prediction horizon in frames.
    dt : float
        Frame time in seconds.
    real_input : bool, optional
        Return ``Re H`` as SISO (for real data).

    Returns
    -------
    control.StateSpace
        Discrete with ``dt``; 1 x 1 (real filter or ``real_input``) or 2 x 2 (real form).

    Examples
    --------
    One AR(1) term measured without noise (``K = 1``): ``H = a^lag``.

    >>> import numpy as np
    >>> from lqgfourier.kalman import mode_state_space
    >>> a = 0.9 * np.exp(0.5j * np.pi / 2)  # a^2 = 0.81 i
    >>> sys = mode_state_space(np.array([a]), np.array([1.0]), lag=2, dt=1e-3)
    >>> (sys.ninputs, sys.noutputs, sys.nstates)
    (2, 2, 2)
    >>> np.asarray(sys(np.exp(0.3j))).real.round(12).tolist()  # [[Re, -Im], [Im, Re]]
    [[0.0, -0.81], [0.81, 0.0]]
    """
    import control

    lag = check_int(lag, "lag", minimum=1)
    alpha = np.asarray(alpha, dtype=complex).ravel()
    gain = np.asarray(gain, dtype=complex).ravel()
    if gain.shape != alpha.shape:
        raise ValueError(
            f"alpha and gain must have one shape (L,), got {alpha.shape} and {gain.shape}"
        )
    width = alpha.size
    f = (np.eye(width) - gain[:, None] @ np.ones((1, width))) * alpha[None, :]
    g = (alpha**lag)[None, :]
    b = gain[:, None]
    c = g @ f
    d = g @ b
    if not (np.any(alpha.imag) or np.any(gain.imag)):
        return control.ss(f.real, b.real, c.real, d.real, dt)
    rf, rb, rc, rd = real_form(f), real_form(b), real_form(c), real_form(d)
    if real_input or _real_polynomials(*filter_polynomials(alpha, gain, lag=lag)):
        # A real input drives the first column; the first output row is Re H, which is H
        # itself when H has real coefficients (the self-conjugate modes such as (0, 0),
        # whose complex AR(1) terms come in conjugate pairs).
        return control.ss(rf, rb[:, :1], rc[:1], rd[:1, :1], dt)
    return control.ss(rf, rb, rc, rd, dt)


def _real_polynomials(num: np.ndarray, den: np.ndarray) -> bool:
    """Whether ``H = N / D`` has real coefficients, to 1e-14 relative: the one test by
    which :func:`mode_transfer_function` and :func:`mode_state_space` choose between
    their SISO and 2x2 forms."""
    scale = max(float(np.abs(num).max()), float(np.abs(den).max()), 1e-300)
    return bool(
        np.abs(num.imag).max() <= 1e-14 * scale and np.abs(den.imag).max() <= 1e-14 * scale
    )
