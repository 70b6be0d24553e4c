"""Render the README's results and performance sections from the committed result files.

Each section sits between ``<!-- results:NAME -->`` and ``<!-- /results:NAME -->`` in
README.md and is rebuilt from ``benchmarks/results/``:

- ``battle-paper`` and ``battle-quick``: ``battle-paper.json`` and ``battle-quick.json``,
  the ``battle.json`` of ``lqgfourier battle --preset paper`` and ``--quick``;
- ``telemetry-keck``: ``telemetry-keck.json``, the ``telemetry.json`` of
  ``lqgfourier telemetry`` on the Keck tip/tilt data;
- ``benchmarks``: ``latest.md``, written by ``benchmarks/run.py``.

The targets quoted beside the battle's ratios are the benchmark table's. The paper file
and quick files come from runs that read screens an earlier run had cached; the prose
says so. Run from the repository::

    python docs/_scripts/readme_tables.py          # rewrite README.md's sections
    python docs/_scripts/readme_tables.py --check  # exit 1 if README.md differs
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import textwrap
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
RESULTS = ROOT / "benchmarks" / "results"

_SECTION = re.compile(r"(<!-- results:([\w-]+) -->\n)(.*?)(<!-- /results:\2 -->)", re.DOTALL)


# -- reading the files -------------------------------------------------------------------


def _load_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        raise ValueError(f"cannot read {path}: {error}") from error
    if not isinstance(data, dict) or "rows" not in data:
        raise ValueError(f"{path} is not a battle.json or telemetry.json (no 'rows')")
    return data


def _benchmark_rows(text: str) -> dict[str, dict[str, str]]:
    """The rows of the benchmark table of latest.md, by benchmark name."""
    lines = [line for line in text.splitlines() if line.startswith("|")]
    header = [cell.strip() for cell in lines[0].strip("|").split("|")]
    rows = {}
    for line in lines[2:]:
        # A detail may hold an escaped bar; the first four cells never do.
        cells = [cell.strip() for cell in line.strip().strip("|").split("|", len(header) - 1)]
        rows[cells[0]] = dict(zip(header, cells, strict=True))
    return rows


def _benchmark_header(text: str) -> dict[str, str]:
    """``Machine:``, ``Source:``, ``Date:`` and ``Wall time per module:`` of latest.md."""
    found = {}
    for line in text.splitlines():
        key, sep, value = line.partition(": ")
        if sep and key in ("Machine", "Source", "Date", "Wall time per module"):
            found[key] = value.strip()
    return found


# -- formatting --------------------------------------------------------------------------


def _frames(n: int) -> str:
    """10000 -> "10 000", as the README writes frame counts."""
    return f"{n:,}".replace(",", " ")


def _ratio(value: float) -> str:
    return f"{value:.3f}" if value < 10 else f"{value:.0f}"


def _source(data: Mapping[str, Any]) -> str:
    source = data.get("source")
    if not source:
        return "an installed package"
    n = len(source.get("local_changes") or [])
    return f"commit {source['commit']}" + (
        f" with uncommitted changes to {n} file{'s' if n > 1 else ''} of src/" if n else ""
    )


def _machine(data: Mapping[str, Any]) -> str:
    """ "a 2-core machine (load average 1.3 over the last 15 min)" """
    cores = data.get("cpu_count")
    load = data.get("load_average_1_5_15")
    return (f"a {cores}-core machine" if cores else "this machine") + (
        f" (load average {load[2]:.1f} over the last 15 min)" if load else ""
    )


def _wrap(paragraph: str) -> str:
    """A prose paragraph wrapped as the rest of the README (90 columns)."""
    # "10 000" stays on one line: its space is held by a placeholder while wrapping.
    held = re.sub(r"(?<=\d) (?=\d{3}\b)", "\x00", paragraph)
    text = textwrap.fill(held, width=90, break_long_words=False, break_on_hyphens=False)
    return text.replace("\x00", " ")


def _joined(items: list[str]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + f" and {items[-1]}"


def _rows(data: Mapping[str, Any]) -> dict[tuple[str, str], dict[str, Any]]:
    return {(r["atmosphere"], r["predictor"]): r for r in data["rows"]}


def _parameter(data: Mapping[str, Any], atmosphere: str, predictor: str, name: str) -> str:
    """A constructor argument of a predictor, read from its recorded ``repr``."""
    text = data["predictors"][atmosphere][predictor]
    match = re.search(rf"\b{name}=([^,)]+)", text)
    if match is None:
        raise ValueError(f"{predictor!r} of {atmosphere} has no {name}= in {text!r}")
    return match.group(1)


def _target(benchmarks: Mapping[str, Mapping[str, str]], name: str) -> str:
    """The target of a benchmark row ("" if it has none: a reference is not a target)."""
    row = benchmarks.get(name)
    if row is None or not row["met"]:
        return ""
    return " ".join(row["target"].split())


def _simulation_minutes(data: Mapping[str, Any], benchmarks: Mapping[str, Any]) -> float:
    """Minutes hcipy needs for the battle's screens at the benchmark's rates."""
    rates = {}
    for name in ("single-14", "maunakea"):
        row = benchmarks[f"atmosphere: simulate {name}, 48x48"]
        value, unit = row["result"].split()
        if unit != "ms/frame":
            raise ValueError(f"unexpected unit {unit!r} in the benchmark {name}")
        rates[name] = float(value) * 1e-3
    # single-7 is one layer like single-14: the same cost per frame.
    rates["single-7"] = rates["single-14"]
    sizes = data["sizes"]
    seconds = 0.0
    for atmosphere in data["atmospheres"]:
        eof = sizes["n_train_eof_7ms"] if atmosphere == "single-7" else sizes["n_train_eof"]
        longest = max(sizes["n_train_pfc"], eof, sizes["n_train_eof_local"])
        seconds += (longest + sizes["n_test"]) * rates[atmosphere]
    return seconds / 60


# -- the sections ------------------------------------------------------------------------


# Issue 12's targets for the global EOF at the study's sizes (the study's ratio for
# single-7, 0.05 and 0.14 of the quasi-integrator for single-14 and Maunakea).
GLOBAL_EOF_TARGETS = {"single-7": 0.27, "single-14": 0.05, "maunakea": 0.14}


def _choices(data: Mapping[str, Any], predictor: str = "eof") -> str:
    """What the EOFs chose on their training frames, from the battle's eof_choices."""
    parts = []
    for atmosphere, choices in data.get("eof_choices", {}).items():
        c = choices.get(predictor)
        if not c:
            continue
        rank = "dense" if c["rank"] is None else f"rank {c['rank']}"
        alpha = (
            f"alpha {c['alpha_nm2']:.3g} nm^2"
            if c["alpha_relative"] is None
            else f"alpha {c['alpha_relative']:.3g} of the mean eigenvalue"
        )
        if c.get("group_alphas"):
            a = c["group_alphas"]
            alpha = (
                f"alpha per edge ring {a[0]:.2g} (outer) to {a[-1]:.2g} (interior) of the "
                "mean eigenvalue"
            )
        # Battle files written before the criterion was recorded used the hold-out.
        how = "by GCV" if c.get("criterion") == "gcv" else "by the hold-out of the last fifth"
        parts.append(f"{atmosphere} {alpha}, {c['target']} target, {rank} ({how})")
    return "; ".join(parts)


def _study_facts(data: Mapping[str, Any]) -> str:
    facts = data.get("study_code_facts")
    if not facts:
        return ""
    return (
        "The study's column, measured about its code: "
        + " ".join(facts[:2])
        + f" (These facts were {data['study_code_provenance']}.)"
    )


def _battle_paper(files: Mapping[str, Any]) -> str:
    data, bench = files["battle-paper"], files["benchmarks"]
    rows, sizes = _rows(data), data["sizes"]
    atmospheres = data["atmospheres"]
    radius = _parameter(data, atmospheres[0], "eof-local", "local_radius")
    table = [
        f"| atmosphere | PFC | global EOF | local EOF (radius {radius}, "
        f"{_frames(sizes['n_train_eof_local'])} frames) | targets |",
        "|---|---|---|---|---|",
    ]
    behind: dict[str, list[str]] = {}
    missed: list[str] = []
    for atmosphere in atmospheres:
        cells = []
        for predictor in ("pfc", "eof"):
            row = rows[atmosphere, predictor]
            cells.append(f"{_ratio(row['ratio'])} (study {row['study_ratio']:.3f})")
            if row["ratio"] > row["study_ratio"]:
                behind.setdefault(predictor, []).append(atmosphere)
        cells.append(_ratio(rows[atmosphere, "eof-local"]["ratio"]))
        benchmarks = {
            "PFC": f"pfc: PFC / integrator RMS, {atmosphere}",
            "local EOF": f"eof: {atmosphere}: local EOF (r={radius}) / integrator",
        }
        targets = [
            f"{label} {_target(bench['rows'], name)}"
            for label, name in benchmarks.items()
            if _target(bench["rows"], name)
        ]
        goal = GLOBAL_EOF_TARGETS.get(atmosphere)
        if goal is not None:
            targets.insert(1, f"global EOF <= {goal}x")
            if rows[atmosphere, "eof"]["ratio"] > goal:
                missed.append(atmosphere)
        table.append(f"| {atmosphere} | {' | '.join(cells)} | {', '.join(targets)} |")
    ours = [rows[a, "integrator"]["wfe_mean_nm"] for a in atmospheres]
    study = [rows[a, "integrator"]["study_wfe_mean_nm"] for a in atmospheres]
    names = {"pfc": "PFC", "eof": "global EOF"}
    shortfall = "".join(
        f" The {names[p]} falls short of the study's ratio on {_joined(a)}."
        for p, a in behind.items()
    )
    if missed:
        shortfall += f" It misses its target on {_joined(missed)}."
    choices = _choices(data)
    chosen = f" The global EOF chose, on its training frames only: {choices}." if choices else ""
    return "\n".join(
        [
            f"`{data['command']}` runs the study's comparison at its sizes: "
            f"{_frames(sizes['n_train_eof'])} global-EOF training frames "
            f"({_frames(sizes['n_train_eof_7ms'])} at 7 m/s), "
            f"{_frames(sizes['n_train_pfc'])} PFC and {_frames(sizes['n_train_eof_local'])} "
            f"local-EOF training frames, {_frames(sizes['n_test'])} test frames, lag "
            f"{data['lag']}, inner {data['eval_diameter_m']:g} m. The committed run "
            "([`benchmarks/results/battle-paper.json`](benchmarks/results/battle-paper.json); "
            f"{_source(data)}, {data['date_utc']} UTC) took {data['wall_time_s'] / 60:.1f} min "
            f"on {_machine(data)}, reading screens an earlier run had cached; a first run "
            "also simulates them with hcipy, about "
            f"{_simulation_minutes(data, bench['rows']):.0f} min more at the rates of "
            "`benchmarks/`. Residual RMS over the quasi-integrator's, ours beside the "
            "study's:",
            "",
            *table,
            "",
            f"The quasi-integrator itself gives {_joined([f'{v:.3g}' for v in ours])} nm "
            f"against the study's {_joined([f'{v:g}' for v in study])} nm; the report "
            "explains both gaps (the single layers follow from the bilinear interpolation "
            "of hcipy's screens, Maunakea matches once scaled to the r0 = 8 cm that the "
            "study's Cn2 table sums to)." + shortfall + chosen,
            "",
            _study_facts(data),
        ]
    )


def _battle_quick(files: Mapping[str, Any]) -> str:
    data = files["battle-quick"]
    rows, sizes = _rows(data), data["sizes"]
    atmospheres = data["atmospheres"]
    train = {sizes[k] for k in sizes if k.startswith("n_train")}
    frames = (
        f"{_frames(train.pop())} training frames for every predictor"
        if len(train) == 1
        else "smaller training sets"
    )

    def listed(predictor: str) -> str:
        return _joined([_ratio(rows[a, predictor]["ratio"]) for a in atmospheres])

    eof = [rows[a, "eof"]["ratio"] for a in atmospheres]
    memory = (
        f" with a peak resident memory of {data['max_rss_gb']:.1f} GB (`ru_maxrss`, which "
        "counts the memory-mapped screens)"
        if data.get("max_rss_gb")
        else ""
    )
    verdict = (
        "no worse than the quasi-integrator on any atmosphere"
        if max(eof) <= 1
        else "above the quasi-integrator on "
        + _joined([a for a, r in zip(atmospheres, eof, strict=True) if r > 1])
    )
    choices = _choices(data)
    chosen = f" ({choices})" if choices else ""
    return (
        f"The quick preset of the main command ({frames}, {_frames(sizes['n_test'])} test "
        "frames; [`benchmarks/results/battle-quick.json`](benchmarks/results/battle-quick.json)) "
        f"took {data['wall_time_s'] / 60:.1f} min on {_machine(data)}, reading screens an "
        f"earlier run had cached,{memory}, and gives PFC {listed('pfc')}, local EOF "
        f"{listed('eof-local')} and global EOF {listed('eof')}, {verdict}: with 10 000 "
        f"frames for 5 412 features the global EOF is data-limited, and its "
        f"regularisation, chosen on the training frames{chosen}, shrinks it towards the "
        "quasi-integrator instead of letting it overfit."
    )


def _telemetry_keck(files: Mapping[str, Any]) -> str:
    data, bench = files["telemetry-keck"], files["benchmarks"]
    ratio = {r["name"]: r["ratio"] for r in data["rows"]}
    selection = data.get("eof_selection") or ""
    history = re.search(r"\bn_history (\d+)", selection) or re.search(
        r"\bn_history=(\d+)", data["predictors"]["eof"]
    )
    target = _target(bench["rows"], "eof: Keck tip/tilt: EOF improvement over the integrator")
    eof = f"EOF (`n_history={history.group(1)}`)" if history else "EOF"
    below = f"EOF {100 * (1 - ratio['eof']):.1f} % below it" + (
        f"; target {target}" if target else ""
    )
    on_sky = f"; Keck's own loop left {ratio['on-sky']:.3f}x on sky" if "on-sky" in ratio else ""
    chosen = (
        " The EOF chose its history length, alpha and target form on the training frames "
        f"({selection})."
        if selection
        else ""
    )
    return (
        f"On the Keck tip/tilt telemetry (`{data['command']}`, the first "
        f"{_frames(data['n_train'])} frames training, the last {_frames(data['n_test'])} test, "
        f"lag {data['lag']}; [`benchmarks/results/telemetry-keck.json`]"
        f"(benchmarks/results/telemetry-keck.json)) PFC leaves {ratio['pfc']:.3f}x and {eof} "
        f"{ratio['eof']:.3f}x the quasi-integrator's residual RMS ({below}), the leaky "
        f"integrator {ratio['leaky']:.3f}x{on_sky}. The fits took "
        f"{sum(data['fit_seconds'].values()):.2f} s in all.{chosen}"
    )


def _benchmarks(files: Mapping[str, Any]) -> str:
    bench = files["benchmarks"]
    header = bench["header"]
    modules = re.findall(r"(\w+) (\d+(?:\.\d+)?) s", header["Wall time per module"])
    minutes = sum(float(seconds) for _, seconds in modules) / 60
    cores = re.search(r"(\d+) cores", header["Machine"])
    loads = re.findall(r"([\d.]+), [\d.]+, [\d.]+ \(1, 5, 15 min\)", header["Date"])
    load = (
        f", 1-minute load average {loads[0]} at the start and {loads[1]} at the end"
        if len(loads) == 2
        else ""
    )
    table = ["| benchmark | latest | target | met |", "|---|---|---|---|"]
    misses = []
    for name, row in bench["rows"].items():
        if not row["met"]:  # no target, or a reference value (the study's)
            continue
        met = row["met"].strip("*")
        table.append(f"| {name} | {row['result']} | {row['target']} | {met} |")
        if met != "yes":
            misses.append(f"{name} ({row['result']}, target {row['target']})")
    return "\n".join(
        [
            "The latest run of `python benchmarks/run.py --out benchmarks/results/latest.md` "
            f"({minutes:.0f} min of benchmarks on this repository's "
            f"{cores.group(1) + '-core' if cores else ''} machine{load}; source "
            f"{header['Source']}; medians of repeats; the full table with every detail, the "
            "machine and the versions is "
            "[`benchmarks/results/latest.md`](benchmarks/results/latest.md)), the rows with "
            "a target:",
            "",
            *table,
            "",
            ("Missed: " + "; ".join(misses) + ".") if misses else "Every target is met.",
        ]
    )


RENDERERS: dict[str, Callable[[Mapping[str, Any]], str]] = {
    "battle-paper": _battle_paper,
    "battle-quick": _battle_quick,
    "telemetry-keck": _telemetry_keck,
    "benchmarks": _benchmarks,
}


"""Section name -> function of the loaded result files giving the section's Markdown."""


def load_results(results: Path = RESULTS) -> dict[str, Any]:
    """The committed result files, by section name."""
    text = (results / "latest.md").read_text()
    return {
        "battle-paper": _load_json(results / "battle-paper.json"),
        "battle-quick": _load_json(results / "battle-quick.json"),
        "telemetry-keck": _load_json(results / "telemetry-keck.json"),
        "benchmarks": {"rows": _benchmark_rows(text), "header": _benchmark_header(text)},
    }


def render(readme: str, files: Mapping[str, Any]) -> str:
    """``readme`` with every marked section rebuilt from ``files``.

    Raises
    ------
    ValueError
        If a section of :data:`RENDERERS` has no markers, or a marker names no renderer.
    """
    found = [match.group(2) for match in _SECTION.finditer(readme)]
    unknown = sorted(set(found) - set(RENDERERS))
    missing = sorted(set(RENDERERS) - set(found))
    if unknown or missing or len(found) != len(set(found)):
        raise ValueError(
            f"README sections: unknown {unknown}, missing {missing}, found {found}; each of "
            f"{sorted(RENDERERS)} must appear once as <!-- results:NAME --> ... "
            "<!-- /results:NAME -->"
        )

    def rebuild(match: re.Match[str]) -> str:
        blocks = RENDERERS[match.group(2)](files).strip().split("\n\n")
        # Tables stay one row a line; prose is wrapped.
        body = "\n\n".join(b if b.startswith("|") else _wrap(b) for b in blocks)
        return f"{match.group(1)}{body}\n{match.group(4)}"

    return _SECTION.sub(rebuild, readme)


def differences(readme: Path = README, results: Path = RESULTS) -> list[str]:
    """Names of the README's sections that differ from the result files (empty: in sync)."""
    text = readme.read_text()
    expected = render(text, load_results(results))
    ours = {m.group(2): m.group(3) for m in _SECTION.finditer(text)}
    theirs = {m.group(2): m.group(3) for m in _SECTION.finditer(expected)}
    return sorted(name for name in theirs if ours.get(name) != theirs[name])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if README.md differs")
    args = parser.parse_args(argv)
    if args.check:
        stale = differences()
        if stale:
            print(
                f"README.md is out of date in {', '.join(stale)}; run "
                "python docs/_scripts/readme_tables.py",
                file=sys.stderr,
            )
            return 1
        return 0
    text = README.read_text()
    updated = render(text, load_results())
    if updated != text:
        README.write_text(updated)
        print(f"updated {README}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
