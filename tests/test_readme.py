"""The README's results sections agree with the committed result files."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "docs" / "_scripts" / "readme_tables.py"


def _script():
    spec = importlib.util.spec_from_file_location("readme_tables", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


readme_tables = _script()


def test_readme_matches_the_result_files():
    stale = readme_tables.differences()
    assert stale == [], (
        f"README.md sections {stale} differ from benchmarks/results/; run "
        "python docs/_scripts/readme_tables.py"
    )


def test_check_fails_on_an_edited_number(tmp_path):
    text = (ROOT / "README.md").read_text()
    files = readme_tables.load_results()
    paper = files["battle-paper"]
    pfc = next(r for r in paper["rows"] if r["predictor"] == "pfc")
    pfc["ratio"] *= 1.5
    edited = readme_tables.render(text, files)
    assert edited != text
    copy = tmp_path / "README.md"
    copy.write_text(edited)
    assert readme_tables.differences(copy) == ["battle-paper"]
    assert readme_tables.main(["--check"]) == 0  # the repository's README itself


def test_render_needs_every_section_once():
    files = readme_tables.load_results()
    with pytest.raises(ValueError, match=r"missing \['battle-quick'"):
        readme_tables.render(
            "<!-- results:battle-paper -->\n<!-- /results:battle-paper -->\n", files
        )
