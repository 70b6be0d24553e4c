"""Modal telemetry from files: ``.npy``, ``.npz``, FITS, HDF5 and IDL ``.sav``."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..core.data import Modes
from ..core.validation import check_positive

__all__ = ["load_modes"]


_FITS_SUFFIXES = (".fits", ".fit", ".fts", ".fits.gz", ".fit.gz", ".fts.gz")


_HDF5_SUFFIXES = (".h5", ".hdf5", ".hdf", ".he5")


def _format_of(path: Path) -> str:
    name = path.name.lower()
    if name.endswith(".npy"):
        return "npy"
    if name.endswith(".npz"):
        return "npz"
    if name.endswith(_FITS_SUFFIXES):
        return "fits"
    if name.endswith(_HDF5_SUFFIXES):
        return "hdf5"
    if name.endswith(".sav"):
        return "sav"
    raise ValueError(
        f"cannot tell the format of {path.name}: use .npy, .npz, .fits, .h5/.hdf5 or "
        "an IDL .sav file"
    )


def _pick(available: Sequence[str], key: str | None, path: Path, what: str) -> str:
    if key is not None:
        if key not in available:
            raise ValueError(f"{path.name} has no {what} {key!r}; it has {list(available)}")
        return key
    if len(available) == 1:
        return available[0]
    raise ValueError(f"{path.name} holds several {what}s {list(available)}; choose one with key=")


def _read_npz(path: Path, key: str | None) -> Any:
    with np.load(path, allow_pickle=False) as archive:
        name = _pick(list(archive.files), key, path, "array")
        return archive[name]


def _read_fits(path: Path, key: str | None) -> Any:
    try:
        from astropy.io import fits
    except ImportError:
        raise ValueError(
            "reading FITS needs astropy: pip install astropy (it comes with hcipy)"
        ) from None
    with fits.open(path, memmap=False) as hdus:
        if key is not None:
            index: int | str = int(key) if key.isdigit() else key
            try:
                hdu = hdus[index]
            except (KeyError, IndexError):
                names = [h.name for h in hdus]
                raise ValueError(f"{path.name} has no HDU {key!r}; it has {names}") from None
        else:
            with_data = [h for h in hdus if getattr(h, "data", None) is not None]
            if not with_data:
                raise ValueError(f"{path.name} has no HDU with data")
            hdu = with_data[0]
        data = hdu.data
        if data is None:
            raise ValueError(f"HDU {key!r} of {path.name} holds no data")
        if getattr(data.dtype, "names", None):
            # A table HDU: one column per mode, in the table's order.
            return np.stack([np.asarray(data[name]) for name in data.dtype.names], axis=1)
        return np.array(data)


def _read_hdf5(path: Path, key: str | None) -> Any:
    try:
        import h5py
    except ImportError:
        raise ValueError("reading HDF5 needs h5py: pip install h5py") from None
    with h5py.File(path, "r") as handle:
        names: list[str] = []
        handle.visititems(
            lambda name, obj: names.append(name) if isinstance(obj, h5py.Dataset) else None
        )
        name = _pick(names, key.lstrip("/") if key else None, path, "dataset")
        return np.asarray(handle[name][()])


def _read_sav(path: Path, key: str | None) -> Any:
    from scipy.io import readsav

    try:
        content = readsav(str(path), python_dict=True)
    except Exception as error:  # scipy raises several kinds on a bad file
        raise ValueError(f"{path.name} is not a readable IDL .sav file: {error}") from None
    if key is None:
        return content[_pick(sorted(content), None, path, "variable")]
    # "b.dttcentroids" reaches a field of an IDL structure, as in Keck's telemetry files.
    head, *fields = key.lower().split(".")
    value = content[_pick(sorted(content), head, path, "variable")]
    for field in fields:
        names = [n.lower() for n in (getattr(value.dtype, "names", None) or ())]
        if field not in names:
            raise ValueError(f"{path.name}: {key!r} has no field {field!r}; it has {names}")
        value = value[value.dtype.names[names.index(field)]]
        if value.dtype == object and value.size == 1:
            value = value.flat[0]  # IDL structures come back as 1-record object arrays
    return value


def load_modes(
    path: str | os.PathLike[str],
    *,
    dt: float,
    key: str | None = None,
    names: Sequence[str] | None = None,
    unit: str = "nm",
    transpose: bool = False,
) -> Modes:
    """Load a modal time series from ``.npy``, ``.npz``, FITS, HDF5 or IDL ``.sav``.

    Parameters
    ----------
    path : path
        The file; its suffix picks the reader (``.npy``, ``.npz``, ``.fits``/``.fit``/
        ``.fts`` (optionally ``.gz``), ``.h5``/``.hdf5``/``.hdf``, ``.sav``).
    dt : float
        Frame time in seconds (files rarely record it).
    key : str, optional
        Which array: the ``.npz`` member, the FITS HDU (name or index), the HDF5
        dataset path, or the ``.sav`` variable (``"b.dttcentroids"`` for a structure
        field). Needed only when the file holds several.
    names : sequence of str, optional
        One name per mode.
    unit : str, optional
        Unit of the values (default ``"nm"``).
    transpose : bool, optional
        The file stores ``(n_modes, n_frames)``: transpose it.

    Returns
    -------
    Modes
        ``values`` of shape ``(n_frames, n_modes)`` (a 1-D array becomes one mode).

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        For an unknown suffix, a missing reader (astropy, h5py), an ambiguous or
        missing ``key``, an array that is not 1-D or 2-D, non-numeric or non-finite
        values, or ``dt <= 0``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from lqgfourier.telemetry import load_modes
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = pathlib.Path(tmp) / "tt.npy"
    ...     np.save(path, np.zeros((100, 2)))
    ...     m = load_modes(path, dt=1e-3, names=("tip", "tilt"), unit="arcsec")
    >>> m.n_frames, m.n_modes, m.unit
    (100, 2, 'arcsec')
    """
    path = Path(path)
    dt = check_positive(dt, "dt")
    if not path.is_file():
        raise FileNotFoundError(f"no such file: {path}")
    kind = _format_of(path)
    if kind == "npy":
        if key is not None:
            raise ValueError(f"key= does not apply to a .npy file ({path.name})")
        try:
            raw = np.load(path, allow_pickle=False)
        except ValueError as error:
            raise ValueError(f"{path.name} is not a readable .npy file: {error}") from None
    elif kind == "npz":
        raw = _read_npz(path, key)
    elif kind == "fits":
        raw = _read_fits(path, key)
    elif kind == "hdf5":
        raw = _read_hdf5(path, key)
    else:
        raw = _read_sav(path, key)
    values = np.asarray(raw)
    if values.dtype == object or not np.issubdtype(values.dtype, np.number):
        raise ValueError(
            f"{path.name}{'' if key is None else f'[{key}]'} is not a numeric array "
            f"(dtype {values.dtype}); choose a numeric array with key="
        )
    if transpose:
        values = values.T
    if values.ndim == 1:
        values = values[:, None]
    if values.ndim != 2:
        raise ValueError(
            f"{path.name} holds an array of shape {values.shape}; modal telemetry must be "
            "(n_frames, n_modes) or (n_frames,): select or reshape it first"
        )
    if names is None:
        return Modes(values, dt=dt, unit=unit)
    return Modes(values, dt=dt, names=tuple(names), unit=unit)
