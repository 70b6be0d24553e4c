"""Tests of lqgfourier.sweeps and the ``lqgfourier sweep`` command."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import lqgfourier as lf
from lqgfourier import cli, experiments
from lqgfourier.experiments import (
    RunSpec,
    load_sweep_config,
    read_sweep_csv,
    run_sweep,
    sweep_config_from_dict,
    sweep_curves,
)
from lqgfourier.plotting import plot_sweep

BASE = 'atmosphere = "single-14"\nn = 16\nn_train = 300\nn_test = 200\n'
CONFIG = f"""
[base]
{BASE}
[predictors.integrator]
[predictors.leaky]
gain = 0.5

[sweep]
noise_nm = [0.0, 4.0]
"leaky.gain" = [0.3, 0.6]

[output]
plot_x = "noise_nm"
"""


@pytest.fixture(autouse=True)
def _cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("LQGFOURIER_CACHE", str(tmp_path / "cache"))


def write(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def numeric_view(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Rows by run key, without the timing columns (they differ between runs)."""
    return {row["run_key"]: {k: v for k, v in row.items() if not k.endswith("_s")} for row in rows}


def assert_same_rows(a: list[dict[str, Any]], b: list[dict[str, Any]], rtol: float) -> None:
    left, right = numeric_view(a), numeric_view(b)
    assert left.keys() == right.keys()
    for key in left:
        assert left[key].keys() == right[key].keys()
        for column, value in left[key].items():
            other = right[key][column]
            if isinstance(value, float) and isinstance(other, float):
                assert math.isclose(value, other, rel_tol=rtol), (column, value, other)
            else:
                assert value == other, (column, value, other)


# -- configuration ------------------------------------------------------------------------


def test_grid_expands_every_combination(tmp_path: Path) -> None:
    config = load_sweep_config(write(tmp_path, CONFIG))
    assert config.swept == ("noise_nm", "leaky.gain") and config.mode == "grid"
    got = [(s.noise_nm, s.predictors["leaky"]["gain"]) for s in config.specs]
    assert got == [(0.0, 0.3), (0.0, 0.6), (4.0, 0.3), (4.0, 0.6)]
    assert all(s.n == 16 and s.n_train == 300 for s in config.specs)
    assert config.plot_x == ("noise_nm",)


def test_zip_pairs_the_lists_and_duplicates_are_dropped() -> None:
    config = sweep_config_from_dict(
        {
            "base": {"atmosphere": "single-14", "n": 16},
            "predictors": {"leaky": {}},
            "sweep": {"mode": "zip", "lag": [1, 2, 1], "seed": [0, 5, 0]},
        }
    )
    assert [(s.lag, s.seed) for s in config.specs] == [(1, 0), (2, 5)]
    assert config.plot_x == ("lag",)  # seeds are averaged, not an x axis


def test_atmospheres_and_layers_can_be_swept() -> None:
    config = sweep_config_from_dict(
        {
            "base": {"atmosphere": [{"vx": 1.0, "vy": 2.0}]},
            "predictors": {"leaky": {}},
            "sweep": {"atmosphere": ["single-7", "maunakea"], "r0": [0.1, 0.2]},
        }
    )
    assert [(s.atmosphere, s.r0) for s in config.specs][:2] == [
        ("single-7", 0.1),
        ("single-7", 0.2),
    ]
    assert len(config.specs) == 4


BAD = [
    ("[bases]\nx = 1\n", "[bases]", "unknown table"),
    (f"[base]\n{BASE}n_trian = 5\n[predictors.leaky]\n", "[base] n_trian", "unknown key"),
    ("[base]\nn = 16\n[predictors.leaky]\n", "[base] atmosphere", "missing"),
    (f"[base]\n{BASE}", "[predictors]", "missing"),
    (f"[base]\n{BASE}lag = 'two'\n[predictors.leaky]\n", "[base] lag", "whole number"),
    (f"[base]\n{BASE}lag = 9\n[predictors.leaky]\n", "[base] lag", "from 1 to 5"),
    (
        '[base]\natmosphere = "single-21"\n[predictors.leaky]\n',
        "[base] atmosphere",
        "unknown profile",
    ),
    (f"[base]\n{BASE}[predictors.kalman]\n", "[predictors]", "unknown predictor 'kalman'"),
    (f"[base]\n{BASE}[predictors.leaky]\ngian = 1\n", "[predictors]", "unknown hyperparameter"),
    (f"[base]\n{BASE}[predictors.leaky]\n[sweep]\nlag = 3\n", "[sweep] lag", "non-empty list"),
    (f"[base]\n{BASE}[predictors.leaky]\n[sweep]\nlag = [1, 7]\n", "[sweep] lag = 7", "1 to 5"),
    (
        f"[base]\n{BASE}[predictors.leaky]\n[sweep]\natmosphere = ['single-7', 'mars']\n",
        "[sweep] atmosphere = 'mars'",
        "unknown profile",
    ),
    (f"[base]\n{BASE}[predictors.leaky]\n[sweep]\nwind = [1]\n", "[sweep] wind", "unknown key"),
    (
        f"[base]\n{BASE}[predictors.leaky]\n[sweep]\n'eof.alpha' = [1]\n",
        "[sweep] eof.alpha",
        "no [predictors.eof]",
    ),
    (
        f"[base]\n{BASE}[predictors.leaky]\n[sweep]\nmode = 'zip'\nlag = [1, 2]\nseed = [1]\n",
        "mode = 'zip'",
        "same length",
    ),
    (
        f"[base]\n{BASE}[predictors.leaky]\n[sweep]\nmode = 'all'\n",
        "[sweep] mode",
        "'grid' or 'zip'",
    ),
    (
        f"[base]\n{BASE}[predictors.leaky]\n[output]\nformat = 'png'\n",
        "[output] format",
        "unknown key",
    ),
    (
        f"[base]\n{BASE}[predictors.leaky]\n[output]\nplot_x = 'lag'\n",
        "[output] plot_x",
        "not a swept key",
    ),
    (
        f"[base]\n{BASE}[predictors.leaky]\n[output]\nmetric = 'psnr'\n",
        "[output] metric",
        "one of",
    ),
    ("[base\natmosphere = 1\n", "not valid TOML", ""),
]


@pytest.mark.parametrize(("text", "where", "fragment"), BAD)
def test_config_errors_are_one_line_naming_the_key(
    tmp_path: Path, text: str, where: str, fragment: str
) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ValueError) as info:
        load_sweep_config(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: ")
    assert where in message and fragment in message, message


@pytest.mark.parametrize(
    ("text", "where", "fragment"), [BAD[1], BAD[2], BAD[3], BAD[5], BAD[6], BAD[-1]]
)
def test_config_errors_exit_2_through_the_cli(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, where: str, fragment: str
) -> None:
    path = write(tmp_path, text)
    code = cli.main(["sweep", str(path), "--out", str(tmp_path / "out"), "-q"])
    err = capsys.readouterr().err
    assert code == 2
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lqgfourier: error: "), err
    assert where in lines[0] and fragment in lines[0]


def test_missing_config_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = cli.main(["sweep", str(tmp_path / "nope.toml"), "-q"])
    err = capsys.readouterr().err
    assert code == 2 and "no such sweep config" in err and len(err.strip().splitlines()) == 1


# -- running ------------------------------------------------------------------------------


def test_serial_sweep_writes_one_row_per_run_and_resumes(tmp_path: Path) -> None:
    config = load_sweep_config(write(tmp_path, CONFIG))
    out = tmp_path / "sweep.csv"
    first = run_sweep(config, out_csv=out, executor="serial", progress=False)
    assert (first.n_runs, first.n_done, first.n_skipped, first.n_failed) == (4, 4, 0, 0)
    assert [row["run_key"] for row in first.rows] == [s.key for s in config.specs]
    # Every run's row matches a direct run_one of its spec (timings aside).
    direct = [experiments.run_one(s) for s in config.specs]
    as_read = [
        {k: lf.experiments.sweep._parse(k, lf.experiments.sweep._format(v)) for k, v in r.items()}
        for r in direct
    ]
    assert_same_rows(list(first.rows), as_read, rtol=1e-12)
    size = out.stat().st_size
    again = run_sweep(config, out_csv=out, executor="serial", progress=False)
    assert (again.n_done, again.n_skipped) == (0, 4)
    assert out.stat().st_size == size  # nothing appended
    # A longer sweep runs only the new runs.
    longer = load_sweep_config(write(tmp_path, CONFIG.replace("[0.0, 4.0]", "[0.0, 4.0, 8.0]")))
    more = run_sweep(longer, out_csv=out, executor="serial", progress=False)
    assert (more.n_runs, more.n_done, more.n_skipped) == (6, 2, 4)
    assert len(read_sweep_csv(out)) == 6


def test_a_failing_run_is_recorded_and_the_sweep_goes_on(tmp_path: Path) -> None:
    config = load_sweep_config(write(tmp_path, CONFIG.replace("[0.3, 0.6]", "[-1.0, 0.6]")))
    out = tmp_path / "sweep.csv"
    result = run_sweep(config, out_csv=out, executor="process", n_workers=2, progress=False)
    assert (result.n_done, result.n_failed) == (4, 2)
    status = {row["leaky.gain"]: row["status"] for row in result.rows}
    assert status == {-1.0: "error", 0.6: "ok"}
    errors = [row["error"] for row in result.rows if row["status"] == "error"]
    assert errors == ["fit leaky: ValueError: gain must be > 0, got -1.0"] * 2
    # Recorded errors are skipped on a rerun, unless asked to retry them.
    assert run_sweep(config, out_csv=out, executor="serial", progress=False).n_done == 0
    retried = run_sweep(config, out_csv=out, executor="serial", progress=False, retry_errors=True)
    assert (retried.n_done, retried.n_failed, len(retried.rows)) == (2, 2, 4)


def test_an_interrupt_keeps_every_finished_row(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    config = load_sweep_config(write(tmp_path, CONFIG))
    out = tmp_path / "sweep.csv"
    real = lf.experiments.run_one
    calls = []

    def interrupted_on_third(spec: RunSpec, **kwargs: Any) -> dict[str, Any]:
        calls.append(spec.key)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(spec, **kwargs)

    monkeypatch.setattr(lf.experiments.sweep, "run_one", interrupted_on_third)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(config, out_csv=out, executor="serial", progress=False)
    rows = read_sweep_csv(out)
    assert [row["run_key"] for row in rows] == calls[:2]
    assert all(row["status"] == "ok" for row in rows)
    monkeypatch.setattr(lf.experiments.sweep, "run_one", real)
    resumed = run_sweep(config, out_csv=out, executor="serial", progress=False)
    assert (resumed.n_skipped, resumed.n_done, len(resumed.rows)) == (2, 2, 4)


def test_ctrl_c_during_a_process_pool_sweep_keeps_the_written_rows(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    config = load_sweep_config(write(tmp_path, CONFIG))
    out = tmp_path / "sweep.csv"
    real_write = lf.experiments.sweep._CsvLog.write
    written = []

    def write_then_interrupt(self: Any, row: dict[str, Any]) -> None:
        real_write(self, row)
        written.append(row["run_key"])
        if len(written) == 2:
            raise KeyboardInterrupt  # Ctrl-C in the main process, runs still pending

    monkeypatch.setattr(lf.experiments.sweep._CsvLog, "write", write_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(config, out_csv=out, executor="process", n_workers=2, progress=False)
    assert [row["run_key"] for row in read_sweep_csv(out)] == written


def test_cli_interrupt_exits_130_and_says_how_to_resume(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(tmp_path, CONFIG)
    real = lf.experiments.run_one
    calls = []

    def interrupted(spec: RunSpec, **kwargs: Any) -> dict[str, Any]:
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(spec, **kwargs)

    monkeypatch.setattr(lf.experiments.sweep, "run_one", interrupted)
    original = lf.experiments.run_sweep

    def serial(*args: Any, **kwargs: Any) -> Any:
        return original(*args, **{**kwargs, "executor": "serial"})

    monkeypatch.setattr(lf.experiments.sweep, "run_sweep", serial)
    code = cli.main(["sweep", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == cli.EXIT_INTERRUPTED
    assert "kept 1 of 4 finished runs" in err and "again to resume" in err
    assert len(read_sweep_csv(tmp_path / "out" / "sweep.csv")) == 1


def test_a_cut_off_last_line_is_dropped_and_rerun(tmp_path: Path) -> None:
    config = load_sweep_config(write(tmp_path, CONFIG))
    out = tmp_path / "sweep.csv"
    run_sweep(config, out_csv=out, executor="serial", progress=False)
    lines = out.read_text().splitlines(keepends=True)
    out.write_text("".join(lines[:-1]) + lines[-1][:40])  # a crash mid-row
    assert len(read_sweep_csv(out)) == 3
    result = run_sweep(config, out_csv=out, executor="serial", progress=False)
    assert (result.n_done, len(read_sweep_csv(out))) == (1, 4)
    assert out.read_text().count("\n") == 5  # header + 4 whole rows


def test_cli_writes_csv_table_and_plots(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(tmp_path, CONFIG)
    out = tmp_path / "out"
    code = cli.main(["sweep", str(path), "--out", str(out), "--workers", "2", "-q"])
    stdout = capsys.readouterr().out
    assert code == 0
    assert (out / "sweep.csv").is_file() and (out / "sweep_noise_nm.png").is_file()
    assert stdout.startswith("| noise_nm | leaky.gain | integrator wfe_mean_nm")
    assert len(stdout.strip().splitlines()) == 2 + 4


def test_workers_with_dask_is_a_usage_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(tmp_path, CONFIG)
    code = cli.main(["sweep", str(path), "--dask-local", "2", "--workers", "2", "-q"])
    assert code == 2 and "--workers sizes the local process pool" in capsys.readouterr().err


def test_dask_missing_gives_a_clear_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    config = load_sweep_config(write(tmp_path, CONFIG))
    with pytest.raises(ImportError, match=r"pip install 'lqgfourier\[dask\]'"):
        run_sweep(config, out_csv=tmp_path / "s.csv", dask_local=2, progress=False)


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_csv_as_the_process_pool(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)  # dask must not leave dask-scratch-space here
    text = CONFIG.replace(
        "[sweep]", "[predictors.eof_local]\nclass = 'eof'\nlocal_radius = 1\n\n[sweep]"
    )
    config = load_sweep_config(write(tmp_path, text))
    local = run_sweep(config, out_csv=tmp_path / "local.csv", n_workers=2, progress=False)
    dask = run_sweep(config, out_csv=tmp_path / "dask.csv", dask_local=2, progress=False)
    assert (local.n_done, dask.n_done, dask.n_failed) == (4, 4, 0)
    # Integrators agree exactly; the EOF's least squares run on BLAS, whose rounding
    # depends on its thread count (one per Dask worker, more in the pool): 1e-6 covers it.
    assert_same_rows(
        read_sweep_csv(tmp_path / "local.csv"), read_sweep_csv(tmp_path / "dask.csv"), rtol=1e-6
    )
    for name in ("integrator", "leaky"):
        np.testing.assert_array_equal(
            local.column(f"{name}.wfe_mean_nm"), dask.column(f"{name}.wfe_mean_nm")
        )
    assert not (tmp_path / "dask-scratch-space").exists()


# -- curves and plots ---------------------------------------------------------------------


def test_curves_average_over_seeds_and_split_by_hyperparameter() -> None:
    rows = [
        {
            "status": "ok",
            "predictors": "integrator,eof",
            "noise_nm": s,
            "seed": k,
            "eof.alpha": a,
            "integrator.wfe_mean_nm": 10.0 + s,
            "eof.wfe_mean_nm": 1.0 + s * a + k,
        }
        for s in (0.0, 1.0)
        for k in (0, 2)
        for a in (1.0, 3.0)
    ]
    rows.append({"status": "error", "predictors": "integrator,eof", "noise_nm": 9.0})
    curves = sweep_curves(rows, x="noise_nm", by="eof.alpha")
    labels = [c.label for c in curves]
    assert labels == ["integrator", "eof (eof.alpha=1.0)", "eof (eof.alpha=3.0)"]
    integrator, eof1, eof3 = curves
    assert integrator.x.tolist() == [0.0, 1.0] and integrator.n.tolist() == [4, 4]
    assert eof3.mean.tolist() == [2.0, 5.0] and eof3.std.tolist() == [1.0, 1.0]
    assert eof1.mean.tolist() == [2.0, 3.0]
    with pytest.raises(ValueError, match="not a column"):
        sweep_curves(rows, x="lag")


def test_plot_sweep_draws_one_line_per_predictor(tmp_path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    config = load_sweep_config(write(tmp_path, CONFIG))
    result = run_sweep(config, out_csv=tmp_path / "s.csv", executor="serial", progress=False)
    ax = plot_sweep(result, "noise_nm", logy=True)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["integrator", "leaky"]
    ax2 = plot_sweep(tmp_path / "s.csv", "noise_nm", metric="ratio", predictors=["leaky"])
    (container,) = ax2.containers  # one errorbar per curve: leaky, averaged over gains
    np.testing.assert_allclose(container.lines[0].get_xdata(), [0.0, 4.0])
    curve = sweep_curves(result, x="noise_nm", metric="ratio", predictors=["leaky"])[0]
    np.testing.assert_allclose(container.lines[0].get_ydata(), curve.mean)
