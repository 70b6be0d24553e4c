"""The exact optimum of boiling screens with white WFS noise: no predictor can beat it.

On periodic boiling screens (:func:`lqgfourier.atmosphere.simulate_boiling` with
``pad_factor=1``) every Fourier mode is a sum of independent AR(1) terms, one per layer,
known exactly from :func:`lqgfourier.atmosphere.boiling_model`; white noise of ``sigma``
nm on every pixel of the ``N x N`` square is white noise of variance ``N^2 sigma^2`` on
every mode of numpy's ``fft2``, independent across the half plane. The steady-state
Kalman filter of that model with that noise is then the best linear (and, the model being
Gaussian, the best) causal predictor of each mode; :func:`exact_optimum` gives its
``lag``-step error per mode and, by Parseval, as an RMS over the square's pixels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..atmosphere.boiling import BoilingModel, boiling_model, simulate_boiling
from ..core.data import Screens
from ..core.validation import check_int, check_positive
from ..kalman.gains import steady_state_gains

__all__ = ["ModeOptimum", "exact_optimum", "local_filter_optimum", "optimum_screens"]


@dataclass(frozen=True, eq=False)
class ModeOptimum:
    """Per-mode error of the exact Kalman predictor and of the quasi-integrator.

    Attributes
    ----------
    error : ndarray, shape (N, N)
        ``E|c(t + lag) - c_hat(t + lag)|^2`` of the exact steady-state Kalman predictor,
        per grid mode in numpy's FFT layout, nm^2 in ``fft2`` units (0 on the modes the
        generator leaves at zero: piston and the Nyquist row and column).
    integrator : ndarray, shape (N, N)
        The same for the quasi-integrator ``c_hat(t + lag) = y(t)`` (the noisy
        measurement), ``sum_j 2 P_j (1 - Re alpha_j^lag) + noise_var`` (the noise also on
        the modes the generator leaves at zero, where the optimum predicts zero).
    variance : ndarray, shape (N, N)
        Stationary variance of each mode (all layers), nm^2.
    noise_var : float
        Noise variance of every mode, ``N^2 noise_nm^2`` (``fft2`` units).
    noise_nm : float
        Noise RMS per pixel, nm.
    lag : int
        Frames ahead.
    """

    error: np.ndarray
    integrator: np.ndarray
    variance: np.ndarray
    noise_var: float
    noise_nm: float
    lag: int

    @property
    def grid_n(self) -> int:
        """Side ``N`` of the square, pixels."""
        return int(self.error.shape[-1])

    @property
    def rms_nm(self) -> float:
        """The optimum as an RMS over the square's pixels (Parseval: ``/ N^4``), nm."""
        return math.sqrt(float(np.sum(self.error)) / self.grid_n**4)

    @property
    def integrator_rms_nm(self) -> float:
        """The quasi-integrator's RMS over the square's pixels, piston excluded (as
        :func:`lqgfourier.replay` scores it: the noise of the other modes counts), nm."""
        return math.sqrt(float(np.sum(self.integrator) - self.integrator[0, 0]) / self.grid_n**4)

    @property
    def ratio(self) -> float:
        """``rms_nm / integrator_rms_nm``: the optimum's ratio to the quasi-integrator."""
        return self.rms_nm / self.integrator_rms_nm


def _checked(model: BoilingModel, noise_nm: float, lag: int) -> tuple[float, int]:
    """The checks both optima share: a periodic boiling model, noise >= 0, lag >= 1."""
    if not isinstance(model, BoilingModel) or not model.periodic:
        raise ValueError(
            "model must be a periodic BoilingModel: lf.atmosphere.boiling_model(..., "
            "pad_factor=1), whose modes are the screens' own"
        )
    if np.any(np.abs(model.alpha) >= 1):
        raise ValueError(
            "every layer must boil (|alpha| < 1): frozen flow has no stationary optimum "
            "here (its noiseless optimum is zero); give the layers a finite tau_s"
        )
    return check_positive(noise_nm, "noise_nm", allow_zero=True), check_int(lag, "lag", minimum=1)


def exact_optimum(model: BoilingModel, *, noise_nm: float = 0.0, lag: int = 2) -> ModeOptimum:
    """The ``lag``-step error of the steady-state Kalman filter of the true model and noise.

    Per mode, with the layers' terms as states (``A = diag(alpha)``, ``C = (1, ..., 1)``,
    ``Q = diag(sigma2)``, ``R = N^2 noise_nm^2``), the error of ``C A^lag x(t|t)`` is
    ``C A^lag P_post A^lag^H C^H + sum_{j < lag} C A^j Q A^j^H C^H``.

    Parameters
    ----------
    model : BoilingModel
        From :func:`lqgfourier.atmosphere.boiling_model`; it must be periodic
        (``pad_factor=1``), so its modes are the screens' own, and boil (``|alpha| < 1``).
    noise_nm : float, optional
        White measurement noise per pixel, nm RMS (as :func:`lqgfourier.add_wfs_noise`
        draws it on a full-square pupil).
    lag : int, optional
        Frames ahead (default 2).

    Returns
    -------
    ModeOptimum

    Raises
    ------
    ValueError
        If the model is not periodic, has a term with ``|alpha| >= 1`` (frozen flow, whose
        noiseless optimum is zero), or for a negative ``noise_nm`` or ``lag < 1``.

    Examples
    --------
    >>> import lqgfourier as lf
    >>> model = lf.atmosphere.boiling_model("single-14-boiling", n=16, diameter=16 / 6,
    ...                                     pad_factor=1)
    >>> quiet = lf.evaluation.exact_optimum(model)
    >>> noisy = lf.evaluation.exact_optimum(model, noise_nm=5.0)
    >>> bool(quiet.rms_nm < noisy.rms_nm < noisy.integrator_rms_nm)
    True
    """
    noise_nm, lag = _checked(model, noise_nm, lag)
    n = model.grid_n
    n_layers = model.alpha.shape[0]
    rho = model.alpha.reshape(n_layers, -1).T  # (modes, layers)
    sigma2 = model.sigma2.reshape(n_layers, -1).T
    variance = model.variance.reshape(n_layers, -1).T
    noise_var = float(n * n * noise_nm**2)
    live = sigma2.sum(axis=1) > 0  # piston and the Nyquist modes are identically zero
    error = np.zeros(n * n)
    batch = steady_state_gains(rho[live], sigma2[live], noise_var)
    prior, gain = batch.prior_cov, batch.gain
    posterior = prior - gain[:, :, None] * prior.sum(axis=1)[:, None, :]
    ahead = rho[live] ** lag
    predicted = np.real(np.einsum("mi,mij,mj->m", ahead, posterior, np.conj(ahead)))
    # The innovations of the lag future steps, each carried to t + lag by the AR(1).
    weights = sum(np.abs(rho[live]) ** (2 * j) for j in range(lag))
    error[live] = predicted + np.sum(weights * sigma2[live], axis=1)
    integrator = np.sum(2 * variance * (1 - np.real(rho**lag)), axis=1) + noise_var
    shape = (n, n)
    return ModeOptimum(
        error=error.reshape(shape),
        integrator=integrator.reshape(shape),
        variance=variance.sum(axis=1).reshape(shape),
        noise_var=noise_var,
        noise_nm=noise_nm,
        lag=lag,
    )


def optimum_screens(
    name: str, *, n: int, n_frames: int, seed: int = 0
) -> tuple[BoilingModel, Screens]:
    """Periodic boiling screens on the whole ``n x n`` square (the study's 1/6 m pixels)
    and their model: the setting in which :func:`exact_optimum` and
    :func:`local_filter_optimum` hold.

    Parameters
    ----------
    name : str
        A boiling preset of :func:`lqgfourier.atmosphere.boiling_model`.
    n : int
        Grid side, pixels.
    n_frames : int
        Frames to simulate.
    seed : int, optional
        Seed of the screens (default 0).

    Returns
    -------
    model : BoilingModel
    screens : lqgfourier.Screens
        float64 phase, nm, with the full square as pupil.

    Examples
    --------
    >>> import lqgfourier as lf
    >>> model, truth = lf.evaluation.optimum_screens("single-14-boiling", n=8, n_frames=20)
    >>> truth.phase.shape, bool(truth.pupil.all()), model.periodic
    ((20, 8, 8), True, True)
    """
    diameter = n / 6.0
    model = boiling_model(name, seed=seed, n=n, diameter=diameter, pad_factor=1)
    truth = simulate_boiling(
        name, n_frames=n_frames, seed=seed, n=n, diameter=diameter, pad_factor=1, dtype=np.float64
    )
    square = np.ones((n, n), dtype=bool)
    return model, Screens(truth.phase, dt=truth.dt, diameter=truth.diameter, pupil=square)


def _covariance(model: BoilingModel, n_lags: int) -> np.ndarray:
    """``R[tau, dy, dx] = E[x(t + tau, q + d) x(t, q)]`` of the screens' pixels, nm^2."""
    n = model.grid_n
    rho, variance = model.alpha, model.variance  # (layers, N, N): independent AR(1) terms
    return np.stack(
        [
            np.real(np.fft.ifft2(np.sum(variance * rho**tau, axis=0))) / n**2
            for tau in range(n_lags)
        ]
    )


def local_filter_optimum(
    model: BoilingModel, *, noise_nm: float, lag: int = 2, radius: int, n_history: int
) -> float:
    """The error of the best linear predictor from a ``(2 radius + 1)^2`` patch of noisy
    pixels over ``n_history`` frames: the floor of a local EOF of that size.

    On the periodic screens of ``model`` every pixel sees the same statistics, so the
    Wiener filter of the patch (features ``x(t - j, q + o) + noise``, target the true
    ``x(t + lag, q)``) follows from the pixels' space-time covariance, the inverse FFT of
    the modes' AR(1) covariances; it is the limit of ``lf.EOF(local_radius=radius,
    n_history=n_history, local_shared=True)`` with unlimited training frames.

    Parameters
    ----------
    model : BoilingModel
        As for :func:`exact_optimum` (periodic, boiling).
    noise_nm : float
        White measurement noise per pixel, nm RMS.
    lag : int, optional
        Frames ahead (default 2).
    radius : int
        Patch radius, pixels (``2 radius + 1`` at most the grid side).
    n_history : int
        Frames in the history.

    Returns
    -------
    float
        RMS error per pixel, nm (comparable with :attr:`ModeOptimum.rms_nm`).

    Raises
    ------
    ValueError
        For a model that :func:`exact_optimum` refuses, a negative noise, ``lag`` or
        ``n_history`` below 1, or a patch wider than the grid.

    Examples
    --------
    >>> import lqgfourier as lf
    >>> model = lf.atmosphere.boiling_model("single-14-boiling", n=16, diameter=16 / 6,
    ...                                     pad_factor=1)
    >>> best = lf.evaluation.exact_optimum(model, noise_nm=10.0).rms_nm
    >>> small = lf.evaluation.local_filter_optimum(model, noise_nm=10.0, radius=1,
    ...                                            n_history=2)
    >>> bool(small > best)
    True
    """
    noise_nm, lag = _checked(model, noise_nm, lag)
    radius = check_int(radius, "radius", minimum=0)
    n_history = check_int(n_history, "n_history", minimum=1)
    n = model.grid_n
    if 2 * radius + 1 > n:
        raise ValueError(f"radius={radius} makes a patch wider than the {n}-pixel grid")
    cov = _covariance(model, lag + n_history)
    offsets = np.arange(-radius, radius + 1)
    dy, dx = (a.ravel() for a in np.meshgrid(offsets, offsets, indexing="ij"))
    j = np.repeat(np.arange(n_history), dy.size)  # feature (frame t - j, pixel q + o)
    oy, ox = np.tile(dy, n_history), np.tile(dx, n_history)
    later = j[None, :] >= j[:, None]  # feature a's frame is at least as new as b's
    tau = np.abs(j[None, :] - j[:, None])
    sign = np.where(later, 1, -1)
    gram = cov[
        tau, (sign * (oy[:, None] - oy[None, :])) % n, (sign * (ox[:, None] - ox[None, :])) % n
    ]
    gram[np.diag_indices_from(gram)] += noise_nm**2
    cross = cov[lag + j, -oy % n, -ox % n]
    error = cov[0, 0, 0] - cross @ np.linalg.solve(gram, cross)
    return math.sqrt(max(float(error), 0.0))
