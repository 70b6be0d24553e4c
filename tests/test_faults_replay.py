"""Class 4 of the reliability issue: silent NaN or wrong scores in ``replay``.

A predictor without a valid frame, complex predictions of real data, values that overflow,
estimates missing after the warm-up, predictors with disjoint frames: every predictor is
scored on the frames it can, and every NaN or infinite score says why in its note. The
expected RMS values are recomputed here with plain numpy (scaled by hand against
overflow) or are closed forms.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from _fault_log import api_outcome, cli_outcome, record, refused

import lqgfourier as lf
from lqgfourier import cli
from lqgfourier.io import save_dataset


def walk(n_frames: int = 60, n_modes: int = 2, scale: float = 1.0, seed: int = 0) -> lf.Modes:
    rng = np.random.default_rng(seed)
    return lf.Modes(scale * np.cumsum(rng.normal(size=(n_frames, n_modes)), axis=0), dt=1e-3)


def silent_nan(result: lf.ReplayResult) -> bool:
    """A row whose mean is NaN or infinite without a note."""
    return any(not math.isfinite(r.mean_nm) and not r.note for r in result.summary())


def table_outcome(result: lf.ReplayResult) -> str:
    return "silent NaN" if silent_nan(result) else "handled"


class Fixed:
    """A fitted predictor whose predictions are given."""

    def __init__(self, prediction: np.ndarray, lag: int = 1) -> None:
        self.prediction = prediction
        self.lag = lag

    def predict(self, data: object) -> np.ndarray:
        return self.prediction


# -- predictors without a valid frame --------------------------------------------------------


@pytest.mark.parametrize("kind", ["modes", "screens"])
def test_a_predictor_without_a_valid_frame_leaves_the_others_scored(kind: str) -> None:
    if kind == "modes":
        data = walk(60)
    else:
        rng = np.random.default_rng(1)
        phase = np.cumsum(rng.normal(size=(60, 16, 16)), axis=0)
        data = lf.Screens(phase, dt=5e-4, diameter=8.0)
    train, test = data.split(30)
    result = lf.replay(
        {"integrator": lf.Integrator(lag=2).fit(train), "late": lf.Integrator(lag=40).fit(train)},
        test,
    )
    integrator, late = result["integrator"], result["late"]
    # The integrator alone: frames 2..29 of the test set, residual x[t] - x[t - 2].
    x = np.asarray(test.array, dtype=float)
    if kind == "modes":
        expected = np.sqrt(np.mean((x[2:] - x[:-2]) ** 2, axis=1))
    else:
        r = (x[2:] - x[:-2])[:, test.pupil]
        expected = np.sqrt(np.mean((r - r.mean(axis=1, keepdims=True)) ** 2, axis=1))
    right = (
        integrator.n_scored == 28
        and integrator.mean_nm == pytest.approx(expected.mean(), rel=1e-12)
        and late.n_scored == 0
        and "no valid frame" in late.note
        and "| late | n/a |" in result.table()
    )
    outcome = table_outcome(result) if right or silent_nan(result) else "wrong result"
    assert record(4, outcome, kind) == "handled", result.table()


def test_the_cli_prints_the_table_and_exits_2_naming_the_predictor(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    data = save_dataset(walk(80), tmp_path / "tt.npy")
    # EOF fits on 60 frames; its history of 25 frames is longer than the 20 test frames.
    code = cli.main(
        [
            "replay",
            str(data),
            "--predictors",
            "integrator,eof",
            "--param",
            "eof.n_history=25",
            "--split",
            "60",
            "--csv",
            str(tmp_path / "r.csv"),
            "-q",
        ]
    )
    out, err = capsys.readouterr()
    outcome = cli_outcome(code, err, names=["'eof'", "no valid frame"])
    # The table still reports the integrator and the reason for eof.
    shown = "| integrator | " in out and "no valid frame" in out
    written = "no valid frame" in (tmp_path / "r.csv").read_text()
    outcome = outcome if shown and written else "silent NaN"
    assert refused(4, outcome) == "clear error", (out, err)


def test_the_cli_refuses_a_lag_longer_than_the_test_set(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    data = save_dataset(walk(60), tmp_path / "tt.npy")
    code = cli.main(["replay", str(data), "--lag", "40", "-q"])
    _, err = capsys.readouterr()
    assert (
        refused(4, cli_outcome(code, err, names=["--lag 40", "30 test frames"])) == "clear error"
    )


def test_predictors_on_disjoint_frames_are_each_scored_and_say_so() -> None:
    test = walk(10)
    first = np.full((10, 2), np.nan)
    first[:5] = 0.0
    second = np.full((10, 2), np.nan)
    second[5:] = 0.0
    result = lf.replay({"a": Fixed(first), "b": Fixed(second)}, test)
    x = np.asarray(test.values)
    rms = np.sqrt(np.mean(x**2, axis=1))
    right = (
        result["a"].mean_nm == pytest.approx(rms[:5].mean(), rel=1e-12)
        and result["b"].mean_nm == pytest.approx(rms[5:].mean(), rel=1e-12)
        and "scored on its own 5 frames: none in common" in result["b"].note
    )
    assert record(4, table_outcome(result) if right else "silent NaN") == "handled"


def test_estimates_missing_after_the_warm_up_are_noted() -> None:
    test = walk(20)
    prediction = np.zeros((20, 2))
    prediction[:3] = np.nan
    prediction[10] = np.nan
    result = lf.replay({"gappy": Fixed(prediction)}, test)
    right = result["gappy"].n_scored == 16 and "no estimate at 1 frames" in result["gappy"].note
    assert record(4, table_outcome(result) if right else "silent NaN") == "handled"


def test_an_unscored_baseline_gives_no_ratio_not_nan() -> None:
    train, test = walk(60).split(30)
    result = lf.replay(
        {
            "integrator": lf.Integrator(lag=40).fit(train),
            "leaky": lf.LeakyIntegrator(lag=2).fit(train),
        },
        test,
    )
    right = result["leaky"].ratio is None and math.isfinite(result["leaky"].mean_nm)
    assert record(4, table_outcome(result) if right else "silent NaN") == "handled"


# -- complex predictions of real data --------------------------------------------------------


@pytest.mark.parametrize("kind", ["modes", "screens"])
def test_complex_predictions_of_real_data_are_refused(kind: str) -> None:
    test = walk(20) if kind == "modes" else lf.Screens(np.ones((20, 4, 4)), dt=1e-3, diameter=1.0)
    # The real part is the truth: a replay that dropped the imaginary part would score 0.
    prediction = np.asarray(test.array) + 1j
    outcome, error = api_outcome(
        lambda: lf.replay({"bad": Fixed(prediction)}, test), names=["'bad'", "complex"]
    )
    assert refused(4, outcome, kind) == "clear error", error


def test_rounding_level_imaginary_parts_are_accepted() -> None:
    test = walk(20)
    real = np.roll(np.asarray(test.values), 1, axis=0)
    result = lf.replay({"fft": Fixed(real + 1e-14j * np.abs(real))}, test)
    reference = lf.replay({"fft": Fixed(real)}, test)
    same = np.array_equal(result.rms_nm["fft"], reference.rms_nm["fft"])
    assert record(4, "handled" if same else "wrong result") == "handled"


def test_complex_data_keep_their_complex_scores() -> None:
    rng = np.random.default_rng(4)
    values = rng.normal(size=(30, 3)) + 1j * rng.normal(size=(30, 3))
    test = lf.Modes(values, dt=1e-3)
    result = lf.replay({"zero": Fixed(np.zeros((30, 3), complex))}, test)
    expected = np.sqrt(np.mean(np.abs(values) ** 2, axis=1)).mean()
    right = result["zero"].mean_nm == pytest.approx(expected, rel=1e-12)
    assert record(4, "handled" if right else "wrong result") == "handled"


def test_the_closed_loop_refuses_complex_or_misshapen_commands() -> None:
    test = walk(20)

    class Stepper(lf.Integrator):
        def __init__(self, out: object) -> None:
            super().__init__(lag=1)
            self.out = out

        def _step(self, frame: np.ndarray) -> np.ndarray:
            return self.out  # type: ignore[return-value]

    for case, out, names in [
        ("complex", np.ones(2) + 1j, ["complex"]),
        ("scalar", np.float64(1.0), ["shape ()"]),
        ("row", np.ones(3), ["shape (3,)"]),
    ]:
        p = Stepper(out).fit(test)
        outcome, error = api_outcome(
            lambda p=p: lf.replay_closed_loop(p, test, progress=False), names=names
        )
        assert refused(4, outcome, case) == "clear error", error


# -- overflow --------------------------------------------------------------------------------


@pytest.mark.parametrize("dtype", ["float32", "float64"])
@pytest.mark.parametrize("scale", [1e20, 1e30, 1e150, 1e200])
def test_huge_modal_values_give_finite_correct_scores(dtype: str, scale: float) -> None:
    if dtype == "float32" and scale > 1e30:
        pytest.skip("beyond float32")
    base = walk(40, seed=2)
    test = lf.Modes(np.asarray(base.values * scale, dtype=dtype), dt=1e-3)
    result = lf.replay({"zero": Fixed(np.zeros((40, 2)))}, test)
    # sqrt(mean(x^2)) = scale * sqrt(mean((x / scale)^2)), computed on the unscaled walk.
    unit = np.asarray(test.values, dtype=np.float64) / scale
    expected = scale * np.sqrt(np.mean(unit**2, axis=1)).mean()
    right = result["zero"].mean_nm == pytest.approx(expected, rel=1e-6)
    outcome = "handled" if right else ("silent NaN" if silent_nan(result) else "wrong result")
    assert record(4, outcome, f"{dtype} {scale:g}") == "handled", result.table()


@pytest.mark.parametrize("scale", [1e30, 1e150, 1e200])
def test_huge_screens_give_finite_correct_scores(scale: float) -> None:
    rng = np.random.default_rng(5)
    unit = rng.normal(size=(10, 8, 8))
    dtype = np.float32 if scale < 1e38 else np.float64
    test = lf.Screens((unit * scale).astype(dtype), dt=1e-3, diameter=8.0)
    result = lf.replay({"zero": Fixed(np.zeros((10, 8, 8)))}, test)
    pixels = (np.asarray(test.phase, dtype=np.float64) / scale)[:, test.pupil]
    pixels -= pixels.mean(axis=1, keepdims=True)
    expected = scale * np.sqrt(np.mean(pixels**2, axis=1)).mean()
    right = result["zero"].mean_nm == pytest.approx(expected, rel=1e-6)
    assert record(4, "handled" if right else "wrong result", f"{scale:g}") == "handled", (
        result.table()
    )


def test_an_overflowing_residual_is_infinite_and_says_so() -> None:
    test = lf.Modes(np.full((5, 1), 1.5e308), dt=1e-3)
    result = lf.replay({"opposite": Fixed(np.full((5, 1), -1.5e308))}, test)
    row = result["opposite"]
    right = math.isinf(row.mean_nm) and "infinite residual at 5 frames" in row.note
    assert record(4, "handled" if right else table_outcome(result)) == "handled"


def test_an_infinite_prediction_is_reported_not_hidden() -> None:
    test = walk(10)
    prediction = np.zeros((10, 2))
    prediction[6:] = np.inf
    result = lf.replay({"blown": Fixed(prediction)}, test)
    row = result["blown"]
    right = math.isinf(row.mean_nm) and "from frame 6" in row.note
    assert record(4, "handled" if right else table_outcome(result)) == "handled"


def test_the_json_and_csv_carry_the_notes(tmp_path: Path) -> None:
    train, test = walk(60).split(30)
    result = lf.replay(
        {"integrator": lf.Integrator(lag=2).fit(train), "late": lf.Integrator(lag=40).fit(train)},
        test,
    )
    data = lf.io.read_json(result.to_json(tmp_path / "r.json"))
    notes = {row["name"]: row["note"] for row in data["summary"]}
    csv_text = result.to_csv(tmp_path / "r.csv").read_text()
    right = (
        "no valid frame" in notes["late"]
        and notes["integrator"] == ""
        and ("no valid frame" in csv_text)
    )
    assert record(4, "handled" if right else "silent NaN") == "handled"
