"""Provenance of a result: the installed versions and the source commit."""

from __future__ import annotations

import importlib.metadata
import platform
import subprocess
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["DEFAULT_PACKAGES", "package_versions", "source_commit"]

DEFAULT_PACKAGES = (
    "lqgfourier",
    "numpy",
    "scipy",
    "control",
    "hcipy",
    "cvxpy",
    "filterpy",
    "matplotlib",
)


"""Packages whose versions :meth:`Report.add_parameters` records by default."""


def package_versions(packages: Sequence[str] = DEFAULT_PACKAGES) -> dict[str, str]:
    """Installed versions of ``packages`` (``"not installed"`` when absent), and Python's.

    Parameters
    ----------
    packages : sequence of str, optional
        Distribution names.

    Returns
    -------
    dict of str to str

    Examples
    --------
    >>> from lqgfourier.reporting import package_versions
    >>> sorted(package_versions(["numpy"]))
    ['numpy', 'python']
    """
    out = {}
    for name in packages:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    out["python"] = platform.python_version()
    return out


def source_commit() -> dict[str, Any] | None:
    """The git commit of lqgfourier's own source tree, or None if it is not a checkout.

    Returns
    -------
    dict or None
        ``{"commit": short hash, "local_changes": [changed files under src/]}``; None for
        an installed package (or without git).

    Examples
    --------
    >>> from lqgfourier.reporting import source_commit
    >>> state = source_commit()
    >>> state is None or sorted(state)
    ['commit', 'local_changes']
    """
    package = Path(__file__).resolve().parents[1]

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", *args], cwd=package, capture_output=True, text=True, check=True, timeout=30
        ).stdout

    try:
        top = Path(git("rev-parse", "--show-toplevel").strip())
        # A venv inside another repository would otherwise report that repository's commit.
        if (top / "src" / package.name).resolve() != package:
            return None
        commit = git("rev-parse", "--short", "HEAD").strip()
        status = git("status", "--porcelain", "--", str(top / "src")).splitlines()
    except (OSError, subprocess.SubprocessError):
        return None
    # Porcelain lines are "XY PATH".
    return {"commit": commit, "local_changes": [line[3:] for line in status if line.strip()]}
