"""The report of an output folder: one self-contained HTML page.

- :mod:`~servocell.report.page`: the page (:func:`write_report`, :func:`build_report`);
- :mod:`~servocell.report.section`: a scenario's section (heading, meta line, metrics);
- :mod:`~servocell.report.tables`: parameter and metric tables;
- :mod:`~servocell.report.format`: values as short text;
- :mod:`~servocell.report.figures`: the folder's figure files;
- :mod:`~servocell.report.markdown`: the claims ledger (markdown-it-py);
- :mod:`~servocell.report.user`: the page of a user cell (``servocell run``);
- :mod:`~servocell.report.checks`: its verdicts and warnings, from the metrics;
- :mod:`~servocell.report.units`: units from a name's suffix;
- :mod:`~servocell.report.sweep`: the page of a sweep folder.

:func:`write_report` picks the page from the folder's kind (:func:`folder_kind`).
"""

from servocell.report.checks import Finding, Verdict, folder_findings
from servocell.report.figures import find_figures
from servocell.report.format import flatten, format_number, format_value
from servocell.report.markdown import Markdown, inline_markdown, render_markdown
from servocell.report.page import (
    CLAIMS_RELPATH,
    REPORT_NAME,
    MissingMetricsError,
    build_report,
    default_claims_path,
    folder_kind,
    write_report,
)
from servocell.report.tables import key_value_table, metrics_html, records_table
from servocell.report.units import unit_of

__all__ = [
    "CLAIMS_RELPATH",
    "REPORT_NAME",
    "Finding",
    "Markdown",
    "MissingMetricsError",
    "Verdict",
    "build_report",
    "default_claims_path",
    "find_figures",
    "flatten",
    "folder_findings",
    "folder_kind",
    "format_number",
    "format_value",
    "inline_markdown",
    "key_value_table",
    "metrics_html",
    "records_table",
    "render_markdown",
    "unit_of",
    "write_report",
]
