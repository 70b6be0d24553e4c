"""A stop asked for by a signal, remembered so that long loops can act on it.

The command line turns SIGTERM and SIGHUP into :class:`Terminated` (and SIGINT into
``KeyboardInterrupt``), raised by its signal handler in the main thread. Python runs that
handler between two bytecodes of whatever the main thread is doing, and when that is a
finaliser (``__del__``), a weakref callback or a library's ``except BaseException: pass``,
the exception is swallowed and the run goes on with the signal lost. The handler
therefore also records the signal here, and the long loops (frame generators, sweeps,
the battle) call :func:`check_stop` once per step, which raises again until the command
has ended.
"""

from __future__ import annotations

__all__ = ["Terminated", "check_stop", "clear_stop", "request_stop", "stop_requested"]


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised in the main thread so that cleanup code runs.

    A subclass of ``KeyboardInterrupt``: whatever cleans up after Ctrl-C (temporary
    files, a sweep's worker processes) cleans up after a kill as well.

    Parameters
    ----------
    signum : int
        The signal received.
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


# One slot, not a flag: the exit code names the first signal received.
_requested: list[int] = []


def request_stop(signum: int) -> None:
    """Remember that signal ``signum`` asked the process to stop (the first one wins).

    Parameters
    ----------
    signum : int
        The signal received.
    """
    if not _requested:
        _requested.append(int(signum))


def clear_stop() -> None:
    """Forget a stop request (when the command that received it has ended)."""
    _requested.clear()


def stop_requested() -> int | None:
    """The signal that asked for a stop, or None.

    Returns
    -------
    int or None
        The first signal recorded by :func:`request_stop` since the last
        :func:`clear_stop`.
    """
    return _requested[0] if _requested else None


def check_stop() -> None:
    """Raise :class:`Terminated` if a signal has asked the process to stop.

    Call it once per step of a long loop: it costs one list test.

    Raises
    ------
    Terminated
        When :func:`request_stop` was called (for a signal other than SIGINT) and
        :func:`clear_stop` was not since.
    KeyboardInterrupt
        The same for SIGINT (Ctrl-C).

    Examples
    --------
    >>> from lqgfourier.core import interrupts
    >>> interrupts.check_stop()  # nothing asked: returns
    >>> interrupts.request_stop(15)
    >>> try:
    ...     interrupts.check_stop()
    ... except interrupts.Terminated as stop:
    ...     print(stop.signum)
    15
    >>> interrupts.clear_stop()
    """
    if not _requested:
        return
    if _requested[0] == _SIGINT:
        raise KeyboardInterrupt
    raise Terminated(_requested[0])


_SIGINT = 2  # signal.SIGINT on every platform Python supports
