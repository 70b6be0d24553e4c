"""The wind layers of a window of coefficients, and their layer-only filters.

The refit of the adaptive PFC on Screens (:class:`~lqgfourier.pfc.ScreenRefit`) runs
these stages on each window:

1. **Velocities** (:func:`identify_velocities`): Welch PSDs of a subset of modes
   (:func:`identification_modes`: not the low orders, whose peaks merge with 0 Hz, nor
   the Nyquist edge); the strongest local maxima of each vote in
   :func:`~lqgfourier.pfc.identify_layers`, without fitting the peaks.
2. **Shares** (:func:`fit_shares`): frozen-flow layers carry fixed fractions ``s_j`` of
   every mode's variance, so the window's normalised lagged covariances
   (:func:`lag_covariances`) obey ``rho_m(tau) = sum_j s_j exp(2 pi i nu_mj tau dt)``,
   ``nu_mj = -(k vx_j + l vy_j) / D`` (:func:`lag_design`); the shares are their
   non-negative least-squares fit over the subset and sixteen lags
   (:func:`lags_up_to`). Spurious layers of the vote get small shares.
3. **Change test** (:func:`explained_fraction`): how much better than a still
   atmosphere a set of layers explains those covariances.
4. **Filters** (:func:`layer_filters`): the layer-only model of every mode (one nearly
   undamped term per layer at its frequency, as
   :func:`~lqgfourier.pfc.layer_model_peaks`) and its steady-state gains.
"""

from __future__ import annotations

import numpy as np
import scipy.optimize

from ..kalman.gains import steady_state_gains
from .adaptive import LayerSet
from .peaks import Peak
from .psd import mode_psd
from .wind import identify_layers

__all__ = [
    "explained_fraction",
    "fit_shares",
    "identification_modes",
    "identify_velocities",
    "lag_covariances",
    "lag_design",
    "lags_up_to",
    "layer_filters",
]


def identification_modes(k: np.ndarray, l: np.ndarray, *, size: int, n_modes: int) -> np.ndarray:
    """Indices of the modes whose PSDs identify the wind.

    At most ``n_modes`` of them, spread evenly over the modes between an eighth of the
    grid side and one cell short of its Nyquist edge (resolved peaks, unambiguous sign).

    Parameters
    ----------
    k, l : ndarray of int, shape (M,)
        The modes, on a grid of side ``size``.
    size : int
        Side of the grid.
    n_modes : int
        At most this many.

    Returns
    -------
    ndarray of int

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.pfc import identification_modes
    >>> identification_modes(np.array([0, 3, 5, 8]), np.array([1, 2, 6, 0]), size=16,
    ...                      n_modes=10).tolist()
    [1, 2]
    """
    radius = np.hypot(k, l)
    usable = (np.abs(k) < size / 2 - 1) & (np.abs(l) < size / 2 - 1) & (radius > size / 8)
    index = np.flatnonzero(usable)
    if index.size > n_modes:
        index = index[np.linspace(0, index.size - 1, n_modes).round().astype(int)]
    return index


def identify_velocities(
    coeffs: np.ndarray,
    k: np.ndarray,
    l: np.ndarray,
    *,
    size: int,
    diameter: float,
    dt: float,
    nperseg: int,
    max_layers: int = 10,
    n_peaks: int = 5,
) -> np.ndarray:
    """Wind velocities from the PSD peaks of some modes' coefficients.

    The ``n_peaks`` strongest local maxima of each mode's Welch PSD (away from 0 Hz)
    vote in :func:`~lqgfourier.pfc.identify_layers` (velocity grid 0.5 m/s, a layer
    needs 5 % of the modes), without fitting the peaks.

    Parameters
    ----------
    coeffs : ndarray, complex, shape (T, M)
        Coefficients of the modes ``(k, l)``.
    k, l : ndarray of int, shape (M,)
        The modes, on a periodic grid of side ``size``.
    size : int
        Side of the grid in cells.
    diameter : float
        Side of the grid in metres.
    dt : float
        Frame time, seconds.
    nperseg : int
        Welch segment length, at most ``T``.
    max_layers : int, optional
        At most this many velocities.
    n_peaks : int, optional
        Peaks per mode that vote.

    Returns
    -------
    ndarray, shape (J, 2)
        ``(vx, vy)`` in m/s, by decreasing support; ``J = 0`` if none is found.

    Examples
    --------
    Modes of one layer at (30, 10) m/s on a 16-cell grid of side 4 m, exact rotations
    (the strongest of the velocities found; the side lobes of pure tones vote for others,
    to which :func:`fit_shares` gives small shares):

    >>> import numpy as np
    >>> from lqgfourier.pfc import identify_velocities, identification_modes
    >>> kk, ll = np.meshgrid(np.arange(0, 8), np.arange(-7, 8))
    >>> k, l = kk.ravel(), ll.ravel()
    >>> t = np.arange(512)[:, None] * 1e-3
    >>> start = np.random.default_rng(0).uniform(0, 2 * np.pi, k.size)
    >>> coeffs = np.exp(1j * (start - 2 * np.pi * (30 * k + 10 * l) / 4 * t))
    >>> sub = identification_modes(k, l, size=16, n_modes=100)
    >>> v = identify_velocities(coeffs[:, sub], k[sub], l[sub], size=16, diameter=4.0,
    ...                         dt=1e-3, nperseg=256)
    >>> v[0].round(0).tolist()
    [30.0, 10.0]
    """
    psd = mode_psd(coeffs, dt=dt, nperseg=nperseg)
    freqs = psd.freqs_hz
    away = np.abs(freqs) > 1.5 * psd.resolution_hz
    p = np.where(away[None, :], psd.psd, 0.0)
    local = (p > np.roll(p, 1, axis=1)) & (p >= np.roll(p, -1, axis=1))
    p = np.where(local, p, 0.0)
    top = np.argsort(-p, axis=1)[:, :n_peaks]
    peaks = []
    for row, (km, lm) in enumerate(zip(k.tolist(), l.tolist(), strict=True)):
        for j in top[row]:
            if p[row, j] > 0:
                nu = float(freqs[j])
                # The vote uses the frequency (and the variance for power shares, which
                # fit_shares replaces); alpha only has to be a valid AR(1) coefficient.
                alpha = 0.99 * complex(np.exp(2j * np.pi * nu * dt))
                peaks.append(Peak(int(km), int(lm), nu, alpha, float(p[row, j]), "fit"))
    layers = identify_layers(
        peaks, diameter=diameter, n=size, max_layers=max_layers, min_fraction=0.05, v_step=0.5
    )
    return np.array([[layer.vx, layer.vy] for layer in layers]).reshape(-1, 2)


def lag_covariances(coeffs: np.ndarray, lags: np.ndarray) -> np.ndarray:
    """Normalised lagged covariances ``r_m(tau) / r_m(0)`` of each mode (by FFT).

    Parameters
    ----------
    coeffs : ndarray, shape (T, M)
        Coefficient series.
    lags : ndarray of int
        Lags in frames, ``0 < tau < T``.

    Returns
    -------
    ndarray, complex, shape (len(lags), M)
        ``r_m(tau) = mean_t c_m(t + tau) conj(c_m(t))`` over the ``T - tau`` pairs.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.pfc import lag_covariances
    >>> c = np.exp(0.1j * np.arange(100))[:, None]  # a pure rotation
    >>> np.round(lag_covariances(c, np.array([1, 2]))[:, 0], 6).tolist()
    [(0.995004+0.099833j), (0.980067+0.198669j)]
    """
    n = coeffs.shape[0]
    lags = np.asarray(lags, dtype=int)
    spectrum = np.fft.fft(coeffs, n=2 * n, axis=0)
    acf = np.fft.ifft(np.abs(spectrum) ** 2, axis=0)[: int(lags.max()) + 1]
    power = np.where(acf[0].real > 0, acf[0].real / n, 1.0)
    return np.asarray(acf[lags] / (n - lags)[:, None] / power[None, :])


def lag_design(
    k: np.ndarray,
    l: np.ndarray,
    velocities: np.ndarray,
    lags: np.ndarray,
    *,
    diameter: float,
    dt: float,
) -> np.ndarray:
    """The lagged covariances of unit-share frozen-flow layers, one column per layer.

    Parameters
    ----------
    k, l : ndarray of int, shape (M,)
        The modes.
    velocities : ndarray, shape (J, 2)
        ``(vx, vy)`` of the layers, m/s.
    lags : ndarray of int
        Lags in frames.
    diameter : float
        Side of the modes' grid in metres.
    dt : float
        Frame time, seconds.

    Returns
    -------
    ndarray, complex, shape (len(lags) * M, J)
        ``exp(2 pi i nu_mj tau dt)``, ``nu_mj = -(k vx_j + l vy_j) / diameter``, rows in
        the order of ``lag_covariances(...).ravel()``.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.pfc import lag_design
    >>> lag_design(np.array([1]), np.array([0]), np.array([[-2.0, 0.0]]), np.array([1]),
    ...            diameter=8.0, dt=1.0).round(6).tolist()  # nu = 0.25 Hz: a quarter turn
    [[1j]]
    """
    nu = -(k[:, None] * velocities[None, :, 0] + l[:, None] * velocities[None, :, 1]) / diameter
    lags = np.asarray(lags)
    design = np.exp(2j * np.pi * nu[None, :, :] * lags[:, None, None] * dt)
    return design.reshape(-1, velocities.shape[0])


def fit_shares(design: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Non-negative real weights ``s`` minimising ``|design s - target|``.

    Solved by :func:`scipy.optimize.nnls` on the Cholesky factor of the ``J x J`` normal
    equations (the same objective up to a constant; the complex system itself has tens
    of thousands of rows).

    Parameters
    ----------
    design : ndarray, complex, shape (N, J)
        From :func:`lag_design`.
    target : ndarray, complex, shape (N,)
        From :func:`lag_covariances`, flattened.

    Returns
    -------
    ndarray, shape (J,)
        Not normalised: their sum is the part of the covariance the layers explain.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.pfc import fit_shares
    >>> design = np.exp(1j * np.outer(np.arange(1, 30), [0.1, 0.7]))
    >>> fit_shares(design, design @ [0.75, 0.25]).round(6).tolist()
    [0.75, 0.25]
    """
    gram = (design.conj().T @ design).real
    rhs = (design.conj().T @ target).real
    gram += 1e-12 * np.trace(gram) / max(gram.shape[0], 1) * np.eye(gram.shape[0])
    upper = np.linalg.cholesky(gram).T
    return np.asarray(scipy.optimize.nnls(upper, np.linalg.solve(upper.T, rhs))[0])


def explained_fraction(design: np.ndarray, weights: np.ndarray, target: np.ndarray) -> float:
    """How much better than a still atmosphere a layer model explains lagged covariances.

    The fraction of the misfit of a constant ``rho`` (no motion at all) that
    ``design @ weights``, at its best non-negative scale, removes: 1 for a perfect model,
    0 for one no better than no motion, negative for a worse one.

    Parameters
    ----------
    design : ndarray, complex, shape (N, J)
        From :func:`lag_design`.
    weights : ndarray, shape (J,)
        The layers' shares.
    target : ndarray, complex, shape (N,)
        From :func:`lag_covariances`, flattened.

    Returns
    -------
    float

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.pfc import explained_fraction
    >>> design = np.exp(1j * np.outer(np.arange(1, 30), [0.1, 0.7]))
    >>> target = design @ [0.75, 0.25]
    >>> explained_fraction(design, np.array([0.75, 0.25]), target)
    1.0
    """
    still = target - np.mean(target)
    baseline = float(np.vdot(still, still).real)
    model = design @ weights
    norm = float(np.vdot(model, model).real)
    scale = max(float(np.vdot(model, target).real) / norm, 0.0) if norm > 0 else 0.0
    if baseline <= 0:
        return 0.0
    return 1.0 - float(np.sum(np.abs(target - scale * model) ** 2)) / baseline


def lags_up_to(tau_max: int) -> np.ndarray:
    """Sixteen lags from 1 to ``tau_max`` frames, spaced geometrically: the short lags
    weigh the slow layers, the long ones resolve the directions of the low-order modes.

    Parameters
    ----------
    tau_max : int
        The largest lag.

    Returns
    -------
    ndarray of int

    Examples
    --------
    >>> from lqgfourier.pfc import lags_up_to
    >>> lags_up_to(4).tolist()
    [1, 2, 3, 4]
    """
    return np.unique(np.round(np.geomspace(1, tau_max, 16)).astype(int))


def layer_filters(
    k: np.ndarray,
    l: np.ndarray,
    variance: np.ndarray,
    layers: LayerSet,
    *,
    diameter: float,
    dt: float,
    radius: float,
    innovation: float,
    noise_var: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The layer-only model of every mode and its steady-state gains.

    Mode ``(k, l)`` gets one term per layer, ``alpha = radius exp(2 pi i nu dt)`` at
    ``nu = -(k vx + l vy) / diameter``, driven by ``s_j V innovation`` (as
    :func:`~lqgfourier.pfc.layer_model_peaks`; layers at one frequency merged into one
    term); the gains solve the DARE of each mode (modes grouped by their number of
    terms, as the batched solver costs ``L^3`` per mode).

    Parameters
    ----------
    k, l : ndarray of int, shape (M,)
        The modes.
    variance : ndarray, shape (M,)
        Variance of each mode's coefficient.
    layers : LayerSet
        The layers.
    diameter : float
        Side of the modes' grid in metres.
    dt : float
        Frame time, seconds.
    radius : float
        ``|alpha|`` of the terms, in (0, 1).
    innovation : float
        ``1 - |a|^2`` of the layers' decorrelation, in (0, 1).
    noise_var : ndarray, shape (M,)
        Measurement-noise variance of each mode.

    Returns
    -------
    alpha, gain : ndarray, complex, shape (M, L)
        Zero-padded at the end of each row.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgfourier.pfc import LayerSet, layer_filters
    >>> one = LayerSet(np.array([[4.0, 0.0]]), np.array([1.0]))
    >>> alpha, gain = layer_filters(np.array([1]), np.array([0]), np.array([1.0]), one,
    ...     diameter=8.0, dt=1e-3, radius=0.999, innovation=0.01, noise_var=np.zeros(1))
    >>> round(float(np.angle(alpha[0, 0])), 6), round(float(abs(gain[0, 0])), 6)  # -2 pi 0.5 dt
    (-0.003142, 1.0)
    """
    vel, shares = layers.velocities, layers.shares
    nu = -(k[:, None] * vel[None, :, 0] + l[:, None] * vel[None, :, 1]) / diameter
    order = np.argsort(nu, axis=1)
    nu = np.take_along_axis(nu, order, axis=1)
    weight = np.take_along_axis(np.broadcast_to(shares[None, :], nu.shape), order, axis=1)
    # Layers at one frequency (all of them in mode (0, 0)) are exactly one term.
    same = np.zeros(nu.shape, dtype=bool)
    same[:, 1:] = np.isclose(nu[:, 1:], nu[:, :-1], rtol=0.0, atol=1e-9)
    group = np.cumsum(~same, axis=1) - 1
    rows = np.repeat(np.arange(nu.shape[0]), nu.shape[1])
    sigma2 = np.zeros(nu.shape)
    np.add.at(sigma2, (rows, group.ravel()), (variance[:, None] * weight * innovation).ravel())
    freq = np.zeros(nu.shape)
    first = ~same.ravel()
    freq[rows[first], group.ravel()[first]] = nu.ravel()[first]
    counts = group[:, -1] + 1
    used = np.arange(nu.shape[1])[None, :] < counts[:, None]
    alpha = np.where(used, radius * np.exp(2j * np.pi * freq * dt), 0.0)
    # A mode without power and noise would have no model at all: give it a tiny one.
    floor = 1e-12 * max(float(np.mean(variance)), 1e-300) * innovation
    sigma2 = np.where(used, np.maximum(sigma2, floor), 0.0)
    gain = np.zeros(alpha.shape, dtype=complex)
    noise = np.asarray(noise_var, dtype=float)
    for count in np.unique(counts):
        sel = np.flatnonzero(counts == count)
        width = int(count)
        gain[sel, :width] = steady_state_gains(
            alpha[sel, :width], sigma2[sel, :width], noise[sel]
        ).gain
    return alpha, gain
