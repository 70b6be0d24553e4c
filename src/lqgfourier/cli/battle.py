"""``lqgfourier battle``: the study's comparison and its report."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .common import Subcommand, _info, _nonnegative_int, _positive_int

__all__ = ["COMMAND"]


def _configure_battle(parser: argparse.ArgumentParser) -> None:
    from ..experiments.battle import ATMOSPHERES, PRESETS

    size = parser.add_mutually_exclusive_group()
    size.add_argument(
        "--quick",
        action="store_const",
        const="quick",
        dest="preset",
        help="small training sets, minutes on 2 cores (the default)",
    )
    size.add_argument(
        "--preset",
        choices=(*PRESETS, "realistic"),
        dest="preset",
        help="training/test sizes: 'paper' uses the study's (60 000 / 90 000 EOF, "
        "10 000 PFC, 10 000 test frames); 'realistic' runs the realistic battle instead "
        "(boiling, WFS noise and a wind change on single-14 and maunakea, static and "
        "adaptive predictors with the supervisor; minutes on 2 cores)",
    )
    parser.set_defaults(preset="quick")
    parser.add_argument(
        "--out", "-o", type=Path, default=Path("battle-report"), help="report folder"
    )
    parser.add_argument(
        "--atmospheres",
        nargs="+",
        choices=ATMOSPHERES,
        default=None,
        help="atmospheres to run (default: all three; single-14 and maunakea for "
        "--preset realistic)",
    )
    parser.add_argument("--seed", type=_nonnegative_int, default=0, help="simulation seed")
    parser.add_argument("--lag", type=_positive_int, default=2, help="frames of lag")
    parser.add_argument("--quiet", "-q", action="store_true", help="no progress output")


def _run_realistic(args: argparse.Namespace) -> int:
    from ..experiments import realistic
    from ..reporting.realistic_report import write_realistic_report

    # Read at call time, so that a test can make the preset tiny.
    result = realistic.run_realistic(
        sizes=realistic.REALISTIC,
        atmospheres=args.atmospheres,
        lag=args.lag,
        seed=args.seed,
        progress=not args.quiet,
        log=(lambda message: None) if args.quiet else None,
    )
    print(result.table())
    print(
        f"\n({result.sizes.note}; {result.seconds / 60:.1f} min, "
        f"{result.cpu_seconds / 60:.1f} min CPU)"
    )
    paths = write_realistic_report(result, args.out, command=["lqgfourier", *sys.argv[1:]])
    _info(args, f"wrote {paths.markdown} and {paths.html}")
    return 0


def _run_battle(args: argparse.Namespace) -> int:
    from ..experiments.battle import ATMOSPHERES, run_battle
    from ..reporting.battle_report import write_battle_report

    if args.preset == "realistic":
        return _run_realistic(args)
    result = run_battle(
        preset=args.preset,
        atmospheres=ATMOSPHERES if args.atmospheres is None else args.atmospheres,
        lag=args.lag,
        seed=args.seed,
        progress=not args.quiet,
        log=(lambda message: None) if args.quiet else None,
    )
    print(result.table())
    print(f"\n({result.sizes.note}; {result.seconds / 60:.1f} min)")
    paths = write_battle_report(result, args.out, command=["lqgfourier", *sys.argv[1:]])
    _info(args, f"wrote {paths.markdown} and {paths.html}")
    return 0


COMMAND = Subcommand(
    name="battle",
    help="reproduce the study's comparison of PFC and EOF against the integrator",
    description=(
        "Simulate (or load from the cache) the study's three atmospheres (single-7, "
        "single-14, maunakea), fit the quasi-integrator, a leaky integrator, PFC, the "
        "global EOF and the local EOF, replay them at lag 2 over the inner 7 m, print "
        "the study's table with ours beside it, and write OUT/report.md and "
        "OUT/report.html (figures, movie, parameters). --preset realistic runs the "
        "realistic battle instead: the atmospheres boiling, with WFS noise and a wind "
        "change mid-run, static and adaptive PFC and local EOF and the supervisor over "
        "the same frames; its report shows the running ratio to the integrator versus "
        "time, the per-mode bound beside each predictor and the supervisor's switches."
    ),
    examples=(
        "  lqgfourier battle --quick --out battle-report\n"
        "  lqgfourier battle --preset paper --out paper-report\n"
        "  lqgfourier battle --quick --atmospheres single-14 --out one\n"
        "  lqgfourier battle --preset realistic --out realistic-report"
    ),
    configure=_configure_battle,
    run=_run_battle,
)
