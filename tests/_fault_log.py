"""Bookkeeping of the fault-injection tests (``tests/test_faults_*.py``).

Every bad-input or fault case classifies what the package did, from the observable
evidence only (exit code, stderr, exception type and message, files before and after),
then records it and asserts the outcome it must have. With ``LQGFOURIER_FAULT_LOG`` set to
a file, each record is appended to it as one JSON line; ``docs/_scripts/fault_counts.py``
runs the fault tests that way and counts the cases by class and outcome.

Outcomes:

- ``clear error``: refused with one line naming the file or argument (CLI, run with
  ``--quiet``: exit 2 and stderr is that single ``lqgfourier: error:`` line; API:
  ``ValueError`` / ``OSError`` / ``MemoryError`` whose one-line message names it);
- ``handled``: the right behaviour (the test checks what "right" is);
- ``unclear error``: refused, but without naming what is wrong, on several lines or with
  another exit code;
- ``crash``: a traceback, an internal error (exit 1), a signal (SIGBUS) or an unexpected
  exception type;
- ``accepted silently``: a refusal was due, but the call or command went through;
- ``wrong result``: it went through, but not as documented (a wrong score, a copy kept
  writable, ...);
- ``lost data``: an input or an earlier result changed or vanished;
- ``leak``: a temporary file or a process left behind;
- ``silent NaN``: a NaN (or infinite) score without a note saying why.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

CLASSES = {
    1: "data loss",
    2: "full disk",
    3: "kills",
    4: "replay scores",
    5: "CLI tracebacks",
    6: "questionable input",
    7: "messages",
}

OUTCOMES = (
    "clear error",
    "handled",
    "unclear error",
    "crash",
    "accepted silently",
    "wrong result",
    "lost data",
    "leak",
    "silent NaN",
)

ERROR_PREFIX = "lqgfourier: error: "


def record(fault_class: int, outcome: str, case: str = "") -> str:
    """Append one case to ``$LQGFOURIER_FAULT_LOG`` (if set); returns ``outcome``."""
    assert fault_class in CLASSES and outcome in OUTCOMES, (fault_class, outcome)
    target = os.environ.get("LQGFOURIER_FAULT_LOG")
    if target:
        test = os.environ.get("PYTEST_CURRENT_TEST", "?").rsplit(" (", 1)[0]
        entry = {"class": fault_class, "test": test, "case": case, "outcome": outcome}
        with open(target, "a", encoding="utf-8") as handle:
            handle.write(json.dumps(entry) + "\n")
    return outcome


def refused(fault_class: int, outcome: str, case: str = "") -> str:
    """``record`` for a case that must be refused: "handled" there means accepted silently."""
    return record(fault_class, "accepted silently" if outcome == "handled" else outcome, case)


def checked(outcome: str, right: bool) -> str:
    """The outcome of a case that must go through: "handled" only if the result is right."""
    if right:
        return "handled"
    return "wrong result" if outcome == "handled" else outcome


def cli_outcome(
    code: int,
    err: str,
    *,
    names: Iterable[str] = (),
    lost: bool = False,
    leaked: Iterable[object] = (),
) -> str:
    """Classify one run of the command line from its exit code and stderr."""
    if lost:
        return "lost data"
    if "Traceback (most recent call last)" in err or code < 0 or code == 1:
        return "crash"
    if list(leaked):
        return "leak"
    if code == 0:
        return "handled"
    # Run with --quiet: the error must be the only line (no warnings of other libraries).
    lines = err.strip().splitlines()
    if (
        code == 2
        and len(lines) == 1
        and lines[0].startswith(ERROR_PREFIX)
        and all(name in lines[0] for name in names)
    ):
        return "clear error"
    return "unclear error"


def api_outcome(call: Callable[[], Any], *, names: Iterable[str] = ()) -> tuple[str, Any]:
    """Classify one library call: its outcome and its result (or the exception)."""
    try:
        result = call()
    except (ValueError, OSError, MemoryError) as error:
        message = str(error)
        named = all(name in message for name in names)
        return ("clear error" if named and "\n" not in message else "unclear error"), error
    except Exception as error:  # AttributeError, TypeError, ...: not a user-facing error
        return "crash", error
    return "handled", result


def digest(*paths: Path) -> dict[str, str | None]:
    """SHA-256 of each file (None if missing): compare before and after a case."""
    out: dict[str, str | None] = {}
    for path in paths:
        out[str(path)] = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None
    return out


def temporaries(*folders: Path) -> list[Path]:
    """Temporary files of the atomic writers (``.NAME....tmp``) left in ``folders``."""
    found: list[Path] = []
    for folder in folders:
        if folder.is_dir():
            found += sorted(p for p in folder.iterdir() if p.name.endswith(".tmp"))
    return found
