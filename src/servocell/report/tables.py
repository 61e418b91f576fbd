"""HTML tables of parameters and metrics; every piece of text is escaped."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from html import escape
from typing import Any

from servocell.report.format import flatten, format_exact, format_value

#: tables other than ``runs`` with more rows than this are folded into <details>
FOLD_ROWS = 30


def _cell(value: Any, *, exact: bool = False) -> str:
    """One escaped table cell, classed by kind so numbers align right.

    ``exact``: the value as written (:func:`format_exact`; an input, not a result).
    """
    text = escape(format_exact(value) if exact else format_value(value))
    if value is None:
        return f'<td class="null">{text}</td>'
    if isinstance(value, bool):
        return f'<td class="{"yes" if value else "no"}">{text}</td>'
    if isinstance(value, (int, float)):
        return f'<td class="num">{text}</td>'
    return f"<td>{text}</td>"


#: one escaped ``<td>`` for a value (numbers right-aligned), for other modules' tables
value_cell = _cell


def _is_record_list(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, Mapping) for v in value)


def _is_record_dict(value: Any) -> bool:
    return (
        isinstance(value, Mapping)
        and bool(value)
        and all(isinstance(v, Mapping) and v for v in value.values())
    )


def _union_keys(rows: Iterable[Mapping[str, Any]]) -> list[str]:
    keys: dict[str, None] = {}
    for row in rows:
        keys.update(dict.fromkeys(row))
    return list(keys)


def records_table(
    rows: Sequence[Mapping[str, Any]],
    *,
    labels: Sequence[str] | None = None,
    label_header: str = "",
) -> str:
    """A table with one row per record and the union of their (flattened) keys.

    ``labels`` (optional) adds a first column naming each row, headed ``label_header``.
    """
    flat = [flatten(r) for r in rows]
    columns = _union_keys(flat)
    heads = ([label_header] if labels is not None else []) + columns
    head = "".join(f"<th>{escape(c)}</th>" for c in heads)
    body = []
    for n, row in enumerate(flat):
        label = f'<th class="key">{escape(labels[n])}</th>' if labels is not None else ""
        cells = "".join(_cell(row[c]) if c in row else '<td class="absent"></td>' for c in columns)
        body.append(f"<tr>{label}{cells}</tr>")
    return (
        '<div class="scroll"><table class="data">'
        f"<thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table></div>"
    )


def key_value_table(items: Mapping[str, Any], headers: tuple[str, str]) -> str:
    """A two-column table: name, value."""
    rows = "".join(
        f'<tr><th class="key">{escape(k)}</th>{_cell(v)}</tr>' for k, v in items.items()
    )
    return (
        f'<div class="scroll"><table class="kv"><thead><tr><th>{escape(headers[0])}</th>'
        f"<th>{escape(headers[1])}</th></tr></thead><tbody>{rows}</tbody></table></div>"
    )


def metrics_html(metrics: Mapping[str, Any]) -> str:
    """The metrics of one scenario: scalars in one table, record lists as tables.

    ``runs`` (one row per run, the union of keys as columns) comes first; other
    lists of records and dicts of records (e.g. one entry per variant) get a
    table each; nested dicts of scalars are flattened into the scalar table.
    """
    scalars: dict[str, Any] = {}
    tables: list[tuple[str, str, int]] = []
    for key, value in metrics.items():
        if key == "elapsed_s":
            continue
        if _is_record_list(value):
            tables.append((key, records_table(value), len(value)))
        elif _is_record_dict(value):
            table = records_table(list(value.values()), labels=list(value), label_header=key)
            tables.append((key, table, len(value)))
        elif isinstance(value, Mapping) and value:
            scalars.update(flatten(value, f"{key}."))
        else:
            scalars[key] = value
    tables.sort(key=lambda t: t[0] != "runs")  # stable: runs first, others in file order
    parts = []
    if scalars:
        parts.append(key_value_table(scalars, ("metric", "value")))
    for name, table, n in tables:
        caption = f"<code>{escape(name)}</code> ({n} row{'s' if n != 1 else ''})"
        if name != "runs" and n > FOLD_ROWS:
            parts.append(f"<details><summary>{caption}</summary>{table}</details>")
        else:
            parts.append(f'<h4 class="table-title">{caption}</h4>{table}')
    return "".join(parts) or '<p class="muted">No metrics.</p>'
