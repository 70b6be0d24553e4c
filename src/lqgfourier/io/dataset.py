"""Data sets on disk: frames in ``.npy`` with a JSON sidecar of their metadata."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..core.data import DataSet, Modes, Screens
from .atomic import PathLike, _json_default, _with_path, atomic_write_json, read_json
from .npy import file_sha256, load_npy, stream_npy

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "load_dataset",
    "save_dataset",
    "sidecar_path",
    "write_sidecar",
]


FORMAT_NAME = "lqgfourier-dataset"


"""Value of the sidecar's ``"format"`` key."""


FORMAT_VERSION = 1


"""Version of the sidecar layout; bumped when a reader could misread older files."""


def _frames_path(path: PathLike) -> Path:
    path = Path(path)
    if path.suffix == ".json":
        path = path.with_suffix(".npy")
    elif path.suffix != ".npy":
        path = path.with_name(path.name + ".npy")
    return path


def sidecar_path(path: PathLike) -> Path:
    """The JSON sidecar of a data set: ``NAME.npy`` -> ``NAME.json``.

    Parameters
    ----------
    path : str or path-like
        The frames (``.npy``) or sidecar path, or the data set's path without suffix.

    Returns
    -------
    pathlib.Path

    Examples
    --------
    >>> from lqgfourier.io import sidecar_path
    >>> sidecar_path("runs/single-14.npy").as_posix()
    'runs/single-14.json'
    """
    return _frames_path(path).with_suffix(".json")


def _encode_pupil(pupil: np.ndarray) -> list[str] | None:
    if pupil.all():
        return None
    return ["".join("1" if v else "0" for v in row) for row in pupil]


def _decode_pupil(rows: Any, n: int, where: Path) -> np.ndarray | None:
    if rows is None:
        return None
    if (
        not isinstance(rows, list)
        or len(rows) != n
        or not all(isinstance(r, str) and len(r) == n and set(r) <= {"0", "1"} for r in rows)
    ):
        raise ValueError(
            f"{where} is corrupt: 'pupil' must be {n} strings of {n} '0'/'1' characters"
        )
    return np.array([[c == "1" for c in row] for row in rows], dtype=bool)


def save_dataset(
    data: DataSet,
    path: PathLike,
    *,
    provenance: Mapping[str, Any] | None = None,
) -> Path:
    """Save :class:`~lqgfourier.Screens` or :class:`~lqgfourier.Modes` to disk atomically.

    Parameters
    ----------
    data : Screens or Modes
        The data set; a memory-mapped one is copied in blocks, never loaded whole.
    path : str or path-like
        ``NAME.npy`` (``.npy`` is appended to another name); the sidecar is
        ``NAME.json``. The folder is created if missing.
    provenance : mapping, optional
        JSON-serialisable description of where the data came from (e.g. the simulation
        parameters and seed), stored in the sidecar and returned by
        :func:`load_dataset` in ``info``.

    Returns
    -------
    pathlib.Path
        The path of the ``.npy`` file.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> from lqgfourier.io import load_dataset, save_dataset
    >>> s = lf.Screens(np.ones((5, 8, 8), np.float32), dt=5e-4, diameter=8.0,
    ...                pupil=lf.circular_mask(8, 8.0, grid_diameter_m=8.0))
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     p = save_dataset(s, pathlib.Path(tmp) / "run", provenance={"seed": 1})
    ...     back = load_dataset(p)
    ...     p.name, back.n_frames, back.dt, bool((back.pupil == s.pupil).all())
    ('run.npy', 5, 0.0005, True)
    """
    meta = _sidecar_fields(data, provenance)
    frames = _frames_path(path)
    sidecar = frames.with_suffix(".json")
    try:
        frames.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise _with_path(error, frames) from None
    array = data.array
    writer = stream_npy(frames, array.shape, dtype=array.dtype)
    try:
        out = writer.array
        block = max(1, (64 << 20) // max(1, array[:1].nbytes))
        for start in range(0, array.shape[0], block):
            out[start : start + block] = array[start : start + block]
    except BaseException:
        writer.abort()
        raise

    def describe(tmp: Path) -> None:
        load_npy(tmp, shape=tuple(meta["shape"]), dtype=meta["dtype"])
        meta["sha256"] = file_sha256(tmp)
        # An old sidecar must never describe the new frames: it goes just before they
        # replace the old ones, so a failed or interrupted save leaves the old pair whole.
        sidecar.unlink(missing_ok=True)

    writer.commit(before_replace=describe)
    atomic_write_json(sidecar, meta)
    return frames


def _sidecar_fields(data: DataSet, provenance: Mapping[str, Any] | None) -> dict[str, Any]:
    if not isinstance(data, Screens | Modes):
        raise ValueError(f"data must be Screens or Modes, got {type(data).__name__}")
    meta: dict[str, Any] = {"format": FORMAT_NAME, "format_version": FORMAT_VERSION}
    if isinstance(data, Screens):
        meta.update(
            kind="screens",
            dt=data.dt,
            diameter=data.diameter,
            unit="nm",
            pupil=_encode_pupil(data.pupil),
        )
    else:
        meta.update(kind="modes", dt=data.dt, names=list(data.names), unit=data.unit)
    meta.update(shape=list(data.array.shape), dtype=data.array.dtype.str)
    meta["provenance"] = dict(provenance or {})
    meta["lqgfourier_version"] = _package_version()
    # Serialise first so an unserialisable provenance fails before anything is touched.
    try:
        json.dumps(meta, allow_nan=False, default=_json_default)
    except (TypeError, ValueError) as error:
        raise ValueError(f"provenance must be JSON-serialisable: {error}") from error
    return meta


def _write_sidecar_fields(frames: Path, meta: dict[str, Any]) -> Path:
    load_npy(frames, shape=tuple(meta["shape"]), dtype=meta["dtype"])
    meta["sha256"] = file_sha256(frames)
    return atomic_write_json(frames.with_suffix(".json"), meta)


def write_sidecar(
    data: DataSet, path: PathLike, *, provenance: Mapping[str, Any] | None = None
) -> Path:
    """Write the JSON sidecar of frames already on disk (e.g. filled by :func:`stream_npy`).

    Together, :func:`stream_npy` and :func:`write_sidecar` do what :func:`save_dataset`
    does without holding the frames in memory first: stream the frames into place,
    wrap the memory-mapped result in ``Screens`` / ``Modes``, then describe it.

    Parameters
    ----------
    data : Screens or Modes
        The data set whose frames are the file at ``path`` (dt, diameter, pupil, names
        and unit are taken from it).
    path : str or path-like
        The ``.npy`` file of the frames.
    provenance : mapping, optional
        JSON-serialisable description, as in :func:`save_dataset`.

    Returns
    -------
    pathlib.Path
        The sidecar's path, :func:`sidecar_path` of ``path``.

    Raises
    ------
    ValueError
        If the file at ``path`` is corrupt or its shape or dtype differ from ``data``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> import lqgfourier as lf
    >>> from lqgfourier.io import load_dataset, load_npy, stream_npy, write_sidecar
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = pathlib.Path(tmp) / "big.npy"
    ...     with stream_npy(path, (3, 4, 4)) as out:
    ...         out[:] = 1.0
    ...     s = lf.Screens(load_npy(path), dt=5e-4, diameter=8.0)
    ...     side = write_sidecar(s, path, provenance={"seed": 0})
    ...     side.name, load_dataset(path, verify=True).n_frames
    ('big.json', 3)
    """
    meta = _sidecar_fields(data, provenance)
    return _write_sidecar_fields(_frames_path(path), meta)


def _package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("lqgfourier")
    except PackageNotFoundError:  # a source tree without installation
        return "0+unknown"


def _require(meta: Mapping[str, Any], key: str, kind: type | tuple[type, ...], where: Path) -> Any:
    if key not in meta:
        raise ValueError(f"{where} is corrupt: the sidecar has no {key!r}")
    value = meta[key]
    if not isinstance(value, kind) or isinstance(value, bool):
        raise ValueError(f"{where} is corrupt: {key!r} has the wrong type ({value!r})")
    return value


def load_dataset(path: PathLike, *, mmap: bool = True, verify: bool = False) -> Screens | Modes:
    """Load a data set written by :func:`save_dataset`.

    Parameters
    ----------
    path : str or path-like
        The ``.npy`` file, its ``.json`` sidecar, or the name without suffix.
    mmap : bool, optional
        Memory-map the frames read-only (default) instead of reading them into RAM.
    verify : bool, optional
        Check the SHA-256 of the frames against the sidecar (reads the whole file).

    Returns
    -------
    Screens or Modes
        As saved; the sidecar's provenance is not part of the data set, read it with
        :func:`read_json` on :func:`sidecar_path`.

    Raises
    ------
    FileNotFoundError
        If the frames or the sidecar are missing.
    ValueError
        If either file is corrupt, they do not match each other (shape, dtype,
        checksum), or the sidecar is of an unknown format.
    """
    frames = _frames_path(path)
    sidecar = frames.with_suffix(".json")
    if not frames.is_file():
        raise FileNotFoundError(f"no such data file: {frames}")
    if not sidecar.is_file():
        raise FileNotFoundError(
            f"{frames} has no sidecar {sidecar.name} (with dt, diameter, pupil); was it "
            "written by lqgfourier (save_dataset / 'lqgfourier simulate')? For a bare "
            "array use lqgfourier.telemetry.load_modes(path, dt=...)"
        )
    meta = read_json(sidecar)
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME:
        raise ValueError(f"{sidecar} is not an lqgfourier data-set sidecar")
    version = meta.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise ValueError(
            f"{sidecar} has format_version {version!r}; this lqgfourier reads up to "
            f"{FORMAT_VERSION}: upgrade lqgfourier"
        )
    shape = tuple(_require(meta, "shape", list, sidecar))
    try:
        dtype = np.dtype(_require(meta, "dtype", str, sidecar))
    except TypeError as error:
        raise ValueError(f"{sidecar} is corrupt: bad dtype ({error})") from None
    try:
        array = load_npy(frames, mmap=mmap, shape=shape, dtype=dtype)
        # Read into RAM, the array is ours alone: read-only, Screens / Modes need not copy it.
        array.flags.writeable = False
    except ValueError as error:
        raise ValueError(
            f"{error} (the frames do not match their sidecar {sidecar.name})"
        ) from None
    if verify:
        expected = meta.get("sha256")
        if expected != file_sha256(frames):
            raise ValueError(
                f"{frames} does not match the checksum in {sidecar.name}: the file is "
                "corrupt or was replaced; write it again"
            )
    kind = meta.get("kind")
    dt = _require(meta, "dt", (int, float), sidecar)
    try:
        if kind == "screens":
            if len(shape) != 3:
                raise ValueError(f"{sidecar} is corrupt: screens need a 3-D shape, got {shape}")
            diameter = _require(meta, "diameter", (int, float), sidecar)
            pupil = _decode_pupil(meta.get("pupil"), shape[1], sidecar)
            if pupil is None:
                return Screens(array, dt=dt, diameter=diameter)
            return Screens(array, dt=dt, diameter=diameter, pupil=pupil)
        if kind == "modes":
            names = _require(meta, "names", list, sidecar)
            unit = _require(meta, "unit", str, sidecar)
            return Modes(array, dt=dt, names=tuple(names), unit=unit)
    except ValueError as error:
        if str(sidecar) in str(error):
            raise
        # The frames or the sidecar hold values Screens / Modes refuse (NaN, dt <= 0, ...).
        raise ValueError(f"{frames} (with {sidecar.name}): {error}") from None
    raise ValueError(f"{sidecar} is corrupt: unknown kind {kind!r} (expected screens or modes)")
