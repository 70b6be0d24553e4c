"""The battle and the telemetry comparison: tables, numbers, reports, CLI errors."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

import lqgfourier as lf
from lqgfourier.cli import main
from lqgfourier.experiments import (
    PRESETS,
    STUDY_RESULTS,
    BattleSizes,
    run_battle,
    run_telemetry_battle,
)
from lqgfourier.reporting import write_battle_report, write_telemetry_report

TINY = BattleSizes(
    name="tiny",
    n_test=300,
    n_train_pfc=1100,
    n_train_eof=1100,
    n_train_eof_slow=1100,
    n_train_eof_local=1100,
    movie_frames=20,
    note="test sizes",
)


@pytest.fixture(scope="module")
def tiny_battle() -> lf.experiments.BattleResult:
    return run_battle(
        preset=TINY, atmospheres=("single-14",), seed=3, progress=False, log=lambda message: None
    )


@pytest.mark.slow
def test_battle_numbers_and_table(tiny_battle) -> None:
    outcome = tiny_battle.outcomes["single-14"]
    assert set(outcome.result.rms_nm) == {"integrator", "leaky", "pfc", "eof", "eof-local"}
    assert not outcome.errors
    # The quasi-integrator's mean recomputed independently on the same test frames: the
    # screens are the last n_test frames of the seeded simulation.
    screens = lf.atmosphere.simulate(
        "single-14", n_frames=TINY.total_frames("single-14"), seed=3, progress=False
    )
    test = screens[-TINY.n_test :]
    mask = test.inner_mask(7.0)
    rms = []
    for t in range(2, test.n_frames):
        r = (test.phase[t] - test.phase[t - 2])[mask].astype(float)
        rms.append(math.sqrt(np.mean((r - r.mean()) ** 2)))
    # Summaries use the frames where every predictor has an estimate: the EOF (history 3,
    # lag 2) starts at frame 4.
    expected = np.mean(rms[2:])
    rows = {(r["atmosphere"], r["predictor"]): r for r in tiny_battle.rows()}
    assert rows["single-14", "integrator"]["wfe_mean_nm"] == pytest.approx(expected, rel=1e-6)
    assert rows["single-14", "integrator"]["ratio"] == 1.0
    assert rows["single-14", "integrator"]["study_wfe_mean_nm"] == 12.84
    study = STUDY_RESULTS["single-14"]
    assert rows["single-14", "pfc"]["study_ratio"] == pytest.approx(
        study["pfc"][0] / study["integrator"][0], rel=1e-12
    )
    # The local EOF predicts single-layer frozen flow far better than the quasi-integrator
    # even with 1100 training frames (issue 4 measured 0.01x with 20 000); the global EOF,
    # data-limited, does not lose to it (issue 12: its ridge shrinks to the integrator).
    assert rows["single-14", "eof-local"]["ratio"] < 0.2
    assert rows["single-14", "eof"]["ratio"] <= 1.05
    table = tiny_battle.table()
    assert "| single-14 | integrator | 1100 |" in table and "12.84 +/- 1.1" in table
    # The notes below the table: each EOF's choice, and what the study's column measured.
    assert "EOF choices (on the training frames only):" in table
    assert "- single-14 eof-local: alpha" in table and "julesfowler/powerseal" in table
    assert tiny_battle.table(notes=False).count("\n") == 6
    assert outcome.movie["turbulence"].shape == (20, 48, 48)
    assert set(outcome.contrast) == set(outcome.result.rms_nm)


@pytest.mark.slow
def test_battle_report_files(tiny_battle, tmp_path) -> None:
    paths = write_battle_report(tiny_battle, tmp_path, command=["lqgfourier", "battle"])
    html = paths.html.read_text()
    md = paths.markdown.read_text()
    assert "12.84 +/- 1.1" in md and "<td>12.84 +/- 1.1</td>" in html
    assert "data:image/png;base64," in html and "data:image/gif;base64," in html
    for name in (
        "rms-single-14.png",
        "psd-single-14.png",
        "rejection.png",
        "contrast-single-14.png",
        "movie-single-14.gif",
        "battle.csv",
    ):
        assert (tmp_path / name).is_file(), name
    with (tmp_path / "battle.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert [r["predictor"] for r in rows] == ["integrator", "leaky", "pfc", "eof", "eof-local"]
    saved = json.loads((tmp_path / "battle.json").read_text())
    assert saved["rows"] == tiny_battle.rows()
    assert saved["preset"] == "tiny" and saved["sizes"]["n_train_eof"] == 1100
    assert saved["wall_time_s"] == tiny_battle.seconds
    assert saved["command"] == "lqgfourier battle" and saved["atmospheres"] == ["single-14"]
    assert "Wind identification: single-14" in md
    assert "bilinear-interpolation estimate" in md
    # Issue 12: the EOFs' choices, their criterion curves and the facts about the study's
    # code with their provenance.
    assert (tmp_path / "eof-alpha-single-14.png").is_file()
    assert "What the study's column measured" in md and "commit 4055281" in md
    assert "6333 nm^2" in md and "one frame from the future" in md
    choice = saved["eof_choices"]["single-14"]["eof"]
    eof = tiny_battle.outcomes["single-14"].predictors["eof"]
    assert choice["alpha_relative"] == eof.selection_.alpha and choice["target"] == eof.target_
    rings = eof.selection_.group_alphas  # the global EOF takes an alpha per edge ring
    assert rings is not None and choice["group_alphas"] == [float(a) for a in rings]
    listed = "/".join(f"{a:.2g}" for a in rings)
    assert f"- single-14 eof: alpha per edge ring {listed} x the mean eigenvalue" in md


def test_battle_bad_input() -> None:
    with pytest.raises(ValueError, match="unknown battle preset 'huge'"):
        run_battle(preset="huge")
    with pytest.raises(ValueError, match="unknown atmosphere profile 'single-21'"):
        run_battle(atmospheres=("single-21",))
    assert PRESETS["paper"].eof_frames("single-7") == 90_000
    assert PRESETS["paper"].total_frames("single-14") == 70_000


def test_battle_records_a_failing_predictor() -> None:
    class Broken(lf.Integrator):
        def fit(self, data):  # type: ignore[no-untyped-def]
            raise ValueError("cannot fit")

    sizes = BattleSizes(
        "t",
        n_test=50,
        n_train_pfc=100,
        n_train_eof=100,
        n_train_eof_slow=100,
        n_train_eof_local=100,
        movie_frames=5,
    )
    result = run_battle(
        preset=sizes,
        atmospheres=("single-7",),
        progress=False,
        log=lambda m: None,
        predictors=lambda: {"integrator": lf.Integrator(lag=2), "broken": Broken(lag=2)},
    )
    outcome = result.outcomes["single-7"]
    assert outcome.errors == {"broken": "fit failed: cannot fit"}
    assert list(outcome.result.rms_nm) == ["integrator"]


def _keck_or_skip() -> tuple[lf.Modes, lf.Modes]:
    try:
        pol = lf.telemetry.load_keck()
        res = lf.telemetry.load_keck(signal="residual")
    except FileNotFoundError as error:
        pytest.skip(str(error))
    return pol, res.with_array(np.asarray(res.values)[1:])


def test_keck_telemetry_targets(tmp_path) -> None:
    # Issue 6: on n0088 at lag 2 both predictors below the quasi-integrator, EOF by >= 15 %.
    pol, on_sky = _keck_or_skip()
    outcome = run_telemetry_battle(
        pol, on_sky=on_sky, name="keck", progress=False, log=lambda m: None
    )
    result = outcome.result
    assert result["eof"].ratio <= 0.85
    assert result["pfc"].ratio < 1.0
    # The on-sky row is the residual the Keck loop left over the same test frames.
    expected = np.sqrt(np.mean(np.asarray(on_sky.values)[pol.n_frames // 2 :] ** 2, axis=1))
    scored = result.scored_frames()
    assert result["on-sky"].mean_nm == pytest.approx(expected[scored].mean(), rel=1e-9)
    paths = write_telemetry_report(outcome, tmp_path)
    assert "on-sky" in paths.markdown.read_text() and (tmp_path / "psd.png").is_file()
    saved = json.loads((tmp_path / "telemetry.json").read_text())
    assert [r["name"] for r in saved["rows"]] == list(result.rms_nm)
    assert {r["name"]: r["ratio"] for r in saved["rows"]}["eof"] == result["eof"].ratio
    assert (saved["n_train"], saved["n_test"], saved["lag"]) == (
        outcome.train.n_frames,
        outcome.test.n_frames,
        2,
    )


def test_telemetry_bad_input() -> None:
    with pytest.raises(ValueError, match=r"data must be lf\.Modes"):
        run_telemetry_battle(np.zeros((10, 2)))
    m = lf.Modes(np.zeros((100, 2)), dt=1e-3)
    with pytest.raises(ValueError, match=r"on_sky must be lf\.Modes of the same shape"):
        run_telemetry_battle(m, on_sky=lf.Modes(np.zeros((50, 2)), dt=1e-3))


def test_cli_battle_and_telemetry_errors(tmp_path, capsys) -> None:
    assert main(["battle", "--atmospheres", "single-21"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("lqgfourier: error: argument --atmospheres") and err.count("\n") == 1
    assert main(["battle", "--quick", "--preset", "paper"]) == 2
    capsys.readouterr()
    bad = tmp_path / "bad.npy"
    np.save(bad, np.zeros((4, 3, 3)))
    assert main(["telemetry", str(bad), "--dt", "1e-3"]) == 2
    err = capsys.readouterr().err
    assert "lqgfourier: error:" in err and "Traceback" not in err and err.count("\n") == 1
    assert main(["telemetry", str(bad)]) == 2
    assert "--dt is required" in capsys.readouterr().err


def test_cli_telemetry_on_keck(tmp_path, capsys) -> None:
    _keck_or_skip()
    folder = lf.telemetry.keck_directory()
    assert main(["telemetry", str(folder), "--out", str(tmp_path), "-q"]) == 0
    out = capsys.readouterr().out
    assert "| on-sky |" in out and "| eof |" in out
    assert (tmp_path / "report.html").is_file()
