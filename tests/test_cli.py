"""Tests of the lqgfourier command line (in-process through main(), once as a subprocess)."""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import lqgfourier as lf
from lqgfourier import cli
from lqgfourier.cli import app as cli_app
from lqgfourier.io import load_dataset, read_json, save_dataset, sidecar_path
from lqgfourier.predictors import registry


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code: int, err: str, *fragments: str) -> None:
    """Exit code 2, stderr ends with exactly one error line (after any progress lines)."""
    assert code == 2
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    errors = [line for line in lines if line.startswith("lqgfourier: error: ")]
    assert len(errors) == 1 and lines[-1] == errors[0], err
    for fragment in fragments:
        assert fragment in errors[0], errors[0]


@pytest.fixture
def screens_file(tmp_path: Path) -> Path:
    rng = np.random.default_rng(7)
    # A random walk in time: the quasi-integrator's residual is the 2-frame increment.
    phase = np.cumsum(rng.normal(size=(120, 16, 16)), axis=0).astype(np.float32)
    s = lf.Screens(
        phase, dt=5e-4, diameter=8.0, pupil=lf.circular_mask(16, 8.0, grid_diameter_m=8.0)
    )
    return save_dataset(s, tmp_path / "screens.npy")


# -- version, help, argument errors ---------------------------------------------------------


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "--version")
    assert code == 0
    assert out.strip() == f"lqgfourier {lf.__version__}"


@pytest.mark.parametrize("command", [None, "simulate", "replay"])
def test_help_everywhere_with_examples(
    capsys: pytest.CaptureFixture[str], command: str | None
) -> None:
    argv = ["--help"] if command is None else [command, "--help"]
    code, out, _ = run(capsys, *argv)
    assert code == 0
    assert "examples:" in out
    assert "lqgfourier simulate" in out or "lqgfourier replay" in out
    if command is None:
        assert "simulate" in out and "replay" in out


def test_no_command(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys)
    assert_one_line_error(code, err, "choose a command: simulate, replay")


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["bogus"], "invalid choice: 'bogus'"),
        (["simulate", "windy", "--out", "x.npy"], "invalid choice: 'windy'"),
        (["simulate", "single-7"], "the following arguments are required: --out"),
        (["simulate", "single-7", "--out", "x.npy", "--frames", "0"], "expected a number >= 1"),
        (["simulate", "single-7", "--out", "x.npy", "--r0", "-1"], "expected a finite number > 0"),
        (["simulate", "single-7", "--out", "x.npy", "--seed", "x"], "expected a whole number"),
        (["replay", "t.npy", "--lag", "two"], "argument --lag: expected a whole number"),
        (["replay", "t.npy", "--split", "1.5"], "expected a fraction in (0, 1)"),
        (["replay", "t.npy", "--frobnicate"], "unrecognized arguments: --frobnicate"),
        (["replay"], "the following arguments are required: test"),
    ],
)
def test_bad_arguments(capsys: pytest.CaptureFixture[str], argv: list[str], fragment: str) -> None:
    code, _, err = run(capsys, *argv)
    assert_one_line_error(code, err, fragment)


# -- replay ---------------------------------------------------------------------------------


def test_replay_prints_the_table_and_writes_csv_json(
    capsys: pytest.CaptureFixture[str], screens_file: Path, tmp_path: Path
) -> None:
    code, out, err = run(
        capsys,
        "replay",
        str(screens_file),
        "--lag",
        "2",
        "--csv",
        str(tmp_path / "r.csv"),
        "--json",
        str(tmp_path / "r.json"),
    )
    assert code == 0, err
    # Recompute independently: test half, residual = frame t minus frame t-2, inner 7 m,
    # piston removed, mean and std (ddof=0) over the scored frames.
    data = load_dataset(screens_file)
    test = np.asarray(data.phase[60:], dtype=np.float64)
    mask = data.inner_mask(7.0)
    residual = (test[2:] - test[:-2])[:, mask]
    rms = np.sqrt(np.mean((residual - residual.mean(axis=1, keepdims=True)) ** 2, axis=1))
    lines = [line for line in out.splitlines() if line.startswith("| integrator")]
    assert len(lines) == 1
    cells = [c.strip() for c in lines[0].strip("|").split("|")]
    assert float(cells[1]) == pytest.approx(rms.mean(), rel=1e-3)  # printed to 3 digits
    assert float(cells[2]) == pytest.approx(rms.std(), rel=1e-3)
    assert cells[5:] == ["58", "2"]  # 60 test frames, 2 warm-up frames at lag 2
    with (tmp_path / "r.csv").open() as handle:
        row = next(csv.DictReader(handle))
    assert float(row["mean_nm"]) == pytest.approx(rms.mean(), rel=1e-9)
    assert float(row["strehl"]) == pytest.approx(np.exp(-((2 * np.pi * rms.mean() / 500) ** 2)))
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["summary"][0]["n_scored"] == 58


def test_replay_separate_train_and_options(
    capsys: pytest.CaptureFixture[str], screens_file: Path, tmp_path: Path
) -> None:
    data = load_dataset(screens_file)
    train = save_dataset(data[:40], tmp_path / "train")
    test = save_dataset(data[40:], tmp_path / "test")
    code, out, err = run(
        capsys,
        "replay",
        str(test),
        "--train",
        str(train),
        "--lag",
        "3",
        "--eval-diameter",
        "5",
        "--remove-tiptilt",
        "--wavelength-nm",
        "1633",
        "-q",
    )
    assert code == 0, err
    assert err == ""  # --quiet
    assert "Strehl @ 1633 nm" in out
    expected = lf.replay(
        {"integrator": lf.Integrator(lag=3).fit(data[:40])},
        data[40:],
        eval_mask=data.inner_mask(5.0),
        remove_tiptilt=True,
        wavelength_nm=1633,
    )
    assert expected.table() in out


def test_replay_modal_file_with_dt(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    values = np.cumsum(np.random.default_rng(1).normal(size=(200, 2)), axis=0)
    np.save(tmp_path / "tt.npy", values)
    code, out, err = run(
        capsys,
        "replay",
        str(tmp_path / "tt.npy"),
        "--dt",
        "1e-3",
        "--unit",
        "arcsec",
        "--split",
        "100",
    )
    assert code == 0, err
    assert "WFE mean (arcsec)" in out
    expected = lf.replay(
        {"integrator": lf.Integrator(lag=2).fit(lf.Modes(values[:100], dt=1e-3, unit="arcsec"))},
        lf.Modes(values[100:], dt=1e-3, unit="arcsec"),
    )
    assert expected.table() in out


def test_replay_param_reaches_the_predictor(
    capsys: pytest.CaptureFixture[str], screens_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen: dict[str, object] = {}

    class Recorder(lf.Integrator):
        def __init__(self, *, lag: int = 2, label: str = "", scale: float = 1.0) -> None:
            super().__init__(lag=lag)
            self.label, self.scale = label, scale  # scikit-learn rule: store the options
            seen.update(lag=lag, label=label, scale=scale)

    monkeypatch.setitem(registry.REGISTRY, "recorder", Recorder)  # one entry joins it
    code, out, err = run(
        capsys,
        "replay",
        str(screens_file),
        "--predictors",
        "integrator,recorder",
        "--param",
        "recorder.label=hann",
        "--param",
        "recorder.scale=0.5",
        "--lag",
        "4",
    )
    assert code == 0, err
    assert seen == {"lag": 4, "label": "hann", "scale": 0.5}
    assert "| recorder |" in out


def test_registry_lists_the_package_predictors() -> None:
    assert {
        "integrator": lf.Integrator,
        "leaky": lf.LeakyIntegrator,
        "pfc": lf.PFC,
        "eof": lf.EOF,
        "supervised": lf.Supervised,
    } == registry.REGISTRY


@pytest.mark.parametrize(
    ("extra", "fragments"),
    [
        (["--predictors", "oracle"], ["unknown predictor 'oracle'", "integrator"]),
        (["--predictors", ","], ["--predictors is empty"]),
        (["--predictors", "integrator,integrator"], ["names a predictor twice"]),
        (["--param", "integrator.gain"], ["must look like NAME.OPTION=VALUE"]),
        (["--param", "eof.alpha=1"], ["names predictor 'eof', which is not in --predictors"]),
        (["--param", "integrator.gain=0.5"], ["cannot build predictor 'integrator'"]),
        (["--eval-diameter", "0.1"], ["selects no pupil pixel"]),
        (["--split", "500"], ["n_train must leave frames on both sides"]),
        (["--baseline", "pfc"], ["--baseline 'pfc' is not among --predictors"]),
    ],
)
def test_replay_user_errors(
    capsys: pytest.CaptureFixture[str], screens_file: Path, extra: list[str], fragments: list[str]
) -> None:
    code, _, err = run(capsys, "replay", str(screens_file), *extra)
    assert_one_line_error(code, err, *fragments)


def test_replay_file_errors(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, _, err = run(capsys, "replay", str(tmp_path / "missing.npy"))
    assert_one_line_error(code, err, "no such file", "missing.npy")
    np.save(tmp_path / "bare.npy", np.zeros((10, 2)))
    code, _, err = run(capsys, "replay", str(tmp_path / "bare.npy"))
    assert_one_line_error(code, err, "has no lqgfourier sidecar", "pass --dt SECONDS")
    np.save(tmp_path / "cube.npy", np.zeros((10, 2, 2, 2)))
    code, _, err = run(capsys, "replay", str(tmp_path / "cube.npy"), "--dt", "1e-3")
    assert_one_line_error(code, err, "modal telemetry must be (n_frames, n_modes)")
    code, _, err = run(
        capsys, "replay", str(tmp_path / "bare.npy"), "--dt", "1", "--remove-tiptilt"
    )
    assert_one_line_error(code, err, "apply to screens only")
    (tmp_path / "bad.npy").write_bytes(b"garbage")
    (tmp_path / "bad.json").write_text("{")
    code, _, err = run(capsys, "replay", str(tmp_path / "bad.npy"))
    assert_one_line_error(code, err, "corrupt")


def test_system_errors_are_one_line(
    capsys: pytest.CaptureFixture[str], screens_file: Path, tmp_path: Path
) -> None:
    target = tmp_path / "no" / "such" / "folder" / "r.csv"
    code, _, err = run(capsys, "replay", str(screens_file), "--csv", str(target))
    assert_one_line_error(code, err, "does not exist", str(target))


def test_replay_mixed_kinds(
    capsys: pytest.CaptureFixture[str], screens_file: Path, tmp_path: Path
) -> None:
    modes = save_dataset(lf.Modes(np.zeros((50, 2)), dt=1e-3), tmp_path / "modes")
    code, _, err = run(capsys, "replay", str(screens_file), "--train", str(modes))
    assert_one_line_error(code, err, "--train holds Modes but the test file holds Screens")


def test_debug_reraises_user_errors(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        cli.main(["replay", str(tmp_path / "missing.npy"), "--debug"])
    with pytest.raises(FileNotFoundError):
        cli.main(["--debug", "replay", str(tmp_path / "missing.npy")])


# -- simulate -------------------------------------------------------------------------------


def test_simulate_writes_what_replay_reads(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("LQGFOURIER_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "runs" / "s14.npy"
    argv = ["simulate", "single-14", "--frames", "60", "--seed", "3", "--n", "16", "-q"]
    code, _, err = run(capsys, *argv, "--out", str(out), "--dt", "1e-3", "--r0", "0.2")
    assert code == 0, err
    saved = load_dataset(out, verify=True)
    direct = lf.atmosphere.simulate(
        "single-14", n_frames=60, seed=3, n=16, dt=1e-3, r0=0.2, cache=False, progress=False
    )
    np.testing.assert_array_equal(saved.phase, direct.phase)
    np.testing.assert_array_equal(saved.pupil, direct.pupil)
    assert (saved.dt, saved.diameter) == (1e-3, 8.0)
    provenance = read_json(sidecar_path(out))["provenance"]
    assert provenance["profile"] == "single-14" and provenance["seed"] == 3
    assert provenance["r0"] == 0.2 and provenance["n_frames"] == 60
    code, table, err = run(capsys, "replay", str(out), "-q")
    assert code == 0, err
    assert "| integrator |" in table


def test_simulate_refuses_a_folder(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, _, err = run(
        capsys, "simulate", "single-7", "--frames", "5", "--n", "8", "--out", str(tmp_path)
    )
    assert_one_line_error(code, err, "is a folder")


# -- extension, interruption, subprocess ---------------------------------------------------


def test_a_new_subcommand_is_one_registration(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(cli_app, "SUBCOMMANDS", dict(cli_app.SUBCOMMANDS))

    def configure(parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--times", type=int, default=1)

    def execute(args: argparse.Namespace) -> int:
        print("hello " * args.times)
        return 0

    cli_app.SUBCOMMANDS["hello"] = cli.Subcommand(
        "hello", "say hello", "Says hello.", "  lqgfourier hello", configure, execute
    )
    code, out, _ = run(capsys, "hello", "--times", "2")
    assert code == 0 and out.strip() == "hello hello"
    code, out, _ = run(capsys, "--help")
    assert "say hello" in out


def test_user_errors_raised_by_a_command_and_ctrl_c(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(cli_app, "SUBCOMMANDS", dict(cli_app.SUBCOMMANDS))

    def fail(args: argparse.Namespace) -> int:
        raise ValueError("first line\nsecond line")

    def interrupt(args: argparse.Namespace) -> int:
        raise KeyboardInterrupt

    cli_app.SUBCOMMANDS["fail"] = cli.Subcommand("fail", "h", "d", "e", lambda p: None, fail)
    cli_app.SUBCOMMANDS["stop"] = cli.Subcommand("stop", "h", "d", "e", lambda p: None, interrupt)
    code, _, err = run(capsys, "fail")
    assert_one_line_error(code, err, "first line second line")
    code, _, err = run(capsys, "stop")
    assert code == 130 and err.strip() == "lqgfourier: interrupted"


def test_python_dash_m_subprocess(tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "lqgfourier", "--help"], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0
    assert "usage: lqgfourier" in done.stdout and "replay" in done.stdout
    failed = subprocess.run(
        [sys.executable, "-m", "lqgfourier", "replay", str(tmp_path / "none.npy")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert failed.returncode == 2
    assert failed.stderr.strip().count("\n") == 0
    assert failed.stderr.startswith("lqgfourier: error: no such file")
    assert "Traceback" not in failed.stderr
