"""Class 2 of the reliability issue: a full disk, and requests too big for disk or memory.

Where the test runs as root and ``mount -t tmpfs`` works, a 512 KiB tmpfs is a real full
disk; the cases that write through a memmap run in a child process, so that a regression
(SIGBUS) is recorded as a crash instead of killing pytest. Elsewhere those cases skip and
the injected ``OSError(ENOSPC)`` cases below (``os.posix_fallocate``, ``os.fsync`` and
``shutil.disk_usage`` monkeypatched) cover the same code paths.
"""

from __future__ import annotations

import errno
import os
import shutil
import subprocess
import sys
import textwrap
from collections import namedtuple
from pathlib import Path

import numpy as np
import pytest
from _fault_log import api_outcome, cli_outcome, record, refused, temporaries

import lqgfourier as lf
from lqgfourier import cli
from lqgfourier.io import save_dataset, stream_npy

pytestmark = pytest.mark.filterwarnings("ignore::lqgfourier.atmosphere.CacheWarning")

SMALL = 512 * 1024  # bytes of the small file system; a 16 x 16 float32 frame is 1 KiB


def run(capsys: pytest.CaptureFixture[str], *argv: str | Path) -> tuple[int, str, str]:
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def small_fs(tmp_path: Path) -> Path:
    """A 512 KiB tmpfs (root only), unmounted afterwards."""
    folder = tmp_path / "small"
    folder.mkdir()
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root; the injected-ENOSPC tests cover this")
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={SMALL}", "tmpfs", str(folder)],
        capture_output=True,
        text=True,
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
    yield folder
    subprocess.run(["umount", "-l", str(folder)], capture_output=True)


def _fill(folder: Path) -> None:
    """Leave no free block in ``folder``'s file system."""
    with open(folder / "filler", "wb", buffering=0) as handle:
        try:
            while True:
                handle.write(b"\0" * 4096)
        except OSError as error:
            assert error.errno == errno.ENOSPC


def _child(code: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    """Run ``code`` in a child; an OSError ends it with exit 3 and its message on stdout."""
    script = (
        "import sys\ntry:\n"
        + textwrap.indent(textwrap.dedent(code), "    ")
        + ("\nexcept OSError as error:\n    print(error)\n    sys.exit(3)\n")
    )
    return subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
        timeout=300,
    )


def _child_outcome(done: subprocess.CompletedProcess[str], *names: str) -> str:
    if done.returncode < 0 or "Traceback" in done.stderr:
        return "crash"  # SIGBUS is -7
    if done.returncode == 3:
        message = done.stdout.strip()
        one_line = len(message.splitlines()) == 1
        return "clear error" if one_line and all(n in message for n in names) else "unclear error"
    return "handled" if done.returncode == 0 else "unclear error"


# -- a real full disk (tmpfs) ----------------------------------------------------------------


@pytest.mark.parametrize("when", ["full before", "filled meanwhile"])
def test_streamed_npy_on_a_full_disk_is_an_oserror_not_sigbus(small_fs: Path, when: str) -> None:
    # "filled meanwhile": the free-space check is told there is room (another process
    # frees and refills the disk), so the reservation itself must refuse.
    lie = (
        "import shutil, collections\n"
        "U = collections.namedtuple('U', 'total used free')\n"
        "shutil.disk_usage = lambda path: U(10**12, 0, 10**12)\n"
        if when == "filled meanwhile"
        else ""
    )
    done = _child(
        lie
        + f"""from lqgfourier.io import stream_npy
with stream_npy({str(small_fs / "big.npy")!r}, (2000, 16, 16)) as out:
    for t in range(2000):
        out[t] = t
"""
    )
    outcome = _child_outcome(done, "no space left", "big.npy", "needs 2.05 MB")
    outcome = "leak" if temporaries(small_fs) and outcome != "crash" else outcome
    assert refused(2, outcome, when) == "clear error", (done.returncode, done.stdout, done.stderr)


def test_save_dataset_on_a_full_disk(small_fs: Path) -> None:
    done = _child(
        f"""
        import numpy as np, lqgfourier as lf
        s = lf.Screens(np.ones((2000, 16, 16), np.float32), dt=5e-4, diameter=8.0)
        lf.io.save_dataset(s, {str(small_fs / "run.npy")!r})
        """
    )
    outcome = _child_outcome(done, "no space left", "run.npy")
    outcome = "leak" if temporaries(small_fs) and outcome != "crash" else outcome
    assert refused(2, outcome) == "clear error", (done.returncode, done.stdout, done.stderr)


def test_simulate_into_a_full_cache_through_the_api(small_fs: Path) -> None:
    # No CLI up-front check here: the reservation itself refuses, before any frame.
    done = _child(
        """
        import lqgfourier as lf
        lf.atmosphere.simulate("single-7", n_frames=2000, n=16, seed=1, progress=False)
        """,
        env={"LQGFOURIER_CACHE": str(small_fs)},
    )
    outcome = _child_outcome(done, "no space left", "screens-", "needs")
    leaked = temporaries(small_fs / "atmosphere")
    outcome = "leak" if leaked and outcome != "crash" else outcome
    assert refused(2, outcome) == "clear error", (done.returncode, done.stdout, done.stderr)


@pytest.mark.parametrize("where", ["--out", "cache", "both"])
def test_cli_simulate_is_refused_up_front_on_a_small_disk(
    small_fs: Path, tmp_path: Path, where: str
) -> None:
    cache = small_fs if where in ("cache", "both") else tmp_path / "cache"
    out = (small_fs if where in ("--out", "both") else tmp_path) / "s.npy"
    # "both": 300 frames fit once (300 KiB) but not twice on the same disk.
    frames = "300" if where == "both" else "2000"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "lqgfourier",
            "simulate",
            "single-7",
            "--frames",
            frames,
            "--n",
            "16",
            "-q",
            "-o",
            str(out),
        ],
        capture_output=True,
        text=True,
        env={**os.environ, "LQGFOURIER_CACHE": str(cache)},
        timeout=300,
    )
    names = {"--out": ["--out"], "cache": ["cache"], "both": ["--out and the screen cache"]}
    leaked = temporaries(small_fs, small_fs / "atmosphere")
    outcome = cli_outcome(done.returncode, done.stderr, names=names[where], leaked=leaked)
    assert refused(2, outcome, where) == "clear error", done.stderr


@pytest.mark.parametrize("flag", ["--csv", "--json"])
def test_replay_results_onto_a_full_disk(
    capsys: pytest.CaptureFixture[str], small_fs: Path, tmp_path: Path, flag: str
) -> None:
    rng = np.random.default_rng(1)
    data = lf.Modes(np.cumsum(rng.normal(size=(400, 2)), axis=0), dt=1e-3)
    test = save_dataset(data, tmp_path / "tt.npy")
    _fill(small_fs)
    code, _, err = run(capsys, "replay", test, flag, small_fs / "result.out", "-q")
    leaked = temporaries(small_fs)
    outcome = cli_outcome(code, err, names=["no space left", "result.out"], leaked=leaked)
    assert refused(2, outcome, flag) == "clear error", err


def test_sweep_onto_a_full_disk(
    capsys: pytest.CaptureFixture[str], small_fs: Path, tmp_path: Path
) -> None:
    config = tmp_path / "cfg.toml"
    config.write_text(
        '[base]\natmosphere = "single-7"\nn = 16\nn_train = 100\nn_test = 50\n'
        "[predictors.leaky]\ngain = 0.5\n"
    )
    (small_fs / "out").mkdir()
    _fill(small_fs)
    code, _, err = run(capsys, "sweep", config, "--out", small_fs / "out", "-q")
    leaked = temporaries(small_fs / "out")
    outcome = cli_outcome(code, err, names=["no space left", "sweep.csv"], leaked=leaked)
    assert refused(2, outcome) == "clear error", err


def test_a_report_onto_a_full_disk(
    capsys: pytest.CaptureFixture[str], small_fs: Path, tmp_path: Path
) -> None:
    np.save(tmp_path / "tt.npy", np.cumsum(np.random.default_rng(3).normal(size=(3000, 2)), 0))
    _fill(small_fs)
    code, _, err = run(
        capsys,
        "telemetry",
        tmp_path / "tt.npy",
        "--dt",
        "1e-3",
        "--out",
        small_fs / "report",
        "-q",
    )
    # The table reaches stdout before the report is written; the error is the only stderr line.
    leaked = temporaries(small_fs / "report")
    outcome = cli_outcome(code, err, names=["no space left", "report"], leaked=leaked)
    assert refused(2, outcome) == "clear error", err


# -- injected ENOSPC (no mount needed) -------------------------------------------------------


def _no_space(*args: object, **kwargs: object) -> None:
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def _unsupported(*args: object, **kwargs: object) -> None:
    raise OSError(errno.EOPNOTSUPP, os.strerror(errno.EOPNOTSUPP))


Usage = namedtuple("Usage", "total used free")


@pytest.mark.parametrize("reservation", ["ENOSPC", "unsupported", "missing"])
def test_stream_npy_reserves_or_checks_the_space(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, reservation: str
) -> None:
    if reservation == "ENOSPC":
        monkeypatch.setattr("lqgfourier.io.npy.os.posix_fallocate", _no_space, raising=False)
    else:
        # A file system that cannot reserve (or macOS, without posix_fallocate): the free
        # space is checked instead.
        if reservation == "missing":
            monkeypatch.delattr("lqgfourier.io.npy.os.posix_fallocate", raising=False)
        else:
            monkeypatch.setattr(
                "lqgfourier.io.npy.os.posix_fallocate", _unsupported, raising=False
            )
        monkeypatch.setattr("shutil.disk_usage", lambda path: Usage(10**6, 10**6 - 1000, 1000))
    outcome, error = api_outcome(
        lambda: stream_npy(tmp_path / "frames.npy", (100, 16, 16)),
        names=["no space left", "frames.npy", "needs 102 kB"],
    )
    outcome = "leak" if temporaries(tmp_path) else outcome
    assert refused(2, outcome, reservation) == "clear error", error


def test_a_fallback_with_room_still_writes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr("lqgfourier.io.npy.os.posix_fallocate", _unsupported, raising=False)
    with stream_npy(tmp_path / "ok.npy", (3, 2)) as out:
        out[:] = 1.0
    monkeypatch.undo()
    outcome = record(
        2, "handled" if lf.io.load_npy(tmp_path / "ok.npy").sum() == 6 else "wrong result"
    )
    assert outcome == "handled"


def test_cli_simulate_checks_the_disk_before_simulating(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("LQGFOURIER_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr("shutil.disk_usage", lambda path: Usage(10**9, 10**9 - 5000, 5000))
    started = []
    monkeypatch.setattr("lqgfourier.atmosphere.simulate", lambda *a, **k: started.append(1))
    code, _, err = run(
        capsys, "simulate", "single-7", "--frames", "100", "--n", "16", "-o", tmp_path / "s.npy"
    )
    outcome = cli_outcome(code, err, names=["--frames 100", "102 kB", "5 kB free"])
    assert refused(2, outcome) == "clear error" and not started, err


@pytest.mark.parametrize("cache", ["cache", "no cache"])
def test_an_impossible_request_is_refused_up_front(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, cache: str
) -> None:
    # 10**12 frames of 48 x 48 float32: 9.2 PB, on no disk and in no memory.
    monkeypatch.setenv("LQGFOURIER_CACHE", str(tmp_path / "cache"))
    argv = ["simulate", "single-7", "--frames", "1000000000000", "-o", tmp_path / "s.npy"]
    code, _, err = run(capsys, *argv, *(["--no-cache"] if cache == "no cache" else []))
    names = ["--frames 1000000000000", "9.22 PB"] + (["memory"] if cache == "no cache" else [])
    outcome = cli_outcome(code, err, names=names)
    assert refused(2, outcome, cache) == "clear error", err
    assert not (tmp_path / "cache").exists() or not any((tmp_path / "cache").rglob("*.tmp"))


def test_an_impossible_in_memory_simulation_is_refused_with_its_size() -> None:
    outcome, error = api_outcome(
        lambda: lf.atmosphere.simulate("single-7", n_frames=10**10, n=48, seed=1, cache=False),
        names=["10000000000 frames", "92.2 TB"],  # 1e10 * 48 * 48 * 4 bytes
    )
    assert isinstance(error, MemoryError)
    assert refused(2, outcome) == "clear error", error


def test_memory_error_inside_a_command_is_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    data = save_dataset(lf.Modes(np.zeros((100, 2)), dt=1e-3), tmp_path / "tt.npy")

    def out_of_memory(self: object, train: object) -> None:
        raise MemoryError("Unable to allocate 80.0 GiB for an array with shape (10000, 1000000)")

    monkeypatch.setattr(lf.Integrator, "fit", out_of_memory)
    code, _, err = run(capsys, "replay", data, "-q")
    outcome = cli_outcome(code, err, names=["out of memory", "80.0 GiB"])
    assert refused(2, outcome) == "clear error", err


def test_a_full_disk_while_appending_sweep_rows_keeps_the_rows(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    config = tmp_path / "cfg.toml"
    config.write_text(
        '[base]\natmosphere = "single-7"\nn = 16\nn_train = 100\nn_test = 50\n'
        "[predictors.leaky]\ngain = 0.5\n[sweep]\nseed = [1, 2, 3]\n"
    )
    import types

    import lqgfourier.experiments.sweep as sweep_module

    calls = []

    def second_row_fails(fd: int) -> None:
        calls.append(fd)
        if len(calls) == 2:
            _no_space()
        os.fsync(fd)

    # The sweep module's own os (its row appends), not every fsync of the process.
    patched = types.SimpleNamespace(
        **{k: getattr(os, k) for k in dir(os) if not k.startswith("__")}
    )
    patched.fsync = second_row_fails
    monkeypatch.setattr(sweep_module, "os", patched)
    original = sweep_module.run_sweep
    monkeypatch.setattr(
        sweep_module, "run_sweep", lambda *a, **k: original(*a, **{**k, "executor": "serial"})
    )
    code, _, err = run(capsys, "sweep", config, "--out", tmp_path / "out", "-q")
    monkeypatch.undo()
    rows = lf.experiments.read_sweep_csv(tmp_path / "out" / "sweep.csv")
    lost = len(rows) < 1  # the first row was on disk before the disk filled up
    outcome = cli_outcome(code, err, names=["no space left", "sweep.csv"], lost=lost)
    assert refused(2, outcome) == "clear error", err
