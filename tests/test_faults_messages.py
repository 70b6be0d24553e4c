"""Class 7 of the reliability issue: poor messages.

Wrong types for a layer, negative or fractional seeds, non-predictors given to ``replay``,
a cache variable that names a file, a read-only shared cache, NumPy scalars where Python
numbers are accepted: one ``ValueError`` naming the argument (or, for legitimate input,
the same result as with Python numbers).
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from _fault_log import api_outcome, checked, cli_outcome, record, refused

import lqgfourier as lf
from lqgfourier import cli
from lqgfourier.atmosphere import CacheWarning, Layer

SIM = {"n_frames": 5, "n": 16, "progress": False}


@pytest.mark.parametrize(
    ("args", "kwargs", "names"),
    [
        (("fast", 1), {}, ["Layer vx", "'fast'"]),
        ((1, "north"), {}, ["Layer vy", "'north'"]),
        ((1, 2), {"height_m": float("nan")}, ["Layer height_m", "finite"]),
        ((1, 2), {"cn2_weight": 0.0}, ["Layer cn2_weight", "> 0"]),
        ((None, 2), {}, ["Layer vx"]),
    ],
)
def test_layer_errors_name_the_field(args: tuple, kwargs: dict, names: list[str]) -> None:
    outcome, error = api_outcome(lambda: Layer(*args, **kwargs), names=names)
    assert refused(7, outcome, repr((args, kwargs))) == "clear error", error


@pytest.mark.parametrize(
    ("seed", "names"),
    [(-1, ["seed", ">= 0"]), (1.5, ["seed"]), ("1", ["seed"]), (True, ["seed"])],
)
def test_bad_seeds_name_the_seed(seed: object, names: list[str]) -> None:
    outcome, error = api_outcome(
        lambda: lf.atmosphere.simulate("single-7", seed=seed, cache=False, **SIM), names=names
    )
    assert refused(7, outcome, repr(seed)) == "clear error", error


@pytest.mark.parametrize(
    ("predictors", "test", "names"),
    [
        ({"x": 5}, "modes", ["predictors['x']", "int", "predict"]),
        ({"x": "integrator"}, "modes", ["predictors['x']", "str"]),
        ({1: "fitted"}, "modes", ["names must be strings"]),
        ("fitted", "array", ["test must be lf.Screens or lf.Modes", "ndarray"]),
        ("fitted", "list", ["test must be lf.Screens or lf.Modes", "list"]),
    ],
)
def test_replay_of_non_predictors_and_non_data(
    predictors: object, test: str, names: list[str]
) -> None:
    data = lf.Modes(np.cumsum(np.ones((20, 2)), axis=0), dt=1e-3)
    fitted = lf.Integrator(lag=1).fit(data)
    if predictors == "fitted":
        predictors = {"integrator": fitted}
    elif isinstance(predictors, dict) and 1 in predictors:
        predictors = {1: fitted}
    target = {"modes": data, "array": np.asarray(data.values), "list": [1, 2]}[test]
    outcome, error = api_outcome(lambda: lf.replay(predictors, target), names=names)  # type: ignore[arg-type]
    assert refused(7, outcome, f"{predictors!r} {test}") == "clear error", error


@pytest.mark.parametrize("setting", ["LQGFOURIER_CACHE", "cache="])
def test_a_cache_path_that_is_a_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, setting: str
) -> None:
    not_a_folder = tmp_path / "cache.txt"
    not_a_folder.write_text("my notes\n")
    if setting == "LQGFOURIER_CACHE":
        monkeypatch.setenv("LQGFOURIER_CACHE", str(not_a_folder))
        cache: object = True
    else:
        cache = not_a_folder
    outcome, error = api_outcome(
        lambda: lf.atmosphere.simulate("single-7", seed=1, cache=cache, **SIM),  # type: ignore[arg-type]
        names=[setting, "cache.txt", "not a folder"],
    )
    kept = not_a_folder.read_text() == "my notes\n"
    assert refused(7, outcome if kept else "lost data", setting) == "clear error", error


def test_the_cli_with_a_cache_variable_on_a_file(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "cache.txt").write_text("")
    monkeypatch.setenv("LQGFOURIER_CACHE", str(tmp_path / "cache.txt"))
    code = cli.main(
        ["simulate", "single-7", "--frames", "5", "--n", "16", "-q", "-o", str(tmp_path / "s.npy")]
    )
    err = capsys.readouterr().err
    outcome = cli_outcome(code, err, names=["LQGFOURIER_CACHE", "not a folder"])
    assert refused(7, outcome) == "clear error", err


@pytest.fixture(params=["with its lock files", "without lock files"])
def read_only_cache(tmp_path: Path, request: pytest.FixtureRequest) -> Path:
    """A cache folder with one entry, then made read-only (a remounted tmpfs as root)."""
    folder = tmp_path / "shared"
    folder.mkdir()
    mounted = False
    if os.geteuid() == 0:
        if shutil.which("mount") is None:
            pytest.skip("root ignores permissions and cannot mount a read-only file system")
        done = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(folder)], capture_output=True
        )
        if done.returncode != 0:
            pytest.skip("root ignores permissions and cannot mount a read-only file system")
        mounted = True
    lf.atmosphere.simulate("single-7", seed=1, cache=folder, **SIM)
    if request.param == "without lock files":  # e.g. copied in by hand
        for lock in folder.glob("*.lock"):
            lock.unlink()
    if mounted:
        subprocess.run(["mount", "-o", "remount,ro", str(folder)], check=True)
    else:
        for path in [folder, *folder.iterdir()]:
            path.chmod(0o555 if path.is_dir() else 0o444)
    yield folder
    if mounted:
        subprocess.run(["umount", "-l", str(folder)], capture_output=True)
    else:
        for path in [folder, *folder.iterdir()]:
            path.chmod(0o755 if path.is_dir() else 0o644)


def request_param(folder: Path) -> str:
    return "with its lock files" if any(folder.glob("*.lock")) else "without lock files"


def test_a_read_only_cache_is_read(read_only_cache: Path) -> None:
    expected = lf.atmosphere.simulate("single-7", seed=1, cache=False, **SIM)
    files = sorted(p.name for p in read_only_cache.iterdir())
    outcome, screens = api_outcome(
        lambda: lf.atmosphere.simulate("single-7", seed=1, cache=read_only_cache, **SIM)
    )
    right = (
        outcome == "handled"
        and np.array_equal(screens.phase, expected.phase)
        and sorted(p.name for p in read_only_cache.iterdir()) == files
    )
    case = f"hit, {request_param(read_only_cache)}"
    assert record(7, checked(outcome, right), case) == "handled", screens


def test_a_read_only_cache_without_the_entry_simulates_in_memory(read_only_cache: Path) -> None:
    expected = lf.atmosphere.simulate("single-14", seed=2, cache=False, **SIM)
    with pytest.warns(CacheWarning, match="read-only"):
        outcome, screens = api_outcome(
            lambda: lf.atmosphere.simulate("single-14", seed=2, cache=read_only_cache, **SIM)
        )
    right = outcome == "handled" and np.array_equal(screens.phase, expected.phase)
    case = f"miss, {request_param(read_only_cache)}"
    assert record(7, checked(outcome, right), case) == "handled", screens


@pytest.mark.parametrize(
    "kwargs",
    [
        {"L0": np.float32(25)},
        {"r0": np.float64(0.15), "dt": np.float32(5e-4)},
        {"n": np.int64(16), "n_frames": np.int32(5)},
        {"seed": np.int64(7)},
    ],
)
def test_numpy_scalars_work_like_python_numbers(tmp_path: Path, kwargs: dict) -> None:
    plain = {k: v.item() for k, v in kwargs.items()}
    options = {"seed": 7, **SIM}
    expected = lf.atmosphere.simulate("single-7", **{**options, **plain}, cache=tmp_path / "a")
    outcome, got = api_outcome(
        lambda: lf.atmosphere.simulate("single-7", **{**options, **kwargs}, cache=tmp_path / "b")
    )
    cached = outcome == "handled" and any((tmp_path / "b").glob("screens-*.npy"))
    right = cached and np.array_equal(got.phase, expected.phase)
    assert record(7, checked(outcome, right), repr(kwargs)) == "handled", got
