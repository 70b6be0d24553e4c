"""What the subcommands share: the :class:`Subcommand` record, argument types and error
handling.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.interrupts import Terminated

__all__ = ["EXIT_INTERRUPTED", "EXIT_USAGE", "Subcommand", "Terminated", "UsageError"]


PROG = "lqgfourier"


EXIT_USAGE = 2


"""Exit code for bad arguments and user errors (argparse's convention)."""


EXIT_INTERRUPTED = 130


"""Exit code after Ctrl-C (128 + SIGINT)."""


class UsageError(ValueError):
    """A user error found by the CLI itself (reported like a bad argument)."""


@dataclass(frozen=True)
class Subcommand:
    """One ``lqgfourier NAME`` subcommand.

    Attributes
    ----------
    name : str
        What the user types.
    help : str
        One line for ``lqgfourier --help``.
    description : str
        Paragraph at the top of ``lqgfourier NAME --help``.
    examples : str
        Example command lines, shown at the end of ``lqgfourier NAME --help``.
    configure : callable
        ``configure(parser)`` adds the subcommand's arguments.
    run : callable
        ``run(args) -> int`` does the work and returns the exit code.
    """

    name: str
    help: str
    description: str
    examples: str
    configure: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


def _info(args: argparse.Namespace, message: str) -> None:
    if not getattr(args, "quiet", False):
        sys.stderr.write(message + "\n")


def _presets() -> tuple[str, ...]:
    from lqgfourier import atmosphere

    return tuple(getattr(atmosphere, "PRESETS", ("single-7", "single-14", "maunakea")))


def _whole_number(minimum: int) -> Callable[[str], int]:
    """An argparse ``type`` for whole numbers ``>= minimum``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected a number >= {minimum}, got {value}")
        return value

    return parse


_positive_int = _whole_number(1)


_nonnegative_int = _whole_number(0)


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not np.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text}")
    return value


def _data_files(path: Path) -> list[Path]:
    """An input and, for a data set, its frames and JSON sidecar."""
    from lqgfourier.io import sidecar_path

    files = [path]
    if path.suffix in ("", ".npy", ".json"):
        sidecar = sidecar_path(path)
        files += [sidecar.with_suffix(".npy"), sidecar]
    return files


def _same_file(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


def _check_outputs(
    inputs: Mapping[str, Path | None], outputs: Mapping[str, Iterable[Path] | Path | None]
) -> None:
    """Refuse an output that would overwrite an input, its sidecar or another output.

    ``inputs`` and ``outputs`` map the argument's name (``"--csv"``) to its path; an
    output may name several files (a folder's ``sweep.csv`` and plots).
    """
    sources = [
        (label, path, file)
        for label, path in inputs.items()
        if path is not None
        for file in _data_files(path)
    ]
    targets: list[tuple[str, Path]] = []
    for label, value in outputs.items():
        if value is None:
            continue
        targets += [(label, value)] if isinstance(value, Path) else [(label, v) for v in value]
    for label, target in targets:
        for source_label, source, file in sources:
            if _same_file(target, file):
                what = source_label if file == source else f"the data set of {source_label}"
                raise UsageError(
                    f"{label} {target} would overwrite {what} ({file}); outputs never replace "
                    "inputs: choose another file name"
                )
    for i, (label, target) in enumerate(targets):
        for other_label, other in targets[i + 1 :]:
            if _same_file(target, other) and label != other_label:
                raise UsageError(
                    f"{label} and {other_label} name the same file {target}; give each output "
                    "its own file"
                )


def _check_output_file(label: str, path: Path | None) -> None:
    """Refuse up front an output file that cannot be written, before any work is done."""
    if path is None:
        return
    if path.is_dir():
        raise UsageError(f"{label} {path} is a folder; give a file name such as {path}/out")
    parent = path.parent
    if not parent.is_dir():
        raise UsageError(f"{label} {path}: folder {parent} does not exist; create it first")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"{label} {path}: cannot write to folder {parent} (permission denied)")


def _existing_parent(path: Path) -> Path:
    for candidate in (path, *path.parents):
        if candidate.is_dir():
            return candidate
    return Path.cwd()


def _free_bytes(folder: Path) -> int | None:
    try:
        return shutil.disk_usage(folder).free
    except OSError:
        return None


def _gigabytes(n_bytes: float) -> str:
    """A size in the largest decimal unit that keeps it above 1 (``"922 GB"``)."""
    for unit in ("bytes", "kB", "MB", "GB", "TB"):
        if abs(n_bytes) < 1000:
            return f"{n_bytes:.0f} {unit}" if unit == "bytes" else f"{n_bytes:.3g} {unit}"
        n_bytes /= 1000
    return f"{n_bytes:.3g} PB"
