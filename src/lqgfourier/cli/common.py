"""What the subcommands share: the :class:`Subcommand` record, argument types and error
handling.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["EXIT_INTERRUPTED", "EXIT_USAGE", "Subcommand", "UsageError"]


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
