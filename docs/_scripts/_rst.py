"""reStructuredText pieces that the docs scripts write into docs/_generated/."""

from __future__ import annotations


def list_table(header: list[str], rows: list[list[str]], widths: str | None = None) -> str:
    """A ``list-table`` directive with a header row and, if given, its column widths."""
    lines = [".. list-table::", "   :header-rows: 1"]
    if widths is not None:
        lines.append(f"   :widths: {widths}")
    lines.append("")
    for row in [header, *rows]:
        lines.append(f"   * - {row[0]}")
        lines += [f"     - {cell}" for cell in row[1:]]
    return "\n".join(lines) + "\n"
