"""The ``lqgfourier`` command line: parser, dispatch and exit codes."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import NoReturn

from . import battle, replay, simulate, sweep, telemetry
from .common import EXIT_INTERRUPTED, EXIT_USAGE, PROG, Subcommand

__all__ = ["SUBCOMMANDS", "build_parser", "main"]

SUBCOMMANDS: dict[str, Subcommand] = {
    command.name: command
    for command in (
        simulate.COMMAND,
        replay.COMMAND,
        sweep.COMMAND,
        battle.COMMAND,
        telemetry.COMMAND,
    )
}
"""The subcommands, in the order ``--help`` lists them: adding one is a module with a
``COMMAND`` and one entry here."""


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error: ``lqgfourier: error: ... (see '... --help')``."""

    def error(self, message: str) -> NoReturn:
        _print_error(f"{message} (see '{self.prog} --help')")
        raise SystemExit(EXIT_USAGE)


class _Formatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """Keeps the examples' line breaks and shows the defaults that say something."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default in (None, False, [], argparse.SUPPRESS):
            return action.help
        return super()._get_help_string(action)


def _print_error(message: str) -> None:
    one_line = " ".join(str(message).split())
    sys.stderr.write(f"{PROG}: error: {one_line}\n")


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("lqgfourier")
    except PackageNotFoundError:  # a source tree without installation
        return "0+unknown"


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser, one subparser per registered :class:`Subcommand`.

    Returns
    -------
    argparse.ArgumentParser

    Examples
    --------
    >>> from lqgfourier.cli import build_parser
    >>> build_parser().parse_args(["replay", "runs/a.npy"]).command
    'replay'
    """
    common = _Parser(add_help=False)
    common.add_argument(
        "--debug",
        action="store_true",
        default=argparse.SUPPRESS,
        help="show the full traceback of an error instead of one line",
    )
    parser = _Parser(
        prog=PROG,
        description=(
            "Predictive wavefront control for adaptive optics: simulate turbulence, fit "
            "predictors (integrators, PFC, EOF) and replay them causally."
        ),
        epilog=(
            "examples:\n"
            "  lqgfourier simulate single-14 --frames 4000 --seed 1 --out runs/single-14.npy\n"
            "  lqgfourier replay runs/single-14.npy --predictors integrator --lag 2\n"
            "\nrun 'lqgfourier COMMAND --help' for the options of each command."
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        parents=[common],
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {_version()}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for command in SUBCOMMANDS.values():
        sub = subparsers.add_parser(
            command.name,
            help=command.help,
            description=command.description,
            epilog=f"examples:\n{command.examples}",
            formatter_class=_Formatter,
            parents=[common],
        )
        command.configure(sub)
        sub.set_defaults(_run=command.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 on success, 2 on user errors).

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name (default: ``sys.argv[1:]``).

    Examples
    --------
    >>> from lqgfourier.cli import main
    >>> main(["--version"])  # doctest: +ELLIPSIS
    lqgfourier ...
    0
    """
    parser = build_parser()
    try:
        args = parser.parse_args(None if argv is None else list(argv))
    except SystemExit as stop:  # --help, --version and argument errors
        return _exit_code(stop.code)
    run = getattr(args, "_run", None)
    if run is None:
        names = ", ".join(SUBCOMMANDS)
        _print_error(f"choose a command: {names} (see '{PROG} --help')")
        return EXIT_USAGE
    debug = getattr(args, "debug", False)
    try:
        code = run(args)
    except KeyboardInterrupt:
        if debug:
            raise
        sys.stderr.write(f"{PROG}: interrupted\n")
        return EXIT_INTERRUPTED
    except (ValueError, OSError) as error:
        # ValueError: bad input anywhere in the package (its convention); OSError:
        # missing files, permissions, a full disk -- all things the user can fix.
        if debug:
            raise
        _print_error(_describe(error))
        return EXIT_USAGE
    return 0 if code is None else int(code)


def _exit_code(code: object) -> int:
    if code is None:
        return 0
    if isinstance(code, int):
        return code
    return EXIT_USAGE


def _describe(error: BaseException) -> str:
    # OSErrors raised by the system carry (errno, strerror, filename); ours carry a message.
    if isinstance(error, OSError) and error.strerror and error.filename:
        return f"{error.strerror}: {error.filename}"
    return str(error) or type(error).__name__
