"""Class 6 of the reliability issue: questionable input accepted silently.

A whole float as a split fraction, telemetry stored the other way round, a string for the
mode names, data mutated after validation, predictions on another grid, pupil or unit,
an unstable integrator, a sweep whose every run failed: each is refused with a message
naming it, or (where the input is legitimate) handled as documented.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _fault_log import api_outcome, checked, cli_outcome, record, refused

import lqgfourier as lf
from lqgfourier import cli
from lqgfourier.io import save_dataset
from lqgfourier.telemetry import load_modes


def run(capsys: pytest.CaptureFixture[str], *argv: str | Path) -> tuple[int, str, str]:
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def screens(n_frames: int = 300, *, diameter: float = 8.0, pupil: bool = True) -> lf.Screens:
    phase = np.cumsum(np.random.default_rng(0).normal(size=(n_frames, 16, 16)), axis=0)
    mask = lf.circular_mask(16, diameter, grid_diameter_m=diameter) if pupil else None
    return lf.Screens(phase, dt=5e-4, diameter=diameter, pupil=mask)


def modes(n_frames: int = 300, **kwargs: object) -> lf.Modes:
    values = np.cumsum(np.random.default_rng(1).normal(size=(n_frames, 2)), axis=0)
    return lf.Modes(values, dt=1e-3, **kwargs)  # type: ignore[arg-type]


# -- splits ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("n_train", "names"),
    [
        (1.0, ["n_train", "fraction", "1.0", "the int 1"]),
        (0.0, ["n_train", "fraction"]),
        (2.5, ["n_train", "fraction"]),
        (True, ["n_train"]),
        ("10", ["n_train"]),
        (0.999, ["n_train", "both sides"]),  # rounds to all 100 frames
    ],
)
def test_questionable_splits_are_refused(n_train: object, names: list[str]) -> None:
    outcome, error = api_outcome(lambda: modes(100).split(n_train), names=names)  # type: ignore[arg-type]
    assert refused(6, outcome, repr(n_train)) == "clear error", error


@pytest.mark.parametrize("n_train", [np.float32(0.25), np.float64(0.25), np.int64(25), 25])
def test_numpy_and_python_numbers_split_alike(n_train: object) -> None:
    outcome, parts = api_outcome(lambda: modes(100).split(n_train))  # type: ignore[arg-type]
    right = outcome == "handled" and [p.n_frames for p in parts] == [25, 75]
    assert record(6, checked(outcome, right), repr(n_train)) == "handled", parts


@pytest.mark.parametrize("text", ["1.0", "1.5", "0", "-0.5", "abc"])
def test_cli_split_values(capsys: pytest.CaptureFixture[str], tmp_path: Path, text: str) -> None:
    data = save_dataset(modes(100), tmp_path / "tt.npy")
    code, _, err = run(capsys, "replay", data, "--split", text, "-q")
    assert refused(6, cli_outcome(code, err, names=["--split"]), text) == "clear error", err


# -- telemetry stored as (n_modes, n_frames) -------------------------------------------------


@pytest.mark.parametrize("suffix", [".npy", ".npz"])
def test_modes_by_frames_is_refused_as_ambiguous(tmp_path: Path, suffix: str) -> None:
    wide = np.cumsum(np.random.default_rng(2).normal(size=(500, 2)), axis=0).T  # (2, 500)
    path = tmp_path / f"tt{suffix}"
    np.save(path, wide) if suffix == ".npy" else np.savez(path, tt=wide)
    outcome, error = api_outcome(
        lambda: load_modes(path, dt=1e-3), names=[path.name, "(2, 500)", "transpose=True"]
    )
    assert refused(6, outcome, suffix) == "clear error", error
    # Told how it is stored, it loads either way round.
    assert load_modes(path, dt=1e-3, transpose=True).values.shape == (500, 2)
    assert load_modes(path, dt=1e-3, transpose=False).values.shape == (2, 500)


@pytest.mark.parametrize("flag", ["", "--transpose"])
def test_cli_modes_by_frames(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, flag: str
) -> None:
    np.save(tmp_path / "tt.npy", np.cumsum(np.random.default_rng(3).normal(size=(2, 400)), axis=1))
    code, out, err = run(
        capsys, "replay", tmp_path / "tt.npy", "--dt", "1e-3", "-q", *([flag] if flag else [])
    )
    outcome = cli_outcome(code, err, names=["--transpose"])
    if flag:
        right = outcome == "handled" and "| integrator |" in out and "| 198 |" in out
        assert record(6, checked(outcome, right), flag) == "handled", (out, err)
    else:
        assert refused(6, outcome, "no flag") == "clear error", err


# -- names, units ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "names"),
    [
        ({"names": "ab"}, ["names", "string 'ab'"]),
        ({"names": ("tip", "tip")}, ["names", "'tip' twice"]),
        ({"names": (0, 1)}, ["names", "strings"]),
        ({"names": 5}, ["names"]),
        ({"unit": 5}, ["unit"]),
    ],
)
def test_questionable_names_and_units_are_refused(kwargs: dict, names: list[str]) -> None:
    outcome, error = api_outcome(lambda: modes(10, **kwargs), names=names)
    assert refused(6, outcome, repr(kwargs)) == "clear error", error


def test_names_from_any_sequence_of_strings() -> None:
    outcome, m = api_outcome(lambda: modes(10, names=iter(["tip", "tilt"])))
    right = outcome == "handled" and m.names == ("tip", "tilt")
    assert record(6, checked(outcome, right)) == "handled"


# -- data mutated after validation -----------------------------------------------------------


def _mutate_after(kind: str, how: str) -> tuple[object, np.ndarray, np.ndarray]:
    array = np.zeros((4, 4, 4)) if kind == "screens" else np.zeros((4, 3))
    source = array if how == "array" else array.view()
    if how == "read-only view of a writable array":
        source.flags.writeable = False
    data = (
        lf.Screens(source, dt=1e-3, diameter=1.0)
        if kind == "screens"
        else lf.Modes(source, dt=1.0)
    )
    before = np.array(data.array, copy=True)
    array[0] = np.nan  # after the checks: NaN must not get in
    return data, before, np.asarray(data.array)


@pytest.mark.parametrize("how", ["array", "read-only view of a writable array"])
@pytest.mark.parametrize("kind", ["screens", "modes"])
def test_validated_data_do_not_change_when_the_input_does(kind: str, how: str) -> None:
    data, before, after = _mutate_after(kind, how)
    unchanged = np.array_equal(before, after)
    assert record(6, "handled" if unchanged else "lost data", f"{kind} {how}") == "handled"
    with pytest.raises(ValueError, match="read-only"):
        data.array[0] = 1.0  # type: ignore[attr-defined, index]


def test_read_only_arrays_and_memmaps_are_not_copied(tmp_path: Path) -> None:
    frozen = np.zeros((3, 4, 4))
    frozen.flags.writeable = False
    np.save(tmp_path / "p.npy", np.zeros((3, 4, 4)))
    mapped = np.load(tmp_path / "p.npy", mmap_mode="r")
    shared = all(
        np.shares_memory(lf.Screens(a, dt=1e-3, diameter=1.0).phase, a) for a in (frozen, mapped)
    )
    assert record(6, "handled" if shared else "wrong result") == "handled"


# -- predictions on other data than the training data ----------------------------------------


def _predictors() -> dict[str, lf.BasePredictor]:
    return {
        "integrator": lf.Integrator(lag=2),
        "leaky": lf.LeakyIntegrator(lag=2),
        "pfc": lf.PFC(lag=2, nperseg=64, progress=False),
        "eof": lf.EOF(lag=2, n_history=1, progress=False),
    }


@pytest.fixture(scope="module")
def fitted_on_screens() -> dict[str, lf.BasePredictor]:
    train = screens()
    return {name: p.fit(train) for name, p in _predictors().items()}


@pytest.fixture(scope="module")
def fitted_on_modes() -> dict[str, lf.BasePredictor]:
    train = modes(300, names=("tip", "tilt"), unit="arcsec")
    return {name: p.fit(train) for name, p in _predictors().items()}


OTHER_SCREENS = {
    "another diameter": (lambda: screens(40, diameter=4.0), ["diameter=4", "8 m"]),
    "another pupil": (lambda: screens(40, pupil=False), ["pupil"]),
}


@pytest.mark.parametrize("other", list(OTHER_SCREENS))
@pytest.mark.parametrize("name", ["integrator", "leaky", "pfc", "eof"])
def test_predict_refuses_another_grid_or_pupil(
    fitted_on_screens: dict[str, lf.BasePredictor], name: str, other: str
) -> None:
    make, names = OTHER_SCREENS[other]
    test = make()
    outcome, error = api_outcome(lambda: fitted_on_screens[name].predict(test), names=names)
    assert refused(6, outcome, f"{name} {other}") == "clear error", error


OTHER_MODES = {
    "another unit": (lambda: modes(40, names=("tip", "tilt"), unit="nm"), ["'nm'", "'arcsec'"]),
    "columns swapped": (lambda: modes(40, names=("tilt", "tip"), unit="arcsec"), ["modes"]),
}


@pytest.mark.parametrize("other", list(OTHER_MODES))
@pytest.mark.parametrize("name", ["integrator", "leaky", "pfc", "eof"])
def test_predict_refuses_another_unit_or_column_order(
    fitted_on_modes: dict[str, lf.BasePredictor], name: str, other: str
) -> None:
    make, names = OTHER_MODES[other]
    outcome, error = api_outcome(lambda: fitted_on_modes[name].predict(make()), names=names)
    assert refused(6, outcome, f"{name} {other}") == "clear error", error


# -- an unstable leaky integrator ------------------------------------------------------------


@pytest.mark.parametrize(
    ("gain", "leak", "lag", "limit"), [(5.0, 0.0, 2, "1"), (1.0, 0.0, 2, "1"), (2.5, 0.0, 1, "2")]
)
def test_an_unstable_leaky_integrator_refuses_to_predict(
    gain: float, leak: float, lag: int, limit: str
) -> None:
    # The stable gains of H = g / (1 - (1 - l) z^-1 + g z^-lag): 0 < g < 1 at lag 2 (the
    # roots of z^2 - z + g), 0 < g < 2 at lag 1 (the root 1 - g).
    train, test = modes(200).split(100)
    p = lf.LeakyIntegrator(gain=gain, leak=leak, lag=lag).fit(train)
    outcome, error = api_outcome(
        lambda: lf.replay({"leaky": p}, test), names=["unstable", f"gain < {limit}"]
    )
    assert refused(6, outcome, f"gain {gain} lag {lag}") == "clear error", error


def test_a_stable_leaky_integrator_still_predicts_and_steps() -> None:
    train, test = modes(200).split(100)
    stable = lf.LeakyIntegrator(gain=0.99, lag=2).fit(train).predict(test)
    # An unstable H may still run in a closed loop whose real DM gain makes it stable.
    loop = lf.replay_closed_loop(
        lf.LeakyIntegrator(gain=1.2, lag=2).fit(train), test, dm_gain=0.5, progress=False
    )
    right = np.isfinite(stable[2:]).all() and loop.info["closed_loop"]["diverged_at_frame"] is None
    assert record(6, "handled" if right else "wrong result") == "handled"


def test_cli_unstable_gain(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    data = save_dataset(modes(200), tmp_path / "tt.npy")
    code, _, err = run(
        capsys, "replay", data, "--predictors", "leaky", "--param", "leaky.gain=5", "-q"
    )
    assert refused(6, cli_outcome(code, err, names=["gain=5", "unstable"])) == "clear error", err


# -- a sweep whose every run failed ----------------------------------------------------------

SWEEP = """\
[base]
atmosphere = "single-7"
n = 16
n_train = 100
n_test = 50
[predictors.leaky]
gain = {gain}
[sweep]
seed = [1, 2]
"""


@pytest.mark.parametrize(("gain", "expected"), [("5.0", "clear error"), ("[5.0, 0.5]", "handled")])
def test_a_sweep_whose_every_run_failed_exits_2(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, gain: str, expected: str
) -> None:
    text = SWEEP.format(gain="0.5" if gain.startswith("[") else gain)
    if gain.startswith("["):
        text = text.replace("seed = [1, 2]", f'"leaky.gain" = {gain}')
    (tmp_path / "cfg.toml").write_text(text)
    code, _, err = run(capsys, "sweep", tmp_path / "cfg.toml", "--out", tmp_path / "out", "-q")
    outcome = cli_outcome(code, err, names=["every run of the sweep failed", "unstable"])
    assert record(6, outcome, gain) == expected, err


# -- command-line options that would be ignored or mean nothing ------------------------------


@pytest.mark.parametrize(
    ("argv", "names"),
    [
        (["--dt", "1e-3"], ["--dt applies only to files without a sidecar"]),
        (["--key", "x"], ["--key"]),
        (["--unit", "arcsec"], ["--unit"]),
        (["--transpose"], ["--transpose"]),
        (["--eval-diameter", "100"], ["--eval-diameter 100 m", "larger than the grid"]),
        (["--split", "0.001"], ["--split 0.001", "both sides"]),
    ],
)
def test_cli_options_that_would_be_ignored(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, argv: list[str], names: list[str]
) -> None:
    data = save_dataset(screens(100), tmp_path / "s.npy")
    code, _, err = run(capsys, "replay", data, *argv, "-q")
    assert refused(6, cli_outcome(code, err, names=names), " ".join(argv)) == "clear error", err


def test_cli_simulate_grid_of_one_pixel(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    code, _, err = run(capsys, "simulate", "single-7", "--n", "1", "-o", tmp_path / "s.npy", "-q")
    assert refused(6, cli_outcome(code, err, names=["--n", ">= 2"])) == "clear error", err


def test_cli_split_with_train_is_refused(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    test = save_dataset(screens(100), tmp_path / "test.npy")
    train = save_dataset(screens(120), tmp_path / "train.npy")
    code, _, err = run(capsys, "replay", test, "--train", train, "--split", "0.3", "-q")
    outcome = cli_outcome(code, err, names=["--split", "--train"])
    assert refused(6, outcome) == "clear error", err
