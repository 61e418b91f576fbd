"""Every parameter of a user's cell, with its unit, from the record the run wrote.

``servocell run`` records the cell's parameters at run time
(``cell-parameters.json``, :mod:`servocell.config.record`): per section of the file
every key with its value in the file's unit, the unit, its meaning and whether the
file sets it or the default applies. This page renders that record; it parses no
configuration file and imports no loader (the folder may be someone else's, from
another version).
"""

from __future__ import annotations

from collections.abc import Mapping
from html import escape
from pathlib import Path
from typing import Any

from servocell.folder import FolderFileRefused, read_folder_json
from servocell.io import OutputFileError
from servocell.manifest import CELL_PARAMETERS_FILE, CELL_PARAMETERS_FORMAT
from servocell.report.format import format_value
from servocell.report.tables import value_cell

__all__ = ["cell_parameters_html"]

#: the id of the report section (for links)
SECTION_ID = "cell-parameters"


def _unit(unit: str) -> str:
    return f"<td>{escape(unit)}</td>" if unit else '<td class="null">\u2014</td>'


def _row_html(row: Mapping[str, Any], from_files: Mapping[str, Any]) -> str:
    key, doc, unit = str(row["key"]), str(row.get("doc") or ""), str(row.get("unit") or "")
    is_set, value = bool(row.get("set")), row.get("value")
    given = from_files.get(str(row.get("path", "")))
    head = f'<tr><th class="key" title="{escape(doc)}">{escape(key)}</th>'
    if isinstance(given, Mapping) and not is_set and "value" in given:
        shown = value_cell(given["value"], exact=True)
        source = f'<td class="set">{escape(str(given.get("file", "file")))}</td>'
    else:
        if value is not None:
            shown = value_cell(value, exact=True)  # the digits the file wrote
        elif "derived" in row:
            shown = f'<td class="null">unset: {escape(format_value(row["derived"]))}</td>'
        else:
            shown = '<td class="null">unset</td>'
        source = '<td class="set">file</td>' if is_set else '<td class="null">default</td>'
    return f"{head}{shown}{_unit(unit)}{source}<td>{escape(doc)}</td></tr>"


def _table(rows: list[Mapping[str, Any]], from_files: Mapping[str, Any]) -> str:
    body = "".join(_row_html(row, from_files) for row in rows)
    return (
        '<div class="scroll"><table class="kv"><thead><tr><th>key</th><th>value</th>'
        "<th>unit</th><th>from</th><th>meaning</th></tr></thead>"
        f"<tbody>{body}</tbody></table></div>"
    )


def _usable(record: Any) -> str | None:
    """Why the record cannot be shown, or None (a foreign folder's file: every shape checked)."""
    if not isinstance(record, Mapping) or record.get("format") != CELL_PARAMETERS_FORMAT:
        return f"not a record of cell parameters (format {CELL_PARAMETERS_FORMAT!r} expected)"
    if record.get("version") != 1:
        return f"version {record.get('version')!r} of the record (this servocell reads 1)"
    sections = record.get("sections")
    if not isinstance(sections, list) or not isinstance(record.get("stages"), list):
        return "no list of sections and stages"
    if not isinstance(record.get("from_files", {}), Mapping):
        return "its file values are not a table"
    for sec in sections:
        if not isinstance(sec, Mapping) or not isinstance(sec.get("rows"), list):
            return "a section without rows"
        if not isinstance(sec.get("section"), str):
            return "a section without a name"
        for row in sec["rows"]:
            if not isinstance(row, Mapping) or not isinstance(row.get("key"), str):
                return "a row without a key"
    return None


def cell_parameters_html(out_dir: Path) -> str:
    """The report section: a table per section of the cell (every key, value, unit, source).

    Reads the folder's own ``cell-parameters.json`` (:func:`servocell.folder.read_folder_json`);
    the values a calibration or hand-eye file gave (its ``from_files``,
    :func:`servocell.config.record.file_values`) are shown with the file as their source.
    """
    parts = [f'<section id="{SECTION_ID}"><h2>Cell parameters</h2>']
    try:
        record = read_folder_json(out_dir, CELL_PARAMETERS_FILE)
        problem = "missing" if record is None else _usable(record)
    except (FolderFileRefused, OutputFileError) as err:
        problem = str(err)
    if problem == "missing":
        parts.append(
            f'<p class="missing">No record of the cell\'s parameters (<code>{CELL_PARAMETERS_FILE}'
            "</code>) in this folder: the cell's parameters are unknown here.</p></section>"
        )
        return "".join(parts)
    if problem is not None:
        parts.append(
            f'<p class="missing">The record <code>{CELL_PARAMETERS_FILE}</code> cannot be shown: '
            f"{escape(problem)}.</p></section>"
        )
        return "".join(parts)
    sections = record["sections"]
    n_set = sum(bool(r.get("set")) for sec in sections for r in sec["rows"])
    n_all = sum(len(sec["rows"]) for sec in sections)
    copy_name = str(record.get("copy", "config.toml"))
    parts.append(
        f'<p class="meta">Every parameter of the cell in <code>{escape(copy_name)}</code>: '
        f"{n_set} of {n_all} set by the file, the others the defaults (the paper's cell at "
        "50 Hz). Values in the file's units (the key's suffix); the simulation runs in SI "
        "units. <code>servocell schema</code> gives each key's range.</p>"
    )
    ran = {str(s) for s in record["stages"]}
    for sec in sections:
        section = sec["section"]
        if section:
            note = " (not run)" if sec.get("is_stage") and section not in ran else ""
            head = f"<code>[{escape(section)}]</code>{escape(note)}"
        else:
            head = "top level"
        k = sum(bool(r.get("set")) for r in sec["rows"])
        parts.append(
            f'<h3 id="{SECTION_ID}-{escape(section or "top")}">{head}</h3>'
            f'<p class="meta">{escape(str(sec.get("doc") or ""))} \u00b7 {k} of '
            f"{len(sec['rows'])} set by the file</p>"
        )
        parts.append(_table(sec["rows"], record.get("from_files", {})))
    parts.append("</section>")
    return "".join(parts)
