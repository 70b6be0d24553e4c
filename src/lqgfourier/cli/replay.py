"""``lqgfourier replay``: fit predictors and replay them on a test set."""

from __future__ import annotations

import argparse
import ast
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..core.data import Screens
from ..evaluation.open_loop import replay
from ..predictors.registry import REGISTRY
from .common import (
    Subcommand,
    UsageError,
    _check_output_file,
    _check_outputs,
    _data_files,
    _info,
    _positive_float,
    _positive_int,
    _same_file,
)

__all__ = ["COMMAND"]


def _split_value(text: str) -> float | int:
    """A whole number of frames ("2000") or a fraction in (0, 1) ("0.5"); "1.0" is refused
    (a fraction, not one frame)."""
    try:
        return _positive_int(text)
    except argparse.ArgumentTypeError:
        pass
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a fraction in (0, 1) or a number of frames, got {text!r}"
        ) from None
    if 0 < value < 1:
        return value
    raise argparse.ArgumentTypeError(
        f"expected a fraction in (0, 1) or a whole number of frames such as 2000, got {text}"
    )


def _configure_replay(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "test",
        type=Path,
        help="test data: a NAME.npy written by 'simulate' (or save_dataset), or a modal "
        "time series (.npy/.npz/.fits/.h5/.sav, needs --dt)",
    )
    parser.add_argument(
        "--train",
        type=Path,
        default=None,
        help="training data (default: the first part of TEST, see --split)",
    )
    parser.add_argument(
        "--split",
        type=_split_value,
        default=None,
        help="without --train: training share of TEST, a fraction or a number of frames "
        "(default 0.5)",
    )
    parser.add_argument(
        "--lag", type=_positive_int, default=2, help="frames between measurement and correction"
    )
    parser.add_argument(
        "--predictors",
        default="integrator",
        help="comma-separated predictor names; available here: " + ", ".join(REGISTRY),
    )
    parser.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME.OPTION=VALUE",
        help="a predictor hyperparameter, e.g. eof.alpha=1.0 (repeatable)",
    )
    parser.add_argument(
        "--baseline",
        default="auto",
        help="predictor the ratio column refers to ('auto': integrator if present)",
    )
    scoring = parser.add_argument_group("scoring")
    scoring.add_argument(
        "--eval-diameter",
        type=_positive_float,
        default=None,
        help="screens: score the inner circle of this diameter in metres (default 7.0, "
        "the study's inner 7 m)",
    )
    scoring.add_argument(
        "--remove-tiptilt", action="store_true", help="screens: remove tip/tilt before scoring"
    )
    scoring.add_argument(
        "--wavelength-nm",
        type=_positive_float,
        default=500.0,
        help="wavelength of the Strehl column, nm",
    )
    bare = parser.add_argument_group("modal time series (files without a sidecar)")
    bare.add_argument("--dt", type=_positive_float, default=None, help="frame time, seconds")
    bare.add_argument("--key", default=None, help="array inside the file (npz/FITS/HDF5/sav)")
    bare.add_argument("--unit", default=None, help="unit of the values (default nm)")
    bare.add_argument(
        "--transpose",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="the file stores (n_modes, n_frames) (--transpose) or really has fewer frames "
        "than modes (--no-transpose); needed only when it has fewer rows than columns",
    )
    outputs = parser.add_argument_group("outputs (the Markdown table always goes to stdout)")
    outputs.add_argument("--csv", type=Path, default=None, help="write the summary as CSV")
    outputs.add_argument(
        "--json", type=Path, default=None, help="write summary and per-frame RMS as JSON"
    )
    outputs.add_argument("--quiet", "-q", action="store_true", help="no progress messages")


def _load_data(path: Path, args: argparse.Namespace) -> Any:
    from lqgfourier import io, telemetry

    has_sidecar = path.suffix in ("", ".npy", ".json") and io.sidecar_path(path).is_file()
    if has_sidecar:
        # The sidecar says dt, unit and layout: a flag saying otherwise would be ignored.
        ignored = [
            flag
            for flag, value in (
                ("--dt", args.dt),
                ("--key", args.key),
                ("--unit", args.unit),
                ("--transpose" if args.transpose else "--no-transpose", args.transpose),
            )
            if value is not None
        ]
        if ignored:
            several = len(ignored) > 1
            raise UsageError(
                f"{' and '.join(ignored)} {'apply' if several else 'applies'} only to files "
                f"without a sidecar; {path} is a data set, its sidecar "
                f"{io.sidecar_path(path).name} records dt, unit and layout: drop "
                f"{'them' if several else 'it'}"
            )
        return io.load_dataset(path)
    if not path.exists():
        raise FileNotFoundError(f"no such file: {path}")
    if args.dt is None:
        raise UsageError(
            f"{path} has no lqgfourier sidecar ({io.sidecar_path(path).name}); to read it as "
            "a modal time series (n_frames, n_modes) pass --dt SECONDS"
        )
    return telemetry.load_modes(
        path, dt=args.dt, key=args.key, unit=args.unit or "nm", transpose=args.transpose
    )


def _parse_params(items: Sequence[str], names: Sequence[str]) -> dict[str, dict[str, Any]]:
    params: dict[str, dict[str, Any]] = {name: {} for name in names}
    for item in items:
        target, sep, raw = item.partition("=")
        predictor, dot, option = target.partition(".")
        if not sep or not dot or not predictor or not option.isidentifier():
            raise UsageError(
                f"--param {item!r} must look like NAME.OPTION=VALUE, e.g. eof.alpha=1.0"
            )
        if predictor not in params:
            raise UsageError(
                f"--param {item!r} names predictor {predictor!r}, which is not in --predictors "
                f"({', '.join(names)})"
            )
        try:
            value: Any = ast.literal_eval(raw)
        except (ValueError, SyntaxError):
            value = raw  # a bare word such as "hann" stays a string
        params[predictor][option] = value
    return params


def _build_predictors(args: argparse.Namespace) -> dict[str, Any]:
    registry = REGISTRY
    names = [name.strip() for name in args.predictors.split(",") if name.strip()]
    if not names:
        raise UsageError("--predictors is empty; name at least one, e.g. integrator")
    unknown = [name for name in names if name not in registry]
    if unknown:
        raise UsageError(
            f"unknown predictor {unknown[0]!r}; available in this installation: "
            f"{', '.join(registry)}"
        )
    if len(set(names)) != len(names):
        raise UsageError(f"--predictors names a predictor twice: {args.predictors}")
    if args.baseline not in ("auto", *names):
        raise UsageError(
            f"--baseline {args.baseline!r} is not among --predictors ({', '.join(names)})"
        )
    params = _parse_params(args.param, names)
    built = {}
    for name in names:
        try:
            built[name] = registry[name](lag=args.lag, **params[name])
        except TypeError as error:
            raise UsageError(
                f"cannot build predictor {name!r} with {params[name]}: {error}"
            ) from None
    return built


def _check_paths(args: argparse.Namespace) -> None:
    """Before any work: outputs that can be written and replace no input."""
    for label, path in (("--csv", args.csv), ("--json", args.json)):
        _check_output_file(label, path)
    _check_outputs(
        {"TEST": args.test, "--train": args.train},
        {"--csv": args.csv, "--json": args.json},
    )
    if args.train is not None and any(
        _same_file(a, b) for a in _data_files(args.train) for b in _data_files(args.test)
    ):
        raise UsageError(
            f"--train {args.train} is the test data {args.test}: the predictors would be "
            "scored on the frames they were fitted on; omit --train to split TEST (--split)"
        )


def _run_replay(args: argparse.Namespace) -> int:
    _check_paths(args)
    predictors = _build_predictors(args)
    test = _load_data(args.test, args)
    if args.train is None:
        split = 0.5 if args.split is None else args.split
        try:
            train, test = test.split(split)
        except ValueError as error:
            raise UsageError(f"--split {split}: {error}") from None
    elif args.split is not None:
        raise UsageError("--split applies only without --train (it splits TEST); drop one")
    else:
        train = _load_data(args.train, args)
        if type(train) is not type(test):
            raise UsageError(
                f"--train holds {type(train).__name__} but the test file holds "
                f"{type(test).__name__}; pass data of the same kind"
            )
    if args.lag >= test.n_frames:
        raise UsageError(
            f"--lag {args.lag} leaves no test frame to score ({test.n_frames} test frames): "
            "pass a longer test set (--split, --train) or a smaller --lag"
        )
    eval_mask = None
    if isinstance(test, Screens):
        if args.eval_diameter is not None and args.eval_diameter > test.diameter:
            raise UsageError(
                f"--eval-diameter {args.eval_diameter:g} m is larger than the grid "
                f"({test.diameter:g} m); the whole pupil is scored with --eval-diameter "
                f"{test.diameter:g}"
            )
        eval_mask = test.inner_mask(7.0 if args.eval_diameter is None else args.eval_diameter)
        if not eval_mask.any():
            raise UsageError(f"--eval-diameter {args.eval_diameter} m selects no pupil pixel")
    elif args.eval_diameter is not None or args.remove_tiptilt:
        raise UsageError(
            "--eval-diameter and --remove-tiptilt apply to screens only; the test data are "
            "modal time series, scored over all modes"
        )
    params = _parse_params(args.param, list(predictors))
    for name, predictor in predictors.items():
        start = time.perf_counter()
        _info(args, f"fitting {name} on {train.n_frames} frames ...")
        try:
            predictor.fit(train)
        except TypeError as error:
            if not params[name]:
                raise  # not the user's options: a bug
            raise UsageError(
                f"cannot fit {name!r} with --param {params[name]}: {error}; check the "
                "values' types"
            ) from None
        _info(args, f"  done in {time.perf_counter() - start:.1f} s")
    _info(args, f"replaying on {test.n_frames} frames at lag {args.lag} ...")
    result = replay(
        predictors,
        test,
        eval_mask=eval_mask,
        remove_tiptilt=args.remove_tiptilt,
        baseline=args.baseline,
        wavelength_nm=args.wavelength_nm,
    )
    print(result.table())
    if args.csv is not None:
        result.to_csv(args.csv)
        _info(args, f"wrote {args.csv}")
    if args.json is not None:
        result.to_json(args.json)
        _info(args, f"wrote {args.json}")
    unscored = [row for row in result.summary() if row.n_scored == 0]
    if unscored:
        # The table says why; the exit code tells scripts that a row has no score.
        names = ", ".join(repr(row.name) for row in unscored)
        raise UsageError(
            f"no score for {names}: {unscored[0].note}; pass a longer test set (--split, "
            "--train) or shorten the predictor's warm-up (--lag, --param)"
        )
    return 0


COMMAND = Subcommand(
    name="replay",
    help="fit predictors and replay them causally on a test set; print the table",
    description=(
        "Fit the named predictors on training data, replay them causally on the test "
        "data at the given lag, and print a Markdown table of the residual (mean and "
        "std over frames of the per-frame RMS), the Marechal Strehl and the ratio to "
        "the baseline. Screens are scored inside the inner --eval-diameter metres, "
        "piston removed; modal data over all modes."
    ),
    examples=(
        "  lqgfourier replay runs/single-14.npy\n"
        "  lqgfourier replay runs/test.npy --train runs/train.npy --predictors "
        "integrator,leaky --lag 2 --csv out.csv\n"
        "  lqgfourier replay tt.npy --dt 1e-3 --unit arcsec --split 20000 --json out.json"
    ),
    configure=_configure_replay,
    run=_run_replay,
)
