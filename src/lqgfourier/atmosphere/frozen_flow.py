"""Frozen-flow phase screens from hcipy's infinite atmospheric layers."""

from __future__ import annotations

import contextlib
import math
import numbers
import os
import warnings
from collections.abc import Sequence
from dataclasses import asdict
from typing import Any

import numpy as np

from .. import io as lfio
from ..core.data import Screens, circular_mask
from ..core.interrupts import check_stop
from ..core.validation import SeedLike, as_generator, check_int, check_positive
from ..io.atomic import _size
from .cache import (
    _CACHE_VERSION,
    _cache_folder,
    _cache_key,
    _cache_lock,
    _read_cache,
    _remove_entry_temporaries,
)
from .profiles import CacheWarning, Layer, profile

__all__ = ["cached_frames", "simulate"]


def _layers_from(
    profile_arg: str | Sequence[Layer], rng: np.random.Generator
) -> tuple[Layer, ...]:
    if isinstance(profile_arg, str):
        return profile(profile_arg, seed=rng)
    layers = tuple(profile_arg)
    if not layers or not all(isinstance(layer, Layer) for layer in layers):
        raise ValueError(
            "profile must be a preset name or a non-empty sequence of lf.atmosphere.Layer"
        )
    return layers


def _build_atmosphere(
    layers: Sequence[Layer],
    *,
    n: int,
    diameter: float,
    r0: float,
    wavelength_nm: float,
    L0: float,
    rng: np.random.Generator,
) -> Any:
    import hcipy

    grid = hcipy.make_pupil_grid(n, diameter)
    cn2_total = hcipy.Cn_squared_from_fried_parameter(r0, wavelength_nm * 1e-9)
    weights = np.array([layer.cn2_weight for layer in layers])
    weights = weights / weights.sum()
    hc_layers = []
    for layer, weight in zip(layers, weights, strict=True):
        hc_layers.append(
            hcipy.InfiniteAtmosphericLayer(
                grid,
                cn2_total * weight,
                L0=L0,
                # hcipy moves the content towards -velocity: flip to the package's wind sign
                # (the conventions page, docs/conventions.rst).
                velocity=np.array([-layer.vx, -layer.vy]),
                height=layer.height_m,
                use_interpolation=True,
                seed=int(rng.integers(2**63)),
            )
        )
    return hcipy.MultiLayerAtmosphere(hc_layers, scintillation=False)


def _generate_into(
    out: np.ndarray, atmosphere: Any, *, dt: float, n: int, progress: bool, desc: str
) -> None:
    from tqdm.auto import tqdm

    # phase_for(1.0) is the achromatic screen 2 pi * OPD[m]; OPD in nm follows.
    to_nm = 1e9 / (2 * np.pi)
    for t in tqdm(range(out.shape[0]), desc=desc, unit="frame", disable=not progress):
        check_stop()
        atmosphere.evolve_until(t * dt)
        out[t] = np.asarray(atmosphere.phase_for(1.0)).reshape(n, n) * to_nm


def simulate(
    profile: str | Sequence[Layer],
    *,
    n_frames: int,
    seed: SeedLike = None,
    n: int = 48,
    diameter: float = 8.0,
    r0: float = 0.15,
    wavelength_nm: float = 500.0,
    dt: float = 5e-4,
    L0: float = 25.0,
    dtype: Any = np.float32,
    cache: bool | str | os.PathLike[str] = True,
    progress: bool = True,
) -> Screens:
    """Simulate frozen-flow phase screens with hcipy.

    Parameters
    ----------
    profile : str or sequence of Layer
        A preset (``"single-7"``, ``"single-14"``, ``"maunakea"``) or custom layers.
    n_frames : int
        Number of frames.
    seed : int, Generator or None
        Seeds the layer directions (``"maunakea"``) and every layer's screen. Only an
        ``int`` seed is cached (a Generator or None gives fresh, uncached screens).
    n : int, optional
        Grid side in pixels (study: 48).
    diameter : float, optional
        Grid side in metres, also the pupil diameter (study: 8 m).
    r0 : float, optional
        Fried parameter in metres at ``wavelength_nm`` for all layers together
        (study: 0.15 m at 500 nm).
    wavelength_nm : float, optional
        Wavelength at which ``r0`` is given, nm.
    dt : float, optional
        Time between frames, seconds (study: 0.5 ms).
    L0 : float, optional
        Outer scale in metres; must be finite (hcipy fails with ``inf``).
    dtype : numpy dtype, optional
        float32 (default) or float64.
    cache : bool or path, optional
        True: use :func:`~lqgfourier.atmosphere.cache_dir`; a path: use that folder;
        False: no cache. A cached run with at least ``n_frames`` frames serves any
        shorter request with the same parameters (the frames of a seeded run do not
        depend on its length). A read-only cache is read; what it lacks is simulated in
        memory, with a ``CacheWarning``. The whole file is reserved on disk before the
        first frame is simulated, and temporary files left by killed simulations are
        removed.
    progress : bool, optional
        Show a tqdm progress bar while generating.

    Returns
    -------
    Screens
        ``phase`` of shape ``(n_frames, n, n)`` in nm of OPD (a read-only memmap when
        cached), the circular pupil of ``diameter``, ``dt`` and ``diameter``.

    Raises
    ------
    ValueError
        For an unknown profile, a non-finite ``L0``, a negative seed, a cache path that
        is a file, or other bad parameters.
    OSError
        When the cache's disk has no room for the frames (before simulating them).
    MemoryError
        Without the cache, when the frames would not fit in the available memory
        (checked before simulating them).

    References
    ----------
    .. [Fowler2022] J. Fowler, M. van Kooten, R. Jensen-Clem, "Battle of the predictive
       wavefront controls", Proc. SPIE 12185 (2022).
    .. [Neyman2004] C. Neyman, "Atmospheric parameters for Mauna Kea", Keck AO note 303
       (2004).

    Examples
    --------
    >>> import lqgfourier as lf
    >>> s = lf.atmosphere.simulate("single-14", n_frames=4, n=16, seed=1, cache=False,
    ...                            progress=False)
    >>> s.phase.shape, s.phase.dtype.name, s.dt
    ((4, 16, 16), 'float32', 0.0005)
    """
    n_frames = check_int(n_frames, "n_frames", minimum=1)
    n = check_int(n, "n", minimum=2)
    diameter = check_positive(diameter, "diameter")
    r0 = check_positive(r0, "r0")
    wavelength_nm = check_positive(wavelength_nm, "wavelength_nm")
    dt = check_positive(dt, "dt")
    try:
        L0 = check_positive(L0, "L0")
    except ValueError:
        raise ValueError(
            f"L0 must be a finite outer scale in metres (hcipy fails with inf), got {L0!r}; "
            "use e.g. L0=25.0"
        ) from None
    try:
        dtype = np.dtype(dtype)
    except TypeError:
        raise ValueError(f"dtype must be float32 or float64, got {dtype!r}") from None
    if dtype not in (np.float32, np.float64):
        raise ValueError(f"dtype must be float32 or float64, got {dtype}")

    cacheable = (
        cache is not False and isinstance(seed, numbers.Integral) and not isinstance(seed, bool)
    )
    rng = as_generator(seed)
    folder = _cache_folder(cache) if cacheable else None
    layers = _layers_from(profile, rng)
    pupil = circular_mask(n, diameter, grid_diameter_m=diameter)
    desc = profile if isinstance(profile, str) else f"{len(layers)}-layer atmosphere"
    shape = (n_frames, n, n)

    def build() -> Any:
        # rng has made exactly the profile's draws so far, whatever the cache holds, so
        # cached and uncached runs of one seed give the same frames.
        return _build_atmosphere(
            layers, n=n, diameter=diameter, r0=r0, wavelength_nm=wavelength_nm, L0=L0, rng=rng
        )

    def in_memory() -> Screens:
        _check_memory(shape, dtype)
        phase = np.empty(shape, dtype=dtype)
        _generate_into(phase, build(), dt=dt, n=n, progress=progress, desc=desc)
        phase.flags.writeable = False  # ours alone: Screens need not copy it
        return Screens(phase, dt=dt, diameter=diameter, pupil=pupil)

    if folder is None:
        return in_memory()

    params = _cache_params(
        layers,
        seed,
        n=n,
        diameter=diameter,
        r0=r0,
        wavelength_nm=wavelength_nm,
        dt=dt,
        L0=L0,
        dtype=dtype,
    )
    path = folder / f"screens-{_cache_key(params)}.npy"
    with contextlib.suppress(OSError):  # a read-only cache is read, not written
        folder.mkdir(parents=True, exist_ok=True)
    # Temporary files of killed simulations (their writer's process is gone).
    lfio.remove_stale_temporaries(folder)
    # One process at a time per cache entry: a second process asking for the same screens
    # waits for the first to write them instead of generating them again, and never reads
    # a pair of frames and sidecar that another process is halfway through replacing.
    with _cache_lock(path) as writable:
        cached = _read_cache(path, params)
        if cached is not None and cached.n_frames >= n_frames:
            return cached[:n_frames]
        if not writable:
            warnings.warn(
                f"the screen cache {folder} is read-only (or missing and cannot be created) "
                "and does not hold these screens; simulating them without the cache",
                CacheWarning,
                stacklevel=2,
            )
            return in_memory()
        _remove_entry_temporaries(path)
        # A stale sidecar must never describe the new frames, even if writing stops halfway.
        lfio.sidecar_path(path).unlink(missing_ok=True)
        # The whole file is reserved before the first frame: a full disk is an OSError
        # with the size needed, not a crash an hour into the simulation.
        with lfio.stream_npy(path, shape, dtype=dtype) as phase:
            _generate_into(phase, build(), dt=dt, n=n, progress=progress, desc=desc)
        frames = lfio.load_npy(path, shape=shape, dtype=dtype)
        screens = Screens(frames, dt=dt, diameter=diameter, pupil=pupil)
        lfio.write_sidecar(screens, path, provenance=params)
    return screens


def _cache_params(
    layers: Sequence[Layer],
    seed: Any,
    *,
    n: int,
    diameter: float,
    r0: float,
    wavelength_nm: float,
    dt: float,
    L0: float,
    dtype: np.dtype,
) -> dict[str, Any]:
    """What a cache entry depends on: its key and the provenance in its sidecar."""
    return {
        "version": _CACHE_VERSION,
        "layers": [asdict(layer) for layer in layers],
        "seed": int(seed),
        "n": n,
        "diameter": diameter,
        "r0": r0,
        "wavelength_nm": wavelength_nm,
        "dt": dt,
        "L0": float(L0),
        "dtype": dtype.name,
    }


def cached_frames(
    profile: str | Sequence[Layer],
    *,
    seed: SeedLike,
    n: int = 48,
    diameter: float = 8.0,
    r0: float = 0.15,
    wavelength_nm: float = 500.0,
    dt: float = 5e-4,
    L0: float = 25.0,
    dtype: Any = np.float32,
    cache: bool | str | os.PathLike[str] = True,
) -> int:
    """How many frames of :func:`simulate` with these parameters the cache holds.

    Reads the entry's sidecar only (no checksum): a quick answer, e.g. to tell how much
    disk a simulation still needs before starting it.

    Parameters
    ----------
    profile, seed, n, diameter, r0, wavelength_nm, dt, L0, dtype, cache
        As in :func:`simulate`.

    Returns
    -------
    int
        The number of frames of the entry, 0 without one (or without an ``int`` seed,
        or with ``cache=False``).

    Examples
    --------
    >>> import tempfile
    >>> from lqgfourier.atmosphere.frozen_flow import cached_frames
    >>> cached_frames("single-14", seed=1, n=16, cache=tempfile.mkdtemp())
    0
    """
    if cache is False or isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
        return 0
    folder = _cache_folder(cache)
    layers = _layers_from(profile, as_generator(seed))
    params = _cache_params(
        layers,
        seed,
        n=check_int(n, "n", minimum=2),
        diameter=check_positive(diameter, "diameter"),
        r0=check_positive(r0, "r0"),
        wavelength_nm=check_positive(wavelength_nm, "wavelength_nm"),
        dt=check_positive(dt, "dt"),
        L0=check_positive(L0, "L0"),
        dtype=np.dtype(dtype),
    )
    path = folder / f"screens-{_cache_key(params)}.npy"
    try:
        meta = lfio.read_json(lfio.sidecar_path(path))
    except (OSError, ValueError):
        return 0
    if not isinstance(meta, dict) or meta.get("provenance") != params:
        return 0
    shape = meta.get("shape")
    return int(shape[0]) if isinstance(shape, list) and shape and isinstance(shape[0], int) else 0


def _available_memory() -> int | None:
    """Bytes of memory available to a new allocation, or None where unknown."""
    try:
        with open("/proc/meminfo") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        return None


def _check_memory(shape: tuple[int, ...], dtype: np.dtype) -> None:
    needed = math.prod(shape) * dtype.itemsize
    available = _available_memory()
    if available is not None and needed > available:
        raise MemoryError(
            f"{shape[0]} frames of {shape[1]}x{shape[2]} {dtype.name} need "
            f"{_size(needed)} of memory, {_size(available)} available; use the "
            "cache (an int seed and cache=True stream the frames to disk), fewer frames or "
            "a smaller grid"
        )
