"""Class 1 of the reliability issue: data loss.

Outputs aimed at inputs (and at their JSON sidecars, through other spellings, links and
hard links), foreign or corrupt results files in a sweep folder, and writes that fail
half-way: an input or an earlier result must never change or vanish.
"""

from __future__ import annotations

import csv
import errno
import io
import os
from pathlib import Path

import numpy as np
import pytest
from _fault_log import cli_outcome, digest, record, refused, temporaries

import lqgfourier as lf
from lqgfourier import cli
from lqgfourier.experiments import read_sweep_csv
from lqgfourier.io import save_dataset, sidecar_path

pytestmark = pytest.mark.filterwarnings("ignore::lqgfourier.atmosphere.CacheWarning")


def run(capsys: pytest.CaptureFixture[str], *argv: str | Path) -> tuple[int, str, str]:
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def screens(n_frames: int = 80, seed: int = 3) -> lf.Screens:
    rng = np.random.default_rng(seed)
    phase = np.cumsum(rng.normal(size=(n_frames, 16, 16)), axis=0).astype(np.float32)
    return lf.Screens(phase, dt=5e-4, diameter=8.0)


@pytest.fixture
def data(tmp_path: Path) -> dict[str, Path]:
    """A test and a training data set (frames + sidecars) and a bare modal file."""
    test = save_dataset(screens(seed=3), tmp_path / "test.npy")
    train = save_dataset(screens(seed=4), tmp_path / "train.npy")
    bare = tmp_path / "tt.npy"
    np.save(bare, np.cumsum(np.random.default_rng(5).normal(size=(200, 2)), axis=0))
    return {"test": test, "train": train, "bare": bare}


def _inputs(data: dict[str, Path]) -> list[Path]:
    return [data["test"], sidecar_path(data["test"]), data["train"], sidecar_path(data["train"])]


# -- outputs aimed at inputs -----------------------------------------------------------------

TARGETS = {
    "test frames": lambda d: d["test"],
    "test sidecar": lambda d: sidecar_path(d["test"]),
    "train frames": lambda d: d["train"],
    "train sidecar": lambda d: sidecar_path(d["train"]),
    "test frames via ./": lambda d: Path(os.path.relpath(d["test"])).parent / "." / "test.npy",
    "test frames via ..": lambda d: d["test"].parent / ".." / d["test"].parent.name / "test.npy",
}


@pytest.mark.parametrize("flag", ["--csv", "--json"])
@pytest.mark.parametrize("target", list(TARGETS))
def test_replay_outputs_never_overwrite_an_input(
    capsys: pytest.CaptureFixture[str], data: dict[str, Path], flag: str, target: str
) -> None:
    out = TARGETS[target](data)
    before = digest(*_inputs(data))
    code, _, err = run(capsys, "replay", data["test"], "--train", data["train"], flag, out, "-q")
    lost = digest(*_inputs(data)) != before
    outcome = refused(1, cli_outcome(code, err, names=[flag, "overwrite"], lost=lost), target)
    assert outcome == "clear error", err


@pytest.mark.parametrize("link", ["symlink", "hardlink"])
def test_replay_outputs_through_links_are_refused(
    capsys: pytest.CaptureFixture[str], data: dict[str, Path], tmp_path: Path, link: str
) -> None:
    alias = tmp_path / f"alias-{link}.csv"
    if link == "symlink":
        alias.symlink_to(sidecar_path(data["test"]))
    else:
        os.link(data["test"], alias)
    before = digest(*_inputs(data))
    code, _, err = run(capsys, "replay", data["test"], "--csv", alias, "-q")
    lost = digest(*_inputs(data)) != before
    outcome = refused(1, cli_outcome(code, err, names=["--csv"], lost=lost), link)
    assert outcome == "clear error", err


def test_replay_output_aimed_at_a_bare_modal_input(
    capsys: pytest.CaptureFixture[str], data: dict[str, Path]
) -> None:
    before = digest(data["bare"])
    code, _, err = run(
        capsys, "replay", data["bare"], "--dt", "1e-3", "--json", data["bare"], "-q"
    )
    lost = digest(data["bare"]) != before
    outcome = refused(1, cli_outcome(code, err, names=["--json", "tt.npy"], lost=lost))
    assert outcome == "clear error", err


def test_csv_and_json_on_one_file_are_refused(
    capsys: pytest.CaptureFixture[str], data: dict[str, Path], tmp_path: Path
) -> None:
    target = tmp_path / "both.out"
    code, _, err = run(capsys, "replay", data["test"], "--csv", target, "--json", target, "-q")
    outcome = refused(1, cli_outcome(code, err, names=["--csv", "--json"]))
    assert outcome == "clear error" and not target.exists(), err


def test_train_equal_to_test_is_refused(
    capsys: pytest.CaptureFixture[str], data: dict[str, Path]
) -> None:
    code, _, err = run(capsys, "replay", data["test"], "--train", sidecar_path(data["test"]), "-q")
    outcome = refused(1, cli_outcome(code, err, names=["--train"]))
    assert outcome == "clear error", err


def test_simulate_out_inside_the_cache_is_refused(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("LQGFOURIER_CACHE", str(tmp_path / "cache"))
    entry = tmp_path / "cache" / "atmosphere" / "screens-x.npy"
    code, _, err = run(
        capsys, "simulate", "single-7", "--frames", "5", "--n", "16", "-q", "-o", entry
    )
    outcome = refused(1, cli_outcome(code, err, names=["--out", "cache"]))
    assert outcome == "clear error" and not entry.exists(), err


def test_telemetry_report_folder_on_an_input_file_is_refused(
    capsys: pytest.CaptureFixture[str], data: dict[str, Path]
) -> None:
    before = digest(data["bare"])
    code, _, err = run(
        capsys, "telemetry", data["bare"], "--dt", "1e-3", "--out", data["bare"], "-q"
    )
    lost = digest(data["bare"]) != before
    outcome = refused(1, cli_outcome(code, err, names=["--out"], lost=lost))
    assert outcome == "clear error", err


SWEEP = """\
[base]
atmosphere = "single-7"
n = 16
n_train = 200
n_test = 100
[predictors.leaky]
gain = 0.5
[sweep]
seed = [1, 2]
"""


@pytest.mark.parametrize("name", ["sweep.csv", "sweep_seed.png"])
def test_sweep_outputs_never_overwrite_the_config(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, name: str
) -> None:
    config = tmp_path / name
    config.write_text(SWEEP + '[output]\nplot_x = ["seed"]\n')
    before = digest(config)
    code, _, err = run(capsys, "sweep", config, "--out", tmp_path, "-q")
    lost = digest(config) != before
    outcome = refused(1, cli_outcome(code, err, names=["--out", name], lost=lost), name)
    assert outcome == "clear error", err


# -- foreign, corrupt and other sweeps' results files ----------------------------------------


def _rows(text: str) -> list[list[str]]:
    return list(csv.reader(io.StringIO(text)))


def _text(rows: list[list[str]]) -> str:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerows(rows)
    return buffer.getvalue()


def _replace_cell(text: str, line: int, column: str, value: str) -> str:
    rows = _rows(text)
    rows[line][rows[0].index(column)] = value
    return _text(rows)


def _cut_row(text: str, line: int) -> str:
    rows = _rows(text)
    rows[line] = rows[line][:5]
    return _text(rows)


# Each takes a real sweep CSV of two runs (header, two rows) and spoils it.
FOREIGN = {
    "a CSV of another program": lambda text: b"name,value\nalpha,1\nbeta,2\n",
    "not UTF-8": lambda text: text.encode() + b"\xff\xfe garbage\n",
    "NUL in a run key": lambda text: _replace_cell(text, 1, "run_key", "ab\x00cd").encode(),
    "a short middle row": lambda text: _cut_row(text, 1).encode(),
    "an unknown status": lambda text: _replace_cell(text, 2, "status", "running").encode(),
    "a bad run key": lambda text: _replace_cell(text, 1, "run_key", "zz").encode(),
}


@pytest.fixture(scope="module")
def sweep_csv(tmp_path_factory: pytest.TempPathFactory) -> str:
    folder = tmp_path_factory.mktemp("sweep")
    (folder / "cfg.toml").write_text(SWEEP)
    assert cli.main(["sweep", str(folder / "cfg.toml"), "--out", str(folder), "-q"]) == 0
    return (folder / "sweep.csv").read_text()


@pytest.mark.parametrize("kind", list(FOREIGN))
def test_a_foreign_or_corrupt_results_file_is_an_error_and_kept(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, sweep_csv: str, kind: str
) -> None:
    config = tmp_path / "cfg.toml"
    config.write_text(SWEEP.replace("[1, 2]", "[1, 2, 3]"))
    out = tmp_path / "out"
    out.mkdir()
    (out / "sweep.csv").write_bytes(FOREIGN[kind](sweep_csv))
    before = digest(out / "sweep.csv")
    code, _, err = run(capsys, "sweep", config, "--out", out, "-q")
    lost = digest(out / "sweep.csv") != before
    outcome = refused(1, cli_outcome(code, err, names=["sweep.csv"], lost=lost), kind)
    assert outcome == "clear error", err


def test_a_folder_named_like_the_results_file(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    config = tmp_path / "cfg.toml"
    config.write_text(SWEEP)
    (tmp_path / "out" / "sweep.csv").mkdir(parents=True)
    code, _, err = run(capsys, "sweep", config, "--out", tmp_path / "out", "-q")
    outcome = refused(1, cli_outcome(code, err, names=["sweep.csv"]))
    assert outcome == "clear error", err


def test_rows_of_another_sweep_are_kept_when_resuming(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "out"
    first = tmp_path / "first.toml"
    first.write_text(SWEEP)
    assert run(capsys, "sweep", first, "--out", out, "-q")[0] == 0
    old_rows = read_sweep_csv(out / "sweep.csv")
    # Another sweep in the same folder: other run keys and a new predictor column.
    second = tmp_path / "second.toml"
    second.write_text(SWEEP.replace("gain = 0.5", "gain = 0.3").replace("[1, 2]", "[3]"))
    code, _, err = run(capsys, "sweep", second, "--out", out)
    rows = read_sweep_csv(out / "sweep.csv")
    by_key = {row["run_key"]: row for row in rows}
    kept = all(
        by_key.get(row["run_key"], {}).get(column) == value
        for row in old_rows
        for column, value in row.items()
    )
    outcome = record(1, cli_outcome(code, err, lost=not kept))
    assert outcome == "handled" and len(rows) == 3, err
    assert "2 rows of other runs kept" in err


# -- writes that fail half-way ---------------------------------------------------------------


def _no_space(*args: object, **kwargs: object) -> None:
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


@pytest.mark.parametrize("flag", ["--csv", "--json"])
def test_a_failed_result_write_keeps_the_old_file(
    capsys: pytest.CaptureFixture[str],
    data: dict[str, Path],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    flag: str,
) -> None:
    # Injected: the disk fills up while the new file is flushed (no mount needed).
    target = tmp_path / "result.out"
    target.write_text("the previous result\n")
    monkeypatch.setattr("lqgfourier.io.atomic.os.fsync", _no_space)
    code, _, err = run(capsys, "replay", data["test"], flag, target, "-q")
    monkeypatch.undo()
    lost = target.read_text() != "the previous result\n"
    outcome = refused(
        1,
        cli_outcome(
            code, err, names=["no space", "result.out"], lost=lost, leaked=temporaries(tmp_path)
        ),
        flag,
    )
    assert outcome == "clear error", err


def test_a_failed_dataset_overwrite_keeps_the_old_pair(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    old = save_dataset(screens(n_frames=20, seed=1), tmp_path / "run.npy")
    before = digest(old, sidecar_path(old))
    # Injected ENOSPC while the new frames are reserved (posix_fallocate).
    monkeypatch.setattr("lqgfourier.io.npy.os.posix_fallocate", _no_space, raising=False)
    with pytest.raises(OSError, match="no space left") as caught:
        save_dataset(screens(n_frames=40, seed=2), old)
    monkeypatch.undo()
    lost = digest(old, sidecar_path(old)) != before
    named = "run.npy" in str(caught.value)
    back = lf.io.load_dataset(old, verify=True)
    outcome = "lost data" if lost else ("leak" if temporaries(tmp_path) else "clear error")
    refused(1, outcome if named else "unclear error")
    assert outcome == "clear error" and back.n_frames == 20


def test_a_killed_save_leaves_the_old_pair_whole(tmp_path: Path) -> None:
    import subprocess
    import sys

    old = save_dataset(screens(n_frames=20, seed=1), tmp_path / "run.npy")
    before = digest(old, sidecar_path(old))
    # A child saves a large data set over it and is killed while copying the frames.
    script = (
        "import os, signal, numpy as np, lqgfourier as lf\n"
        "import lqgfourier.io.dataset as d\n"
        "class Frames(np.ndarray):\n"
        "    def __getitem__(self, key):\n"
        "        os.kill(os.getpid(), signal.SIGKILL)\n"
        "s = lf.Screens(np.zeros((50, 16, 16), np.float32), dt=5e-4, diameter=8.0)\n"
        "object.__setattr__(s, 'phase', s.phase.view(Frames))\n"
        f"d.save_dataset(s, {str(old)!r})\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    lost = digest(old, sidecar_path(old)) != before
    outcome = record(1, "lost data" if lost else "handled")
    assert done.returncode == -9 and outcome == "handled"
    assert lf.io.load_dataset(old, verify=True).n_frames == 20
    # The killed writer's temporary file goes at the next write to that name.
    assert len(temporaries(tmp_path)) == 1
    save_dataset(screens(n_frames=10, seed=5), tmp_path / "run.npy")
    assert temporaries(tmp_path) == []
