"""Margins and rejection of every mode of a predictor, as maps."""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.validation import check_int
from ..predictors.base import BasePredictor, ModeLike, Predictor
from ..transforms.fourier import mode_index, wind_frequency_hz
from ..transforms.grid import GridName, ModeGrid
from .filters import _Bank, _check_freqs, _check_gain, _Filter, _filter_of, _lag_of
from .margins import StabilityMargins, _margins_batch

__all__ = ["MarginMap", "RejectionMap", "margin_map", "rejection_map", "wind_rejection_map"]


# Modes evaluated together in the margin maps: bounds the (modes, grid) complex temporaries
# to ~100 MB at the default grid.
_MODE_CHUNK = 256


# --------------------------------------------------------------------------------------
# Maps over all modes
# --------------------------------------------------------------------------------------
def _all_modes(
    p: Predictor, grid: GridName
) -> tuple[list[ModeLike], tuple[int, ...], float | None]:
    """Modes to query, in FFT layout order for Screens; the map shape; the grid side (m).

    For Screens the modes are those of ``grid``: the screen's own (default) or the
    predictor's model grid (:attr:`~lqgfourier.BasePredictor.mode_grid_`; PFC's padded
    grid), whose side in metres gives the wind frequencies of
    :func:`wind_rejection_map`.
    """
    kind = getattr(p, "kind_", None)
    shape = getattr(p, "frame_shape_", None)
    if kind is None or shape is None:
        raise ValueError(
            f"p must be a fitted predictor (call fit first); {type(p).__name__} has no kind_"
        )
    if kind == "modes":
        return list(range(shape[0])), (shape[0],), None
    mode_grid = getattr(p, "mode_grid_", None) if isinstance(p, BasePredictor) else None
    if mode_grid is None:
        mode_grid = ModeGrid.identity(shape[0], float(getattr(p, "diameter_", 0.0)))
    modes: list[ModeLike] = list(mode_grid.modes(grid=grid))
    if grid == "screen":
        return modes, (mode_grid.n, mode_grid.n), mode_grid.diameter_m
    return modes, (mode_grid.size, mode_grid.size), mode_grid.grid_diameter_m


def _iter_filters(
    p: Predictor, modes: Sequence[ModeLike], progress: bool, grid: GridName
) -> Iterator[_Filter]:
    from tqdm.auto import tqdm

    for mode in tqdm(modes, desc="transfer functions", disable=not progress, leave=False):
        yield _filter_of(p, mode, grid)


def _unique_filters(filters: list[_Filter]) -> tuple[list[_Filter], np.ndarray]:
    """Distinct filters and, for each input, the index of its copy (integrators give the
    same filter on every mode, which is then analysed once)."""
    seen: dict[tuple[Any, ...], int] = {}
    unique: list[_Filter] = []
    index = np.empty(len(filters), dtype=int)
    for i, f in enumerate(filters):
        key = (
            f.num.tobytes(),
            f.den.tobytes(),
            f.poles.tobytes(),
            f.residues.tobytes(),
            f.is_complex,
            f.dt,
        )
        if key not in seen:
            seen[key] = len(unique)
            unique.append(f)
        index[i] = seen[key]
    return unique, index


@dataclass(frozen=True, eq=False)
class MarginMap:
    """Stability margins of every mode (fields as in :class:`StabilityMargins`).

    Arrays have shape ``(n, n)`` in numpy's FFT layout (``[l % n, k % n]``, docs/conventions.rst)
    for Screens and ``(n_modes,)`` for Modes.

    Attributes
    ----------
    gain_margin, phase_margin_deg, modulus_margin : ndarray
        Per-mode margins.
    gain_crossover_hz, phase_crossover_hz, modulus_crossover_hz : ndarray
        Per-mode frequencies, Hz.
    gain_margin_upper, gain_margin_lower, spectral_radius, delay_margin_frames : ndarray
        Per-mode gain limits, largest closed-loop pole modulus and delay margin.
    stable : ndarray of bool
        Per-mode closed-loop stability from the poles.
    dm_gain : float
        DM gain the margins refer to.
    kind : {"screens", "modes"}
        Layout of the arrays.
    name : str
        Label of the predictor.
    """

    gain_margin: np.ndarray
    phase_margin_deg: np.ndarray
    modulus_margin: np.ndarray
    gain_crossover_hz: np.ndarray
    phase_crossover_hz: np.ndarray
    stable: np.ndarray
    gain_margin_upper: np.ndarray
    gain_margin_lower: np.ndarray
    modulus_crossover_hz: np.ndarray
    spectral_radius: np.ndarray
    delay_margin_frames: np.ndarray
    dm_gain: float
    kind: str
    name: str

    @property
    def n_unstable(self) -> int:
        """Number of modes whose closed loop is unstable."""
        return int((~self.stable).sum())

    def at(self, mode: ModeLike) -> StabilityMargins:
        """The margins of one mode.

        Parameters
        ----------
        mode : (k, l) or int
            A Fourier mode of the map's grid, or a column index for Modes.

        Returns
        -------
        StabilityMargins
        """
        if self.kind == "modes":
            index: Any = check_int(mode, "mode", minimum=0)
        else:
            if not (isinstance(mode, tuple) and len(mode) == 2):
                raise ValueError(f"mode must be a Fourier mode (k, l), got {mode!r}")
            n = self.stable.shape[0]
            index = (mode[1] % n, mode[0] % n)
        values = {
            name: getattr(self, name)[index].item()
            for name in StabilityMargins.__dataclass_fields__
            if name != "dm_gain"
        }
        return StabilityMargins(**values, dm_gain=self.dm_gain)


def margin_map(
    p: Predictor,
    *,
    dm_gain: float = 1.0,
    n_grid: int = 2048,
    name: str | None = None,
    progress: bool = False,
    grid: GridName = "screen",
) -> MarginMap:
    """Stability margins of a fitted predictor on every mode, vectorised.

    Parameters
    ----------
    p : Predictor
        A fitted predictor.
    dm_gain : float, optional
        DM/WFS gain ``g`` (default 1).
    n_grid : int, optional
        Uniform frequency points over the circle before the refinement (default 2048).
    name : str, optional
        Label (default: the class name).
    progress : bool, optional
        Show a progress bar over the modes' transfer functions.
    grid : {"screen", "model"}, optional
        Map the screen's modes (default) or those of the predictor's model grid.

    Returns
    -------
    MarginMap

    Notes
    -----
    Every mode's filter comes from :meth:`~lqgfourier.BasePredictor.filter_system` (PFC:
    an exact state space), or ``p.transfer_function`` for other predictors.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> screens = lf.Screens(np.zeros((4, 8, 8)), dt=5e-4, diameter=8.0)
    >>> p = lf.LeakyIntegrator(gain=0.4, lag=2).fit(screens)
    >>> m = lf.margin_map(p)
    >>> m.gain_margin.shape, float(np.round(m.gain_margin.max(), 9)), m.n_unstable
    ((8, 8), 2.5, 0)
    """
    dm_gain = _check_gain(dm_gain)
    n_grid = check_int(n_grid, "n_grid", minimum=16)
    lag = _lag_of(p)
    modes, shape, _ = _all_modes(p, grid)
    unique, index = _unique_filters(list(_iter_filters(p, modes, progress, grid)))
    bank = _Bank.of(unique)
    parts: dict[str, list[np.ndarray]] = {}
    for start in range(0, len(bank), _MODE_CHUNK):
        out = _margins_batch(bank.take(slice(start, start + _MODE_CHUNK)), lag, dm_gain, n_grid)
        for key, value in out.items():
            parts.setdefault(key, []).append(value)
    arrays = {key: np.concatenate(v)[index].reshape(shape) for key, v in parts.items()}
    return MarginMap(
        **arrays,
        dm_gain=dm_gain,
        kind=getattr(p, "kind_", "screens"),
        name=name or type(p).__name__,
    )


@dataclass(frozen=True, eq=False)
class RejectionMap:
    """The rejection of every mode at one frequency per mode.

    Attributes
    ----------
    rejection : ndarray, complex
        ``R`` of each mode at ``freq_hz``; shape ``(n, n)`` in FFT layout for Screens,
        ``(n_modes,)`` for Modes.
    freq_hz : ndarray
        The frequency (Hz) at which each mode was evaluated.
    wind : (float, float) or None
        ``(vx, vy)`` in m/s for a frozen-flow map (:func:`wind_rejection_map`).
    kind : {"screens", "modes"}
        Layout of the arrays.
    name : str
        Label of the predictor.
    """

    rejection: np.ndarray
    freq_hz: np.ndarray
    wind: tuple[float, float] | None
    kind: str
    name: str

    @property
    def magnitude(self) -> np.ndarray:
        """``|R|``."""
        return np.abs(self.rejection)


def rejection_map(
    p: Predictor,
    freq_hz: Any,
    *,
    name: str | None = None,
    progress: bool = False,
    grid: GridName = "screen",
) -> RejectionMap:
    """Rejection ``R`` of every mode at a chosen frequency (or one frequency per mode).

    Parameters
    ----------
    p : Predictor
        A fitted predictor.
    freq_hz : float or ndarray
        Frequency in Hz, or an array of the map's shape (``(n, n)`` in FFT layout for
        Screens, ``(n_modes,)`` for Modes) with one frequency per mode.
    name : str, optional
        Label (default: the class name).
    progress : bool, optional
        Show a progress bar over the modes' transfer functions.
    grid : {"screen", "model"}, optional
        Map the screen's modes (default) or those of the predictor's model grid.

    Returns
    -------
    RejectionMap

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> p = lf.Integrator(lag=2).fit(lf.Screens(np.zeros((4, 4, 4)), dt=5e-4, diameter=8.0))
    >>> float(np.round(lf.rejection_map(p, 250.0).magnitude.max(), 12))  # |1 - exp(-i pi/2)|
    1.414213562373
    """
    return _rejection_map(p, freq_hz, name, progress, None, grid)


def _rejection_map(
    p: Predictor,
    freq_hz: Any,
    name: str | None,
    progress: bool,
    wind: tuple[float, float] | None,
    grid: GridName,
) -> RejectionMap:
    lag = _lag_of(p)
    modes, shape, _ = _all_modes(p, grid)
    freqs = _check_freqs(freq_hz)
    if freqs.ndim == 0:
        freqs = np.full(shape, float(freqs))
    if freqs.shape != shape:
        raise ValueError(
            f"freq_hz must be a scalar or an array of the map's shape {shape}, got {freqs.shape}"
        )
    bank = _Bank.of(list(_iter_filters(p, modes, progress, grid)))
    w = np.exp(-2j * np.pi * freqs.ravel() * bank.dt)
    h = bank.evaluate(np.arange(len(bank)), w)
    r = (1.0 - w**lag * h).reshape(shape)
    return RejectionMap(r, freqs, wind, getattr(p, "kind_", "screens"), name or type(p).__name__)


def wind_rejection_map(
    p: Predictor,
    vx: float,
    vy: float,
    *,
    name: str | None = None,
    progress: bool = False,
    grid: GridName = "screen",
) -> RejectionMap:
    """Rejection of a frozen-flow plane wave on every Fourier mode.

    A layer moving at ``(vx, vy)`` m/s puts mode ``(k, l)`` at
    ``nu = -(k vx + l vy) / D`` Hz (:func:`lqgfourier.transforms.wind_frequency_hz`); this
    is ``R`` of each mode at its own ``nu``, i.e. the residual of a travelling sinusoid of
    that mode relative to its amplitude.

    Parameters
    ----------
    p : Predictor
        A predictor fitted on Screens (``D`` is the side of ``grid``).
    vx, vy : float
        Wind velocity in m/s (the sign of docs/conventions.rst).
    name : str, optional
        Label (default: the class name).
    progress : bool, optional
        Show a progress bar over the modes' transfer functions.
    grid : {"screen", "model"}, optional
        Map the screen's modes (default) or those of the predictor's model grid.

    Returns
    -------
    RejectionMap
        Shape ``(n, n)`` in FFT layout.

    Examples
    --------
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> p = lf.Integrator(lag=2).fit(lf.Screens(np.zeros((4, 8, 8)), dt=5e-4, diameter=8.0))
    >>> m = lf.wind_rejection_map(p, 2.0, 13.5)
    >>> round(float(m.freq_hz[1, 0]), 4), m.rejection.shape  # mode (k, l) = (0, 1)
    (-1.6875, (8, 8))
    """
    if getattr(p, "kind_", None) != "screens":
        raise ValueError(
            "wind_rejection_map needs a predictor fitted on Screens (Fourier modes); "
            "use rejection_map for Modes"
        )
    vx = float(vx)
    vy = float(vy)
    if not (math.isfinite(vx) and math.isfinite(vy)):
        raise ValueError(f"vx and vy must be finite velocities in m/s, got {vx}, {vy}")
    _, shape, diameter = _all_modes(p, grid)
    index = mode_index(shape[0])
    k, l = np.meshgrid(index, index, indexing="xy")
    nu = wind_frequency_hz(k, l, vx, vy, diameter)  # type: ignore[arg-type]
    return _rejection_map(p, nu, name, progress, (vx, vy), grid)
