"""Measure the global EOF's alpha per edge ring; write ``docs/_generated/eof_edge_rings.rst``.

The EOF guide includes the table this script writes. It was run on *validation* seed 2
(neither the benchmark's seed 1 nor the battle's seed 0) to choose
:data:`lqgfourier.eof.EDGE_RINGS`. Run from the repository root (about 15 minutes on two
shared cores; the screens are cached after the first run)::

    MPLBACKEND=Agg python docs/_scripts/measure_edge_rings.py

For each atmosphere, the first 60 000 frames of ``simulate(name, n_frames=70_000,
seed=2)`` train and the next 10 000 test (lag 2, history 3). As ``alpha="auto"`` does, the
filter is fitted on the first 80 % of the training frames for every alpha of
:data:`lqgfourier.eof.DEFAULT_ALPHAS` and both target forms, and scored on the last 20 %,
per ring of :func:`lqgfourier.eof.edge_rings` (17 one-pixel rings, coarser sets merging
the deep ones); each ring takes its own best alpha, the form is the one with the lower
sum. The test column is exact: one eigendecomposition of the full training Gram and the
test block's normal equations give the test error of every alpha on every ring's pixels
inside the inner 7 m, so the filter refitted on every training frame with the chosen
alphas is scored without a refit. The ratio is RMS over the quasi-integrator's on those
pixels; "hindsight" is the best single alpha and form on the test frames.
"""

from __future__ import annotations

import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from _provenance import source_state
from _rst import list_table

import lqgfourier as lf
from lqgfourier.eof import (
    edge_rings,
    history_normal_equations,
    history_normal_equations_split,
    holdout_curves,
    increment_form,
    ridge_spectrum,
    ridge_systems,
)

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "docs" / "_generated" / "eof_edge_rings.rst"
SEED, N_TRAIN, N_TEST, LAG, HISTORY = 2, 60_000, 10_000, 2, 3
FINE = 17
RING_SETS = (1, 2, 3, 5, 9, 13, 17)
PROFILES = ("single-14", "maunakea", "single-7")


def curves(name: str) -> dict[str, np.ndarray]:
    """Hold-out curves per fine ring, and test curves per fine ring inside the inner 7 m."""
    screens = lf.atmosphere.simulate(name, n_frames=N_TRAIN + N_TEST, seed=SEED)
    train, test = screens[:N_TRAIN], screens[N_TRAIN:]
    pupil, alphas = screens.pupil, np.asarray(lf.eof.DEFAULT_ALPHAS)
    rings = edge_rings(pupil, FINE)
    inner = test.inner_mask(7.0)[pupil]
    parts = history_normal_equations_split(
        train.phase, lag=LAG, n_history=HISTORY, mask=pupil, split=N_TRAIN - N_TRAIN // 5
    )
    fit, val = ridge_systems(parts.fit), ridge_systems(parts.validation)
    pairs = ([fit, increment_form(fit)], [val, increment_form(val)])
    hold = holdout_curves(ridge_spectrum(fit.gram), *pairs, alphas, groups=rings)
    del fit, val, pairs
    full = ridge_systems(parts.full)
    tne = ridge_systems(
        history_normal_equations(test.phase, lag=LAG, n_history=HISTORY, mask=pupil)
    )
    outside = np.where(inner, rings, FINE)  # the rest of the pupil: one more group
    tests = holdout_curves(
        ridge_spectrum(full.gram),
        [full, increment_form(full)],
        [tne, increment_form(tne)],
        alphas,
        groups=outside,
    )
    integrator = increment_form(tne).target_energy[0][inner].sum() / tne.n_samples
    return {
        "alphas": alphas,
        "hold_absolute": hold[0][0],
        "hold_increment": hold[1][0],
        "test_absolute": tests[0][0][:, :FINE],
        "test_increment": tests[1][0][:, :FINE],
        "integrator": np.array(integrator),
    }


def merge(curve: np.ndarray, n_rings: int) -> np.ndarray:
    """Fine-ring columns summed into ``n_rings`` (the deep ones into the last)."""
    deep = curve[:, n_rings - 1 :].sum(axis=1, keepdims=True)
    return np.concatenate([curve[:, : n_rings - 1], deep], axis=1)


def choose(d: dict[str, np.ndarray], n_rings: int) -> tuple[str, np.ndarray, float]:
    """Form, alpha index per ring, and the test RMS ratio of that choice."""
    best: tuple[float, str, np.ndarray] | None = None
    for form in ("absolute", "increment"):
        hold = merge(d[f"hold_{form}"], n_rings)
        idx = np.nanargmin(hold, axis=0)
        total = float(hold[idx, np.arange(n_rings)].sum())
        if best is None or total < best[0]:
            best = (total, form, idx)
    assert best is not None
    _, form, idx = best
    test = merge(d[f"test_{form}"], n_rings)
    ratio = np.sqrt(test[idx, np.arange(n_rings)].sum() / float(d["integrator"]))
    return form, idx, float(ratio)


def table() -> str:
    body = []
    for name in PROFILES:
        start = time.perf_counter()
        d = curves(name)
        hindsight = min(
            float(np.sqrt(np.nanmin(d[f"test_{f}"].sum(1)) / float(d["integrator"])))
            for f in ("absolute", "increment")
        )
        row = [name]
        for n_rings in RING_SETS:
            row.append(f"{choose(d, n_rings)[2]:.4f}")
        row.append(f"{hindsight:.4f}")
        alphas = d["alphas"][choose(d, lf.eof.EDGE_RINGS)[1]]
        row.append(" / ".join(f"{a:.0e}" for a in alphas))
        body.append(row)
        print(name, row, f"{time.perf_counter() - start:.0f} s", flush=True)
    header = ["atmosphere"] + [f"{n} ring{'s' if n > 1 else ''}" for n in RING_SETS]
    header += ["hindsight (one alpha)", f"alphas chosen with {lf.eof.EDGE_RINGS} rings"]
    stamp = (
        f"Measured {datetime.now(UTC):%Y-%m-%d} on {source_state()} by "
        "``docs/_scripts/measure_edge_rings.py``; test RMS over the quasi-integrator's, "
        "inner 7 m, validation seed 2, 60 000 training frames (1 ring: one alpha for all)."
    )
    widths = " ".join(["10"] + ["7"] * len(RING_SETS) + ["9", "30"])
    return stamp + "\n\n" + list_table(header, body, widths)


def main() -> None:
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(table() + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
