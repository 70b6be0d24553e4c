"""Streamed and memory-mapped ``.npy`` files, and their checksums."""

from __future__ import annotations

import contextlib
import errno
import hashlib
import math
import os
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from .atomic import PathLike, _commit, _free_bytes, _temp_path, _with_path

__all__ = ["NpyStreamWriter", "file_sha256", "load_npy", "stream_npy"]


_HASH_CHUNK = 1 << 24  # 16 MiB per read keeps hashing memory-flat on huge files


# posix_fallocate's answers for "this file system cannot reserve": check the free space.
_NO_FALLOCATE = {errno.EINVAL, errno.ENOSYS, getattr(errno, "EOPNOTSUPP", errno.EINVAL)}


def _reserve(path: Path, n_bytes: int, destination: Path) -> None:
    """Allocate ``n_bytes`` for ``path`` now, so that writing through a memmap cannot fail.

    A memmap of a sparse file allocates its blocks as pages are written back: on a full
    disk that kills the process with SIGBUS, without a message. Reserved blocks turn a
    full disk into an ``OSError`` here, before any frame is computed.
    """
    # Checked first as well: a hopeless reservation would fill the disk before failing.
    free = _free_bytes(path.parent)
    if free is not None and free < n_bytes:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(destination))
    fallocate = getattr(os, "posix_fallocate", None)
    if fallocate is None or n_bytes == 0:
        return  # no reservation possible (macOS): the free space was checked
    with open(path, "r+b") as handle:
        try:
            fallocate(handle.fileno(), 0, n_bytes)
        except OSError as error:
            # A file system that cannot reserve (some network ones): the check above stands.
            if error.errno not in _NO_FALLOCATE:
                raise


class NpyStreamWriter:
    """Fill a ``.npy`` file frame by frame through a memmap, then move it into place.

    The file is created at a temporary path in the destination folder, its whole size
    reserved on disk at once (so a full disk is an ``OSError`` here, not a crash while
    writing), exposed as a writable :class:`numpy.memmap` of the final shape, and moved
    to ``path`` only by
    :meth:`commit`; :meth:`abort` (or an exception inside the ``with`` block) deletes
    it. RAM use is independent of the file size: write blocks of frames and let the
    operating system page them out.

    Use :func:`stream_npy` to build one; as a context manager it yields the memmap.

    Parameters
    ----------
    path : str or path-like
        Final destination; its folder must exist.
    shape : tuple of int
        Shape of the whole array, e.g. ``(n_frames, n, n)``.
    dtype : numpy dtype, optional
        Element type (default float32).

    Attributes
    ----------
    path : pathlib.Path
        Final destination.
    tmp_path : pathlib.Path or None
        Where the data is being written; None once committed or aborted.
    array : numpy.memmap
        The writable array (only while open).
    """

    def __init__(self, path: PathLike, shape: tuple[int, ...], dtype: Any = np.float32) -> None:
        self.path = Path(path)
        try:
            self.shape = tuple(int(s) for s in shape)
        except TypeError:
            raise ValueError(f"shape must be a tuple of integers, got {shape!r}") from None
        if any(s < 0 for s in self.shape):
            raise ValueError(f"shape must have non-negative sizes, got {self.shape}")
        self.dtype = np.dtype(dtype)
        if self.dtype.hasobject:
            raise ValueError(f"dtype must be numeric, got {self.dtype}")
        if not self.path.parent.is_dir():
            raise ValueError(
                f"cannot write {self.path}: folder {self.path.parent} does not exist; create it"
            )
        self.tmp_path: Path | None = _temp_path(self.path)
        n_bytes = math.prod(self.shape) * self.dtype.itemsize
        try:
            self._array: np.memmap | None = np.lib.format.open_memmap(
                self.tmp_path, mode="w+", dtype=self.dtype, shape=self.shape
            )
            _reserve(self.tmp_path, os.path.getsize(self.tmp_path), self.path)
        except OSError as error:
            self._discard()
            raise _with_path(error, self.path, needed=n_bytes) from None
        except BaseException:
            self._discard()
            raise

    def _discard(self) -> None:
        self._array = None
        if self.tmp_path is not None:
            self.tmp_path.unlink(missing_ok=True)
            self.tmp_path = None

    @property
    def array(self) -> np.memmap:
        """The writable memmap; raises ``ValueError`` once committed or aborted."""
        if self._array is None:
            raise ValueError(f"the stream to {self.path} is closed (committed or aborted)")
        return self._array

    def commit(self, *, before_replace: Callable[[Path], None] | None = None) -> Path:
        """Flush the data, close the memmap and move the file to :attr:`path`.

        Parameters
        ----------
        before_replace : callable, optional
            Called with the temporary file, complete and on disk, just before it replaces
            :attr:`path` (e.g. to checksum it); if it raises, nothing is replaced.

        Returns
        -------
        pathlib.Path
            :attr:`path`.
        """
        array = self.array
        tmp = self.tmp_path
        if tmp is None:  # unreachable: _array and tmp_path are cleared together
            raise ValueError(f"the stream to {self.path} is closed")
        array.flush()
        # The memmap must be closed before the rename on platforms that lock open files.
        mm = getattr(array, "_mmap", None)
        self._array = None
        del array
        if mm is not None:
            with contextlib.suppress(BufferError, ValueError):
                mm.close()
        self.tmp_path = None
        try:
            with open(tmp, "rb+") as handle:
                os.fsync(handle.fileno())
            if before_replace is not None:
                before_replace(tmp)
            return _commit(tmp, self.path)
        except OSError as error:
            tmp.unlink(missing_ok=True)
            raise _with_path(error, self.path) from None
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise

    def abort(self) -> None:
        """Discard the temporary file; the destination is left untouched."""
        self._discard()

    def __enter__(self) -> np.memmap:
        return self.array

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.abort()

    def __del__(self) -> None:
        # A writer dropped without commit must not leave its temporary file behind.
        with contextlib.suppress(Exception):
            self.abort()


def stream_npy(
    path: PathLike, shape: tuple[int, ...], *, dtype: Any = np.float32
) -> NpyStreamWriter:
    """Open a ``.npy`` memmap at a temporary path, to fill and then commit atomically.

    Parameters
    ----------
    path : str or path-like
        Final destination; its folder must exist.
    shape : tuple of int
        Shape of the whole array.
    dtype : numpy dtype, optional
        Element type (default float32).

    Returns
    -------
    NpyStreamWriter
        Use it as a context manager (it yields the memmap, commits on a clean exit and
        deletes the temporary file on an exception), or call ``.array``, ``.commit()``
        and ``.abort()`` yourself.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from lqgfourier.io import load_npy, stream_npy
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = pathlib.Path(tmp) / "frames.npy"
    ...     with stream_npy(path, (4, 2, 2)) as out:
    ...         for t in range(4):
    ...             out[t] = t
    ...     load_npy(path, shape=(4, 2, 2))[:, 0, 0].tolist()
    [0.0, 1.0, 2.0, 3.0]
    """
    return NpyStreamWriter(path, shape, dtype)


def load_npy(
    path: PathLike,
    *,
    mmap: bool = True,
    shape: tuple[int, ...] | None = None,
    dtype: Any = None,
) -> np.ndarray:
    """Load a ``.npy`` file, checking it is complete and optionally its shape and dtype.

    Parameters
    ----------
    path : str or path-like
        The file.
    mmap : bool, optional
        Memory-map it read-only (default) instead of reading it into RAM.
    shape : tuple of int, optional
        Expected shape; a different one raises ``ValueError``.
    dtype : numpy dtype, optional
        Expected dtype (byte order included); a different one raises ``ValueError``.

    Returns
    -------
    ndarray or numpy.memmap

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        If the file is not a valid ``.npy`` file, is truncated or has trailing bytes,
        holds pickled objects, or does not match ``shape`` / ``dtype``.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such file: {path}")
    try:
        with open(path, "rb") as handle:
            version = np.lib.format.read_magic(handle)
            # Version 3.0 only differs by allowing UTF-8 field names: the 2.0 reader parses it.
            read_header = (
                np.lib.format.read_array_header_1_0
                if version == (1, 0)
                else np.lib.format.read_array_header_2_0
            )
            header = read_header(handle, max_header_size=100_000)
            offset = handle.tell()
    except Exception as error:  # numpy raises ValueError, OSError or SyntaxError here
        raise ValueError(f"{path} is corrupt (not a valid .npy file): {error}") from None
    file_shape, _fortran, file_dtype = header
    if file_dtype.hasobject:
        raise ValueError(f"{path} holds pickled objects; refusing to load it")
    expected = offset + math.prod(file_shape) * file_dtype.itemsize
    actual = path.stat().st_size
    if actual != expected:
        what = "truncated" if actual < expected else "longer than its header says"
        raise ValueError(
            f"{path} is corrupt ({what}: {actual} bytes, expected {expected} for shape "
            f"{tuple(file_shape)} {file_dtype}); delete it and write it again"
        )
    if shape is not None and tuple(file_shape) != tuple(shape):
        raise ValueError(f"{path} has shape {tuple(file_shape)}, expected {tuple(shape)}")
    if dtype is not None and file_dtype != np.dtype(dtype):
        raise ValueError(f"{path} has dtype {file_dtype}, expected {np.dtype(dtype)}")
    try:
        return np.load(path, mmap_mode="r" if mmap else None, allow_pickle=False)
    except Exception as error:
        raise ValueError(f"{path} is corrupt: {error}") from None


def file_sha256(path: PathLike) -> str:
    """SHA-256 hex digest of a file, read in 16 MiB blocks.

    Parameters
    ----------
    path : str or path-like
        The file.

    Returns
    -------
    str
        64 hexadecimal digits.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from lqgfourier.io import file_sha256
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     p = pathlib.Path(tmp) / "empty"
    ...     _ = p.write_bytes(b"")
    ...     file_sha256(p)[:16]  # the digest of no bytes
    'e3b0c44298fc1c14'
    """
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while block := handle.read(_HASH_CHUNK):
            digest.update(block)
    return digest.hexdigest()
