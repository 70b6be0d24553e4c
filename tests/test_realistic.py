"""The realistic battle, the exact optimum of boiling screens with noise, the running ratio.

Expected values: the optimum of one AR(1) term without noise is ``(1 + |a|^2) sigma2`` at
lag 2 (two innovations, the filter knowing the present exactly); with noise, one mode's
error is recomputed from scipy's DARE solver (an independent route to the steady-state
Kalman filter) and the lag-2 error formula; the quasi-integrator's model error is checked
against the integrator replayed on seeded periodic screens with seeded white noise (the
tolerance is sized to the 4000-frame sample). The realistic battle runs at a tiny size
(16 x 16 pixels, about a thousand frames); its checks are the wind change's effect on the
static PFC and that the supervised output is, frame by frame, the residual of whichever
predictor the supervisor had in control.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

import lqgfourier as lf
from lqgfourier.experiments import (
    RealisticSizes,
    realistic_predictors,
    run_realistic,
    running_ratio,
)
from lqgfourier.predictors import FALLBACK, PREDICTOR

TINY = RealisticSizes(
    name="tiny",
    atmospheres=("single-14",),
    n=16,
    n_train=600,
    n_test=800,
    change_frame=350,
    noise_nm=2.0,
    window=100,
    nperseg=128,
    n_select=150,
    note="tiny test preset",
)
# The preset's predictors with windows that fit a few hundred frames, and the noise
# study's fixed EOF alpha (the selection's eigendecompositions are most of the CPU time).
_ADAPT = {"window": 300, "period": 150, "warmup": 80, "score_frames": 80}
TINY_ENTRIES = tuple(
    dataclasses.replace(
        entry,
        options={
            **entry.options,
            **({"nperseg": 256} if entry.factory is lf.PFC else {}),
            **({"adapt": _ADAPT} if entry.factory is lf.PFC and entry.adaptive else {}),
            **({"alpha": 1.0} if entry.factory is lf.EOF else {}),
        },
    )
    for entry in lf.experiments.REALISTIC_PREDICTORS
)


def test_optimum_one_layer_without_noise_is_two_innovations() -> None:
    layer = lf.atmosphere.BoilingLayer(4.0, 1.0, tau_s=0.05)
    model = lf.atmosphere.boiling_model([layer], n=16, diameter=16 / 6, pad_factor=1)
    opt = lf.evaluation.exact_optimum(model, lag=2)
    a, s2 = model.alpha[0], model.sigma2[0]
    expected = (1 + np.abs(a) ** 2) * s2
    np.testing.assert_allclose(opt.error, expected, rtol=1e-9, atol=1e-9 * s2.max())
    # lag 1: one innovation
    one = lf.evaluation.exact_optimum(model, lag=1)
    np.testing.assert_allclose(one.error, s2, rtol=1e-9, atol=1e-9 * s2.max())


def test_optimum_with_noise_matches_scipy_dare_on_one_mode() -> None:
    model = lf.atmosphere.boiling_model(
        "maunakea-boiling", seed=1, n=16, diameter=16 / 6, pad_factor=1
    )
    noise_nm = 7.0
    opt = lf.evaluation.exact_optimum(model, noise_nm=noise_nm, lag=2)
    k, l = 3, -2
    a, s2 = model.mode(k, l)
    r = 16**2 * noise_nm**2
    big_a, c, q = np.diag(a), np.ones((1, a.size)), np.diag(s2)
    # Filtering DARE: the prior covariance P solves the dual of the control DARE.
    p = scipy.linalg.solve_discrete_are(big_a.conj().T, c.T, q, np.array([[r]]))
    gain = p @ c.T / (c @ p @ c.T + r).real
    post = p - gain @ c @ p
    a2 = np.linalg.matrix_power(big_a, 2)
    error = (c @ a2 @ post @ a2.conj().T @ c.T).real.item()
    error += float(np.sum(s2) + np.sum(np.abs(a) ** 2 * s2))
    row, col = l % 16, k % 16
    assert opt.error[row, col] == pytest.approx(error, rel=1e-8)
    assert opt.noise_var == r
    assert opt.rms_nm < opt.integrator_rms_nm


def test_optimum_integrator_matches_replayed_integrator() -> None:
    n, noise_nm = 16, 10.0
    model, truth = lf.evaluation.optimum_screens("single-14-boiling", n=n, n_frames=4100, seed=5)
    opt = lf.evaluation.exact_optimum(model, noise_nm=noise_nm, lag=2)
    square = np.ones((n, n), dtype=bool)
    noisy = lf.add_wfs_noise(truth, noise_nm=noise_nm, seed=6)
    _, test = truth.split(100)
    _, measured = noisy.split(100)
    res = lf.replay(
        {"integrator": lf.Integrator(lag=2).fit(test)},
        test,
        eval_mask=square,
        measurements=measured,
    )
    rms = float(np.sqrt(np.nanmean(res.rms_nm["integrator"] ** 2)))
    # The noise (100 nm^2 of ~135) is white: its mean square over 4000 x 255 values is
    # known to 0.2 %; the turbulence's, correlated over frames, to a few per cent.
    assert rms == pytest.approx(opt.integrator_rms_nm, rel=0.03)


def test_optimum_screens_are_the_models_periodic_screens() -> None:
    model, truth = lf.evaluation.optimum_screens("maunakea-boiling", n=8, n_frames=30, seed=4)
    direct = lf.atmosphere.simulate_boiling(
        "maunakea-boiling",
        n_frames=30,
        seed=4,
        n=8,
        diameter=8 / 6,
        pad_factor=1,
        dtype=np.float64,
    )
    np.testing.assert_array_equal(truth.phase, direct.phase)
    assert truth.pupil.all() and truth.diameter == pytest.approx(8 / 6)
    reference = lf.atmosphere.boiling_model(
        "maunakea-boiling", seed=4, n=8, diameter=8 / 6, pad_factor=1
    )
    np.testing.assert_array_equal(model.alpha, reference.alpha)


def test_optimum_refuses_padded_and_frozen_models() -> None:
    padded = lf.atmosphere.boiling_model("single-14-boiling", n=16, pad_factor=2)
    with pytest.raises(ValueError, match="periodic"):
        lf.evaluation.exact_optimum(padded)
    frozen = lf.atmosphere.boiling_model("single-14", n=16, pad_factor=1)
    with pytest.raises(ValueError, match="boil"):
        lf.evaluation.exact_optimum(frozen)
    model = lf.atmosphere.boiling_model("single-14-boiling", n=16, pad_factor=1)
    with pytest.raises(ValueError, match="noise_nm"):
        lf.evaluation.exact_optimum(model, noise_nm=-1.0)


def test_running_ratio_by_hand() -> None:
    rms = np.array([np.nan, np.nan, 1.0, 2.0, 3.0, 4.0])
    base = np.array([np.nan, 1.0, 1.0, 1.0, 1.0, 2.0])
    out = running_ratio(rms, base, 2)
    # windows start at the first frame where both are finite (frame 2)
    np.testing.assert_allclose(out[3:], [3.0 / 2.0, 5.0 / 2.0, 7.0 / 3.0])
    assert np.isnan(out[:3]).all()
    with pytest.raises(ValueError, match="window"):
        running_ratio(rms, base, 0)


def test_predictor_list_leaves_out_what_does_not_exist() -> None:
    predictors, adaptive, missing = realistic_predictors()
    assert {"integrator", "pfc", "pfc-adaptive", "eof-local"} <= set(predictors)
    assert "pfc-adaptive" in adaptive
    for label in missing:  # only an entry whose class lacks an option may be missing
        assert label not in predictors


@pytest.fixture(scope="module")
def tiny_result() -> lf.experiments.RealisticResult:
    return run_realistic(sizes=TINY, seed=3, entries=TINY_ENTRIES, log=lambda message: None)


def test_tiny_realistic_battle(tiny_result: lf.experiments.RealisticResult) -> None:
    outcome = tiny_result.outcomes["single-14"]
    rms = outcome.result.rms_nm
    assert {"integrator", "pfc", "pfc-adaptive", "eof-local", "supervised"} <= set(rms)
    rows = {r["predictor"]: r for r in tiny_result.rows()}
    assert rows["integrator"]["ratio_before"] == pytest.approx(1.0)
    # The static PFC learnt the wind before the turn; after it, its model is wrong.
    assert rows["pfc"]["ratio_after_2s"] is None  # the tiny run has no frames 2 s after
    pfc = outcome.ratios["pfc"]
    before = np.nanmean(pfc[TINY.window : TINY.change_frame])
    after = np.nanmean(pfc[TINY.change_frame + TINY.window :])
    assert after > 1.5 * before
    # The supervised residual is, frame by frame, that of whoever was in control.
    decisions = outcome.decisions
    assert decisions is not None and outcome.supervised_of in rms
    chosen, fallback = rms[outcome.supervised_of], rms["integrator"]
    sup = rms["supervised"]
    on_p = decisions.in_control == PREDICTOR
    on_f = decisions.in_control == FALLBACK
    np.testing.assert_allclose(sup[on_p], chosen[on_p], rtol=1e-5)
    np.testing.assert_allclose(sup[on_f], fallback[on_f], rtol=1e-5)
    assert on_f.any()  # the supervisor started on the fallback, at least
    for key in ("before", "after"):
        assert outcome.bounds[key].rms_nm > 0
        assert set(outcome.modal_rms[key]) == set(rms)
    assert "| single-14 | supervised |" in tiny_result.table()


def test_tiny_report(tiny_result: lf.experiments.RealisticResult, tmp_path: Path) -> None:
    paths = lf.reporting.write_realistic_report(tiny_result, tmp_path, command=["x"])
    text = paths.markdown.read_text()
    assert "running ratio" in text and "per-mode bound" in text
    data = json.loads((tmp_path / "realistic.json").read_text())
    assert data["kind"] == "realistic-battle"
    outcome = tiny_result.outcomes["single-14"]
    assert data["supervisor"]["single-14"]["supervised"] == outcome.supervised_of
    assert outcome.decisions is not None
    assert data["supervisor"]["single-14"]["switch_frames"] == (
        outcome.decisions.switch_frames.tolist()
    )
    assert len(data["rows"]) == len(outcome.result.rms_nm)
    assert (tmp_path / "ratio-single-14.png").exists()


def test_cli_preset_realistic(
    tiny_result: lf.experiments.RealisticResult,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    from lqgfourier.cli.app import main
    from lqgfourier.experiments import realistic

    calls = []

    def tiny_run(**options: object) -> lf.experiments.RealisticResult:
        calls.append(options)
        return tiny_result

    monkeypatch.setattr(realistic, "run_realistic", tiny_run)
    code = main(["battle", "--preset", "realistic", "--out", str(tmp_path), "-q", "--seed", "4"])
    assert code == 0
    assert "| single-14 | supervised |" in capsys.readouterr().out
    assert (tmp_path / "report.html").exists()
    assert calls[0]["seed"] == 4 and calls[0]["sizes"] is realistic.REALISTIC
    assert calls[0]["atmospheres"] is None  # the preset's own
    with pytest.raises(ValueError, match="n_select"):
        run_realistic(sizes=RealisticSizes(n_train=900, n_select=1000))
    with pytest.raises(ValueError, match="change_frame"):
        run_realistic(sizes=RealisticSizes(n_test=600, change_frame=500, nperseg=256))
