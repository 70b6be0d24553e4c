"""The on-disk cache of simulated screens: keys, locks and integrity checks."""

from __future__ import annotations

import contextlib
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


@contextlib.contextmanager
def _cache_lock(path: Path) -> Iterator[None]:
    """Exclusive advisory lock on ``path``'s cache entry (no-op where fcntl is missing)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows
        yield
        return
    with open(path.with_suffix(".lock"), "a+") as handle:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)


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
