"""One scenario's (or stage's) section of a report page, and its row in the contents.

The reproduction's page (:mod:`servocell.report.page`) and a user cell's
(:mod:`servocell.report.user`) give each scenario the same frame (heading, meta line,
metrics) and the same id and seconds cells in their contents table; what each shows
inside (figures, parameters, verdicts) is theirs. Every piece of text is escaped.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from html import escape
from typing import Any

from servocell.report.format import format_value
from servocell.report.tables import metrics_html

__all__ = ["elapsed_meta", "elapsed_of", "id_cell", "scenario_section_html", "seconds_cell"]


def elapsed_of(metrics: Any) -> float | None:
    """The scenario's run time, s, as its metrics record it (``elapsed_s``); None: none."""
    elapsed = metrics.get("elapsed_s") if isinstance(metrics, Mapping) else None
    return elapsed if isinstance(elapsed, (int, float)) else None


def elapsed_meta(metrics: Any) -> list[str]:
    """The meta line's run time (``took 1.23 s``) when the metrics record one, else nothing."""
    elapsed = elapsed_of(metrics)
    return [] if elapsed is None else [f"took {elapsed:.2f} s"]


def id_cell(anchor: str, sid: str) -> str:
    """The contents table's first cell: the scenario's id, linking to its section."""
    return f'<td><a href="#{escape(anchor)}"><code>{escape(sid)}</code></a></td>'


def seconds_cell(elapsed: float | None) -> str:
    """The contents table's run-time cell, s (a dash when not recorded)."""
    return (
        '<td class="null">\u2014</td>'
        if elapsed is None
        else f'<td class="num">{elapsed:.2f}</td>'
    )


def scenario_section_html(
    anchor: str,
    sid: str,
    title: str,
    meta: Sequence[str],
    metrics: Any,
    what: str,
    body: Sequence[str],
) -> str:
    """One scenario's ``<section>``, its parts one a line.

    Parameters
    ----------
    anchor : str
        The section's id (the page's link target for ``sid``).
    sid : str
        The scenario's id, shown in the heading.
    title : str
        Its title, shown in the heading.
    meta : sequence of str
        Items of the meta line (HTML, already escaped), joined by a middle dot; no line
        when empty.
    metrics : Any
        The scenario's entry in ``metrics.json``; None: it did not finish, which the
        section says.
    what : str
        What the page calls it (``"scenario"``, ``"stage"``), in that sentence.
    body : sequence of str
        The page's own parts (HTML), between the meta line and the metrics.
    """
    parts = [
        f'<section id="{escape(anchor)}">',
        f'<h2><span class="sid">{escape(sid)}</span> \u2014 {escape(title)}</h2>',
    ]
    if meta:
        parts.append('<p class="meta">' + " \u00b7 ".join(meta) + "</p>")
    if metrics is None:
        parts.append(
            f'<p class="missing">No entry in <code>metrics.json</code>: this {what} did not '
            "finish in this folder.</p>"
        )
    parts += body
    if metrics is not None:
        parts.append("<h3>Metrics</h3>")
        parts.append(
            metrics_html(metrics)
            if isinstance(metrics, Mapping)
            else f"<p><code>{escape(format_value(metrics))}</code></p>"
        )
    parts.append("</section>")
    return "\n".join(parts)
