"""Run every benchmark in this folder and print one Markdown table.

Usage::

    python benchmarks/run.py            # full sizes
    python benchmarks/run.py --quick    # small sizes, for a smoke test
    python benchmarks/run.py --only atmosphere integrator --out benchmarks/results/latest.md

Each ``bench_*.py`` module beside this file defines ``collect(quick: bool)`` returning a
list of :class:`_harness.BenchResult`. The table header records the machine, the
versions, the commit (and whether the tree had local changes) and the load average at the
start and the end of the run (the machine is shared: a load above the core count means
other jobs competed for the cores), so that numbers can be compared across runs. The wall
time of every module is listed under the table.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import subprocess
import sys
import time
import traceback
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _harness import BenchResult  # noqa: E402

PACKAGES = ("lqgfourier", "numpy", "scipy", "control", "filterpy", "cvxpy", "hcipy")


def load_average() -> str:
    """The 1, 5 and 15 minute load averages, as text."""
    try:
        one, five, fifteen = os.getloadavg()
    except OSError:  # not available on this platform
        return "unavailable"
    return f"{one:.2f}, {five:.2f}, {fifteen:.2f} (1, 5, 15 min)"


def git_state() -> str:
    """Commit of the source tree, and the files with uncommitted changes."""

    def git(*args: str) -> str:
        out = subprocess.run(
            ["git", *args], cwd=HERE.parent, capture_output=True, text=True, check=True
        )
        return out.stdout

    try:
        commit = git("rev-parse", "--short", "HEAD").strip()
        # Porcelain lines are "XY PATH": the status takes the first three characters.
        status = git("status", "--porcelain", "--", "src").splitlines()
        changed = [line[3:] for line in status if line.strip()]
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"
    if not changed:
        return f"{commit}, no local changes in src/"
    return f"{commit} with local changes in {', '.join(changed)}"


def header(load_at_start: str | None = None, source: str | None = None) -> str:
    """The report's header: machine, versions, source state, date and load averages.

    ``source`` is :func:`git_state` taken when the benchmarks started (the code they ran);
    by default it is taken now.
    """
    versions = []
    for name in PACKAGES:
        try:
            versions.append(f"{name} {metadata.version(name)}")
        except metadata.PackageNotFoundError:
            versions.append(f"{name} (not installed)")
    load = f"{load_at_start} at the start, " if load_at_start else ""
    return (
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, {platform.platform()}; "
        f"Python {platform.python_version()}\n\nVersions: {', '.join(versions)}\n\n"
        f"Source: {source or git_state()}\n\n"
        f"Date: {datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')}; load average "
        f"{load}{load_average()} at the end\n"
    )


def format_table(results: list[tuple[str, BenchResult]]) -> str:
    lines = [
        "| benchmark | result | target | met | detail |",
        "|---|---|---|---|---|",
    ]
    for module, r in results:
        met = {True: "yes", False: "**no**", None: ""}[r.passed]
        lines.append(
            f"| {module}: {r.name} | {r.value:.4g} {r.unit} | {r.target} | {met} | {r.detail} |"
        )
    return "\n".join(lines)


def _rst_escape(text: str) -> str:
    """Escape the characters reStructuredText would read as markup in a table cell."""
    for char in "\\`*_|":
        text = text.replace(char, "\\" + char)
    return text


def format_rst(results: list[tuple[str, BenchResult]], preamble: str) -> str:
    """The same report as reStructuredText (a ``list-table``), for the Sphinx site."""
    paragraphs = [_rst_escape(p.strip()) for p in preamble.strip().split("\n\n")]
    lines = [*("\n".join([p, ""]) for p in paragraphs)]
    lines += [
        ".. list-table::",
        "   :header-rows: 1",
        "   :widths: 30 12 12 6 40",
        "",
        "   * - benchmark",
        "     - result",
        "     - target",
        "     - met",
        "     - detail",
    ]
    for module, r in results:
        met = {True: "yes", False: "**no**", None: ""}[r.passed]
        cells = [
            _rst_escape(f"{module}: {r.name}"),
            _rst_escape(f"{r.value:.4g} {r.unit}"),
            _rst_escape(r.target),
            met,
            _rst_escape(r.detail),
        ]
        lines.append(f"   * - {cells[0]}")
        lines += [f"     - {cell}" if cell else "     -" for cell in cells[1:]]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes (smoke test)")
    parser.add_argument(
        "--only",
        nargs="*",
        help="run only these modules (bench_NAME.py), space- or comma-separated",
    )
    parser.add_argument(
        "--out",
        type=Path,
        help="also write the report to this Markdown file, and as reStructuredText to the "
        "same name with the suffix .rst (included by docs/performance.rst)",
    )
    args = parser.parse_args(argv)

    modules = sorted(HERE.glob("bench_*.py"))
    if args.only:
        wanted = {name for item in args.only for name in item.split(",") if name}
        unknown = wanted - {m.stem.removeprefix("bench_") for m in modules}
        if unknown:
            parser.error(f"--only: no benchmark module named {', '.join(sorted(unknown))}")
        modules = [m for m in modules if m.stem.removeprefix("bench_") in wanted]
    results: list[tuple[str, BenchResult]] = []
    failed = []
    durations = []
    load_at_start = load_average()
    source = git_state()  # the code the benchmarks import now, whatever changes later
    for path in modules:
        name = path.stem.removeprefix("bench_")
        print(f"running {name} ...", file=sys.stderr, flush=True)
        spec = importlib.util.spec_from_file_location(path.stem, path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        start = time.perf_counter()
        try:
            spec.loader.exec_module(module)
            results += [(name, r) for r in module.collect(quick=args.quick)]
        except Exception:
            traceback.print_exc()
            failed.append(name)
        durations.append(f"{name} {time.perf_counter() - start:.0f} s")
    preamble = header(load_at_start, source)
    if args.quick:
        preamble += "\nSizes: --quick (small sizes, a smoke test: not comparable to the targets)\n"
    footer = f"Wall time per module: {', '.join(durations)}.\n"
    if failed:
        footer += f"\nFailed modules: {', '.join(failed)}\n"
    text = preamble + "\n" + format_table(results) + "\n\n" + footer
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
        rst = format_rst(results, preamble) + "\n" + _rst_escape(footer)
        args.out.with_suffix(".rst").write_text(rst)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
