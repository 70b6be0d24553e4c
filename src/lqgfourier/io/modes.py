"""Modal telemetry from files: ``.npy``, ``.npz``, FITS, HDF5 and IDL ``.sav``."""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..core.data import Modes
from ..core.validation import check_positive
from .npy import load_npy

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


def _unreadable(path: Path, what: str, error: BaseException | Warning | str) -> ValueError:
    detail = " ".join(str(error).split()) or type(error).__name__
    return ValueError(f"{path} is not a readable {what} file (truncated or corrupt?): {detail}")


def _read_npz(path: Path, key: str | None) -> Any:
    try:
        archive = np.load(path, allow_pickle=False)
    except Exception as error:  # BadZipFile, EOFError, pickled content, ...
        raise _unreadable(path, ".npz", error) from None
    if isinstance(archive, np.ndarray):  # a .npy file under a .npz name: its one array
        if key is not None:
            raise ValueError(f"{path.name} holds a single array (a .npy file); drop key=")
        return archive
    with archive:
        name = _pick(list(archive.files), key, path, "array")
        try:
            return archive[name]
        except Exception as error:  # a bad CRC or a cut-off member
            raise _unreadable(path, ".npz", error) from None


def _read_fits(path: Path, key: str | None) -> Any:
    try:
        from astropy.io import fits
    except ImportError:
        raise ValueError(
            "reading FITS needs astropy: pip install astropy (it comes with hcipy)"
        ) from None
    # astropy warns (and logs to stderr) about a truncated file, then may fail or not:
    # a warning that says so is an error here, the others are noise for the user.
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        array = _read_fits_hdus(fits, path, key)
    for warning in caught:
        if "truncat" in str(warning.message).lower():
            raise _unreadable(path, "FITS", warning.message)
    return array


def _read_fits_hdus(fits: Any, path: Path, key: str | None) -> Any:
    try:
        hdus = fits.open(path, memmap=False)
    except Exception as error:  # OSError, gzip errors, ValueError on odd headers
        raise _unreadable(path, "FITS", error) from None
    with hdus:
        if key is not None:
            index: int | str = int(key) if key.isdigit() else key
            try:
                hdu = hdus[index]
            except (KeyError, IndexError):
                names = [h.name for h in hdus]
                raise ValueError(f"{path.name} has no HDU {key!r}; it has {names}") from None
            except Exception as error:
                raise _unreadable(path, "FITS", error) from None
        else:
            hdu = None
        try:
            # Reading the data is where a truncated file fails (astropy reshapes it).
            if hdu is None:
                with_data = [h for h in hdus if getattr(h, "data", None) is not None]
                if not with_data:
                    raise _NoData
                hdu = with_data[0]
            data = hdu.data
            if data is not None and getattr(data.dtype, "names", None):
                # A table HDU: one column per mode, in the table's order.
                return np.stack([np.asarray(data[name]) for name in data.dtype.names], axis=1)
            array = None if data is None else np.array(data)
        except _NoData:
            raise ValueError(f"{path.name} has no HDU with data") from None
        except Exception as error:
            raise _unreadable(path, "FITS", error) from None
        if array is None:
            raise ValueError(f"HDU {key!r} of {path.name} holds no data")
        return array


class _NoData(Exception):
    """A FITS file without an HDU holding data."""


def _read_hdf5(path: Path, key: str | None) -> Any:
    try:
        import h5py
    except ImportError:
        raise ValueError("reading HDF5 needs h5py: pip install h5py") from None
    try:
        handle = h5py.File(path, "r")
    except Exception as error:  # h5py raises OSError for truncated or foreign files
        raise _unreadable(path, "HDF5", error) from None
    with handle:
        names: list[str] = []
        try:
            handle.visititems(
                lambda name, obj: names.append(name) if isinstance(obj, h5py.Dataset) else None
            )
        except Exception as error:
            raise _unreadable(path, "HDF5", error) from None
        name = _pick(names, key.lstrip("/") if key else None, path, "dataset")
        try:
            return np.asarray(handle[name][()])
        except Exception as error:
            raise _unreadable(path, "HDF5", error) from None


def _read_sav(path: Path, key: str | None) -> Any:
    from scipy.io import readsav

    try:
        content = readsav(str(path), python_dict=True)
    except Exception as error:  # scipy raises several kinds on a bad file
        raise _unreadable(path, "IDL .sav", error) from None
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
    transpose: bool | None = None,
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
        True: the file stores ``(n_modes, n_frames)``, transpose it; False: it stores
        ``(n_frames, n_modes)``. Default (None): ``(n_frames, n_modes)``, but an array
        with fewer rows than columns is refused as ambiguous (it is more often
        ``(n_modes, n_frames)`` telemetry than a few frames of many modes).

    Returns
    -------
    Modes
        ``values`` of shape ``(n_frames, n_modes)`` (a 1-D array becomes one mode).

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        Naming the file: an unknown suffix, a truncated or corrupt file, a missing
        reader (astropy, h5py), an ambiguous or missing ``key``, an array that is not
        1-D or 2-D, fewer frames than modes without ``transpose``, non-numeric or
        non-finite values, or ``dt <= 0``.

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
        # load_npy refuses truncated files and pickles, naming the file.
        raw = load_npy(path, mmap=False)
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
    if transpose not in (None, True, False):
        raise ValueError(f"transpose must be True, False or None, got {transpose!r}")
    if transpose:
        values = values.T
    if values.ndim == 1:
        values = values[:, None]
    if values.ndim != 2:
        raise ValueError(
            f"{path.name} holds an array of shape {values.shape}; modal telemetry must be "
            "(n_frames, n_modes) or (n_frames,): select or reshape it first"
        )
    if transpose is None and values.shape[0] < values.shape[1]:
        rows, columns = values.shape
        raise ValueError(
            f"{path.name} holds shape {values.shape}: {rows} frames of {columns} modes? "
            "Modal telemetry is (n_frames, n_modes): if the file stores (n_modes, "
            "n_frames) pass transpose=True (--transpose), if it really has fewer frames "
            "than modes pass transpose=False (--no-transpose)"
        )
    try:
        if names is None:
            return Modes(values, dt=dt, unit=unit)
        return Modes(values, dt=dt, names=names, unit=unit)  # type: ignore[arg-type]
    except ValueError as error:
        raise ValueError(f"{path}: {error}") from None
