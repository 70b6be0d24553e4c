"""``lqgfourier sweep``: run a sweep from a TOML configuration."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, cast

from ..io.atomic import _atomic_handle
from .common import Subcommand, UsageError, _check_outputs, _info, _positive_int

__all__ = ["COMMAND"]


def _configure_sweep(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "config", type=Path, help="sweep config (TOML), see lqgfourier.experiments.sweep_config"
    )
    parser.add_argument(
        "--out",
        "-o",
        type=Path,
        default=None,
        help="output folder for sweep.csv and sweep_*.png (default: [output] dir, else "
        "runs/CONFIG-NAME)",
    )
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help="run on an existing Dask cluster (its workers need lqgfourier installed)",
    )
    where.add_argument(
        "--dask-local",
        type=_positive_int,
        default=None,
        metavar="N",
        help="run on a Dask LocalCluster of N single-threaded worker processes",
    )
    parser.add_argument(
        "--workers",
        type=_positive_int,
        default=None,
        help="processes of the local pool (default: the number of CPUs)",
    )
    parser.add_argument(
        "--retry-errors",
        action="store_true",
        help="run again the runs recorded with status error (default: skip every recorded run)",
    )
    parser.add_argument("--quiet", "-q", action="store_true", help="no progress bar or messages")


def _run_sweep(args: argparse.Namespace) -> int:
    """``lqgfourier sweep``: the CSV, a Markdown table on stdout, one plot per x."""
    from ..experiments.sweep import read_sweep_csv, run_sweep
    from ..experiments.sweep_config import load_sweep_config
    from ..plotting.sweeps import save_sweep_plot

    config = load_sweep_config(args.config)
    if args.workers is not None and (args.scheduler or args.dask_local):
        raise ValueError(
            "--workers sizes the local process pool; with --scheduler or --dask-local the "
            "Dask workers run the sweep (--dask-local N sets their number)"
        )
    out = args.out if args.out is not None else Path(config.output.get("dir", "runs"))
    if args.out is None and "dir" not in config.output:
        out = out / Path(args.config).stem
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file; give a folder for sweep.csv and the plots")
    csv_path = out / "sweep.csv"
    pngs = [out / f"sweep_{x}.png" for x in config.plot_x]
    _check_outputs({"CONFIG": Path(args.config)}, {"--out": [csv_path, *pngs]})
    out.mkdir(parents=True, exist_ok=True)
    _info(args, f"{len(config.specs)} runs from {args.config}; rows go to {csv_path}")
    try:
        result = run_sweep(
            config,
            out_csv=csv_path,
            scheduler=args.scheduler,
            dask_local=args.dask_local,
            n_workers=args.workers,
            progress=not args.quiet,
            retry_errors=args.retry_errors,
        )
    except KeyboardInterrupt:
        keys = {spec.key for spec in config.specs}
        kept = sum(row["run_key"] in keys for row in read_sweep_csv(csv_path))
        _info(
            args,
            f"kept {kept} of {len(keys)} finished runs in {csv_path}; run the same command "
            "again to resume",
        )
        raise
    except ImportError as error:
        raise ValueError(str(error)) from None
    metric = config.output.get("metric", "wfe_mean_nm")
    print(result.table(metric=metric))
    for x, png in zip(config.plot_x, pngs, strict=True):
        # Through an atomic handle: an old plot is replaced whole or not at all.
        with _atomic_handle(png, "wb") as handle:
            save_sweep_plot(
                result,
                x,
                cast(Any, handle),  # matplotlib writes PNG to a binary file object too
                metric=metric,
                logx=config.output.get("logx", False),
                logy=config.output.get("logy", False),
                title=f"{Path(args.config).stem}: {metric} versus {x}",
            )
        _info(args, f"wrote {png}")
    keys = {spec.key for spec in config.specs}
    others = sum(row["run_key"] not in keys for row in read_sweep_csv(csv_path))
    _info(
        args,
        f"wrote {csv_path}: {len(result.rows)} of {result.n_runs} runs "
        f"({result.n_skipped} skipped as already there, {result.n_failed} with errors"
        + (f", {result.n_lost} lost to dead workers: run again" if result.n_lost else "")
        + (f"; {others} rows of other runs kept in the file" if others > 0 else "")
        + ")",
    )
    if result.rows and result.n_failed == len(result.rows):
        first = next(row["error"] for row in result.rows if row.get("error"))
        raise UsageError(
            f"every run of the sweep failed ({result.n_failed} of {result.n_runs}); the "
            f"first error: {first}"
        )
    return 0


COMMAND = Subcommand(
    name="sweep",
    help="run a parameter sweep from a TOML config; tidy CSV and plots",
    description=(
        "Run every combination of the [sweep] lists of CONFIG (wind, profile, r0, lag, "
        "training length, noise, predictor hyperparameters; format in the docs of "
        "lqgfourier.experiments.sweep_config), each run a task on a local process pool or "
        "on Dask. Rows are appended to OUT/sweep.csv as runs finish; a rerun skips the runs "
        "already there, so an interrupted sweep resumes. Failed runs are recorded with their "
        "error. Plots of the residual versus each swept key go to OUT/sweep_KEY.png."
    ),
    examples=(
        "  lqgfourier sweep examples/sweeps/noise.toml --out runs/noise\n"
        "  lqgfourier sweep examples/sweeps/noise.toml --dask-local 2\n"
        "  lqgfourier sweep big.toml --scheduler tcp://10.0.0.5:8786 --out runs/big"
    ),
    configure=_configure_sweep,
    run=_run_sweep,
)
