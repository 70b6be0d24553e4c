"""Tests of lqgfourier.experiments: RunSpec validation and run_one's tidy rows."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest

import lqgfourier as lf
from lqgfourier.evaluation import signal_rms
from lqgfourier.experiments import METRICS, RunSpec, row_columns, run_one, simulate_truth
from lqgfourier.predictors import registry

TINY = {"n": 16, "n_train": 300, "n_test": 300}


@pytest.fixture(autouse=True)
def _cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("LQGFOURIER_CACHE", str(tmp_path / "cache"))


class Spy(lf.Integrator):
    """A quasi-integrator that records what it was fitted on and what it predicted from."""

    seen: ClassVar[dict[str, Any]] = {}

    def __init__(self, *, lag: int = 2, noise_var: Any = 0.0) -> None:
        super().__init__(lag=lag)
        self.noise_var = noise_var

    def fit(self, data: lf.DataSet) -> Spy:
        Spy.seen["fit"] = np.array(data.array)
        Spy.seen["noise_var"] = self.noise_var
        return super().fit(data)

    def predict(self, data: lf.DataSet) -> np.ndarray:
        Spy.seen["predict"] = np.array(data.array)
        return super().predict(data)


@pytest.fixture
def spy_registry(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(registry.REGISTRY, "spy", Spy)
    Spy.seen.clear()


# -- RunSpec ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("changes", "fragment"),
    [
        ({"lag": 0}, "lag must be from 1 to 5, got 0"),
        ({"lag": 6}, "lag must be from 1 to 5, got 6"),
        ({"lag": 2.5}, "lag must be a whole number"),
        ({"atmosphere": "single-21"}, "atmosphere 'single-21' is an unknown profile"),
        ({"atmosphere": [{"vx": 1.0}]}, "needs vx and vy"),
        ({"atmosphere": "maunakea", "wind_speed": 10.0}, "override a single-layer"),
        ({"r0": -0.1}, "r0 must be > 0"),
        ({"r0": "big"}, "r0 must be a number"),
        ({"n_train": 1}, "n_train must be >= 2"),
        ({"noise_nm": -1.0}, "noise_nm must be >= 0"),
        ({"noise_nm": 1.0, "snr": 2.0}, "not both"),
        ({"loop": "half"}, "loop must be one of open, closed"),
        ({"predictors": {"kalman": {}}}, "unknown predictor 'kalman'"),
        ({"predictors": {"eof": {"alpah": 1.0}}}, "unknown hyperparameter 'alpah'"),
        ({"predictors": {"eof": {"lag": 3}}}, "the lag is a run parameter"),
        ({"predictors": {"integrator": {"class": "eof"}}}, "reserved for the quasi-integrator"),
        ({"predictors": {"eof": {"alpha": {"x": 1}}}}, "predictors.eof.alpha must be"),
    ],
)
def test_bad_specs_name_the_field(changes: dict[str, Any], fragment: str) -> None:
    with pytest.raises(ValueError, match="^" + "[^\n]*" + _escape(fragment) + "[^\n]*$"):
        RunSpec(**changes)


def _escape(text: str) -> str:
    import re

    return re.escape(text)


def test_quasi_integrator_is_always_the_baseline() -> None:
    spec = RunSpec(predictors={"leaky": {"gain": 0.4}})
    assert list(spec.predictors) == ["integrator", "leaky"]
    variant = RunSpec(predictors={"eof_local": {"class": "eof", "local_radius": 2}})
    assert variant.predictors["eof_local"] == {"class": "eof", "local_radius": 2}


def test_run_key_is_the_hash_of_the_spec() -> None:
    spec = RunSpec(**TINY, noise_nm=2.0)
    # Independently: SHA-256 of the sorted JSON of every field.
    text = json.dumps(spec.to_dict(), sort_keys=True)
    assert spec.key == hashlib.sha256(text.encode()).hexdigest()[:16]
    assert RunSpec(**TINY, noise_nm=2.0).key == spec.key
    assert spec.replace(noise_nm=3.0).key != spec.key
    assert spec.replace(predictors={"eof": {"alpha": 2.0}}).key != spec.key
    assert hash(spec) == hash(RunSpec(**TINY, noise_nm=2.0)) and spec == RunSpec(
        **TINY, noise_nm=2.0
    )
    assert RunSpec(**spec.to_dict()) == spec  # round trip


def test_wind_overrides_of_a_single_layer() -> None:
    (base,) = RunSpec(atmosphere="single-14").layers()
    (faster,) = RunSpec(atmosphere="single-14", wind_speed=20.0).layers()
    assert faster.speed == pytest.approx(20.0, rel=1e-12)
    assert math.atan2(faster.vy, faster.vx) == pytest.approx(math.atan2(13.5, 2.0), rel=1e-12)
    (turned,) = RunSpec(atmosphere="single-14", wind_direction_deg=180.0).layers()
    assert (turned.vx, turned.vy) == pytest.approx((-base.speed, 0.0), abs=1e-12)
    custom = RunSpec(atmosphere=[{"vx": 3.0, "vy": 4.0}], wind_direction_deg=90.0)
    assert (custom.layers()[0].vx, custom.layers()[0].vy) == pytest.approx((0.0, 5.0), abs=1e-12)


def test_row_columns_are_spec_meta_and_metrics() -> None:
    spec = RunSpec(**TINY, predictors={"leaky": {"gain": 0.5}})
    columns = row_columns(spec)
    assert columns[: len(spec.flat())] == list(spec.flat())
    assert "leaky.gain" in columns and "run_key" in columns and "status" in columns
    for name in ("integrator", "leaky"):
        assert [c for c in columns if c.startswith(f"{name}.") and c != "leaky.gain"] == [
            f"{name}.{m}" for m in METRICS
        ]


# -- run_one ----------------------------------------------------------------------------------


def test_noiseless_run_matches_an_independent_replay() -> None:
    spec = RunSpec(**TINY, seed=2, predictors={"leaky": {"gain": 0.5}})
    row = run_one(spec)
    assert row["status"] == "ok" and row["error"] == ""
    assert list(row) == row_columns(spec)
    truth = lf.atmosphere.simulate("single-14", n_frames=600, n=16, seed=2, progress=False)
    train, test = truth.split(300)
    ref = lf.replay(
        {
            "integrator": lf.Integrator(lag=2).fit(train),
            "leaky": lf.LeakyIntegrator(gain=0.5, lag=2).fit(train),
        },
        test,
        eval_mask=test.inner_mask(7.0),
    )
    for name in ("integrator", "leaky"):
        assert row[f"{name}.wfe_mean_nm"] == pytest.approx(ref[name].mean_nm, rel=1e-12)
        assert row[f"{name}.wfe_std_nm"] == pytest.approx(ref[name].std_nm, rel=1e-12)
        assert row[f"{name}.strehl"] == pytest.approx(lf.strehl(ref[name].mean_nm, 500.0))
    assert row["integrator.ratio"] == 1.0
    assert row["leaky.ratio"] == pytest.approx(ref["leaky"].ratio, rel=1e-12)
    assert row["n_scored"] == ref["integrator"].n_scored


def test_noise_adds_its_variance_to_the_quasi_integrator() -> None:
    clean = run_one(RunSpec(**TINY, seed=4))
    sigma = 5.0
    noisy = run_one(RunSpec(**TINY, seed=4, noise_nm=sigma))
    assert noisy["noise_sigma_nm"] == sigma

    def mean_square(row: dict[str, Any]) -> float:
        return row["integrator.wfe_mean_nm"] ** 2 + row["integrator.wfe_std_nm"] ** 2

    m = int(lf.circular_mask(16, 7.0, grid_diameter_m=8.0).sum())
    # residual = truth increment - noise(t - lag): the mean square grows by
    # sigma^2 (1 - 1/m) (piston removed); the cross term's standard deviation over
    # 298 frames x m pixels is 2 * 13 nm * sigma / sqrt(298 m), about 0.6 nm^2 here.
    gained = mean_square(noisy) - mean_square(clean)
    assert gained == pytest.approx(sigma**2 * (1 - 1 / m), abs=3.0)


def test_predictors_fit_and_predict_on_noisy_frames_scored_on_truth(spy_registry: None) -> None:
    sigma = 3.0
    spec = RunSpec(**TINY, seed=1, noise_nm=sigma, predictors={"spy": {"noise_var": "matched"}})
    row = run_one(spec)
    assert row["status"] == "ok", row["error"]
    truth = simulate_truth(spec)
    train, test = truth.split(300)
    pupil = truth.pupil
    fit_noise = (Spy.seen["fit"] - train.phase)[:, pupil]
    predict_noise = (Spy.seen["predict"] - test.phase)[:, pupil]
    for noise in (fit_noise, predict_noise):
        assert abs(noise.std() / sigma - 1.0) < 5 / math.sqrt(2 * noise.size)
    assert not np.allclose(fit_noise[:10], predict_noise[:10])  # fresh draws for the test
    # "matched" became the run's noise variance, nm^2 per pixel.
    assert Spy.seen["noise_var"] == pytest.approx(sigma**2)
    # The spy is a quasi-integrator fed the same noisy frames: the same residual.
    assert row["spy.wfe_mean_nm"] == pytest.approx(row["integrator.wfe_mean_nm"], rel=1e-12)


def test_snr_is_converted_with_the_signal_rms() -> None:
    spec = RunSpec(**TINY, seed=3, snr=2.0)
    row = run_one(spec)
    expected = signal_rms(simulate_truth(spec)) / 2.0
    assert row["noise_sigma_nm"] == pytest.approx(expected, rel=1e-12)


def test_a_failing_run_is_a_row_with_its_error() -> None:
    spec = RunSpec(**TINY, predictors={"leaky": {"gain": -1.0}})
    row = run_one(spec)
    assert row["status"] == "error"
    assert row["error"] == "fit leaky: ValueError: gain must be > 0, got -1.0"
    assert list(row) == row_columns(spec)
    assert all(row[f"{n}.{m}"] is None for n in ("integrator", "leaky") for m in METRICS)
    assert row["leaky.gain"] == -1.0 and row["run_key"] == spec.key


def test_closed_loop_at_unit_gain_without_noise_is_the_open_loop() -> None:
    open_row = run_one(RunSpec(**TINY, seed=5, predictors={"leaky": {"gain": 0.5}}))
    closed_row = run_one(
        RunSpec(**TINY, seed=5, loop="closed", dm_gain=1.0, predictors={"leaky": {"gain": 0.5}})
    )
    assert closed_row["status"] == "ok", closed_row["error"]
    for name in ("integrator", "leaky"):
        assert closed_row[f"{name}.wfe_mean_nm"] == pytest.approx(
            open_row[f"{name}.wfe_mean_nm"], rel=1e-9
        )


def test_closed_loop_noise_reaches_the_quasi_integrator_residual() -> None:
    # At unit DM gain the pseudo-open-loop signal is the truth plus the noise, so the
    # quasi-integrator's mean square grows by sigma^2 (1 - 1/m), as in open loop.
    sigma = 5.0
    clean = run_one(RunSpec(**TINY, seed=4, loop="closed"))
    noisy = run_one(RunSpec(**TINY, seed=4, loop="closed", noise_nm=sigma))
    assert noisy["status"] == "ok", noisy["error"]

    def mean_square(row: dict[str, Any]) -> float:
        return row["integrator.wfe_mean_nm"] ** 2 + row["integrator.wfe_std_nm"] ** 2

    m = int(lf.circular_mask(16, 7.0, grid_diameter_m=8.0).sum())
    gained = mean_square(noisy) - mean_square(clean)
    assert gained == pytest.approx(sigma**2 * (1 - 1 / m), abs=3.0)


def test_wind_speed_override_scales_the_integrator_residual() -> None:
    slow = run_one(RunSpec(**TINY, seed=6, wind_speed=5.0))
    fast = run_one(RunSpec(**TINY, seed=6, wind_speed=10.0))
    # Same screen, twice the speed: the residual is the screen's change over twice the
    # distance. For Kolmogorov turbulence the structure function goes as r^(5/3), so
    # the RMS grows by 2^(5/6) = 1.78 (less at these sub-pixel shifts, where hcipy's
    # bilinear interpolation smooths; more than linear growth would be a bug).
    ratio = fast["integrator.wfe_mean_nm"] / slow["integrator.wfe_mean_nm"]
    assert 1.5 < ratio < 2.1


def test_local_eof_beats_the_integrator_on_a_tiny_grid() -> None:
    spec = RunSpec(
        n=16,
        n_train=2000,
        n_test=500,
        seed=0,
        noise_nm=1.0,
        predictors={"eof_local": {"class": "eof", "local_radius": 2}},
    )
    row = run_one(spec)
    assert row["status"] == "ok", row["error"]
    # Seeded simulation (measured 0.475 here; 0.40-0.57 over seeds 0-2): a local EOF
    # predicts frozen flow much better than the quasi-integrator.
    assert 0.2 < row["eof_local.ratio"] < 0.9
    assert row["eof_local.fit_s"] > 0 and row["eof_local.replay_s"] > 0


def test_pfc_runs_on_a_tiny_grid(monkeypatch: pytest.MonkeyPatch) -> None:
    spec = RunSpec(n=16, n_train=1200, n_test=400, predictors={"pfc": {"nperseg": 256}})
    row = run_one(spec)
    assert row["status"] == "ok", row["error"]
    # Seeded simulation: measured 0.50 (seed 0; 0.51 with 2000 frames and nperseg 512).
    assert 0.2 < row["pfc.ratio"] < 0.8
