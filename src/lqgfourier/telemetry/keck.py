"""The Keck tip/tilt telemetry (night n0088)."""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ..core.data import Modes
from ..core.validation import check_positive
from ..io.npy import load_npy
from .reconstruction import pseudo_open_loop

__all__ = [
    "KECK_DIR_ENV",
    "KECK_DT_S",
    "KECK_NAMES",
    "STUDY_KECK_FORMULA",
    "keck_directory",
    "load_keck",
    "shipped_keck_directory",
]


KECK_DIR_ENV = "LQGFOURIER_KECK_DIR"


"""Environment variable naming the folder of the Keck tip/tilt files."""


KECK_DT_S = 1e-3


"""Frame time of the Keck tip/tilt telemetry, seconds (1 kHz).

The data's README says "about 1 kHz" and records no exact rate; the source repository
(aditya-sengupta/tip-tilt-control) sets ``f_sampling = 1000`` Hz in its simulations of
the same loop, and its controller scripts that replay these files label the sample axis
"Time (ms)". Pass ``dt=`` to :func:`load_keck` if you know better.
"""


KECK_NAMES = ("tip", "tilt")


"""Column names of the Keck tip/tilt files."""


STUDY_KECK_FORMULA: dict[str, Any] = {"sign": -1, "gain": 0.6, "command_lag": 1}


"""The reference study's pseudo-open-loop settings, for data recorded like its own.

The study's Keck formula (Fowler et al. 2022, as quoted in the project's foundation
issue) has sign -1 and gain 0.6; here the gain multiplies the commands, as in
:func:`pseudo_open_loop`. The study identifies wind peaks on 484 = 22 x 22 Fourier modes
of its Keck data, so it used wavefront telemetry (Keck's ``.sav`` files hold a residual
wavefront and DM commands in other units, e.g. ``a.residualwavefront`` and
``a.dmcommand``, readable with :func:`load_modes`), where a gain converting command
units is needed. The shipped tip/tilt files follow another convention (``sign=+1,
gain=1``): pass ``**STUDY_KECK_FORMULA`` only to data recorded like the study's.
"""


_KECK_FILES = {"open_loop": "OpenLoop", "residual": "Centroid", "commands": "Commands"}


def shipped_keck_directory() -> Path:
    """Folder of the Keck tip/tilt files shipped inside the package.

    Returns
    -------
    pathlib.Path
        ``lqgfourier/telemetry/data``, found with :mod:`importlib.resources`; it holds
        the three ``.npy`` files of night n0088, their ``LICENSE`` (MIT) and a
        ``README.md`` with their source and checksums.

    Examples
    --------
    >>> from lqgfourier.telemetry import shipped_keck_directory
    >>> (shipped_keck_directory() / "OpenLoop_n0088.npy").is_file()
    True
    """
    data = resources.files("lqgfourier.telemetry") / "data"
    if isinstance(data, Path):
        return data
    # An installation that is not a plain folder (a zip): extract the files once, for the
    # life of the process, since load_npy reads paths.
    return _extracted(data)


def _extracted(data: Any) -> Path:
    import atexit
    import contextlib

    stack = contextlib.ExitStack()
    atexit.register(stack.close)
    return Path(stack.enter_context(resources.as_file(data)))


def keck_directory(directory: str | os.PathLike[str] | None = None) -> Path:
    """Folder of the Keck tip/tilt telemetry.

    Parameters
    ----------
    directory : path, optional
        Use this folder. Without it: ``$LQGFOURIER_KECK_DIR`` if set, else the copy of
        night n0088 shipped with the package (:func:`shipped_keck_directory`).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    FileNotFoundError
        If the folder does not exist, with how to point at the data.
    """
    hint = (
        f"set {KECK_DIR_ENV}=/path/to/keck_tt or pass directory= "
        "(the folder holding Centroid_n0088.npy, Commands_n0088.npy, OpenLoop_n0088.npy)"
    )
    if directory is not None:
        path = Path(directory).expanduser()
        if not path.is_dir():
            raise FileNotFoundError(f"Keck telemetry folder {path} does not exist; {hint}")
        return path
    env = os.environ.get(KECK_DIR_ENV)
    if env:
        path = Path(env).expanduser()
        if not path.is_dir():
            raise FileNotFoundError(
                f"{KECK_DIR_ENV}={env} is not a folder; point it at the keck_tt folder"
            )
        return path
    path = shipped_keck_directory()
    if not path.is_dir():
        raise FileNotFoundError(
            f"the package's copy of the Keck telemetry ({path}) is missing: reinstall "
            f"lqgfourier, or {hint}"
        )
    return path


def _read_keck(folder: Path, stem: str, night: str) -> np.ndarray:
    path = folder / f"{stem}_{night}.npy"
    if not path.is_file():
        available = sorted(p.name for p in folder.glob("*.npy"))
        raise FileNotFoundError(
            f"no Keck file {path.name} in {folder} (has {available}); check night= and the folder"
        )
    # load_npy names the file and refuses truncated files and pickles (np.load would
    # raise EOFError on an empty file).
    array = load_npy(path, mmap=False)
    if not np.issubdtype(array.dtype, np.number) or np.issubdtype(array.dtype, np.complexfloating):
        raise ValueError(f"{path} holds {array.dtype} values, expected real numbers")
    if array.ndim != 2 or array.shape[1] != len(KECK_NAMES):
        raise ValueError(f"{path} has shape {array.shape}, expected (n_frames, 2) for (tip, tilt)")
    # The Centroid and Commands files are big-endian float32: convert to native float64
    # so sums are exact to float32 rounding and numerical code sees native order.
    return array.astype(np.float64)


def load_keck(
    directory: str | os.PathLike[str] | None = None,
    *,
    night: str = "n0088",
    signal: Literal["open_loop", "residual", "commands"] = "open_loop",
    dt: float = KECK_DT_S,
    sign: int | None = None,
    gain: float | None = None,
    command_lag: int | None = None,
) -> Modes:
    """Load the Keck II tip/tilt telemetry as :class:`~lqgfourier.Modes` in arcsec.

    Parameters
    ----------
    directory : path, optional
        Folder of the files (see :func:`keck_directory` for the default).
    night : str, optional
        Night tag in the file names (default ``"n0088"``).
    signal : {"open_loop", "residual", "commands"}, optional
        ``"open_loop"`` (default): the pseudo-open-loop disturbance, ``n_frames - 1``
        frames, frame ``i`` aligned with residual frame ``i + 1``; ``"residual"``: the
        on-sky residual under the Keck integrator (``Centroid``); ``"commands"``: the
        tip/tilt mirror commands.
    dt : float, optional
        Frame time in seconds (default :data:`KECK_DT_S`, 1 ms).
    sign, gain, command_lag : optional
        For ``signal="open_loop"`` only: if any is given, the open loop is rebuilt from
        ``Centroid`` and ``Commands`` by :func:`pseudo_open_loop` with these values
        (the others at their defaults); otherwise the shipped ``OpenLoop`` file is read
        (or, if absent, rebuilt with the defaults, which reproduce it).

    Returns
    -------
    Modes
        ``values[t, 0]`` tip and ``values[t, 1]`` tilt in arcsec, ``names=("tip",
        "tilt")``, ``unit="arcsec"``.

    Raises
    ------
    FileNotFoundError
        If the folder or a file is missing (the message says how to point at the data).
    ValueError
        For an unknown ``signal``, options that do not apply, or a file of the wrong
        shape.

    Examples
    --------
    >>> from lqgfourier.telemetry import load_keck
    >>> ol = load_keck()  # the copy shipped with the package, or $LQGFOURIER_KECK_DIR
    >>> ol.n_frames, ol.names, ol.unit
    (35805, ('tip', 'tilt'), 'arcsec')
    """
    if signal not in _KECK_FILES:
        raise ValueError(f"signal must be one of {sorted(_KECK_FILES)}, got {signal!r}")
    rebuild_options = {
        k: v
        for k, v in {"sign": sign, "gain": gain, "command_lag": command_lag}.items()
        if v is not None
    }
    if rebuild_options and signal != "open_loop":
        raise ValueError(
            f"{', '.join(rebuild_options)} apply to signal='open_loop' only, got signal={signal!r}"
        )
    dt = check_positive(dt, "dt")
    folder = keck_directory(directory)
    if signal != "open_loop":
        values = _read_keck(folder, _KECK_FILES[signal], night)
        return Modes(values, dt=dt, names=KECK_NAMES, unit="arcsec")
    if not rebuild_options and (folder / f"OpenLoop_{night}.npy").is_file():
        values = _read_keck(folder, "OpenLoop", night)
        return Modes(values, dt=dt, names=KECK_NAMES, unit="arcsec")
    residual = _read_keck(folder, "Centroid", night)
    commands = _read_keck(folder, "Commands", night)
    values = pseudo_open_loop(
        residual,
        commands,
        sign=1 if sign is None else sign,
        gain=1.0 if gain is None else gain,
        command_lag=1 if command_lag is None else command_lag,
    )
    return Modes(values, dt=dt, names=KECK_NAMES, unit="arcsec")
