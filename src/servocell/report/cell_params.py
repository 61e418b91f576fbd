"""Every parameter of a user's cell, with its unit, from the folder's config copy.

The copy (``config.toml``, written by ``servocell run``) is parsed as a
:class:`~servocell.cell.Cell`; each section of the file becomes a table of its
keys (every key of :func:`servocell.config.fields.fields`, in file order) with the
value in the file's unit, the unit, and whether the file sets it or the default
applies. Reads only the copy: a file it names (``hand_eye.file``, a robot model
file) is neither opened nor looked for, and shown as written (it was the run's,
relative to where it started, and the folder may be someone else's).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from html import escape
from pathlib import Path
from typing import Any

from servocell.cell.model import SECTIONS, STAGES, Cell
from servocell.cell.scene import angle_of_view, pixel_pitch
from servocell.config.fields import FieldInfo, fields
from servocell.config.file import ConfigError, parse_cell, to_file_dict
from servocell.folder import FolderFileRefused, read_folder_file
from servocell.io import MAX_TOML_BYTES, parse_toml
from servocell.report.format import format_value
from servocell.report.tables import value_cell

__all__ = ["CellParameters", "cell_parameters", "cell_parameters_html"]

#: the id of the report section (for links)
SECTION_ID = "cell-parameters"


class CellParameters:
    """A parsed config copy: the cell, the file's own tables, and every field's row.

    Attributes
    ----------
    cell : Cell
        The cell the copy describes (SI values).
    given : dict
        The copy's TOML tables as written (what the file sets).
    rows : dict of str to list of tuple
        Per section (``""``: top level), ``(field, value, set_in_file)`` per file key;
        ``value`` is in the file's unit, ``None`` for an unset optional field.
    derived : dict of str to object
        What the stages use for an unset optional field, by file path, in the file's
        unit (the angle of view from the pitch, the image centre, ...).
    """

    def __init__(self, cell: Cell, given: dict[str, Any]) -> None:
        self.cell = cell
        self.given = given
        values = to_file_dict(cell)
        self.rows: dict[str, list[tuple[FieldInfo, Any, bool]]] = {}
        for f in fields():
            section, _, key = f.path.rpartition(".")
            table = values.get(section, {}) if section else values
            written = given.get(section, {}) if section else given
            is_set = isinstance(written, dict) and key in written
            self.rows.setdefault(section, []).append((f, table.get(key), is_set))
        self.derived = _derived(cell)


def _derived(cell: Cell) -> dict[str, Any]:
    cam = cell.camera
    w, h = cam.resolution_px
    return {
        "camera.fv_m": cam.fu_m,
        "camera.pixel_pitch_m": float(f"{pixel_pitch(cam):.6g}"),
        "camera.angle_of_view_deg": float(f"{math.degrees(angle_of_view(cam)):.6g}"),
        "camera.principal_point_px": [w / 2.0, h / 2.0],
    }


def cell_parameters(data: bytes, where: str = "config.toml") -> CellParameters:
    """The cell of a config copy's bytes, validated as ``servocell run`` did, files aside.

    The files the copy names (``hand_eye.file``, robot model files) are neither
    opened nor looked for (:func:`~servocell.config.file.parse_cell` with
    ``check_files=False``): they were the run's, relative to where it started, and
    the folder may be someone else's; the page shows them as written.

    Parameters
    ----------
    data : bytes
        The copy's bytes (read by :func:`servocell.folder.read_folder_file`).
    where : str
        The copy's name, for the messages.

    Raises
    ------
    ConfigError
        The copy is not a valid cell file (changed after the run, written by an older
        servocell, not UTF-8 TOML), naming the field.
    """
    try:
        text = data.decode("utf-8").removeprefix("\ufeff")
    except UnicodeDecodeError as exc:
        raise ConfigError("CONFIG", "a UTF-8 TOML file", f"{where} ({exc})") from None
    given = parse_toml(text, "CONFIG", where, error=ConfigError)
    # a xacro model ran with --allow-xacro, or was refused before the run: described only
    cell = parse_cell(given, allow_xacro=True, check_files=False)
    return CellParameters(cell, given)


def _unit(unit: str) -> str:
    return f"<td>{escape(unit)}</td>" if unit else '<td class="null">\u2014</td>'


def _table(
    rows: list[tuple[FieldInfo, Any, bool]],
    derived: dict[str, Any],
    from_files: Mapping[str, Any],
) -> str:
    body = []
    for f, value, is_set in rows:
        key = f.path.rpartition(".")[2]
        given = from_files.get(f.path)
        if isinstance(given, Mapping) and not is_set and "value" in given:
            shown = value_cell(given["value"], exact=True)
            source = f'<td class="set">{escape(str(given.get("file", "file")))}</td>'
            body.append(
                f'<tr><th class="key" title="{escape(f.doc)}">{escape(key)}</th>{shown}'
                f"{_unit(f.unit)}{source}<td>{escape(f.doc)}</td></tr>"
            )
            continue
        if value is not None:
            shown = value_cell(value, exact=True)  # the digits the file wrote
        elif f.path in derived:
            shown = f'<td class="null">unset: {escape(format_value(derived[f.path]))}</td>'
        else:
            shown = '<td class="null">unset</td>'
        source = '<td class="set">file</td>' if is_set else '<td class="null">default</td>'
        body.append(
            f'<tr><th class="key" title="{escape(f.doc)}">{escape(key)}</th>{shown}'
            f"{_unit(f.unit)}{source}<td>{escape(f.doc)}</td></tr>"
        )
    return (
        '<div class="scroll"><table class="kv"><thead><tr><th>key</th><th>value</th>'
        "<th>unit</th><th>from</th><th>meaning</th></tr></thead>"
        f"<tbody>{''.join(body)}</tbody></table></div>"
    )


def cell_parameters_html(
    out_dir: Path,
    copy_name: str,
    data: bytes | None = None,
    from_files: Mapping[str, Any] | None = None,
) -> str:
    """The report section: a table per section of the cell (every key, value, unit, source).

    ``data`` is the copy's bytes when already read; else the folder's own file
    ``copy_name`` is read (:func:`servocell.folder.read_folder_file`).
    ``from_files``: the values a calibration file gave (the run's record,
    :func:`servocell.userrun.file_values`), shown with the file as their source.
    """
    parts = [f'<section id="{SECTION_ID}"><h2>Cell parameters</h2>']
    if data is None:
        try:
            data = read_folder_file(out_dir, copy_name, max_bytes=MAX_TOML_BYTES)
        except (FileNotFoundError, FolderFileRefused) as err:
            what = "No" if isinstance(err, FileNotFoundError) else "No usable"
            parts.append(
                f'<p class="missing">{what} copy of the configuration file (<code>'
                f"{escape(copy_name)}</code>) in this folder: the cell's parameters are "
                "unknown here.</p></section>"
            )
            return "".join(parts)
    try:
        params = cell_parameters(data, copy_name)
    except ConfigError as err:
        parts.append(
            f'<p class="missing">The copy <code>{escape(copy_name)}</code> is not a valid '
            f"cell file for this servocell: {escape(str(err))}.</p></section>"
        )
        return "".join(parts)
    n_set = sum(is_set for rows in params.rows.values() for _, _, is_set in rows)
    n_all = sum(len(rows) for rows in params.rows.values())
    parts.append(
        f'<p class="meta">Every parameter of the cell in <code>{escape(copy_name)}</code>: '
        f"{n_set} of {n_all} set by the file, the others the defaults (the paper's cell at "
        "50 Hz). Values in the file's units (the key's suffix); the simulation runs in SI "
        "units. <code>servocell schema</code> gives each key's range.</p>"
    )
    ran = set(params.cell.stages)
    for section, rows in params.rows.items():
        if section:
            doc = (SECTIONS[section].__doc__ or "").strip().splitlines()[0]
            note = " (not run)" if section in STAGES and section not in ran else ""
            head = f"<code>[{escape(section)}]</code>{escape(note)}"
        else:
            doc, head = "name, seed and the stages run", "top level"
        k = sum(is_set for _, _, is_set in rows)
        parts.append(
            f'<h3 id="{SECTION_ID}-{escape(section or "top")}">{head}</h3>'
            f'<p class="meta">{escape(doc)} \u00b7 {k} of {len(rows)} set by the file</p>'
        )
        parts.append(_table(rows, params.derived, from_files or {}))
    parts.append("</section>")
    return "".join(parts)
