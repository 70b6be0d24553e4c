"""A signal whose exception is swallowed is not lost: the long loops raise it again.

Python raises a signal handler's exception in whatever the main thread runs at that
moment; in a finaliser or a library's catch-all it is swallowed. These tests swallow it
on purpose and check that the next long loop (a simulation's frame loop) stops.
"""

from __future__ import annotations

import os
import signal
import sys
import time

import numpy as np
import pytest

import lqgfourier as lf
from lqgfourier.cli.app import _signals_as_exceptions
from lqgfourier.core import interrupts

pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGTERM"), reason="POSIX signals")


def _swallowed(signum: int) -> None:
    """Deliver ``signum`` to this process while code that swallows everything runs."""
    try:
        os.kill(os.getpid(), signum)
        for _ in range(1000):  # the handler runs between two bytecodes of this loop
            pass
    except BaseException:  # the finaliser-like code under test
        pass


@pytest.mark.parametrize(
    ("name", "expected"),
    [("SIGTERM", interrupts.Terminated), ("SIGHUP", interrupts.Terminated)],
)
def test_a_swallowed_termination_stops_the_next_simulation(name, expected):
    with _signals_as_exceptions():
        _swallowed(getattr(signal, name))
        with pytest.raises(expected) as stop:
            lf.atmosphere.simulate(
                "single-7", n_frames=200, n=16, seed=1, cache=False, progress=False
            )
    assert stop.value.signum == getattr(signal, name)
    interrupts.check_stop()  # cleared once the command has ended: no raise


def test_a_swallowed_ctrl_c_stops_a_boiling_simulation():
    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        pytest.skip("SIGINT is not Python's default here (ignored by the parent shell)")
    with _signals_as_exceptions():
        _swallowed(signal.SIGINT)
        with pytest.raises(KeyboardInterrupt) as stop:
            lf.atmosphere.simulate_boiling("single-7", n_frames=200, n=16, seed=1)
    assert not isinstance(stop.value, interrupts.Terminated)


def test_without_a_signal_the_loops_run_to_the_end():
    with _signals_as_exceptions():
        screens = lf.atmosphere.simulate(
            "single-7", n_frames=20, n=16, seed=1, cache=False, progress=False
        )
    assert screens.n_frames == 20 and np.isfinite(screens.phase).all()


def test_later_signals_are_ignored_while_the_first_is_handled():
    with _signals_as_exceptions():
        with pytest.raises(interrupts.Terminated):
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(1000):
                pass
        # The cleanup that the first signal started is not cut short by a second one.
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(1000):
            pass
        assert interrupts.stop_requested() == signal.SIGTERM
    assert interrupts.stop_requested() is None


def test_an_ignored_sigint_stays_ignored():
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with _signals_as_exceptions():
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)


def test_a_signal_during_an_import_waits_for_the_import_to_finish(tmp_path, monkeypatch):
    # An extension module interrupted while it initialises turns the signal into an
    # ImportError; a pure-Python module shows the same timing: the raise must wait.
    (tmp_path / "slow_module_for_signals.py").write_text(
        "import os, signal\n"
        "os.kill(os.getpid(), signal.SIGTERM)\n"
        "total = sum(range(200_000))\n"
        "COMPLETE = True\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    with _signals_as_exceptions(), pytest.raises(interrupts.Terminated):
        import slow_module_for_signals  # noqa: F401

        for _ in range(100):  # the deferred raise lands here, after the import
            time.sleep(0.05)
    module = sys.modules.pop("slow_module_for_signals")
    assert module.COMPLETE


def test_an_exception_after_a_signal_is_reported_as_the_termination():
    with pytest.raises(interrupts.Terminated) as stop, _signals_as_exceptions():
        _swallowed(signal.SIGTERM)
        raise ValueError("what a library made of the signal")
    assert isinstance(stop.value.__cause__, ValueError)
