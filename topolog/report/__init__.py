"""The self-contained HTML report: signals, detectors, keyframes, graph, metrics."""

from __future__ import annotations

from topolog.report.html import ReportResult, write_report

__all__ = ["ReportResult", "write_report"]
