"""Class 3 of the reliability issue: processes killed by signal, by PID.

``python -m lqgfourier simulate`` and ``sweep`` run as child processes (16 x 16 screens)
and are sent SIGTERM, SIGINT, SIGHUP or SIGKILL once they are busy; afterwards the cache
and output folders must hold no temporary file (SIGKILL cannot be handled: its leftovers
must go at the next start) and no worker process may outlive its sweep.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from _fault_log import cli_outcome, record, temporaries

import lqgfourier as lf

pytestmark = [
    pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc for children"),
    pytest.mark.filterwarnings("ignore::lqgfourier.atmosphere.CacheWarning"),
]


def _wait(condition: Callable[[], object], timeout: float, what: str) -> object:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = condition()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def _busy(child: subprocess.Popen[str], folder: Path, count: int = 1) -> None:
    """Wait until ``child`` writes ``count`` temporary files in ``folder``."""

    def ready() -> bool:
        if child.poll() is not None:
            _, err = child.communicate()
            raise AssertionError(f"the child ended early ({child.returncode}): {err}")
        return len(temporaries(folder)) >= count

    _wait(ready, 180, f"{count} temporary file(s) in {folder}")


def _children(pid: int) -> list[int]:
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.append(int(stat.parent.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"  # a zombie has exited


def _start(argv: list[str], cache: Path, cwd: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "lqgfourier", *argv],
        cwd=cwd,
        env={**os.environ, "LQGFOURIER_CACHE": str(cache)},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # A job started in the background by a non-interactive shell (as CI may start
        # this suite) inherits SIGINT ignored, and Python then never raises
        # KeyboardInterrupt: give the child the disposition a terminal user has.
        preexec_fn=_default_sigint,
    )


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


SIGNALS = {"SIGTERM": signal.SIGTERM, "SIGINT": signal.SIGINT, "SIGHUP": signal.SIGHUP}
EXIT = {"SIGTERM": 143, "SIGINT": 130, "SIGHUP": 129}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SIGNALS))
def test_a_killed_simulate_removes_its_temporary_file(tmp_path: Path, name: str) -> None:
    cache = tmp_path / "cache"
    folder = cache / "atmosphere"
    child = _start(
        ["simulate", "single-7", "--frames", "400000", "--n", "16", "-q", "-o", "s.npy"],
        cache,
        tmp_path,
    )
    try:
        _busy(child, folder)
        time.sleep(0.5)
        child.send_signal(SIGNALS[name])
        _, err = child.communicate(timeout=60)
    finally:
        child.kill()
    leaked = temporaries(folder, tmp_path)
    outcome = cli_outcome(child.returncode, err, leaked=leaked)
    # Not an error of the user's: exit 128 + the signal, one line, nothing left behind.
    clean = child.returncode == EXIT[name] and len(err.strip().splitlines()) == 1
    outcome = record(3, "handled" if outcome == "unclear error" and clean else outcome, name)
    assert outcome == "handled", (child.returncode, err, leaked)
    assert not (folder.glob("*.json") and any(folder.glob("*.npy")))


@pytest.mark.slow
def test_sigterm_at_random_moments_always_ends_a_simulation_cleanly(tmp_path: Path) -> None:
    # A signal can land anywhere, also in code that swallows its exception (a
    # finaliser); seeded random delays spread the moment over the simulation's frames.
    delays = np.random.default_rng(7).uniform(0.0, 1.5, size=6)
    for i, delay in enumerate(delays):
        cache = tmp_path / f"cache{i}"
        child = _start(
            ["simulate", "single-7", "--frames", "400000", "--n", "16", "-q", "-o", f"{i}.npy"],
            cache,
            tmp_path,
        )
        try:
            _busy(child, cache / "atmosphere")
            time.sleep(delay)
            child.send_signal(signal.SIGTERM)
            _, err = child.communicate(timeout=60)
        finally:
            child.kill()
        leaked = temporaries(cache / "atmosphere", tmp_path)
        assert (child.returncode, leaked) == (143, []), (delay, child.returncode, err)
        assert len(err.strip().splitlines()) == 1, err


@pytest.mark.slow
def test_sigkill_leftovers_go_at_the_next_start(tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    folder = cache / "atmosphere"
    child = _start(
        ["simulate", "single-7", "--frames", "400000", "--n", "16", "-q", "-o", "s.npy"],
        cache,
        tmp_path,
    )
    try:
        _busy(child, folder)
        child.send_signal(signal.SIGKILL)
        child.communicate(timeout=60)
    finally:
        child.kill()
    assert child.returncode == -signal.SIGKILL and temporaries(folder)  # cannot be handled
    # The next simulation (other parameters) removes the dead writer's file.
    lf.atmosphere.simulate("single-14", n_frames=5, n=16, seed=2, cache=folder, progress=False)
    leaked = temporaries(folder)
    outcome = record(3, "leak" if leaked else "handled")
    assert outcome == "handled", leaked


def test_stale_temporaries_are_recognised_by_their_writer() -> None:
    import tempfile

    folder = Path(tempfile.mkdtemp())
    host = lf.io.atomic._host()
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        capture_output=True,
        text=True,
        check=True,
    )
    names = {
        "dead writer": f".run.npy.{int(dead.stdout)}@{host}.abcdefgh.tmp",
        "live writer": f".run.npy.{os.getpid()}@{host}.abcdefgh.tmp",
        "other host": f".run.npy.{int(dead.stdout)}@not-{socket.gethostname()}.abcdefgh.tmp",
        "not ours": ".run.npy.tmp",
    }
    for name in names.values():
        (folder / name).write_bytes(b"")
    removed = lf.io.remove_stale_temporaries(folder)
    kept = {p.name for p in folder.iterdir()}
    right = [p.name for p in removed] == [names["dead writer"]] and kept == {
        names["live writer"],
        names["other host"],
        names["not ours"],
    }
    assert record(3, "handled" if right else "leak") == "handled", (removed, kept)


def test_old_style_temporaries_of_an_entry_go_under_its_lock(tmp_path: Path) -> None:
    # Written before temporary names carried their writer (no PID): only the entry's
    # exclusive lock tells that nobody is writing them.
    lf.atmosphere.simulate("single-7", n_frames=5, n=16, seed=3, cache=tmp_path, progress=False)
    entry = next(tmp_path.glob("screens-*.npy"))
    stale = tmp_path / f".{entry.name}.k3j5x0q1.tmp"
    stale.write_bytes(b"\0" * 1000)
    lf.atmosphere.simulate("single-7", n_frames=8, n=16, seed=3, cache=tmp_path, progress=False)
    outcome = record(3, "leak" if stale.exists() else "handled")
    assert outcome == "handled"


SWEEP = """\
[base]
atmosphere = "single-7"
n = 16
n_train = 60000
n_test = 20000
[predictors.leaky]
gain = 0.5
[sweep]
seed = [21, 22]
"""


@pytest.mark.slow
@pytest.mark.parametrize("name", ["SIGTERM", "SIGINT", "SIGKILL"])
def test_a_killed_sweep_ends_its_workers(tmp_path: Path, name: str) -> None:
    (tmp_path / "cfg.toml").write_text(SWEEP)
    cache = tmp_path / "cache"
    child = _start(["sweep", "cfg.toml", "--out", "out", "--workers", "2"], cache, tmp_path)
    workers: list[int] = []
    try:
        # Both workers are simulating their atmosphere into the cache.
        _busy(child, cache / "atmosphere", count=2)
        workers = _children(child.pid)
        assert len(workers) >= 2, workers
        child.send_signal(signal.SIGKILL if name == "SIGKILL" else SIGNALS[name])
        _, err = child.communicate(timeout=60)
        try:
            _wait(lambda: not any(_alive(pid) for pid in workers), 30, "the workers to end")
            left: list[int] = []
        except AssertionError:
            left = [pid for pid in workers if _alive(pid)]
        # The workers' temporary files go with them (their runs are unwound).
        _wait(lambda: not temporaries(cache / "atmosphere"), 10, "the temporary files to go")
    finally:
        child.kill()
        for pid in workers:  # whatever survived: not left running after the test
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
    leaked = [*left, *temporaries(cache / "atmosphere")]
    if name == "SIGKILL":
        outcome = "leak" if leaked else "handled"
    else:
        outcome = cli_outcome(child.returncode, err, leaked=leaked)
        resumable = "again to resume" in err and child.returncode == {"SIGTERM": 143}.get(
            name, 130
        )
        outcome = "handled" if outcome == "unclear error" and resumable else outcome
    assert record(3, outcome, name) == "handled", (child.returncode, err, leaked)


@pytest.mark.slow
def test_a_killed_dask_sweep_ends_its_cluster(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    (tmp_path / "cfg.toml").write_text(SWEEP)
    cache = tmp_path / "cache"
    child = _start(
        ["sweep", "cfg.toml", "--out", "out", "--dask-local", "2", "-q"], cache, tmp_path
    )
    family: list[int] = []
    try:
        _busy(child, cache / "atmosphere", count=2)
        family = _children(child.pid)
        family += [pid for parent in family for pid in _children(parent)]
        assert len(family) >= 2, family  # the nannies and their workers
        child.send_signal(signal.SIGTERM)
        _, err = child.communicate(timeout=120)
        try:
            _wait(lambda: not any(_alive(pid) for pid in family), 60, "the cluster to end")
            left: list[int] = []
        except AssertionError:
            left = [pid for pid in family if _alive(pid)]
    finally:
        child.kill()
        for pid in family:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
    outcome = cli_outcome(child.returncode, err, leaked=left)
    outcome = "handled" if outcome == "unclear error" and child.returncode == 143 else outcome
    assert record(3, outcome) == "handled", (child.returncode, err, left)
