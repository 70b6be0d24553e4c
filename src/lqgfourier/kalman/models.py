"""State-space models of AR(1) layers: the full model of the study and the reduced one.

Every Fourier mode's coefficient is modelled as a sum of independent complex AR(1) terms,
one per wind layer plus a quasi-static DC term [Poyneer2007]_; the two formulations and
their equivalence at lag 2 are on the theory page, docs/theory.rst.

References
----------
.. [Poyneer2007] L. A. Poyneer, B. A. Macintosh, J.-P. Veran, "Fourier transform wavefront
   control with adaptive prediction of the atmosphere", JOSA A 24, 2645 (2007).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..core.realform import real_form
from ..core.validation import check_int, check_positive

if TYPE_CHECKING:
    import control

__all__ = ["LayerModel", "StateSpaceModel", "layer_model", "reduced_model", "study_model"]


@dataclass(frozen=True, eq=False)
class LayerModel:
    """The AR(1) terms of one mode: what a PSD fit gives, before any formulation.

    Attributes
    ----------
    alpha : ndarray, complex, shape (L,)
        AR(1) coefficients, ``|alpha| < 1``; ``arg(alpha) = 2 pi nu dt``.
    sigma2 : ndarray, float, shape (L,)
        Driving-noise variances ``E|w|^2`` (nm^2 for Fourier coefficients in nm).
    noise_var : float
        Measurement-noise variance ``r = E|v|^2``, same unit as ``sigma2``.
    dt : float
        Frame time in seconds.
    """

    alpha: np.ndarray
    sigma2: np.ndarray
    noise_var: float
    dt: float

    @property
    def n_layers(self) -> int:
        """Number of AR(1) terms ``L``."""
        return int(self.alpha.size)

    @property
    def freqs_hz(self) -> np.ndarray:
        """Peak frequencies ``arg(alpha) / (2 pi dt)`` in Hz, shape (L,)."""
        return np.angle(self.alpha) / (2 * np.pi * self.dt)

    def psd(self, freqs_hz: np.ndarray) -> np.ndarray:
        """Model density per Hz, ``dt (sum_j s2_j / |1 - alpha_j e^{-i w}|^2 + r)``.

        Parameters
        ----------
        freqs_hz : array_like
            Frequencies in Hz; ``w = 2 pi f dt``.

        Returns
        -------
        ndarray
            Shaped like ``freqs_hz``, in the unit of :class:`lqgfourier.pfc.ModePSD`: it
            integrates over ``[-1/(2 dt), 1/(2 dt))`` Hz to the variance of the measured
            coefficient.

        Examples
        --------
        >>> from lqgfourier.kalman import layer_model
        >>> m = layer_model([0.5], [1.0], dt=1e-3)
        >>> float(m.psd(0.0))  # dt * 1 / (1 - 0.5)**2
        0.004
        """
        w = 2 * np.pi * np.asarray(freqs_hz, dtype=float) * self.dt
        z = np.exp(-1j * w)[..., None]
        per_cycle = np.sum(self.sigma2 / np.abs(1 - self.alpha * z) ** 2, axis=-1)
        return self.dt * (per_cycle + self.noise_var)

    def conjugate(self) -> LayerModel:
        """Model of the conjugate coefficient ``conj(c)`` (mode ``(-k, -l)``)."""
        return LayerModel(np.conj(self.alpha), self.sigma2, self.noise_var, self.dt)


def layer_model(
    alpha: Sequence[complex] | np.ndarray,
    sigma2: Sequence[float] | np.ndarray,
    *,
    noise_var: float = 0.0,
    dt: float,
) -> LayerModel:
    """Validate and bundle the AR(1) terms of one mode.

    Parameters
    ----------
    alpha : sequence of complex, length L >= 1
        AR(1) coefficients, each ``|alpha| < 1``.
    sigma2 : sequence of float, length L
        Driving-noise variances, ``>= 0`` and not all zero.
    noise_var : float, optional
        Measurement-noise variance (default 0, the study's simulation setting).
    dt : float
        Frame time in seconds.

    Returns
    -------
    LayerModel

    Raises
    ------
    ValueError
        For no term, a term with ``|alpha| >= 1``, ``sigma2`` of another length, negative
        or all zero, or a negative ``noise_var``.

    Examples
    --------
    >>> from lqgfourier.kalman import layer_model
    >>> m = layer_model([0.999, 0.99j], [1.0, 2.0], dt=5e-4)
    >>> m.n_layers, m.freqs_hz.round(3).tolist()
    (2, [0.0, 500.0])
    """
    a = np.atleast_1d(np.asarray(alpha, dtype=complex)).ravel()
    s = np.atleast_1d(np.asarray(sigma2, dtype=float)).ravel()
    if a.size < 1:
        raise ValueError("alpha is empty; a mode needs at least one AR(1) term")
    if s.shape != a.shape:
        raise ValueError(f"sigma2 must have one entry per alpha ({a.size}), got {s.size}")
    if not (np.all(np.isfinite(a)) and np.all(np.abs(a) < 1)):
        raise ValueError(
            f"every |alpha| must be < 1 (a stable AR(1) term), got {np.abs(a).max():g}"
        )
    if not np.all(np.isfinite(s)) or np.any(s < 0) or not np.any(s > 0):
        raise ValueError("sigma2 must be finite, >= 0 and not all zero")
    noise_var = check_positive(noise_var, "noise_var", allow_zero=True)
    return LayerModel(a, s, noise_var, check_positive(dt, "dt"))


@dataclass(frozen=True, eq=False)
class StateSpaceModel:
    """Complex state-space model of one mode, with its prediction output.

    ``x(t+1) = A x(t) + G d(t) + w(t)``, ``E w w^H = Q``; ``y(t) = C x(t) + v(t)``,
    ``E|v|^2 = R``; the prediction from the filtered state is ``H x(t|t)`` and
    :attr:`lag` frames separate the newest measured phase and the predicted one.

    Attributes
    ----------
    A : ndarray, complex, shape (n, n)
    G : ndarray, complex, shape (n, 1)
        Known-input (DM command) matrix; zero for the reduced model.
    C : ndarray, complex, shape (1, n)
    H : ndarray, complex, shape (1, n)
        Prediction output row.
    Q : ndarray, complex, shape (n, n)
        Process-noise covariance (Hermitian, positive semi-definite).
    noise_input : ndarray, float, shape (n, L)
        ``Q = noise_input diag(sigma2) noise_input^T`` (the study's ``B``).
    R : float
        Measurement-noise variance.
    lag : int
        Frames between the newest measured phase and the predicted phase.
    dt : float
        Frame time in seconds.
    formulation : {"reduced", "study"}
    layers : LayerModel
        The AR(1) terms the model was built from.
    """

    A: np.ndarray
    G: np.ndarray
    C: np.ndarray
    H: np.ndarray
    Q: np.ndarray
    noise_input: np.ndarray
    R: float
    lag: int
    dt: float
    formulation: str
    layers: LayerModel

    @property
    def n_states(self) -> int:
        """Number of complex states."""
        return int(self.A.shape[0])

    def to_control(self) -> control.StateSpace:
        """The model as a discrete :class:`control.StateSpace` in real form.

        Inputs are the real and imaginary parts of ``(w_1, ..., w_L, d)``, outputs the
        real and imaginary parts of ``(y, prediction)``; the state is
        :func:`~lqgfourier.core.real_vector` of the complex state. python-control keeps
        only real matrices, hence the real form.

        Returns
        -------
        control.StateSpace
        """
        import control

        b = np.hstack([self.noise_input.astype(complex), self.G])
        c = np.vstack([self.C, self.H])
        return control.ss(
            real_form(self.A),
            real_form(b),
            real_form(c),
            np.zeros((4, 2 * b.shape[1])),
            self.dt,
        )


def reduced_model(layers: LayerModel, *, lag: int = 2) -> StateSpaceModel:
    """The open-loop model of the AR(1) terms, predicting ``lag`` frames ahead.

    Parameters
    ----------
    layers : LayerModel
        The AR(1) terms (:func:`layer_model`).
    lag : int, optional
        Prediction horizon in frames, ``>= 1`` (default 2).

    Returns
    -------
    StateSpaceModel
        ``A = diag(alpha)``, ``C = (1, ..., 1)``, ``Q = diag(sigma2)``, ``G = 0``,
        ``H = C A^lag``.

    Raises
    ------
    ValueError
        If ``lag < 1``.

    Examples
    --------
    >>> from lqgfourier.kalman import layer_model, reduced_model
    >>> m = reduced_model(layer_model([0.5, 0.9], [1.0, 1.0], dt=1e-3), lag=2)
    >>> m.n_states, m.H.real.round(2).tolist()
    (2, [[0.25, 0.81]])
    """
    lag = check_int(lag, "lag", minimum=1)
    n = layers.n_layers
    a = np.diag(layers.alpha)
    c = np.ones((1, n), dtype=complex)
    return StateSpaceModel(
        A=a,
        G=np.zeros((n, 1), dtype=complex),
        C=c,
        H=c * layers.alpha[None, :] ** lag,
        Q=np.diag(layers.sigma2).astype(complex),
        noise_input=np.eye(n),
        R=layers.noise_var,
        lag=lag,
        dt=layers.dt,
        formulation="reduced",
        layers=layers,
    )


def study_model(layers: LayerModel) -> StateSpaceModel:
    """The reference study's closed-loop formulation, ``L + 5`` states, lag 2.

    State at step ``t``: ``(x_1 .. x_L, phi(t+1), phi(t), phi(t-1), d(t-1), d(t-2))``
    where the AR(1) terms sum to ``phi(t+2)``. Dynamics ``x_j <- alpha_j x_j + w_j``,
    ``phi(t+2) <- sum_j x_j``, the phases and commands shift down, ``d(t)`` enters
    through ``G``; the sensor reads ``y(t) = phi(t-1) - d(t-1)`` (``C``), and the
    prediction is the ``phi(t+1)`` entry (``H``) [Fowler2022]_. The study counts ``L``
    wind layers plus the DC layer, hence its "L + 6".

    Parameters
    ----------
    layers : LayerModel
        The ``L`` AR(1) terms (the study's ``L`` wind layers and its DC layer).

    Returns
    -------
    StateSpaceModel
        ``lag = 2``, ``formulation = "study"``.

    References
    ----------
    .. [Fowler2022] J. Fowler, M. van Kooten, R. Jensen-Clem, "Battle of the predictive
       wavefront controls", Proc. SPIE 12185 (2022), appendix.

    Examples
    --------
    >>> from lqgfourier.kalman import layer_model, study_model
    >>> m = study_model(layer_model([0.999, 0.9j], [1.0, 1.0], dt=5e-4))
    >>> m.n_states, m.C.real.tolist()
    (7, [[0.0, 0.0, 0.0, 0.0, 1.0, -1.0, 0.0]])
    """
    n_ar = layers.n_layers
    n = n_ar + 5
    phi1, phi0, phim1, d1, d2 = range(n_ar, n)
    a = np.zeros((n, n), dtype=complex)
    a[:n_ar, :n_ar] = np.diag(layers.alpha)
    a[phi1, :n_ar] = 1.0
    a[phi0, phi1] = 1.0
    a[phim1, phi0] = 1.0
    a[d2, d1] = 1.0
    g = np.zeros((n, 1), dtype=complex)
    g[d1, 0] = 1.0
    c = np.zeros((1, n), dtype=complex)
    c[0, phim1] = 1.0
    c[0, d1] = -1.0
    h = np.zeros((1, n), dtype=complex)
    h[0, phi1] = 1.0
    noise_input = np.zeros((n, n_ar))
    noise_input[:n_ar, :n_ar] = np.eye(n_ar)
    q = noise_input @ np.diag(layers.sigma2) @ noise_input.T
    return StateSpaceModel(
        A=a,
        G=g,
        C=c,
        H=h,
        Q=q.astype(complex),
        noise_input=noise_input,
        R=layers.noise_var,
        lag=2,
        dt=layers.dt,
        formulation="study",
        layers=layers,
    )
