"""Measure how the EOF's defaults were chosen; write ``docs/_generated/eof_*.rst``.

The EOF guide (``docs/user_guide/eof.rst``) and the theory page include the tables this
script writes, so every number there comes from the code as it stands. The defaults were
chosen on these *validation* seeds, not on the benchmark's (seed 1) or the battle's
(seed 0). Run from the repository root (about half an hour on two shared cores; the
screens are cached after the first run)::

    MPLBACKEND=Agg python docs/_scripts/measure_eof_selection.py
    MPLBACKEND=Agg python docs/_scripts/measure_eof_selection.py --part rule --curves DIR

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
4. The criterion rule (``--part rule``, ``docs/_generated/eof_rule.rst``): for the global
   EOF on seed 2, ``single-14`` at the battle's quick size (the GCV column of measurement 1
   covers the other atmospheres) and ``single-14`` and ``maunakea`` at its paper size
   (60 000 training frames, the next 10 000 for the test), one
   eigendecomposition of the training Gram gives, for every alpha of the grid and both
   target forms, the GCV criterion and the exact test error (the test block's normal
   equations, the inner 7 m targets); at the quick size a second one, of the first 80 %
   of the frames, the hold-out criterion. The table gives the test RMS ratio to the
   quasi-integrator at the alpha each criterion chooses, beside the best alpha of the grid
   in hindsight. With
   ``--curves DIR`` the per-case curves are kept in ``DIR`` (``.npz``) and reused.
"""

from __future__ import annotations

import argparse
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from _provenance import source_state
from _rst import list_table

import lqgfourier as lf
from lqgfourier.eof import (
    RidgeSystems,
    history_normal_equations,
    history_normal_equations_split,
    holdout_curves,
    increment_form,
    partial_spectrum,
    ridge_spectrum,
    ridge_systems,
)

# The rule this page measured (commit 97140a8, replaced by the hold-out at every size):
# GCV for the global EOF from this many training samples per feature.
GCV_SAMPLES_PER_FEATURE = 5.0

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


# -- the criterion rule ------------------------------------------------------------------
RULE_CASES = [("single-14", 2, "quick"), ("single-14", 2, "paper"), ("maunakea", 2, "paper")]


def _targets(systems: RidgeSystems, rows: np.ndarray, energy: float, form: str) -> RidgeSystems:
    """``systems`` restricted to the target rows ``rows`` (their energy given)."""
    return RidgeSystems(
        systems.gram,
        systems.cross[:, rows],
        np.array([energy]),
        systems.n_samples,
        systems.self_index[:, rows],
        form=form,  # type: ignore[arg-type]
    )


def rule_curves(name: str, seed: int, size: str) -> dict[str, np.ndarray]:
    """GCV, hold-out and exact test curves of one case (see the module docstring)."""
    if size == "quick":
        n_train, n_test = N_TRAIN, N_TEST
    else:
        n_train, n_test = (90_000 if name == "single-7" else 60_000), 10_000
    screens = lf.atmosphere.simulate(name, n_frames=n_train + n_test, seed=seed)
    train, test = screens[:n_train], screens[n_train:]
    pupil, alphas = screens.pupil, np.asarray(lf.eof.DEFAULT_ALPHAS)
    rows = np.flatnonzero(test.inner_mask(7.0)[pupil])
    out: dict[str, np.ndarray] = {"alphas": alphas}
    tne = ridge_systems(history_normal_equations(test.phase, lag=LAG, n_history=3, mask=pupil))
    x = np.asarray(test.phase, dtype=np.float64)[:, pupil][:, rows]
    tests = [
        _targets(tne, rows, float(np.sum(x[4:] ** 2)), "absolute"),
        _targets(increment_form(tne), rows, float(np.sum((x[4:] - x[2:-2]) ** 2)), "increment"),
    ]
    out["test_integrator"] = np.array(tests[1].energy[0] / tne.n_samples / rows.size)
    if size == "quick":
        parts = history_normal_equations_split(
            train.phase, lag=LAG, n_history=3, mask=pupil, split=n_train - round(0.2 * n_train)
        )
        full = ridge_systems(parts.full)
    else:
        parts = None
        full = ridge_systems(
            history_normal_equations(train.phase, lag=LAG, n_history=3, mask=pupil)
        )
    spec = ridge_spectrum(full.gram)
    lam, vec = spec.eigenvalues, spec.eigenvectors
    w = 1.0 / (lam[:, None, :] + (alphas * spec.scale[0])[None, :, None])
    out["gcv_df"] = (lam[:, None, :] * w).sum(-1)[0]
    out["gcv_n"] = np.array(full.n_samples)
    out["n_features"] = np.array(lam.shape[1])
    fits = []
    for form, systems in (("absolute", full), ("increment", increment_form(full))):
        c2 = np.sum(np.abs(systems.cross @ vec) ** 2, axis=1)
        fitted = (c2[:, None, :] * (2 * w - lam[:, None, :] * w**2)).sum(-1)
        out[f"gcv_rss_{form}"] = (systems.energy[:, None] - fitted)[0]
        fits.append(_targets(systems, rows, 0.0, form))
    curves = holdout_curves(spec, fits, tests, alphas)
    for form, curve in zip(("absolute", "increment"), curves, strict=True):
        out[f"test_{form}"] = curve[0] / rows.size
    del spec, vec, w, fits
    if parts is not None:
        fit, val = ridge_systems(parts.fit), ridge_systems(parts.validation)
        spec = ridge_spectrum(fit.gram)
        pairs = holdout_curves(
            spec, [fit, increment_form(fit)], [val, increment_form(val)], alphas
        )
        for form, curve in zip(("absolute", "increment"), pairs, strict=True):
            out[f"holdout_{form}"] = curve[0] / fit.cross.shape[1]
    return out


def _choice(curves: dict[str, np.ndarray]) -> tuple[str, int]:
    form = min(curves, key=lambda f: float(np.nanmin(curves[f])))
    return form, int(np.nanargmin(curves[form]))


def rule_table(folder: Path | None) -> str:
    rows = []
    for name, seed, size in RULE_CASES:
        path = None if folder is None else folder / f"{name}_{seed}_{size}.npz"
        if path is not None and path.exists():
            d = dict(np.load(path))
        else:
            d = rule_curves(name, seed, size)
            if path is not None:
                folder.mkdir(parents=True, exist_ok=True)  # type: ignore[union-attr]
                np.savez(path, **d)
        alphas, n, df = d["alphas"], float(d["gcv_n"]), d["gcv_df"]
        per_feature = n / float(d["n_features"])

        def test(choice: tuple[str, int], d: dict = d) -> float:
            return float(np.sqrt(d[f"test_{choice[0]}"][choice[1]] / d["test_integrator"]))

        def label(choice: tuple[str, int], alphas: np.ndarray = alphas) -> str:
            return f"{test(choice):.3g} ({alphas[choice[1]]:.2g}, {choice[0][:3]})"

        best = _choice({f: d[f"test_{f}"] for f in ("absolute", "increment")})
        gcv = _choice(
            {
                f: np.where(
                    df < n, np.maximum(d[f"gcv_rss_{f}"], 0) / n / (1 - df / n) ** 2, np.inf
                )
                for f in ("absolute", "increment")
            }
        )
        holdout = (
            _choice({f: d[f"holdout_{f}"] for f in ("absolute", "increment")})
            if "holdout_absolute" in d
            else None
        )
        auto = gcv if per_feature >= GCV_SAMPLES_PER_FEATURE else holdout
        rows.append(
            [
                f"{name}, seed {seed}, {int(n + LAG + 2)} frames",
                f"{per_feature:.1f}",
                label(best),
                "" if holdout is None else label(holdout),
                label(gcv),
                "" if auto is None else f"{test(auto) / test(best):.3f}",
            ]
        )
    return list_table(
        [
            "case (training frames)",
            "samples per feature",
            "best alpha in hindsight: test ratio (alpha, form)",
            "hold-out's choice",
            "GCV's choice",
            "the 97140a8 rule's test RMS / hindsight best",
        ],
        rows,
        "22 10 20 16 16 16",
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", choices=("all", "rule"), default="all")
    parser.add_argument("--curves", type=Path, help="keep and reuse per-case curves here")
    args = parser.parse_args()
    OUT.mkdir(exist_ok=True)
    start = time.perf_counter()
    stamp = datetime.now(UTC).strftime("%Y-%m-%d %H:%M")
    (OUT / "eof_rule.rst").write_text(
        rule_table(args.curves)
        + f"\n*Measured by* ``docs/_scripts/measure_eof_selection.py --part rule`` *on "
        f"{source_state()}, {stamp} UTC; test ratios are the RMS over the inner 7 m of "
        "every test frame over the quasi-integrator's, lag 2.*\n"
    )
    if args.part == "rule":
        return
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
