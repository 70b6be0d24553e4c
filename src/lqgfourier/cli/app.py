"""The ``lqgfourier`` command line: parser, dispatch and exit codes."""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading
from collections.abc import Iterator, Sequence
from typing import Any, NoReturn

from ..core import interrupts
from . import battle, replay, simulate, sweep, telemetry
from .common import EXIT_INTERRUPTED, EXIT_USAGE, PROG, Subcommand, Terminated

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
    """Run the command line; returns the exit code.

    0 on success; 2 for a user error (one line on stderr naming the argument or file:
    bad arguments, unreadable files, a full disk, too little memory); 130 after Ctrl-C
    and 128 + the signal after SIGTERM or SIGHUP (temporary files removed, worker
    processes ended); 1 for an unexpected exception (a bug: one line, the traceback with
    ``--debug``).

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
        with _signals_as_exceptions():
            code = run(args)
    except KeyboardInterrupt as stop:
        if debug:
            raise
        if isinstance(stop, Terminated):
            sys.stderr.write(f"{PROG}: terminated by signal {stop.signum}\n")
            return 128 + stop.signum
        sys.stderr.write(f"{PROG}: interrupted\n")
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # The reader of stdout went away (e.g. "| head"): not an error of ours to report.
        with contextlib.suppress(OSError, ValueError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except (ValueError, OSError) as error:
        # ValueError: bad input anywhere in the package (its convention); OSError:
        # missing files, permissions, a full disk -- all things the user can fix.
        if debug:
            raise
        _print_error(_describe(error))
        return EXIT_USAGE
    except MemoryError as error:
        if debug:
            raise
        detail = str(error) or "the request does not fit in memory"
        _print_error(f"out of memory: {detail}; use fewer frames, a smaller grid or the cache")
        return EXIT_USAGE
    except Exception as error:
        # A bug, not the user's doing: one line all the same, and how to see more.
        if debug:
            raise
        _print_error(
            f"internal error ({type(error).__name__}: {_describe(error)}); this is a bug in "
            f"lqgfourier: rerun with --debug for the traceback and report it"
        )
        return EXIT_INTERNAL
    return 0 if code is None else int(code)


EXIT_INTERNAL = 1


"""Exit code of an unexpected exception (a bug), reported in one line without --debug."""


EXIT_BROKEN_PIPE = 128 + 13


"""Exit code when stdout's reader has gone (128 + SIGPIPE, as a shell reports it)."""


@contextlib.contextmanager
def _signals_as_exceptions() -> Iterator[None]:
    """Turn SIGTERM and SIGHUP into :class:`Terminated`, and SIGINT into
    ``KeyboardInterrupt``, while a command runs.

    Python's default for SIGTERM and SIGHUP ends the process at once: no ``finally``
    block runs, so a killed simulation left its temporary file in the cache and a killed
    sweep its worker processes. The first signal raises and is recorded
    (:mod:`lqgfourier.core.interrupts`); later signals are ignored so that the cleanup it
    starts can finish (SIGKILL still ends everything). A SIGINT that the process
    inherited as ignored stays ignored.

    Where an exception cannot be raised safely, the raise waits: inside an import (an
    extension module interrupted while it initialises turns the signal into an
    ``ImportError`` and leaves the interpreter unable to shut down cleanly) or a
    finaliser (which swallows it), it is retried every few milliseconds. Should it still
    be swallowed, the long loops raise it again (:func:`~lqgfourier.core.interrupts.
    check_stop`), and any other exception that escapes after the signal is reported as
    the termination it most likely is.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    raised: list[bool] = []

    def deliver(frame: Any) -> None:
        if raised:
            return
        if _raising_is_unsafe(frame) and hasattr(signal, "setitimer"):
            signal.setitimer(signal.ITIMER_REAL, _RETRY_S)
            return
        raised.append(True)
        interrupts.check_stop()

    def handler(signum: int, frame: Any) -> None:
        if interrupts.stop_requested() is not None:
            return
        interrupts.request_stop(signum)
        deliver(frame)

    def retry(signum: int, frame: Any) -> None:
        deliver(frame)

    previous = {}
    for name in ("SIGTERM", "SIGHUP", "SIGINT", "SIGALRM"):
        number = getattr(signal, name, None)
        if number is None:
            continue
        if number == signal.SIGINT and signal.getsignal(number) is not signal.default_int_handler:
            continue  # ignored (a background job) or the caller's own handler: leave it
        with contextlib.suppress(ValueError, OSError):
            previous[number] = signal.signal(number, retry if name == "SIGALRM" else handler)
    try:
        yield
    except Exception as error:
        signum = interrupts.stop_requested()
        if signum is None:
            raise
        # E.g. the ImportError an interrupted extension module makes of the signal.
        stop = KeyboardInterrupt() if signum == signal.SIGINT else Terminated(signum)
        raise stop from error
    finally:
        if hasattr(signal, "setitimer"):
            signal.setitimer(signal.ITIMER_REAL, 0)
        interrupts.clear_stop()
        for number, old in previous.items():
            with contextlib.suppress(ValueError, OSError, TypeError):
                signal.signal(number, old)


# How long a signal's exception waits before it is tried again, while raising is unsafe.
_RETRY_S = 0.005


def _raising_is_unsafe(frame: Any) -> bool:
    """Whether ``frame`` (the main thread's, as a signal handler sees it) is inside an
    import or a finaliser, where an exception would be mangled or swallowed."""
    while frame is not None:
        code = frame.f_code
        if code.co_filename.startswith("<frozen importlib") or code.co_name == "__del__":
            return True
        frame = frame.f_back
    return False


def _exit_code(code: object) -> int:
    if code is None:
        return 0
    if isinstance(code, int):
        return code
    return EXIT_USAGE


def _describe(error: BaseException) -> str:
    # OSErrors raised by the system carry (errno, strerror, filename); ours carry a message.
    if isinstance(error, OSError) and error.strerror and error.filename:
        if str(error.filename) in error.strerror:
            return error.strerror
        return f"{error.strerror}: {error.filename}"
    return str(error) or type(error).__name__
