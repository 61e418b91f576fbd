"""Every parameter of a user's cell, recorded at run time for the report.

``servocell run`` writes ``cell-parameters.json`` beside the configuration copy: per
section of the file, each key (every key of :func:`servocell.config.fields.fields`,
in file order) with its value in the file's unit, its unit and meaning, whether the
file sets it or the default applies, and what the stages use for an unset optional
field (the angle of view from the pitch, the image centre, ...). The report renders
this record and nothing else of the cell: it never parses a configuration file.

Files the copy names (``hand_eye.file``, a robot model file) are neither opened nor
looked for here: they were the run's, relative to where it started, and are shown
as written.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from servocell.cell.model import SECTIONS, STAGES, Cell
from servocell.cell.quantity import significant
from servocell.cell.scene import angle_of_view, pixel_pitch
from servocell.config.fields import FieldInfo, fields
from servocell.config.file import ConfigError, parse_cell, resolve_paths, to_file_dict
from servocell.io import atomic_write_json, parse_toml, to_jsonable
from servocell.manifest import CELL_PARAMETERS_FILE, CELL_PARAMETERS_FORMAT

__all__ = [
    "CellParameters",
    "cell_parameters",
    "file_values",
    "parameter_record",
    "write_parameter_record",
]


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
        unit.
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


#: The fields a calibration file sets (config.file.with_files), in the file's units (SI).
_FILE_FIELDS = {
    "camera.file": (
        "camera.resolution_px",
        "camera.fu_m",
        "camera.fv_m",
        "camera.principal_point_px",
        "camera.skew",
        "camera.distortion",
    ),
}
_FILE_FIELDS["stereo.file"] = (*_FILE_FIELDS["camera.file"], "stereo.baseline_m")


def file_values(cell: Cell) -> dict[str, dict[str, Any]]:
    """The values the cell's calibration and hand-eye files gave: ``{"value", "file"}`` per field.

    The report shows them in the cell's parameters with the file as their source (the
    config copy names only the file, and the report reads nothing outside the output
    folder).
    """
    out = {}
    source = "stereo.file" if cell.stereo.file else "camera.file" if cell.camera.file else None
    for path in _FILE_FIELDS.get(source, ()):
        section, _, key = path.partition(".")
        value = getattr(getattr(cell, section), key)
        out[path] = {"value": list(value) if isinstance(value, tuple) else value, "file": source}
    if cell.hand_eye.file is not None:
        # the mounting the stages use is the file's pose (pipeline.scene.hand_eye_pose),
        # in the file's keys: xyz in m, roll-pitch-yaw about fixed x, y, z in deg
        from scipy.spatial.transform import Rotation

        from servocell.camera.hand_eye_file import load_hand_eye

        T = load_hand_eye(cell.hand_eye.file)
        rpy = Rotation.from_matrix(T[:3, :3]).as_euler("xyz", degrees=True)
        out["hand_eye.xyz_m"] = {
            "value": [significant(v) for v in T[:3, 3]],
            "file": "hand_eye.file",
        }
        out["hand_eye.rpy_deg"] = {"value": [significant(v) for v in rpy], "file": "hand_eye.file"}
    return out


def cell_parameters(data: bytes, where: str = "config.toml") -> CellParameters:
    """The cell of a config copy's bytes, validated as ``servocell run`` did, files aside.

    Raises
    ------
    ConfigError
        The copy is not a valid cell file (not UTF-8 TOML, a value out of range),
        naming the field.
    """
    try:
        text = data.decode("utf-8").removeprefix("\ufeff")
    except UnicodeDecodeError as exc:
        raise ConfigError("CONFIG", "a UTF-8 TOML file", f"{where} ({exc})") from None
    given = parse_toml(text, "CONFIG", where, error=ConfigError)
    # a xacro model ran with --allow-xacro, or was refused before the run: described only
    cell = parse_cell(given, allow_xacro=True, check_files=False)
    return CellParameters(cell, given)


def parameter_record(
    data: bytes, copy_name: str = "config.toml", source: Path | str | None = None
) -> dict[str, Any]:
    """The JSON record of a config copy's parameters (see the module docstring).

    ``source``: the cell file the run read. Its calibration and hand-eye files
    (relative to it) then give the values they set (``from_files``,
    :func:`file_values`) and what the stages derive for an unset field (the angle of
    view from the file's focal length), as the run saw them.

    Returns
    -------
    dict
        ``format``, ``version``, ``copy`` (the copy's name), ``stages`` (those the cell
        runs) and ``sections``: per section ``section`` (``""``: top level), ``doc``,
        ``is_stage`` and ``rows`` of ``key``, ``path``, ``value`` (file unit, None
        unset), ``unit``, ``doc``, ``set`` and, for an unset field the stages derive,
        ``derived``; ``from_files`` (:func:`file_values`).
    """
    params = cell_parameters(data, copy_name)
    from_files: dict[str, dict[str, Any]] = {}
    if source is not None:
        ran = parse_cell(
            resolve_paths(params.given, Path(source).resolve().parent), allow_xacro=True
        )
        params.derived = _derived(ran)
        from_files = file_values(ran)
    sections = []
    for section, rows in params.rows.items():
        doc = (
            (SECTIONS[section].__doc__ or "").strip().splitlines()[0]
            if section
            else "name, seed and the stages run"
        )
        out_rows = []
        for f, value, is_set in rows:
            row = {
                "key": f.path.rpartition(".")[2],
                "path": f.path,
                "value": to_jsonable(value, f.path),
                "unit": f.unit,
                "doc": f.doc,
                "set": is_set,
            }
            if value is None and f.path in params.derived:
                row["derived"] = params.derived[f.path]
            out_rows.append(row)
        sections.append(
            {"section": section, "doc": doc, "is_stage": section in STAGES, "rows": out_rows}
        )
    return {
        "format": CELL_PARAMETERS_FORMAT,
        "version": 1,
        "copy": copy_name,
        "stages": list(params.cell.stages),
        "sections": sections,
        "from_files": from_files,
    }


def write_parameter_record(
    out_dir: Path | str, data: bytes, copy_name: str, source: Path | str | None = None
) -> None:
    """Write :func:`parameter_record` of the copy's bytes as ``out_dir/cell-parameters.json``."""
    record = parameter_record(data, copy_name, source)
    atomic_write_json(Path(out_dir) / CELL_PARAMETERS_FILE, record)
