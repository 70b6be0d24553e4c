"""Run a sweep: processes, Dask or serial, resumable from its CSV."""

from __future__ import annotations

import csv
import io as _io
import json
import math
import os
import re
from collections.abc import Generator, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..core.interrupts import check_stop
from ..io.atomic import _with_path, atomic_write_text
from .executors import dask_rows, process_pool_rows
from .run import run_one
from .spec import _META, RunSpec, row_columns
from .sweep_config import SweepConfig, load_sweep_config

__all__ = ["EXECUTORS", "SweepResult", "read_sweep_csv", "run_sweep"]


EXECUTORS = ("process", "dask", "serial")


"""Where the runs execute: a local process pool, Dask distributed, or this process."""


# A run key (spec.run_key): 16 hexadecimal digits.
_RUN_KEY = re.compile(r"[0-9a-f]{16}")


# Columns read back as text even when they look like numbers.
_TEXT_COLUMNS = {"run_key", "status", "error", "atmosphere", "predictors", "loop"}


def _format(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)  # shortest text that reads back to the same float
    if isinstance(value, list | tuple | dict):
        return json.dumps(value)
    return str(value)


def _parse(column: str, text: str | None) -> Any:
    if text is None or text == "":
        return None
    if column in _TEXT_COLUMNS:
        return text
    if text in ("True", "False"):
        return text == "True"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def read_sweep_csv(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Rows of a sweep CSV, numbers parsed back (empty cells are None).

    A truncated last line (a crash while writing, no line end) is left out; a missing or
    empty file has no rows.

    Parameters
    ----------
    path : str or path-like
        The CSV written by :func:`run_sweep`.

    Returns
    -------
    list of dict
        One dict per row, column name to value.

    Raises
    ------
    ValueError
        Naming the file, for a file that is not a sweep CSV (not UTF-8 text, without
        the columns every sweep row has: ``run_key``, ``status``, ``error``, ...) or a
        corrupt one (a row of the wrong length, without a 16-digit run key or with an
        unknown status): such a file is never rewritten.
    """
    header, rows = _read_raw(Path(path))
    return [{c: _parse(c, row.get(c)) for c in header} for row in rows]


def _read_raw(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    if path.is_dir():
        raise ValueError(f"{path} is a folder, not a sweep CSV; remove it or choose another --out")
    if not path.is_file() or path.stat().st_size == 0:
        return [], []
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ValueError(
            f"{path} is not a sweep CSV (not UTF-8 text); move it away or choose another "
            "output folder: the sweep will not overwrite it"
        ) from None
    if not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]  # the last line was cut short by a crash
    try:
        lines = list(csv.reader(_io.StringIO(text)))
    except csv.Error as error:
        raise ValueError(f"{path} is not a readable sweep CSV ({error}); move it away") from None
    header = lines[0] if lines else []
    missing = [column for column in _META if column not in header]
    if header and missing:
        raise ValueError(
            f"{path} is not a sweep CSV (it has no {', '.join(missing)} column"
            f"{'s' if len(missing) > 1 else ''}): it was not written by lqgfourier sweep; "
            "move it away or choose another output folder, the sweep will not overwrite it"
        )
    rows = []
    for number, cells in enumerate(lines[1:], start=2):
        if not cells:
            continue
        row = dict(zip(header, cells, strict=False))
        if (
            len(cells) != len(header)
            or not _RUN_KEY.fullmatch(row.get("run_key", ""))
            or row.get("status") not in ("ok", "error")
        ):
            raise ValueError(
                f"{path} line {number} is not a sweep row ({len(cells)} cells for "
                f"{len(header)} columns, run_key {row.get('run_key')!r}, status "
                f"{row.get('status')!r}): the file is corrupt or was edited; fix or move it, "
                "the sweep will not drop its rows"
            )
        rows.append(row)
    return header, rows


class _CsvLog:
    """Appends rows to the sweep CSV, each flushed to disk before the next run ends."""

    def __init__(self, path: Path, columns: Sequence[str]) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        header, rows = _read_raw(path)
        merged = list(header) + [c for c in columns if c not in header]
        clean = path.is_file() and path.read_bytes().endswith(b"\n")
        if merged != header or not clean:
            # A new column (another predictor, a new swept key) or a cut-off last line:
            # rewrite the finished rows under the full header, atomically.
            buffer = _io.StringIO()
            writer = csv.DictWriter(buffer, fieldnames=merged, restval="", lineterminator="\n")
            writer.writeheader()
            writer.writerows(rows)
            atomic_write_text(path, buffer.getvalue())
        self.path = path
        self.columns = merged
        self.rows = rows
        self._handle = path.open("a", newline="", encoding="utf-8")
        self._writer = csv.DictWriter(
            self._handle, fieldnames=merged, restval="", extrasaction="raise", lineterminator="\n"
        )

    def write(self, row: Mapping[str, Any]) -> None:
        try:
            self._writer.writerow({key: _format(value) for key, value in row.items()})
            self._handle.flush()
            os.fsync(self._handle.fileno())
        except OSError as error:
            # A cut-off line at the end is dropped and its run redone on the next resume.
            raise _with_path(error, self.path) from None

    def close(self) -> None:
        self._handle.close()


@dataclass(frozen=True)
class SweepResult:
    """What :func:`run_sweep` did, and the sweep's rows as read back from its CSV.

    Attributes
    ----------
    csv_path : Path
        The tidy CSV, one row per run.
    rows : tuple of dict
        One row per run of the sweep that has a row (the latest, if a retried run has
        several), in the sweep's order, numbers parsed.
    swept : tuple of str
        The swept keys.
    n_runs : int
        Runs in the sweep.
    n_skipped : int
        Runs already in the CSV before this call, not run again.
    n_done : int
        Runs finished by this call (ok or error).
    n_failed : int
        Rows of the sweep with ``status = "error"`` (this call's and earlier ones).
    n_lost : int
        Runs whose worker died (a crash of the process or the Dask worker, not an error
        of the run): no row is written and the next call runs them again.
    plot_x : tuple of str
        x axes of the sweep's plots (:attr:`SweepConfig.plot_x`).
    """

    csv_path: Path
    rows: tuple[dict[str, Any], ...]
    swept: tuple[str, ...] = ()
    n_runs: int = 0
    n_skipped: int = 0
    n_done: int = 0
    n_failed: int = 0
    n_lost: int = 0
    plot_x: tuple[str, ...] = field(default=())

    def column(self, name: str) -> np.ndarray:
        """One column over :attr:`rows` as floats (NaN where empty or not a number).

        Parameters
        ----------
        name : str
            Column name, e.g. ``"noise_nm"`` or ``"pfc.wfe_mean_nm"``.

        Returns
        -------
        ndarray, shape (len(rows),)
        """
        out = []
        for row in self.rows:
            value = row.get(name)
            out.append(float(value) if isinstance(value, int | float) else math.nan)
        return np.asarray(out)

    def table(self, *, metric: str = "wfe_mean_nm", digits: int = 3) -> str:
        """A Markdown table: the swept keys, ``status`` and ``metric`` per predictor.

        Parameters
        ----------
        metric : str, optional
            One of :data:`METRICS`.
        digits : int, optional
            Significant digits of the numbers.

        Returns
        -------
        str
        """
        names = _predictor_names(self.rows)
        header = [*self.swept, *(f"{n} {metric}" for n in names), "status"]
        lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for row in self.rows:
            cells = [_short(row.get(key), digits) for key in self.swept]
            cells += [_short(row.get(f"{n}.{metric}"), digits) for n in names]
            cells.append(row.get("status") or "")
            lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines)


def _short(value: Any, digits: int) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


def _predictor_names(rows: Iterable[Mapping[str, Any]]) -> list[str]:
    names: dict[str, None] = {}
    for row in rows:
        for name in str(row.get("predictors") or "").split(","):
            if name:
                names.setdefault(name)
    return list(names)


def run_sweep(
    config: SweepConfig | Sequence[RunSpec] | str | os.PathLike[str],
    *,
    out_csv: str | os.PathLike[str],
    executor: str | None = None,
    scheduler: str | None = None,
    dask_local: int | None = None,
    n_workers: int | None = None,
    progress: bool = True,
    retry_errors: bool = False,
    cache: bool = True,
) -> SweepResult:
    """Run every run of a sweep, appending one CSV row per finished run.

    Parameters
    ----------
    config : SweepConfig, sequence of RunSpec, or path
        The sweep (a path is read with :func:`load_sweep_config`).
    out_csv : path
        The tidy CSV. Rows are appended as runs finish, each flushed to disk at once;
        runs whose key is already in the file are skipped.
    executor : {"process", "dask", "serial"}, optional
        Default: ``"dask"`` when ``scheduler`` or ``dask_local`` is given, else
        ``"process"`` (a local :class:`concurrent.futures.ProcessPoolExecutor`).
        ``"serial"`` runs in this process (debugging, tests).
    scheduler : str, optional
        Address of a running Dask scheduler, e.g. ``"tcp://10.0.0.5:8786"``; its workers
        need lqgfourier installed and see their own screen cache.
    dask_local : int, optional
        Start a Dask ``LocalCluster`` of this many single-threaded worker processes
        (its scratch files in a temporary folder, removed afterwards).
    n_workers : int, optional
        Processes of the local pool (default: the number of CPUs, at most the number of
        runs to do).
    progress : bool, optional
        A tqdm progress bar over runs.
    retry_errors : bool, optional
        Run again the runs recorded with ``status = "error"`` (default: skip them too).
    cache : bool, optional
        Use the on-disk screen cache (default True). Before the runs, every distinct
        atmosphere is simulated once into it, so that runs sharing one do not all
        simulate it.

    Returns
    -------
    SweepResult

    Raises
    ------
    KeyboardInterrupt
        Re-raised after Ctrl-C, once the pending runs are cancelled; every row finished
        before it is in the CSV.
    ImportError
        For the Dask executor without the ``dask`` extra installed.
    ValueError
        For bad options (an unknown executor, both ``scheduler`` and ``dask_local``).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from lqgfourier.experiments import RunSpec
    >>> from lqgfourier.experiments import run_sweep
    >>> specs = [RunSpec(n=16, n_train=200, n_test=100, noise_nm=s) for s in (0.0, 5.0)]
    >>> out = pathlib.Path(tempfile.mkdtemp()) / "sweep.csv"
    >>> result = run_sweep(specs, out_csv=out, executor="serial", progress=False, cache=False)
    >>> result.n_done, [row["noise_sigma_nm"] for row in result.rows]
    (2, [0.0, 5.0])
    >>> run_sweep(specs, out_csv=out, executor="serial", progress=False).n_skipped
    2
    """
    if isinstance(config, str | os.PathLike):
        config = load_sweep_config(config)
    if isinstance(config, SweepConfig):
        specs = list(config.specs)
        swept, plot_x = config.swept, config.plot_x
    else:
        specs = list({spec.key: spec for spec in config}.values())
        if not all(isinstance(spec, RunSpec) for spec in specs):
            raise ValueError("config must be a SweepConfig, a path or a sequence of RunSpec")
        swept, plot_x = (), ()
    if scheduler is not None and dask_local is not None:
        raise ValueError("give either scheduler (an existing cluster) or dask_local, not both")
    if executor is None:
        executor = "dask" if scheduler is not None or dask_local is not None else "process"
    if executor not in EXECUTORS:
        raise ValueError(f"executor must be one of {', '.join(EXECUTORS)}, got {executor!r}")
    if executor != "dask" and (scheduler is not None or dask_local is not None):
        raise ValueError(f"scheduler and dask_local need executor='dask', got {executor!r}")
    if dask_local is not None and (isinstance(dask_local, bool) or int(dask_local) < 1):
        raise ValueError(f"dask_local must be a number of workers >= 1, got {dask_local!r}")
    if n_workers is not None and (isinstance(n_workers, bool) or int(n_workers) < 1):
        raise ValueError(f"n_workers must be >= 1, got {n_workers!r}")

    out_csv = Path(out_csv)
    columns: dict[str, None] = {}
    for spec in specs:
        columns.update(dict.fromkeys(row_columns(spec)))
    log = _CsvLog(out_csv, list(columns))
    recorded = {row["run_key"]: row["status"] for row in log.rows}
    todo = [
        spec
        for spec in specs
        if spec.key not in recorded or (retry_errors and recorded[spec.key] == "error")
    ]
    n_skipped = len(specs) - len(todo)

    from tqdm.auto import tqdm

    bar = tqdm(total=len(specs), initial=n_skipped, desc="sweep", unit="run", disable=not progress)
    failed = 0
    done = 0
    lost = 0
    stream: Generator[dict[str, Any] | None, None, None] | None = None
    try:
        if todo:
            if executor == "serial":
                stream = (run_one(s, cache=cache) for s in todo)
            elif executor == "process":
                workers = n_workers or os.cpu_count() or 1
                stream = process_pool_rows(todo, min(workers, len(todo)), cache)
            else:
                stream = dask_rows(todo, scheduler, dask_local, cache)
            for row in stream:
                check_stop()
                if row is None:
                    lost += 1
                    continue
                log.write(row)
                done += 1
                failed += row["status"] == "error"
                bar.update(1)
                bar.set_postfix(errors=failed, refresh=False)
    finally:
        # Ctrl-C lands here too: the generators cancel their pending runs as they close.
        if stream is not None:
            stream.close()
        bar.close()
        log.close()

    rows_by_key = {row["run_key"]: row for row in read_sweep_csv(out_csv)}
    rows = tuple(rows_by_key[s.key] for s in specs if s.key in rows_by_key)
    return SweepResult(
        csv_path=out_csv,
        rows=rows,
        swept=swept,
        n_runs=len(specs),
        n_skipped=n_skipped,
        n_done=done,
        n_failed=sum(row["status"] == "error" for row in rows),
        n_lost=lost,
        plot_x=plot_x,
    )
