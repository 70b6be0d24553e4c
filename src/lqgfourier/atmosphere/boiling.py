"""Boiling and non-stationary phase screens: the autoregressive Fourier method.

Every Fourier mode of every layer is one complex AR(1) process [Srinath2015]_,
``c(t + 1) = a(f) exp(-2 pi i (k vx + l vy) dt / G) c(t) + w(t)``, on a periodic grid of
side ``G = pad_factor * diameter``; the screen is the ``n x n`` corner of that grid. The
frozen-flow phase turns each mode by the layer's displacement over the step, so the
position of a layer is the integral of its velocity however the wind changes.

References
----------
.. [Srinath2015] S. Srinath, L. A. Poyneer, A. R. Rudy, S. M. Ammons, "Computationally
   efficient autoregressive method for generating phase screens with frozen flow and
   turbulence in optical simulations", Optics Express 23, 33335 (2015).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.fft

from .. import io as lfio
from ..core.data import Screens, circular_mask
from ..core.interrupts import check_stop
from ..core.validation import SeedLike, as_generator, check_int, check_positive
from ..transforms.fourier import fft_position, mode_grid
from .boiling_layer import BoilingLayer
from .boiling_presets import boiling_profile
from .profiles import Layer
from .schedule import Schedule

__all__ = ["BoilingModel", "boiling_model", "simulate_boiling"]


# Complex noise values drawn per block of frames (16 MB of float64 pairs): large enough to
# amortise the per-call overhead of the generator and the FFTs, small enough for the cache.
_BLOCK_VALUES = 1 << 20
_MAX_BLOCK = 128


@dataclass(frozen=True)
class _Run:
    """The checked parameters of one run, shared by the generator and the model."""

    layers: tuple[BoilingLayer, ...]
    n: int
    grid_n: int
    diameter: float
    r0: float
    wavelength_nm: float
    dt: float
    L0: float

    @property
    def grid_diameter_m(self) -> float:
        return self.grid_n * self.diameter / self.n


def _layers_from(
    profile: str | Sequence[Layer | BoilingLayer],
    rng: np.random.Generator,
    change_time_s: float | None,
) -> tuple[BoilingLayer, ...]:
    if isinstance(profile, str):
        return boiling_profile(profile, seed=rng, change_time_s=change_time_s)
    if change_time_s is not None:
        raise ValueError(
            "change_time_s sets the turn of the wind-change presets; for custom layers "
            "put the change in each layer's schedule (lf.atmosphere.with_schedule)"
        )
    layers = tuple(profile)
    if not layers or not all(isinstance(layer, Layer | BoilingLayer) for layer in layers):
        raise ValueError(
            "profile must be a preset name or a non-empty sequence of lf.atmosphere.Layer "
            "or lf.atmosphere.BoilingLayer"
        )
    return tuple(
        layer if isinstance(layer, BoilingLayer) else BoilingLayer.from_layer(layer)
        for layer in layers
    )


def _run(
    profile: str | Sequence[Layer | BoilingLayer],
    rng: np.random.Generator,
    *,
    n: int,
    diameter: float,
    r0: float,
    wavelength_nm: float,
    dt: float,
    L0: float,
    pad_factor: float,
    change_time_s: float | None,
) -> _Run:
    n = check_int(n, "n", minimum=2)
    pad_factor = check_positive(pad_factor, "pad_factor")
    grid_n = round(pad_factor * n)
    if pad_factor < 1 or grid_n < n:
        raise ValueError(f"pad_factor must be >= 1 (the grid holds the screen), got {pad_factor}")
    if not (isinstance(L0, int | float) and math.isfinite(L0) and L0 > 0):
        raise ValueError(f"L0 must be a finite outer scale in metres, got {L0}; use e.g. L0=25.0")
    return _Run(
        layers=_layers_from(profile, rng, change_time_s),
        n=n,
        grid_n=grid_n,
        diameter=check_positive(diameter, "diameter"),
        r0=check_positive(r0, "r0"),
        wavelength_nm=check_positive(wavelength_nm, "wavelength_nm"),
        dt=check_positive(dt, "dt"),
        L0=float(L0),
    )


def _layer_terms(run: _Run) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mode indices ``k, l`` (N, N), boiling factors ``a`` and powers ``P`` (L, N, N).

    ``P`` is ``E|c|^2`` of numpy's fft2 coefficients of each layer (nm^2): a periodic
    field of side G with phase PSD ``Phi`` has Fourier-series coefficients of variance
    ``Phi(k / G) / G^2``, and fft2 sums N^2 pixels.
    """
    big_n, side = run.grid_n, run.grid_diameter_m
    k, l = mode_grid(big_n)
    f2 = (k**2 + l**2) / side**2
    rad2 = 0.023 * run.r0 ** (-5 / 3) * (f2 + run.L0**-2) ** (-11 / 6) / side**2
    power = rad2 * big_n**4 * (run.wavelength_nm / (2 * np.pi)) ** 2
    # Piston is a constant over the periodic grid; a Nyquist mode (+N/2 and -N/2 are one
    # cell) cannot translate by a fraction of a pixel and stay real, so both are left out.
    power[0, 0] = 0.0
    if big_n % 2 == 0:
        power[big_n // 2, :] = 0.0
        power[:, big_n // 2] = 0.0
    weights = np.array([layer.cn2_weight for layer in run.layers])
    weights = weights / weights.sum()
    # Callables see |f| > 0 only: piston gets the fundamental's factor (its power is 0).
    f_abs = np.sqrt(f2)
    f_abs[0, 0] = 1.0 / side
    alpha = np.stack([layer.alpha(f_abs, dt=run.dt) for layer in run.layers])
    return k, l, alpha, weights[:, None, None] * power


def _schedules(layers: Sequence[BoilingLayer]) -> list[Schedule]:
    return [layer.schedule or Schedule() for layer in layers]


def _wind_phase(
    k: np.ndarray, l: np.ndarray, vx: np.ndarray, vy: np.ndarray, *, dt: float, side: float
) -> np.ndarray:
    """``exp(-2 pi i (k vx + l vy) dt / G)`` for each layer, shape (L, rows, cols).

    ``k`` is one row of x indices and ``l`` one column of y indices: the phase is the
    outer product of one exponential per axis, far cheaper than one per cell.
    """
    ex = np.exp(-2j * np.pi * dt / side * vx[:, None] * k[None, :])
    ey = np.exp(-2j * np.pi * dt / side * vy[:, None] * l[None, :])
    return ey[:, :, None] * ex[:, None, :]


def _hermitian_column(coeffs: np.ndarray) -> None:
    """Make the ``k = 0`` column of half-plane coefficients Hermitian along ``l``, in place.

    ``irfft2`` keeps only the Hermitian part of that column: without this its modes
    would get half their power.
    """
    big_n = coeffs.shape[-2]
    half = (big_n - 1) // 2
    coeffs[..., big_n - half :, 0] = np.conj(coeffs[..., half:0:-1, 0])


def _complex_normal(
    rng: np.random.Generator, shape: tuple[int, ...], out: np.ndarray | None = None
) -> np.ndarray:
    """Circular complex normals of ``E|z|^2 = 2`` (unit variance per real part).

    ``out``, a float64 array of ``shape + (2,)``, is filled in place (no new pages per
    block of frames); the same numbers are drawn either way.
    """
    pairs = rng.standard_normal((*shape, 2), out=out)
    return pairs.view(np.complex128)[..., 0]


def _generate_into(out: np.ndarray, run: _Run, rng: np.random.Generator, progress: bool) -> None:
    from tqdm.auto import tqdm

    n_frames, n, big_n, side, dt = out.shape[0], run.n, run.grid_n, run.grid_diameter_m, run.dt
    cols = big_n // 2 + 1
    k, l, alpha, power = _layer_terms(run)
    alpha, power = alpha[..., :cols], power[..., :cols]
    noise_std = np.sqrt((1.0 - alpha**2) * power / 2.0)
    # Boiling layers first: they alone draw innovations, the frozen ones only turn.
    boils = noise_std.reshape(len(run.layers), -1).any(axis=1)
    order = np.concatenate([np.flatnonzero(boils), np.flatnonzero(~boils)])
    n_boil = int(boils.sum())
    alpha, power, noise_std = alpha[order], power[order], noise_std[order][:n_boil]
    layers = [run.layers[j] for j in order]
    schedules = _schedules(layers)

    state = _complex_normal(rng, power.shape) * np.sqrt(power / 2.0)
    _hermitian_column(state)
    # Step t -> t + 1 moves each layer by its velocity at mid-step times dt: exact for
    # constant winds and for jumps at frame times, second order in dt along a ramp.
    times = np.arange(n_frames) * dt
    velocity = np.empty((n_frames, len(layers), 2))
    amplitude = np.empty((n_frames, len(layers)))
    for j, (layer, sched) in enumerate(zip(layers, schedules, strict=True)):
        velocity[:, j, 0], velocity[:, j, 1] = sched.velocity(layer.vx, layer.vy, times + dt / 2)
        amplitude[:, j] = np.sqrt(sched.strength_factor(times))
    wind_changes = np.zeros(n_frames, dtype=bool)
    wind_changes[1:] = np.any(velocity[1:] != velocity[:-1], axis=(1, 2))
    k_row, l_col = k[0, :cols], l[:, 0]
    step = alpha * _wind_phase(
        k_row, l_col, velocity[0, :, 0], velocity[0, :, 1], dt=dt, side=side
    )

    block = max(1, min(_MAX_BLOCK, _BLOCK_VALUES // max(1, n_boil * big_n * cols)))
    total = np.empty((block, big_n, cols), dtype=np.complex128)
    # float32 screens are transformed back in single precision: half the FFT time, and
    # its rounding (1e-7 of the screen's range) is that of float32 itself.
    single = out.dtype == np.float32
    spectrum = np.empty((block, big_n, cols), dtype=np.complex64) if single else total
    pairs = np.empty((block, n_boil, big_n, cols, 2))
    # One layer at unit strength throughout: the screen's coefficients are its own.
    alone = len(layers) == 1 and bool(np.all(amplitude == 1.0))
    # The weighted sum over layers as a real matrix-vector product on the float pairs:
    # numpy's matmul of a real vector with a complex matrix does not reach BLAS.
    flat_state = state.reshape(len(layers), -1).view(np.float64)
    with tqdm(total=n_frames, desc="boiling", unit="frame", disable=not progress) as bar:
        for start in range(0, n_frames, block):
            m = min(block, n_frames - start)
            if n_boil:
                noise = _complex_normal(rng, (m, n_boil, big_n, cols), out=pairs[:m])
                _hermitian_column(noise)
                noise *= noise_std
            for i in range(m):
                t = start + i
                check_stop()
                if alone:
                    np.copyto(total[i], state[0])
                else:
                    np.matmul(amplitude[t], flat_state, out=total[i].reshape(-1).view(np.float64))
                if t + 1 == n_frames:
                    break
                if wind_changes[t]:
                    changed = np.flatnonzero((velocity[t] != velocity[t - 1]).any(axis=1))
                    step[changed] = alpha[changed] * _wind_phase(
                        k_row,
                        l_col,
                        velocity[t, changed, 0],
                        velocity[t, changed, 1],
                        dt=dt,
                        side=side,
                    )
                state *= step
                if n_boil:
                    state[:n_boil] += noise[i]
            # Only the screen's n rows and columns of the big grid are transformed back.
            if single:
                np.copyto(spectrum[:m], total[:m], casting="same_kind")
            rows = scipy.fft.ifft(spectrum[:m], axis=1, overwrite_x=single)[:, :n, :]
            out[start : start + m] = scipy.fft.irfft(rows, n=big_n, axis=2)[:, :, :n]
            bar.update(m)


def _provenance(run: _Run, seed: SeedLike, dtype: np.dtype) -> dict[str, Any]:
    def layer_dict(layer: BoilingLayer) -> dict[str, Any]:
        item = dataclasses.asdict(layer)
        tau = layer.tau_s
        if dataclasses.is_dataclass(tau):
            item["tau_s"] = {"type": type(tau).__name__, **dataclasses.asdict(tau)}
        elif callable(tau):
            item["tau_s"] = repr(tau)
        elif math.isinf(tau):
            item["tau_s"] = "inf"
        return item

    return {
        "generator": "lqgfourier.atmosphere.simulate_boiling",
        "layers": [layer_dict(layer) for layer in run.layers],
        "seed": seed if isinstance(seed, int) and not isinstance(seed, bool) else None,
        "n": run.n,
        "grid_n": run.grid_n,
        "diameter": run.diameter,
        "r0": run.r0,
        "wavelength_nm": run.wavelength_nm,
        "dt": run.dt,
        "L0": run.L0,
        "dtype": dtype.name,
    }


def simulate_boiling(
    profile: str | Sequence[Layer | BoilingLayer],
    *,
    n_frames: int,
    seed: SeedLike = None,
    n: int = 48,
    diameter: float = 8.0,
    r0: float = 0.15,
    wavelength_nm: float = 500.0,
    dt: float = 5e-4,
    L0: float = 25.0,
    pad_factor: float = 2.0,
    change_time_s: float | None = None,
    out: str | Path | None = None,
    dtype: Any = np.float32,
    progress: bool = False,
) -> Screens:
    """Simulate boiling, non-stationary phase screens with the autoregressive Fourier method.

    Each layer's modes on a periodic grid of ``pad_factor * n`` pixels evolve as the AR(1)
    of :class:`~lqgfourier.atmosphere.BoilingLayer`, starting from a stationary draw, and
    the screen is the grid's ``n x n`` corner. :func:`boiling_model` gives the exact
    per-mode model of the run.

    Parameters
    ----------
    profile : str or sequence of Layer or BoilingLayer
        A preset of :func:`~lqgfourier.atmosphere.boiling_profile` or custom layers
        (frozen-flow ``Layer`` records do not boil).
    n_frames : int
        Number of frames.
    seed : int, Generator or None
        Seeds the preset's wind directions, then the screens. With a fixed seed the first
        frames do not depend on ``n_frames``.
    n : int, optional
        Screen side in pixels (study: 48).
    diameter : float, optional
        Screen side in metres, also the pupil diameter (study: 8 m).
    r0 : float, optional
        Fried parameter in metres at ``wavelength_nm`` for all layers together, at the
        start of the run (study: 0.15 m at 500 nm).
    wavelength_nm : float, optional
        Wavelength at which ``r0`` is given, nm.
    dt : float, optional
        Time between frames, seconds (study: 0.5 ms).
    L0 : float, optional
        Outer scale in metres; must be finite.
    pad_factor : float, optional
        Side of the periodic simulation grid over the screen side (default 2; at least
        1). At 1 the screens are periodic and each of their modes is exactly the model's;
        larger grids cut non-periodic screens with more large-scale power (the
        turbulence page, docs/user_guide/turbulence.rst, gives the figures).
    change_time_s : float or None, optional
        Time of the turn of a ``*-wind-change`` preset, seconds; default mid-run,
        ``n_frames * dt / 2``. Only for those presets.
    out : str, path or None, optional
        Stream the frames into this ``.npy`` file (with a JSON sidecar, so that
        :func:`lqgfourier.io.load_dataset` reads it back) instead of RAM; the result is a
        read-only memmap of it.
    dtype : numpy dtype, optional
        float32 (default) or float64.
    progress : bool, optional
        Show a tqdm progress bar.

    Returns
    -------
    Screens
        ``phase`` of shape ``(n_frames, n, n)`` in nm of OPD, the circular pupil of
        ``diameter``, ``dt`` and ``diameter``.

    Raises
    ------
    ValueError
        For an unknown preset, bad layers or schedules, a non-finite ``L0``,
        ``pad_factor < 1`` or other bad parameters.

    Examples
    --------
    >>> import lqgfourier as lf
    >>> s = lf.atmosphere.simulate_boiling("single-14-boiling", n_frames=4, n=16, seed=1)
    >>> s.phase.shape, s.phase.dtype.name, s.dt
    ((4, 16, 16), 'float32', 0.0005)
    """
    n_frames = check_int(n_frames, "n_frames", minimum=1)
    dtype = np.dtype(dtype)
    if dtype not in (np.float32, np.float64):
        raise ValueError(f"dtype must be float32 or float64, got {dtype}")
    dt_checked = check_positive(dt, "dt")
    if isinstance(profile, str) and profile.endswith("-wind-change") and change_time_s is None:
        change_time_s = n_frames * dt_checked / 2
    rng = as_generator(seed)
    run = _run(
        profile,
        rng,
        n=n,
        diameter=diameter,
        r0=r0,
        wavelength_nm=wavelength_nm,
        dt=dt,
        L0=L0,
        pad_factor=pad_factor,
        change_time_s=change_time_s,
    )
    pupil = circular_mask(run.n, run.diameter, grid_diameter_m=run.diameter)
    shape = (n_frames, run.n, run.n)
    if out is None:
        phase = np.empty(shape, dtype=dtype)
        _generate_into(phase, run, rng, progress)
        return Screens(phase, dt=run.dt, diameter=run.diameter, pupil=pupil)
    path = Path(out)
    with lfio.stream_npy(path, shape, dtype=dtype) as frames:
        _generate_into(frames, run, rng, progress)
    screens = Screens(
        lfio.load_npy(path, shape=shape, dtype=dtype),
        dt=run.dt,
        diameter=run.diameter,
        pupil=pupil,
    )
    lfio.write_sidecar(screens, path, provenance=_provenance(run, seed, dtype))
    return screens


@dataclass(frozen=True, eq=False)
class BoilingModel:
    """The exact per-mode AR(1) model of a :func:`simulate_boiling` run.

    Mode ``(k, l)`` of layer ``j`` on the simulation grid follows
    ``c(t + 1) = alpha[j, row, col] c(t) + w(t)``, ``E|w|^2 = sigma2[j, row, col]``,
    ``(row, col) = (l % N, k % N)``, in numpy's fft2 units of the grid in nm; the grid's
    mode is the sum over layers. With ``pad_factor=1`` the grid is the screen, so these
    are the screens' own modes (``periodic``); on a larger grid the screen's modes mix
    them.

    Attributes
    ----------
    alpha : ndarray, complex, shape (L, N, N)
        Per-frame AR(1) coefficients, boiling factor times the wind phase
        ``exp(-2 pi i (k vx + l vy) dt / G)``.
    sigma2 : ndarray, shape (L, N, N)
        Innovation variances ``E|w|^2`` in nm^2.
    variance : ndarray, shape (L, N, N)
        Stationary variances ``E|c|^2`` in nm^2 (0 for piston and the Nyquist modes).
    dt : float
        Time between frames, seconds.
    grid_diameter_m : float
        Side ``G`` of the simulation grid in metres.
    screen_n : int
        Side of the screens in pixels.
    layers : tuple of BoilingLayer
        The layers, in the order of the first axis.
    """

    alpha: np.ndarray
    sigma2: np.ndarray
    variance: np.ndarray
    dt: float
    grid_diameter_m: float
    screen_n: int
    layers: tuple[BoilingLayer, ...]

    @property
    def grid_n(self) -> int:
        """Side ``N`` of the simulation grid in pixels."""
        return int(self.alpha.shape[-1])

    @property
    def periodic(self) -> bool:
        """True when the grid is the screen, so the model is the screens' own modes."""
        return self.grid_n == self.screen_n

    def mode(self, k: int, l: int) -> tuple[np.ndarray, np.ndarray]:
        """AR(1) coefficients and innovation variances of grid mode ``(k, l)``, per layer.

        Parameters
        ----------
        k, l : int
            Mode indices in ``[-N/2, N/2)`` of the simulation grid.

        Returns
        -------
        alpha : ndarray, complex, shape (L,)
        sigma2 : ndarray, shape (L,)

        Examples
        --------
        >>> import lqgfourier as lf
        >>> m = lf.atmosphere.boiling_model("single-14-boiling", n=16, pad_factor=1)
        >>> alpha, sigma2 = m.mode(1, -2)
        >>> alpha.shape, bool(abs(alpha[0]) < 1)
        ((1,), True)
        """
        row, col = fft_position(k, l, self.grid_n)
        return self.alpha[:, row, col], self.sigma2[:, row, col]


def boiling_model(
    profile: str | Sequence[Layer | BoilingLayer],
    *,
    seed: SeedLike = None,
    n: int = 48,
    diameter: float = 8.0,
    r0: float = 0.15,
    wavelength_nm: float = 500.0,
    dt: float = 5e-4,
    L0: float = 25.0,
    pad_factor: float = 2.0,
    change_time_s: float | None = None,
    time_s: float = 0.0,
) -> BoilingModel:
    """The exact per-mode AR(1) model of :func:`simulate_boiling` with these parameters.

    Parameters
    ----------
    profile : str or sequence of Layer or BoilingLayer
        As for :func:`simulate_boiling`.
    seed : int, Generator or None
        As for :func:`simulate_boiling`: the same ``int`` gives the same wind directions.
    n, diameter, r0, wavelength_nm, dt, L0, pad_factor : optional
        As for :func:`simulate_boiling`.
    change_time_s : float or None, optional
        Time of the turn of a ``*-wind-change`` preset; required for those presets here
        (:func:`simulate_boiling` puts it at ``n_frames * dt / 2`` by default).
    time_s : float, optional
        Time of the step described, seconds: the wind of a schedule at ``time_s + dt / 2``
        and its strengths at ``time_s``.

    Returns
    -------
    BoilingModel

    Raises
    ------
    ValueError
        As :func:`simulate_boiling`, or for a negative ``time_s``.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> m = lf.atmosphere.boiling_model([lf.atmosphere.BoilingLayer(4.0, 0.0, tau_s=0.1)],
    ...                                 n=16, diameter=8.0, dt=1e-3, pad_factor=1)
    >>> a, _ = m.mode(1, 0)  # exp(-1 ms / 0.1 s) exp(-2 pi i 1 * 4 m/s * 1 ms / 8 m)
    >>> bool(np.isclose(a[0], np.exp(-0.01) * np.exp(-2j * np.pi * 4e-3 / 8)))
    True
    """
    time_s = check_positive(time_s, "time_s", allow_zero=True)
    run = _run(
        profile,
        as_generator(seed),
        n=n,
        diameter=diameter,
        r0=r0,
        wavelength_nm=wavelength_nm,
        dt=dt,
        L0=L0,
        pad_factor=pad_factor,
        change_time_s=change_time_s,
    )
    k, l, magnitude, power = _layer_terms(run)
    alpha = np.empty(magnitude.shape, dtype=np.complex128)
    factor = np.empty(len(run.layers))
    for j, (layer, sched) in enumerate(zip(run.layers, _schedules(run.layers), strict=True)):
        vx, vy = sched.velocity(layer.vx, layer.vy, [time_s + run.dt / 2])
        phase = -2 * np.pi * (k * vx[0] + l * vy[0]) * run.dt / run.grid_diameter_m
        alpha[j] = magnitude[j] * np.exp(1j * phase)
        factor[j] = float(sched.strength_factor([time_s])[0])
    variance = power * factor[:, None, None]
    return BoilingModel(
        alpha=alpha,
        sigma2=(1.0 - magnitude**2) * variance,
        variance=variance,
        dt=run.dt,
        grid_diameter_m=run.grid_diameter_m,
        screen_n=run.n,
        layers=run.layers,
    )
