"""Measure what the reference study's choices cost; write ``docs/_generated/deviations_*.rst``.

The Theory page (``docs/theory.rst``) includes the tables this script writes, so every
number there comes from the code as it stands. Run from the repository root, on a quiet
machine (about five minutes on two cores; screens come from the on-disk cache)::

    MPLBACKEND=Agg python docs/_scripts/measure_deviations.py

Measurements (all at lag 2):

1. PFC on ``simulate("single-14", seed=1)``, 10 000 training and 4000 test frames, scored
   over the inner 7 m: with PSD fits on every mode as in the study (``layer_cutoff=0``),
   the study's DC rule ``dc_sigma2="max"`` against the default ``"matched"``; and PFC
   with every default. Each on the plain masked FFT (the study's) and with the default
   harmonic edge extension; and the exact-wind oracle of issue 3 (every coefficient
   rotated by the true wind phase) on both transforms, over 1000 test frames.
2. The DARE: on a mode with a DC term and one wind layer (complex AR(1) terms), the gain
   of the filtering DARE solved with the conjugate transpose (this package) and with the
   plain transpose ``solve_discrete_are(A.T, C.T, Q, R)`` (the study's call), and the
   exact steady-state lag-2 error variance of each gain (a Stein equation).
3. Measurement noise: PFC with ``noise_var=0`` (the study's setting), the true noise
   variance and ``"auto"``, fitted and replayed on ``single-14`` with 5 nm RMS of white
   noise per pupil pixel on the measurements (10 000 / 4000 frames); and on the Keck
   tip/tilt telemetry (first half training, second half test), ``noise_var=0`` against
   ``"auto"``.
4. The Strehl column: ``exp(-2 pi wfe / lambda)`` (the study's) against Marechal's
   ``exp(-(2 pi wfe / lambda)^2)`` for the study's quasi-integrator numbers.
"""

from __future__ import annotations

import os
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import scipy.linalg
from _provenance import source_state
from _rst import list_table

import lqgfourier as lf
from lqgfourier.transforms import edge_transform

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "docs" / "_generated"
SEED, N_TRAIN, N_TEST, LAG = 1, 10_000, 4000, 2


def pfc_ratio(train: lf.Screens, test: lf.Screens, measurements=None, **options) -> float:
    p = lf.PFC(lag=LAG, progress=False, **options).fit(train)
    res = lf.replay(
        {"integrator": lf.Integrator(lag=LAG).fit(train), "pfc": p},
        test,
        eval_mask=test.inner_mask(7.0),
        measurements=measurements,
    )
    return float(res["pfc"].ratio)


def oracle(test: lf.Screens, vx: float, vy: float, method: str) -> float:
    phase = np.asarray(test.phase[:1000], dtype=float)
    inner = test.inner_mask(7.0)
    baseline = lf.residual_rms(phase[LAG:] - phase[:-LAG], inner).mean()
    tr = edge_transform(test.pupil, diameter=test.diameter, method=method)
    k, l = tr.mode_indices()
    rotation = np.exp(-2j * np.pi * (k * vx + l * vy) * LAG * test.dt / tr.grid_diameter_m)
    pred = tr.inverse(tr.forward(phase[:-LAG]) * rotation)
    return float(lf.residual_rms(phase[LAG:] - pred, inner).mean() / baseline)


def dc_and_edge() -> str:
    screens = lf.atmosphere.simulate("single-14", n_frames=N_TRAIN + N_TEST, seed=SEED)
    train, test = screens.split(N_TRAIN)
    # The study fits every mode from its own PSD; this package's default replaces the
    # low-order modes' fits by a model of the identified wind layers (``layer_cutoff``).
    # The DC rule is compared on the study's pipeline, PSD fits on every mode.
    study_pipeline = {"layer_cutoff": 0.0} if "layer_cutoff" in lf.PFC().get_params() else {}
    rows = []
    for edge in ("masked", "harmonic"):
        study = pfc_ratio(train, test, edge=edge, dc_sigma2="max", **study_pipeline)
        matched = pfc_ratio(train, test, edge=edge, dc_sigma2="matched", **study_pipeline)
        default = pfc_ratio(train, test, edge=edge)
        rows.append(
            [
                f'``edge="{edge}"``',
                f"{study:.3f}x",
                f"{matched:.3f}x",
                f"{default:.3f}x",
                f"{oracle(test, 2.0, 13.5, edge):.3f}x",
            ]
        )
    header = [
        "transform",
        'PFC, PSD fits on every mode, study\'s DC rule (``dc_sigma2="max"``)',
        'the same, ``dc_sigma2="matched"``',
        "PFC with every default",
        "exact-wind oracle",
    ]
    if not study_pipeline:
        header[1:3] = ['PFC, ``dc_sigma2="max"``', 'PFC, ``dc_sigma2="matched"``']
    return list_table(header, rows, "16 24 20 20 20")


def spectral_radius(model: lf.kalman.StateSpaceModel, gain: np.ndarray) -> float:
    """Largest pole modulus of the filter ``x(t|t) = (I - K C) A x(t-1|t-1) + K y(t)``."""
    f = (np.eye(model.A.shape[0]) - gain @ model.C) @ model.A
    return float(np.max(np.abs(np.linalg.eigvals(f))))


def stein_lag_error(model: lf.kalman.StateSpaceModel, gain: np.ndarray) -> float:
    """Exact steady-state ``E|phi(t + lag) - C A^lag x(t|t)|^2`` of any gain ``K``.

    ``inf`` when the filter is unstable (its error then grows without bound).
    """
    if spectral_radius(model, gain) >= 1:
        return float("inf")
    a, c, q, r = model.A, model.C, model.Q, float(np.real(model.R))
    n = a.shape[0]
    m = np.eye(n) - gain @ c
    f = m @ a  # posterior error e(t) = (I - K C)(A e(t-1) + w) - K v
    sigma = scipy.linalg.solve_discrete_lyapunov(f, m @ q @ m.conj().T + r * gain @ gain.conj().T)
    h = c @ np.linalg.matrix_power(a, LAG)
    future = sum(
        (c @ np.linalg.matrix_power(a, j) @ q @ np.linalg.matrix_power(a, j).conj().T @ c.conj().T)
        for j in range(LAG)
    )
    return float(np.real(h @ sigma @ h.conj().T + future).item())


def simulated_lag_error(
    model: lf.kalman.StateSpaceModel, gain: np.ndarray, n: int = 50_000
) -> float:
    """The same error measured on a simulated series (seeded), or inf if it diverges."""
    rng = np.random.default_rng(0)
    a, c, q, r = model.A, model.C, model.Q, float(np.real(model.R))
    alpha = np.diag(a)
    x = np.zeros(alpha.size, complex)
    state = np.zeros(alpha.size, complex)
    f = (np.eye(alpha.size) - gain @ c) @ a
    h = (c @ np.linalg.matrix_power(a, LAG)).ravel()
    truth, pred = np.empty(n, complex), np.empty(n, complex)
    for t in range(n):
        w = np.sqrt(np.real(np.diag(q)) / 2) * (
            rng.normal(size=alpha.size) + 1j * rng.normal(size=alpha.size)
        )
        x = alpha * x + w
        truth[t] = x.sum()
        y = truth[t] + np.sqrt(r / 2) * (rng.normal() + 1j * rng.normal())
        state = f @ state + gain.ravel() * y
        pred[t] = h @ state
        if not np.isfinite(pred[t]) or abs(pred[t]) > 1e12:
            return float("inf")
    return float(np.mean(np.abs(truth[1000 + LAG :] - pred[1000:-LAG]) ** 2))


def dare_transpose() -> str:
    dt = 5e-4
    layer = lf.kalman.layer_model(
        [0.999, 0.995 * np.exp(2j * np.pi * 40.0 * dt)], [0.02, 1.0], noise_var=0.05, dt=dt
    )
    model = lf.kalman.reduced_model(layer, lag=LAG)
    right = lf.kalman.steady_state_gain(model.A, model.C, model.Q, model.R)
    # The study's call: the plain transpose where the filtering dual needs A^H, C^H.
    p_study = scipy.linalg.solve_discrete_are(
        model.A.T, model.C.T, model.Q, np.array([[float(np.real(model.R))]])
    )
    c = model.C
    k_study = p_study @ c.T / (c @ p_study @ c.T + float(np.real(model.R)))

    def row(label: str, gain: np.ndarray) -> list[str]:
        exact = stein_lag_error(model, gain)
        simulated = simulated_lag_error(model, gain)
        return [
            label,
            np.array2string(np.round(gain.ravel(), 3), separator=", "),
            f"{spectral_radius(model, gain):.4f}",
            "diverges" if not np.isfinite(exact) else f"{exact:.3f}",
            "diverges" if not np.isfinite(simulated) else f"{simulated:.3f}",
        ]

    rows = [
        row("``A^H, C^H`` (this package)", right.gain),
        row("``A.T, C.T`` (the study's call)", k_study),
    ]
    return list_table(
        [
            "DARE solved with",
            "gain K (DC term, layer)",
            "filter pole modulus",
            "lag-2 error variance, exact",
            "same, simulated",
        ],
        rows,
        "24 28 16 16 16",
    )


def noise() -> str:
    screens = lf.atmosphere.simulate("single-14", n_frames=N_TRAIN + N_TEST, seed=SEED)
    train, test = screens.split(N_TRAIN)
    noise_nm = 5.0
    noisy_train = lf.add_wfs_noise(train, noise_nm=noise_nm, seed=11)
    noisy_test = lf.add_wfs_noise(test, noise_nm=noise_nm, seed=12)

    def ratio(noise_var):
        return pfc_ratio(noisy_train, test, measurements=noisy_test, noise_var=noise_var)

    rows = [
        [
            f"single-14, {noise_nm:g} nm per pixel",
            f"{ratio(0.0):.3f}x",
            f"{ratio(noise_nm**2):.3f}x",
            f"{ratio('auto'):.3f}x",
        ]
    ]
    from lqgfourier.telemetry import load_keck

    try:
        keck = load_keck()
    except FileNotFoundError:
        rows.append(["Keck n0088 tip/tilt", "(data not found)", "", ""])
    else:
        ktrain, ktest = keck.split(0.5)

        def kratio(noise_var):
            p = lf.PFC(lag=LAG, noise_var=noise_var, progress=False).fit(ktrain)
            res = lf.replay({"integrator": lf.Integrator(lag=LAG).fit(ktrain), "pfc": p}, ktest)
            return float(res["pfc"].ratio)

        rows.append(
            ["Keck n0088 tip/tilt", f"{kratio(0.0):.3f}x", "(unknown)", f"{kratio('auto'):.3f}x"]
        )
    return list_table(
        ["data", "``noise_var=0`` (the study's)", "true variance", '``noise_var="auto"``'],
        rows,
        "31 23 23 23",
    )


def strehl() -> str:
    rows = []
    for name, wfe in [("7 m/s", 6.45), ("14 m/s", 12.84), ("Maunakea", 36.84)]:
        study = np.exp(-2 * np.pi * wfe / 500.0)
        rows.append(
            [name, f"{wfe} nm", f"{100 * study:.1f} %", f"{100 * lf.strehl(wfe, 500.0):.2f} %"]
        )
    return list_table(
        [
            "atmosphere",
            "quasi-integrator WFE (study)",
            "exp(-2 pi wfe / lambda)",
            "lf.strehl (Marechal)",
        ],
        rows,
        "25 25 25 25",
    )


def provenance(seconds: float) -> str:
    state = source_state()
    return (
        f"Measured by ``docs/_scripts/measure_deviations.py`` on "
        f"{datetime.now(UTC).strftime('%Y-%m-%d')}, {state}, lqgfourier "
        f"{lf.__version__}, in {seconds:.0f} s (load average {os.getloadavg()[0]:.1f} "
        "at the end).\n"
    )


def main() -> None:
    start = time.perf_counter()
    sections = {
        "dc_edge": dc_and_edge(),
        "dare": dare_transpose(),
        "noise": noise(),
        "strehl": strehl(),
    }
    sections["provenance"] = provenance(time.perf_counter() - start)
    OUT.mkdir(parents=True, exist_ok=True)
    # One file per table, so that the Theory page can place each where it is discussed.
    for name, table in sections.items():
        (OUT / f"deviations_{name}.rst").write_text(
            f".. Generated by docs/_scripts/measure_deviations.py; do not edit.\n\n{table}"
        )
        print(table)


if __name__ == "__main__":
    main()
