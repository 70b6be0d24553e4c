"""Class 5 of the reliability issue: tracebacks at the command line.

Truncated, empty and garbage files of every format the command line reads (data sets and
their sidecars, bare ``.npy``, ``.npz``, FITS, gzipped FITS, HDF5, IDL ``.sav``, sweep
TOML, the Keck folder), folders given as files, out-of-memory errors, a closed stdout:
each must end in one line naming the file (exit 2), never in a traceback.
"""

from __future__ import annotations

import gzip
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from _fault_log import cli_outcome, record, refused

import lqgfourier as lf
from lqgfourier import cli
from lqgfourier.io import save_dataset, sidecar_path

GARBAGE = bytes(range(256)) * 20  # not any format's magic number


def run(capsys: pytest.CaptureFixture[str], *argv: str | Path) -> tuple[int, str, str]:
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def values(n_frames: int = 100) -> np.ndarray:
    return np.cumsum(np.random.default_rng(2).normal(size=(n_frames, 2)), axis=0)


# One writer per format: a valid file of modal telemetry at the given path.
def _npy(path: Path) -> None:
    np.save(path, values())


def _npz(path: Path) -> None:
    np.savez_compressed(path, tt=values())


def _fits(path: Path) -> None:
    from astropy.io import fits

    fits.writeto(path, values(), overwrite=True)


def _fits_gz(path: Path) -> None:
    from astropy.io import fits

    plain = path.with_suffix("")
    fits.writeto(plain, values(), overwrite=True)
    path.write_bytes(gzip.compress(plain.read_bytes()))
    plain.unlink()


def _hdf5(path: Path) -> None:
    h5py = pytest.importorskip("h5py")
    with h5py.File(path, "w") as handle:
        handle["tt"] = values()


def _sav(path: Path) -> None:
    import scipy.io

    source = Path(scipy.io.__file__).parent / "tests" / "data" / "array_float32_2d.sav"
    if not source.is_file():
        pytest.skip("scipy installed without its IDL test files")
    shutil.copy(source, path)


FORMATS: dict[str, tuple[str, Callable[[Path], None]]] = {
    "npy": ("tt.npy", _npy),
    "npz": ("tt.npz", _npz),
    "fits": ("tt.fits", _fits),
    "fits.gz": ("tt.fits.gz", _fits_gz),
    "hdf5": ("tt.h5", _hdf5),
    "sav": ("tt.sav", _sav),
}


def _spoil(path: Path, how: str) -> None:
    data = path.read_bytes()
    if how == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif how == "cut after the header":
        path.write_bytes(data[: min(len(data) - 1, 200)])
    elif how == "empty":
        path.write_bytes(b"")
    elif how == "garbage":
        path.write_bytes(GARBAGE)
    elif how == "a byte changed":
        middle = len(data) * 3 // 4
        path.write_bytes(data[:middle] + bytes([data[middle] ^ 0xFF]) + data[middle + 1 :])
    else:
        raise AssertionError(how)


SPOILS = ["truncated", "cut after the header", "empty", "garbage"]


@pytest.mark.parametrize("how", SPOILS)
@pytest.mark.parametrize("fmt", list(FORMATS))
def test_bad_modal_files_are_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, fmt: str, how: str
) -> None:
    name, write = FORMATS[fmt]
    path = tmp_path / name
    write(path)
    _spoil(path, how)
    code, _, err = run(capsys, "replay", path, "--dt", "1e-3", "-q")
    outcome = refused(5, cli_outcome(code, err, names=[name]), f"{fmt} {how}")
    assert outcome == "clear error", err


def test_a_corrupt_member_of_a_compressed_npz(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    path = tmp_path / "tt.npz"
    _npz(path)
    _spoil(path, "a byte changed")
    code, _, err = run(capsys, "replay", path, "--dt", "1e-3", "-q")
    assert refused(5, cli_outcome(code, err, names=["tt.npz"])) == "clear error", err


@pytest.mark.parametrize("how", [*SPOILS, "trailing bytes", "pickled objects"])
def test_bad_frames_of_a_data_set_are_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, how: str
) -> None:
    path = save_dataset(lf.Modes(values(), dt=1e-3), tmp_path / "run.npy")
    if how == "trailing bytes":
        path.write_bytes(path.read_bytes() + b"\0" * 16)
    elif how == "pickled objects":
        np.save(path, np.array([{"a": 1}] * 4, dtype=object), allow_pickle=True)
    else:
        _spoil(path, how)
    code, _, err = run(capsys, "replay", path, "-q")
    assert refused(5, cli_outcome(code, err, names=["run.npy"]), how) == "clear error", err


SIDECARS = {
    "truncated": lambda text: text[: len(text) // 2],
    "empty": lambda text: "",
    "garbage": lambda text: GARBAGE.decode("latin-1"),
    "not an object": lambda text: "[1, 2, 3]",
    "dt a string": lambda text: text.replace('"dt": 0.001', '"dt": "fast"'),
    "dt negative": lambda text: text.replace('"dt": 0.001', '"dt": -0.001'),
    "names of the wrong length": lambda text: text.replace('"mode1"', '"mode1", "x"'),
    "shape a string": lambda text: text.replace('"shape": [', '"shape": ["a", '),
    "format from the future": lambda text: text.replace(
        '"format_version": 1', '"format_version": 99'
    ),
    "kind unknown": lambda text: text.replace('"kind": "modes"', '"kind": "voxels"'),
}


@pytest.mark.parametrize("how", list(SIDECARS))
def test_bad_sidecars_are_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, how: str
) -> None:
    path = save_dataset(lf.Modes(values(), dt=1e-3), tmp_path / "run.npy")
    sidecar = sidecar_path(path)
    spoilt = SIDECARS[how](sidecar.read_text())
    assert spoilt != sidecar.read_text()
    sidecar.write_text(spoilt, encoding="latin-1")
    code, _, err = run(capsys, "replay", path, "-q")
    outcome = refused(5, cli_outcome(code, err, names=["run."]), how)
    assert outcome == "clear error", err


TOML = '[base]\natmosphere = "single-7"\nn = 16\n[predictors.leaky]\ngain = 0.5\n'


@pytest.mark.parametrize("how", ["truncated", "empty", "garbage"])
def test_bad_sweep_configs_are_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, how: str
) -> None:
    path = tmp_path / "cfg.toml"
    path.write_text(TOML)
    _spoil(path, how)
    code, _, err = run(capsys, "sweep", path, "--out", tmp_path / "out", "-q")
    assert refused(5, cli_outcome(code, err, names=["cfg.toml"]), how) == "clear error", err


@pytest.mark.parametrize("how", SPOILS)
@pytest.mark.parametrize("stem", ["OpenLoop", "Centroid"])
def test_bad_keck_files_are_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, stem: str, how: str
) -> None:
    folder = tmp_path / "keck"
    folder.mkdir()
    for name in ("OpenLoop", "Centroid", "Commands"):
        np.save(folder / f"{name}_n0088.npy", values(400).astype(">f4"))
    _spoil(folder / f"{stem}_n0088.npy", how)
    code, _, err = run(capsys, "telemetry", folder, "--out", tmp_path / "report", "-q")
    outcome = refused(5, cli_outcome(code, err, names=[f"{stem}_n0088.npy"]), f"{stem} {how}")
    assert outcome == "clear error", err


@pytest.mark.parametrize("command", ["replay", "replay --dt", "telemetry", "sweep"])
def test_a_folder_where_a_file_is_expected(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, command: str
) -> None:
    folder = tmp_path / "data.npy"
    folder.mkdir()
    argv = {
        "replay": ["replay", folder],
        "replay --dt": ["replay", folder, "--dt", "1e-3"],
        "telemetry": ["telemetry", folder, "--dt", "1e-3", "--out", tmp_path / "r"],
        "sweep": ["sweep", folder, "--out", tmp_path / "o"],
    }[command]
    code, _, err = run(capsys, *argv, "-q")
    assert refused(5, cli_outcome(code, err, names=["data.npy"]), command) == "clear error", err


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root reads anything")
def test_an_unreadable_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "tt.npy"
    _npy(path)
    path.chmod(0)
    code, _, err = run(capsys, "replay", path, "--dt", "1e-3", "-q")
    assert refused(5, cli_outcome(code, err, names=["tt.npy"])) == "clear error", err


def test_a_closed_stdout_is_not_a_traceback(tmp_path: Path) -> None:
    path = save_dataset(lf.Modes(values(), dt=1e-3), tmp_path / "run.npy")
    child = subprocess.Popen(
        [sys.executable, "-m", "lqgfourier", "replay", str(path), "-q"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert child.stdout is not None and child.stderr is not None
    child.stdout.close()  # like "| head" exiting before the table is printed
    err = child.stderr.read()
    code = child.wait(timeout=120)
    outcome = "crash" if "Traceback" in err or "Exception ignored" in err else "handled"
    assert record(5, outcome) == "handled" and code == 141, (code, err)


def test_an_unexpected_exception_is_one_line_and_exit_1(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The safety net for bugs (not a user error, so not counted): one line, how to see more.
    path = save_dataset(lf.Modes(values(), dt=1e-3), tmp_path / "run.npy")

    def bug(self: object, data: object) -> None:
        raise TypeError("unsupported operand")

    monkeypatch.setattr(lf.Integrator, "fit", bug)
    code, _, err = run(capsys, "replay", path, "-q")
    lines = err.strip().splitlines()
    assert code == 1 and len(lines) == 1 and "Traceback" not in err
    assert "internal error (TypeError: unsupported operand)" in lines[0] and "--debug" in lines[0]
