"""``lqgfourier telemetry``: the comparison on the Keck tip/tilt telemetry."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from .common import (
    Subcommand,
    UsageError,
    _check_outputs,
    _info,
    _nonnegative_int,
    _positive_float,
    _positive_int,
)
from .replay import _split_value

__all__ = ["COMMAND"]


SHIPPED_KECK = "keck"


def _configure_telemetry(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "data",
        help="'keck' for the Keck tip/tilt night n0088 shipped with the package (or "
        "$LQGFOURIER_KECK_DIR), a Keck folder (Centroid/Commands/OpenLoop_NIGHT.npy; "
        "./keck for a folder of that name), or a modal file (.npy, .npz, FITS, HDF5, IDL "
        ".sav) of shape (n_frames, n_modes)",
    )
    parser.add_argument("--night", default="n0088", help="Keck night tag in the file names")
    parser.add_argument(
        "--dt", type=_positive_float, help="frame time in seconds (files other than Keck's)"
    )
    parser.add_argument("--key", help="dataset name inside FITS/HDF5/.sav/.npz files")
    parser.add_argument(
        "--commands",
        type=Path,
        help="commands file: DATA is then the residual and the pseudo-open loop is "
        "residual + sign * gain * commands[t - command-lag]",
    )
    parser.add_argument("--sign", type=int, choices=(-1, 1), default=1, help="command sign")
    parser.add_argument("--gain", type=_positive_float, default=1.0, help="command gain")
    parser.add_argument(
        "--command-lag", type=_nonnegative_int, default=1, help="frames of command delay"
    )
    parser.add_argument("--unit", default="arcsec", help="unit of the values")
    parser.add_argument(
        "--transpose",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="the file stores (n_modes, n_frames) (--transpose) or really has fewer frames "
        "than modes (--no-transpose); needed only when it has fewer rows than columns",
    )
    parser.add_argument(
        "--train-fraction",
        type=_split_value,
        default=0.5,
        help="fraction of the frames (the first ones) used for training",
    )
    parser.add_argument("--lag", type=_positive_int, default=2, help="frames of lag")
    parser.add_argument(
        "--out", "-o", type=Path, default=Path("telemetry-report"), help="report folder"
    )
    parser.add_argument("--quiet", "-q", action="store_true", help="no progress output")


def _run_telemetry(args: argparse.Namespace) -> int:
    from lqgfourier import telemetry

    from ..experiments.telemetry_battle import run_telemetry_battle
    from ..reporting.battle_report import write_telemetry_report

    # "keck" names the shipped data; a path spelled "./keck" is a folder of that name.
    builtin = args.data == SHIPPED_KECK
    args.data = telemetry.keck_directory() if builtin else Path(args.data)
    if args.out.exists() and not args.out.is_dir():
        raise UsageError(f"--out {args.out} is a file; give a folder for the report")
    report_files = [args.out / name for name in ("report.md", "report.html", "parameters.json")]
    _check_outputs(
        {"DATA": None if builtin else args.data, "--commands": args.commands},
        {"--out": report_files},
    )
    on_sky = None
    if args.data.is_dir():
        data = telemetry.load_keck(args.data, night=args.night)
        residual = telemetry.load_keck(args.data, night=args.night, signal="residual")
        # OpenLoop[i] = Centroid[i + 1] + Commands[i]: the residual of frame i is Centroid[i + 1].
        on_sky = residual.with_array(np.asarray(residual.values)[1:])
        name = f"Keck {args.night}"
    else:
        if args.dt is None:
            raise UsageError("--dt is required for telemetry files (the frame time, seconds)")
        data = telemetry.load_modes(
            args.data, dt=args.dt, key=args.key, unit=args.unit, transpose=args.transpose
        )
        name = args.data.stem
        if args.commands is not None:
            commands = telemetry.load_modes(
                args.commands, dt=args.dt, key=args.key, transpose=args.transpose
            )
            on_sky = data[args.command_lag :]
            data = telemetry.pseudo_open_loop(
                data, commands, sign=args.sign, gain=args.gain, command_lag=args.command_lag
            )
    outcome = run_telemetry_battle(
        data,
        on_sky=on_sky,
        name=name,
        train_fraction=args.train_fraction,
        lag=args.lag,
        progress=not args.quiet,
        log=(lambda message: None) if args.quiet else None,
    )
    print(outcome.result.table())
    paths = write_telemetry_report(outcome, args.out, command=["lqgfourier", *sys.argv[1:]])
    _info(args, f"wrote {paths.markdown} and {paths.html}")
    return 0


COMMAND = Subcommand(
    name="telemetry",
    help="fit PFC and EOF on modal telemetry and replay them on the rest",
    description=(
        "Fit the quasi-integrator, a leaky integrator, PFC and EOF on the first part of "
        "pseudo-open-loop modal telemetry (e.g. Keck tip/tilt), replay them at lag 2 on "
        "the rest, compare with the on-sky residual when it is known, and write "
        "OUT/report.md and OUT/report.html."
    ),
    examples=(
        "  lqgfourier telemetry keck --out keck-report\n"
        "  lqgfourier telemetry path/to/keck_tt --night n0088\n"
        "  lqgfourier telemetry residual.npy --commands commands.npy --dt 1e-3 "
        "--sign -1 --gain 0.6"
    ),
    configure=_configure_telemetry,
    run=_run_telemetry,
)
