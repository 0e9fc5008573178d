"""``gcs report DIR``: a sweep's results folder to the paper's figures and report.md.

    from gcs.report import make_report, ReportError
    make_report(Path("results/paper-quick"))   # -> results/paper-quick/report.md

Reads only what ``gcs sweep`` writes (manifest.json, runs.csv, runs/<KEY>/coverage.csv);
what each figure shows: docs/report.md.
"""

from gcs.report.build import REPORT_DIR, REPORT_MD, make_report
from gcs.report.load import ReportError

__all__ = ["REPORT_DIR", "REPORT_MD", "ReportError", "make_report"]
