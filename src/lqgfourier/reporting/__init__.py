"""Reports: Markdown and HTML with figures, and the battle report."""

from .battle_report import PSD_MODES, REJECTION_MODE, write_battle_report, write_telemetry_report
from .report import DEFAULT_PACKAGES, Report, ReportPaths, markdown_to_html, package_versions

__all__ = [
    "DEFAULT_PACKAGES",
    "PSD_MODES",
    "REJECTION_MODE",
    "Report",
    "ReportPaths",
    "markdown_to_html",
    "package_versions",
    "write_battle_report",
    "write_telemetry_report",
]
