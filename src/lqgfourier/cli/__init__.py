"""The ``lqgfourier`` command line, one module per subcommand.

:mod:`.main` builds the parser from the ``COMMAND`` of each subcommand module
(:mod:`.simulate`, :mod:`.replay`, :mod:`.sweep`, :mod:`.battle`, :mod:`.telemetry`) and
turns user errors into one line on stderr and exit code 2.
"""

from .app import SUBCOMMANDS, build_parser, main
from .common import EXIT_INTERRUPTED, EXIT_USAGE, Subcommand, UsageError

__all__ = [
    "EXIT_INTERRUPTED",
    "EXIT_USAGE",
    "SUBCOMMANDS",
    "Subcommand",
    "UsageError",
    "build_parser",
    "main",
]
