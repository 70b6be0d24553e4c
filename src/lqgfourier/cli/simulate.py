"""``lqgfourier simulate``: simulate an atmosphere to a ``.npy`` file."""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from .common import (
    Subcommand,
    UsageError,
    _existing_parent,
    _free_bytes,
    _gigabytes,
    _info,
    _nonnegative_int,
    _positive_float,
    _positive_int,
    _presets,
    _whole_number,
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
    grid.add_argument("--n", type=_whole_number(2), default=48, help="grid side in pixels")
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


def _check_room(args: argparse.Namespace) -> None:
    """Refuse, before simulating, a request the disk (or memory) cannot hold."""
    from lqgfourier import atmosphere, io
    from lqgfourier.atmosphere.frozen_flow import _available_memory, cached_frames

    dtype = np.dtype(args.dtype)
    needed = args.frames * args.n * args.n * dtype.itemsize
    size = f"--frames {args.frames} of {args.n}x{args.n} {dtype.name} ({_gigabytes(needed)})"
    frames = io.sidecar_path(args.out).with_suffix(".npy")
    demands: dict[int, list[Any]] = {}  # device -> [bytes, folder, what]

    def demand(folder: Path, what: str) -> None:
        try:
            device = folder.stat().st_dev
        except OSError:
            return
        entry = demands.setdefault(device, [0, folder, []])
        entry[0] += needed
        entry[2].append(what)

    demand(_existing_parent(frames.parent), "--out")
    in_memory = args.no_cache
    if not args.no_cache:
        folder = atmosphere.cache_dir()
        options = {
            "seed": args.seed,
            "n": args.n,
            "diameter": args.diameter,
            "r0": args.r0,
            "wavelength_nm": args.wavelength_nm,
            "dt": args.dt,
            "L0": args.L0,
            "dtype": dtype,
        }
        if cached_frames(args.profile, **options) < args.frames:
            if _writable(folder):
                demand(_existing_parent(folder), "the screen cache")
            else:
                in_memory = True  # a read-only cache without these screens
    if in_memory:
        available = _available_memory()
        if available is not None and needed > available:
            why = "with --no-cache" if args.no_cache else "with a read-only cache"
            raise UsageError(
                f"{size} need that much memory {why}, {_gigabytes(available)} available; "
                "use a writable cache (it streams the frames to disk), fewer frames or a "
                "smaller --n"
            )
    for bytes_needed, folder, what in demands.values():
        free = _free_bytes(folder)
        if free is not None and free < bytes_needed:
            raise UsageError(
                f"{size} need {_gigabytes(bytes_needed)} on the disk of {folder} (for "
                f"{' and '.join(what)}), {_gigabytes(free)} free; free some space, write "
                "--out elsewhere or use fewer frames"
            )


def _writable(folder: Path) -> bool:
    existing = _existing_parent(folder)
    return os.access(existing, os.W_OK | os.X_OK)


def _run_simulate(args: argparse.Namespace) -> int:
    from lqgfourier import atmosphere, io

    out = args.out
    if out.exists() and out.is_dir():
        raise UsageError(f"--out {out} is a folder; give a file name such as {out}/screens.npy")
    if not args.no_cache:
        cache = atmosphere.cache_dir()
        try:
            inside = io.sidecar_path(out).resolve().is_relative_to(cache.resolve())
        except OSError:
            inside = False
        if inside:
            raise UsageError(
                f"--out {out} is inside the screen cache {cache}, which lqgfourier manages "
                "(and may replace); write it elsewhere"
            )
    parent = _existing_parent(io.sidecar_path(out).parent)
    if not _writable(parent):
        raise UsageError(f"--out {out}: cannot write to folder {parent} (permission denied)")
    _check_room(args)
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
