"""Measure the local EOF with one filter per kind of pixel under WFS noise; write
``docs/_generated/eof_shared.rst``.

The EOF guide includes the table this script writes. It runs on *validation* seed 2 (the
benchmark ``benchmarks/bench_realistic.py`` uses seed 1): the cases of its ``optimum``
part, single-14 boiling on the periodic 48 x 48 square of 8 m, white noise on every pixel,
6000 training and 2000 test frames, lag 2, residual RMS over the square against the exact
Kalman optimum (:func:`lqgfourier.evaluation.exact_optimum`). Each filter is fitted with
``alpha="auto"`` and ``n_history="auto"``; "floor" is
:func:`lqgfourier.evaluation.local_filter_optimum` for the patch and the history the
criterion chose: the best any filter of that size can do. Run from the repository root
(about 25 minutes on two shared cores)::

    MPLBACKEND=Agg python docs/_scripts/measure_shared_eof.py
"""

from __future__ import annotations

import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from _provenance import source_state
from _rst import list_table

import lqgfourier as lf

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "docs" / "_generated" / "eof_shared.rst"
SEED, N, N_TRAIN, N_TEST, LAG = 2, 48, 6000, 2000, 2
NOISE_LEVELS = (1.0, 2.0, 5.0, 10.0, 20.0, 30.0)
# (label, radius, shared)
FILTERS = (("own, r = 2", 2, False), ("shared, r = 2", 2, True), ("shared, r = 3", 3, True))


def row(noise_nm: float, truth: lf.Screens, model) -> list[str]:
    square = np.ones((N, N), dtype=bool)
    measured = lf.add_wfs_noise(truth, noise_nm=noise_nm, seed=SEED + 1)
    train, _ = measured.split(N_TRAIN)
    _, test = truth.split(N_TRAIN)
    _, test_measured = measured.split(N_TRAIN)
    optimum = lf.evaluation.exact_optimum(model, noise_nm=noise_nm, lag=LAG).rms_nm
    cells = [f"{noise_nm:g}", f"{optimum:.2f}"]
    for _, radius, shared in FILTERS:
        start = time.process_time()
        eof = lf.EOF(lag=LAG, n_history="auto", local_radius=radius, local_shared=shared)
        eof.fit(train)
        result = lf.replay({"eof": eof}, test, eval_mask=square, measurements=test_measured)
        rms = float(np.sqrt(np.nanmean(result.rms_nm["eof"] ** 2)))
        floor = lf.evaluation.local_filter_optimum(
            model, noise_nm=noise_nm, lag=LAG, radius=radius, n_history=eof.n_history_
        )
        cells.append(f"{rms / optimum:.3f} ({floor / optimum:.3f}, {eof.n_history_})")
        print(noise_nm, radius, shared, cells[-1], f"{time.process_time() - start:.0f} s CPU")
    return cells


def table() -> str:
    model, truth = lf.evaluation.optimum_screens(
        "single-14-boiling", n=N, n_frames=N_TRAIN + N_TEST, seed=SEED
    )
    body = [row(level, truth, model) for level in NOISE_LEVELS]
    header = ["noise (nm)", "optimum (nm)"] + [label for label, _, _ in FILTERS]
    stamp = (
        f"Measured {datetime.now(UTC):%Y-%m-%d} on {source_state()} by "
        "``docs/_scripts/measure_shared_eof.py``; validation seed 2. Each cell: the test "
        "RMS over the exact optimum's (the floor of that patch and history; the history "
        "the criterion chose)."
    )
    return stamp + "\n\n" + list_table(header, body, "8 8 18 18 18")


def main() -> None:
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(table() + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
