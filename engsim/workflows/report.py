"""The HTML report: results computed (modes, damped modes, verification, videos), then rendered."""

from engsim.report.html import build_report

__all__ = ["build_report"]
