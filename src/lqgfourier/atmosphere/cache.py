"""The on-disk cache of simulated screens: keys, locks and integrity checks."""

from __future__ import annotations

import contextlib
import glob
import hashlib
import json
import os
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from .. import io as lfio
from ..core.data import Screens
from .profiles import CacheWarning

__all__ = ["cache_dir"]


# Bumped whenever the generated frames would change for the same parameters, so that old
# cache files are never served for the new code.
_CACHE_VERSION = 1


def cache_dir() -> Path:
    """Folder of the screen cache, ``atmosphere/`` under ``$LQGFOURIER_CACHE``.

    Without the variable the root is ``~/.cache/lqgfourier``.

    Returns
    -------
    pathlib.Path

    Examples
    --------
    >>> import lqgfourier as lf
    >>> lf.atmosphere.cache_dir().name
    'atmosphere'
    """
    root = os.environ.get("LQGFOURIER_CACHE")
    base = Path(root) if root else Path.home() / ".cache" / "lqgfourier"
    return base / "atmosphere"


def _cache_key(params: dict[str, Any]) -> str:
    text = json.dumps(params, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def _cache_folder(cache: object) -> Path:
    """The cache folder of ``simulate(cache=...)``, refused clearly if it cannot be one."""
    if cache is True:
        folder = cache_dir()
        root = os.environ.get("LQGFOURIER_CACHE")
        origin = f"LQGFOURIER_CACHE={root}" if root else "the screen cache"
    elif isinstance(cache, str | os.PathLike) and str(cache):
        folder = Path(cache)
        origin = f"cache={os.fspath(cache)!r}"
    else:
        raise ValueError(f"cache must be True, False or a folder path, got {cache!r}")
    for candidate in (folder, *folder.parents):
        if candidate.exists():
            if not candidate.is_dir():
                raise ValueError(
                    f"{origin}: {candidate} is a file, not a folder; point it at a folder "
                    "for the screen cache (or pass cache=False / --no-cache)"
                )
            break
    return folder


def _writable(folder: Path) -> bool:
    return os.access(folder, os.W_OK | os.X_OK)


@contextlib.contextmanager
def _cache_lock(path: Path) -> Iterator[bool]:
    """Lock ``path``'s cache entry; yields whether this process may write the entry.

    A writer takes an exclusive advisory lock, so that a second process asking for the
    same screens waits for the first to write them. A cache this process cannot write to
    (a shared, read-only cache) is read under a shared lock when its lock file exists,
    without one otherwise: nobody can be writing it through this folder. Where fcntl is
    missing (Windows) there is no lock.
    """
    writable = _writable(path.parent)
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows
        yield writable
        return
    lock = path.with_suffix(".lock")
    handle = None
    if writable:
        try:
            handle = open(lock, "a+")  # noqa: SIM115 - closed below, after the unlock
        except OSError:  # e.g. a read-only file system that os.access did not report
            writable = False
    if handle is None:
        try:
            handle = open(lock)  # noqa: SIM115
        except OSError:
            handle = None
    if handle is None:
        yield False
        return
    with handle:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX if writable else fcntl.LOCK_SH)
        try:
            yield writable
        finally:
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)


def _remove_entry_temporaries(path: Path) -> None:
    """Under the entry's exclusive lock, any temporary file of the entry is a dead writer's."""
    for name in (path.name, lfio.sidecar_path(path).name):
        for tmp in path.parent.glob(f".{glob.escape(name)}.*.tmp"):
            with contextlib.suppress(OSError):
                tmp.unlink()


def _read_cache(path: Path, params: dict[str, Any]) -> Screens | None:
    """The cached screens for ``params``, or None if absent, stale or corrupt."""
    if not path.is_file():
        return None
    try:
        meta = lfio.read_json(lfio.sidecar_path(path))
        if not isinstance(meta, dict) or meta.get("provenance") != params:
            return None
        data = lfio.load_dataset(path, verify=True)
    except (FileNotFoundError, ValueError) as error:
        warnings.warn(
            f"ignoring the corrupt screen cache {path} ({error}); regenerating it",
            CacheWarning,
            stacklevel=3,
        )
        return None
    return data if isinstance(data, Screens) else None
