"""Atomic file writes: a temporary file in the same folder, fsync, then ``os.replace``.

Each temporary file is named after its destination and its writer,
``.NAME.PID@HOST.RANDOM.tmp``, so that one left behind by a killed process is recognised
and removed at the next write (:func:`remove_stale_temporaries`).
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import shutil
import socket
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "atomic_save_npy",
    "atomic_write_json",
    "atomic_write_text",
    "read_json",
    "remove_stale_temporaries",
]


PathLike = str | os.PathLike[str]


def _file_mode() -> int:
    # mkstemp creates files 0600; a saved data set should get the usual umask-based mode.
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


_NO_SPACE = {errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC)}


# .NAME.PID@HOST.RANDOM.tmp; mkstemp's RANDOM is 8 characters of [a-z0-9_].
_TEMP_NAME = re.compile(r"^\.(?P<target>.+)\.(?P<pid>\d+)@(?P<host>.+)\.(?P<rand>\w+)\.tmp$")


def _host() -> str:
    return re.sub(r"[^\w.-]", "_", socket.gethostname() or "localhost")


def _temp_path(path: Path) -> Path:
    # Same folder as the destination: os.replace is atomic only within one file system.
    remove_stale_temporaries(path.parent, target=path.name)
    prefix = f".{path.name}.{os.getpid()}@{_host()}."
    try:
        fd, name = tempfile.mkstemp(dir=path.parent, prefix=prefix, suffix=".tmp")
    except OSError as error:
        raise _with_path(error, path) from None
    os.close(fd)
    return Path(name)


def _pid_alive(pid: int) -> bool:
    if os.name == "nt":  # os.kill would terminate the process there: never guess
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # e.g. EPERM: the process exists but belongs to someone else
        return True
    return True


def remove_stale_temporaries(folder: PathLike, *, target: str | None = None) -> list[Path]:
    """Delete the temporary files that killed writers of this package left in ``folder``.

    A temporary file is stale when its name says it was written by a process of this
    host that no longer runs. Files of live processes, of other hosts (a shared folder)
    and files of other names are left alone.

    Parameters
    ----------
    folder : str or path-like
        The folder to clean; a missing folder has nothing to clean.
    target : str, optional
        Only the temporary files of this destination name (e.g. ``"run.npy"``).

    Returns
    -------
    list of pathlib.Path
        The files deleted.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from lqgfourier.io import remove_stale_temporaries
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> dead = folder / ".run.npy.999999999@nohost.abcdefgh.tmp"  # another host: kept
    >>> _ = dead.write_bytes(b"")
    >>> remove_stale_temporaries(folder)
    []
    """
    folder = Path(folder)
    try:
        names = [entry.name for entry in os.scandir(folder) if entry.name.endswith(".tmp")]
    except OSError:  # missing, not a folder, unreadable: nothing we may clean
        return []
    host = _host()
    removed = []
    for name in names:
        match = _TEMP_NAME.match(name)
        if match is None or match["host"] != host:
            continue
        if target is not None and match["target"] != target:
            continue
        if _pid_alive(int(match["pid"])):
            continue
        with contextlib.suppress(OSError):  # gone already, or a read-only folder
            (folder / name).unlink()
            removed.append(folder / name)
    return removed


def _size(n_bytes: float) -> str:
    for unit in ("bytes", "kB", "MB", "GB", "TB", "PB"):
        if abs(n_bytes) < 1000 or unit == "PB":
            return f"{n_bytes:.0f} {unit}" if unit == "bytes" else f"{n_bytes:.3g} {unit}"
        n_bytes /= 1000
    raise AssertionError("unreachable")


def _free_bytes(folder: Path) -> int | None:
    for candidate in (folder, *folder.parents):
        if candidate.is_dir():
            try:
                return shutil.disk_usage(candidate).free
            except OSError:
                return None
    return None


def _with_path(error: OSError, path: Path, needed: int | None = None) -> OSError:
    """``error`` with a message naming ``path`` (and, for a full disk, the space)."""
    if error.errno in _NO_SPACE:
        free = _free_bytes(path.parent)
        sizes = []
        if needed is not None:
            sizes.append(f"needs {_size(needed)}")
        if free is not None:
            sizes.append(f"{_size(free)} free")
        detail = f" ({', '.join(sizes)})" if sizes else ""
        message = (
            f"no space left on the device of {path.parent} to write {path.name}{detail}; "
            "free some space or write to another folder"
        )
        return OSError(error.errno, message, str(path))
    if error.filename is None:
        return OSError(error.errno, f"{error.strerror or error} ({path})", str(path))
    return error


def _fsync_dir(folder: Path) -> None:
    # Makes the rename itself durable; not every platform can open a directory.
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _commit(tmp: Path, path: Path) -> Path:
    os.chmod(tmp, _file_mode())
    os.replace(tmp, path)
    _fsync_dir(path.parent)
    return path


@contextlib.contextmanager
def _atomic_handle(path: PathLike, mode: str) -> Iterator[Any]:
    path = Path(path)
    if not path.parent.is_dir():
        raise ValueError(f"cannot write {path}: folder {path.parent} does not exist; create it")
    tmp = _temp_path(path)
    try:
        with open(tmp, mode) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        _commit(tmp, path)
    except OSError as error:
        tmp.unlink(missing_ok=True)
        raise _with_path(error, path) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_text(path: PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically.

    Parameters
    ----------
    path : str or path-like
        Destination; its folder must exist. An existing file is replaced.
    text : str
        The content.

    Returns
    -------
    pathlib.Path
        ``path``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from lqgfourier.io import atomic_write_text
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     p = atomic_write_text(pathlib.Path(tmp) / "note.txt", "hello")
    ...     p.read_text()
    'hello'
    """
    with _atomic_handle(path, "w") as handle:
        handle.write(text)
    return Path(path)


def atomic_write_json(path: PathLike, obj: Any, *, indent: int | None = 2) -> Path:
    """Write ``obj`` as JSON to ``path`` atomically.

    NaN and infinity are refused (they are not JSON); NumPy scalars and arrays are
    converted to Python numbers and lists.

    Parameters
    ----------
    path : str or path-like
        Destination; its folder must exist.
    obj : JSON-serialisable object
        The content.
    indent : int or None, optional
        Indentation of the output (default 2).

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    ValueError
        If ``obj`` is not JSON-serialisable (NaN included) or the folder does not exist.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from lqgfourier.io import atomic_write_json, read_json
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     p = atomic_write_json(pathlib.Path(tmp) / "a.json", {"lag": 2})
    ...     read_json(p)
    {'lag': 2}
    """
    try:
        text = json.dumps(obj, indent=indent, allow_nan=False, default=_json_default)
    except (TypeError, ValueError) as error:
        raise ValueError(f"cannot write {path} as JSON: {error}") from error
    return atomic_write_text(path, text + "\n")


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def read_json(path: PathLike) -> Any:
    """Read a JSON file, turning a missing or corrupt file into a clear error.

    Parameters
    ----------
    path : str or path-like
        The file.

    Returns
    -------
    object
        The decoded JSON value.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        If the file is not valid JSON.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise FileNotFoundError(f"no such file: {path}") from None
    except UnicodeDecodeError as error:
        raise ValueError(f"{path} is not a text (JSON) file: {error}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as error:
        raise ValueError(f"{path} is corrupt (not valid JSON): {error}") from None


def atomic_save_npy(path: PathLike, array: Any) -> Path:
    """Save ``array`` as a ``.npy`` file atomically.

    Parameters
    ----------
    path : str or path-like
        Destination, used as given (no ``.npy`` is appended, unlike :func:`numpy.save`);
        its folder must exist.
    array : array_like
        Numeric data; object arrays are refused (they would need pickle to load).

    Returns
    -------
    pathlib.Path
        ``path``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from lqgfourier.io import atomic_save_npy, load_npy
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     p = atomic_save_npy(pathlib.Path(tmp) / "a.npy", np.arange(6.0).reshape(2, 3))
    ...     load_npy(p, mmap=False).tolist()
    [[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]]
    """
    array = np.asanyarray(array)
    if array.dtype.hasobject:
        raise ValueError(f"cannot save an object array to {path}; pass a numeric array")
    with _atomic_handle(path, "wb") as handle:
        np.save(handle, np.asarray(array), allow_pickle=False)
    return Path(path)
