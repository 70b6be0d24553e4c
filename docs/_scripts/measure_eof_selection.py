"""Measure how the EOF's defaults were chosen; write ``docs/_generated/eof_*.rst``.

The EOF guide (``docs/user_guide/eof.rst``) and the theory page include the tables this
script writes, so every number there comes from the code as it stands. The defaults were
chosen on these *validation* seeds, not on the benchmark's (seed 1) or the battle's
(seed 0). Run from the repository root (about half an hour on two shared cores; the
screens are cached after the first run)::

    MPLBACKEND=Agg python docs/_scripts/measure_eof_selection.py

Measurements (lag 2, residual RMS over the inner 7 m over the quasi-integrator's, the
battle's quick sizes: the first 10 000 frames of ``simulate(name, seed=2)`` for training,
the next 2000 for the test):

1. The criterion: the global EOF with the defaults (``criterion="holdout"``, the last
   fifth of the training frames as the validation block), the dense filter at the alpha
   and form it chose, and GCV (``criterion="gcv"``) on all training frames.
2. The spectrum of the history Gram of the first 8000 of those training frames of
   ``single-14``: how many eigenvalues exceed a tenth and a ten-millionth of the mean.
3. The low-rank filter on ``single-14``: at the hold-out's alpha and form, the test ratio
   of the reduced-rank filter (the default: the dense filter projected on the leading
   directions of its predictions) and of principal-component regression (the filter on
   the leading eigenvectors of the fit block's Gram, refitted on every training frame),
   rank by rank, beside the dense filter.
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
    history_normal_equations_split,
    increment_form,
    partial_spectrum,
    ridge_systems,
)

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "docs" / "_generated"
SEED, N_TRAIN, N_TEST, LAG = 2, 10_000, 2_000, 2
RANKS = (64, 128, 256, 362, 512, 1024)


def split(name: str) -> tuple[lf.Screens, lf.Screens]:
    screens = lf.atmosphere.simulate(name, n_frames=N_TRAIN + N_TEST, seed=SEED)
    return screens[:N_TRAIN], screens[N_TRAIN:]


def ratios(train: lf.Screens, test: lf.Screens, **predictors: lf.EOF) -> dict[str, float]:
    fitted = {"integrator": lf.Integrator(lag=LAG).fit(train), **predictors}
    result = lf.replay(fitted, test, eval_mask=test.inner_mask(7.0))
    return {name: float(result[name].ratio) for name in predictors}


def criterion_table() -> str:
    rows = []
    for name in lf.experiments.ATMOSPHERES:
        train, test = split(name)
        auto = lf.EOF(lag=LAG).fit(train)
        sel = auto.selection_
        dense = lf.EOF(
            lag=LAG, alpha=sel.alpha, alpha_scale="relative", target=sel.target, rank=None
        ).fit(train)
        gcv = lf.EOF(lag=LAG, criterion="gcv", rank=None).fit(train)
        got = ratios(train, test, auto=auto, dense=dense, gcv=gcv)
        rank = "dense" if auto.rank_ is None else f"rank {auto.rank_}"
        rows.append(
            [
                name,
                f"{sel.alpha:.3g}, {sel.target}, {rank}",
                f"{got['auto']:.3f}",
                f"{got['dense']:.3f}",
                f"{gcv.selection_.alpha:.3g}, {gcv.target_}",
                f"{got['gcv']:.3g}",
            ]
        )
    return list_table(
        [
            "atmosphere",
            "hold-out: alpha (relative), form, rank",
            "hold-out (default)",
            "hold-out, dense",
            "GCV: alpha, form",
            "GCV",
        ],
        rows,
        "14 26 14 14 18 14",
    )


def rank_table() -> str:
    train, test = split("single-14")
    sel = lf.EOF(lag=LAG).fit(train).selection_  # the defaults: rank="auto"
    auto = lf.EOF(
        lag=LAG, alpha=sel.alpha, alpha_scale="relative", target=sel.target, rank=None
    ).fit(train)
    p = auto.n_features_
    mask = test.inner_mask(7.0)
    integrator = lf.Integrator(lag=LAG).fit(train)
    dense = lf.replay({"integrator": integrator, "e": auto}, test, eval_mask=mask)["e"].ratio
    # The hold-out RMS of each rank over the dense filter's, as rank="auto" compares them.
    dense_score = float(np.interp(np.log(sel.alpha), np.log(sel.alphas), sel.curves[sel.target]))
    on_block = dict(zip(sel.ranks.tolist(), np.sqrt(sel.rank_curve / dense_score), strict=True))
    # Principal-component regression: the leading eigenvectors V of the fit block's Gram,
    # the coefficients refitted on every frame: F = B V (V^T G V + alpha I)^-1 V^T.
    parts = history_normal_equations_split(
        train.phase, lag=LAG, n_history=3, mask=train.pupil, split=sel.split
    )
    spectrum = partial_spectrum(ridge_systems(parts.fit).gram, max(RANKS))
    full = ridge_systems(parts.full)
    cross = (increment_form(full) if sel.target == "increment" else full).cross[0]
    gram = full.gram[0]
    alpha = sel.alpha * np.trace(gram) / gram.shape[0]
    x = np.asarray(test.phase, dtype=np.float64)[:, test.pupil]
    hist = np.concatenate([x[2 - j : len(x) - 2 - j] for j in range(3)], axis=1)
    reference = integrator.predict(test)
    rows = []
    for rank in RANKS:
        reduced = lf.EOF(
            lag=LAG, alpha=sel.alpha, alpha_scale="relative", target=sel.target, rank=rank
        ).fit(train)
        rrr = lf.replay({"integrator": integrator, "e": reduced}, test, eval_mask=mask)
        basis = spectrum.eigenvectors[0][:, -rank:]
        small = basis.T @ gram @ basis + alpha * np.eye(rank)
        coef = np.linalg.solve(small, (cross @ basis).T).T @ basis.T
        pred = np.full(test.phase.shape, np.nan)
        pred[4:] = 0.0
        pred[4:, test.pupil] = hist @ coef.T + (x[2:-2] if sel.target == "increment" else 0)
        pcr = lf.score(
            test, {"integrator": reference, "e": pred}, eval_mask=mask, baseline="integrator"
        )
        block = f"{on_block[rank]:.4f}" if rank in on_block else ""
        rows.append([str(rank), block, f"{rrr['e'].ratio:.4f}", f"{pcr['e'].ratio:.4f}"])
    rows.append([f"dense ({3 * p} features, {p} targets)", "1", f"{dense:.4f}", f"{dense:.4f}"])
    chosen = "dense" if sel.rank is None else f"rank {sel.rank}"
    return (
        list_table(
            [
                "rank",
                "hold-out RMS / dense (reduced-rank)",
                "test: reduced-rank (default)",
                "test: principal components",
            ],
            rows,
            "22 26 26 26",
        )
        + f'\nWith the default tolerance ``rank="auto"`` chose {chosen} here; '
        + "; ".join(
            f"at {100 * tol:g} % it would choose "
            + next((f"rank {r}" for r, v in on_block.items() if v <= 1 + tol), "dense")
            for tol in (0.002, 0.005, 0.01, 0.02)
        )
        + " (hold-out column; the test columns are ratios to the quasi-integrator).\n"
    )


def spectrum_sentence() -> str:
    import scipy.linalg

    train, _ = split("single-14")
    ne = lf.eof.history_normal_equations(
        train.phase[:8000], lag=LAG, n_history=3, mask=train.pupil
    )
    lam = scipy.linalg.eigh(ne.gram, eigvals_only=True)
    mean = lam.mean()
    return (
        f"on ``single-14`` (seed {SEED}, 8000 frames, {lam.size} features), "
        f"{int(np.sum(lam > 0.1 * mean))} eigenvalues exceed a tenth of the mean, "
        f"{int(np.sum(lam > 1e-7 * mean))} a ten-millionth, and the largest is "
        f"{lam.max() / mean:.0f} times the mean (``docs/_scripts/measure_eof_selection.py``).\n"
    )


def main() -> None:
    OUT.mkdir(exist_ok=True)
    start = time.perf_counter()
    (OUT / "eof_spectrum.rst").write_text(spectrum_sentence())
    (OUT / "eof_criterion.rst").write_text(criterion_table())
    (OUT / "eof_ranks.rst").write_text(rank_table())
    minutes = (time.perf_counter() - start) / 60
    stamp = datetime.now(UTC).strftime("%Y-%m-%d %H:%M")
    (OUT / "eof_provenance.rst").write_text(
        f"*Measured by* ``docs/_scripts/measure_eof_selection.py`` *on {source_state()}, "
        f"{stamp} UTC, in {minutes:.0f} min; seed {SEED}, {N_TRAIN} training and {N_TEST} "
        "test frames, lag 2, inner 7 m.*\n"
    )


if __name__ == "__main__":
    main()
