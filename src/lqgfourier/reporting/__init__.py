"""Reports: Markdown and HTML with figures, and the battle report."""

from .battle_report import PSD_MODES, REJECTION_MODE, write_battle_report, write_telemetry_report
from .provenance import DEFAULT_PACKAGES, package_versions, source_commit
from .realistic_report import write_realistic_report
from .report import Report, ReportPaths, markdown_to_html

__all__ = [
    "DEFAULT_PACKAGES",
    "PSD_MODES",
    "REJECTION_MODE",
    "Report",
    "ReportPaths",
    "markdown_to_html",
    "package_versions",
    "source_commit",
    "write_battle_report",
    "write_realistic_report",
    "write_telemetry_report",
]
