"""``lqgfourier simulate``: simulate an atmosphere to a ``.npy`` file."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from .common import (
    Subcommand,
    UsageError,
    _info,
    _nonnegative_int,
    _positive_float,
    _positive_int,
    _presets,
)

__all__ = ["COMMAND"]


def _configure_simulate(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("profile", choices=_presets(), help="atmosphere preset")
    parser.add_argument(
        "--frames", type=_positive_int, default=10_000, help="number of frames to simulate"
    )
    parser.add_argument(
        "--seed",
        type=_nonnegative_int,
        default=0,
        help="random seed (layer screens and, for maunakea, wind directions)",
    )
    parser.add_argument(
        "--out",
        "-o",
        type=Path,
        required=True,
        help="output NAME.npy (frames, memory-mappable); NAME.json gets dt, diameter, "
        "pupil and the parameters",
    )
    grid = parser.add_argument_group("simulation options (defaults: the reference study)")
    grid.add_argument("--n", type=_positive_int, default=48, help="grid side in pixels")
    grid.add_argument(
        "--diameter", type=_positive_float, default=8.0, help="grid and pupil side, metres"
    )
    grid.add_argument(
        "--r0", type=_positive_float, default=0.15, help="Fried parameter at --wavelength-nm, m"
    )
    grid.add_argument(
        "--wavelength-nm", type=_positive_float, default=500.0, help="wavelength of r0, nm"
    )
    grid.add_argument("--dt", type=_positive_float, default=5e-4, help="frame time, seconds")
    grid.add_argument("--L0", type=_positive_float, default=25.0, help="outer scale, metres")
    grid.add_argument(
        "--dtype", choices=("float32", "float64"), default="float32", help="output precision"
    )
    grid.add_argument(
        "--no-cache",
        action="store_true",
        help="do not read or write the screen cache ($LQGFOURIER_CACHE or ~/.cache/lqgfourier)",
    )
    grid.add_argument("--quiet", "-q", action="store_true", help="no progress bar or messages")


def _run_simulate(args: argparse.Namespace) -> int:
    from lqgfourier import atmosphere, io

    out = args.out
    if out.exists() and out.is_dir():
        raise UsageError(f"--out {out} is a folder; give a file name such as {out}/screens.npy")
    start = time.perf_counter()
    screens = atmosphere.simulate(
        args.profile,
        n_frames=args.frames,
        seed=args.seed,
        n=args.n,
        diameter=args.diameter,
        r0=args.r0,
        wavelength_nm=args.wavelength_nm,
        dt=args.dt,
        L0=args.L0,
        dtype=np.dtype(args.dtype),
        cache=not args.no_cache,
        progress=not args.quiet,
    )
    provenance = {
        "command": "simulate",
        "profile": args.profile,
        "n_frames": args.frames,
        "seed": args.seed,
        "n": args.n,
        "diameter": args.diameter,
        "r0": args.r0,
        "wavelength_nm": args.wavelength_nm,
        "dt": args.dt,
        "L0": args.L0,
        "dtype": args.dtype,
    }
    path = io.save_dataset(screens, out, provenance=provenance)
    _info(
        args,
        f"wrote {path} and {io.sidecar_path(path).name}: {screens.n_frames} frames of "
        f"{screens.n}x{screens.n} px, dt {screens.dt * 1e3:g} ms "
        f"({time.perf_counter() - start:.1f} s)",
    )
    return 0


COMMAND = Subcommand(
    name="simulate",
    help="simulate frozen-flow phase screens (nm of OPD) and save them",
    description=(
        "Simulate an atmosphere with hcipy (the wind sign of docs/conventions.rst, nm of "
        "optical path) and save it as NAME.npy plus a NAME.json sidecar, the input of "
        "'replay'. "
        "Presets: single-7 (vx, vy = 2.13, 6.67 m/s), single-14 (2, 13.5 m/s), "
        "maunakea (7 layers, Neyman 2004, seeded directions). Results are cached."
    ),
    examples=(
        "  lqgfourier simulate single-14 --frames 4000 --seed 1 --out runs/single-14.npy\n"
        "  lqgfourier simulate maunakea --frames 20000 --seed 3 --n 32 -o runs/mk.npy"
    ),
    configure=_configure_simulate,
    run=_run_simulate,
)
