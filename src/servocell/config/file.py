"""The configuration file of a cell: TOML <-> :class:`~servocell.cell.model.Cell`.

The file maps one to one onto the cell: a table per section, a key per field,
named as :func:`~servocell.cell.quantity.file_name` says (``phi_rad`` is
``phi_deg`` in the file). The pydantic models that validate it are generated from
the cell's dataclasses (:data:`CellConfig`), so the file, the schema and the cell
cannot drift apart. Validation is strict (``true`` is not 1, ``"7"`` is not a
number, ``7.0`` is not a whole number), with the field's range on every number;
the cross-field checks that need no model are in :func:`check_cell`, those that
need the robots and cameras in :mod:`servocell.preflight`. Every error is a
:class:`ConfigError` naming the field by its dotted file path.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, create_model

from servocell.cell import model as m
from servocell.cell.quantity import declared_range, file_name, from_si, significant, to_si
from servocell.errors import Described, InputError
from servocell.io import read_toml

__all__ = [
    "CellConfig",
    "ConfigError",
    "check_cell",
    "file_value",
    "load_cell",
    "parse_cell",
    "resolve_paths",
    "to_file_dict",
    "with_files",
]


class ConfigError(InputError):
    """A configuration field is invalid (message: ``field: expected X, got Y``)."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


def _number(tp: type, q: dict[str, Any]) -> Any:
    bounds = {k: q[k] for k in ("ge", "gt", "le", "lt") if q[k] is not None}
    return (
        Annotated[tp, Field(allow_inf_nan=False, **bounds)]
        if tp is float
        else Annotated[tp, Field(**bounds)]
    )


def _file_type(tp: Any, q: dict[str, Any], outer: bool = True) -> Any:
    """The pydantic type of a file value for a cell type (tuples become lists)."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        return _file_type(inner[0], q, outer) | None
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            item = _file_type(args[0], q, outer=False)
            lo, hi = q["min_items"], q["max_items"]
            return Annotated[list[item], Field(min_length=lo, max_length=hi)]
        item = _file_type(args[0], q, outer=False)
        n = len(args)
        return Annotated[list[item], Field(min_length=n, max_length=n)]
    if tp in (float, int):
        return _number(tp, q)
    return tp  # bool, str, Literal


def _section_model(cls: type, name: str) -> type[BaseModel]:
    hints = typing.get_type_hints(cls, vars(m))
    fields: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        q = f.metadata["quantity"]
        default = file_value(from_si(f, f.default))
        fields[file_name(f)] = (
            _file_type(hints[f.name], q),
            Field(default, description=_description(q)),
        )
    return create_model(name, __base__=_Strict, __doc__=cls.__doc__, **fields)


def _description(q: dict[str, Any]) -> str:
    unit = q["file_unit"] or q["unit"]
    return f"{q['doc']}{f' [{unit}]' if unit else ''}"


def file_value(value: Any) -> Any:
    """A cell value (file units already) as the file writes it: lists, 12 significant digits."""
    if isinstance(value, tuple):
        return [file_value(v) for v in value]
    if isinstance(value, float):
        return significant(value)
    return value


_SECTION_MODELS = {
    name: _section_model(cls, cls.__name__ + "Config") for name, cls in m.SECTIONS.items()
}


def _root_model() -> type[BaseModel]:
    fields: dict[str, Any] = {}
    for f in dataclasses.fields(m.Cell):
        if f.name in _SECTION_MODELS:
            sec = _SECTION_MODELS[f.name]
            fields[f.name] = (
                sec,
                Field(default_factory=sec, description=m.SECTIONS[f.name].__doc__),
            )
    q = {f.name: f.metadata["quantity"] for f in dataclasses.fields(m.Cell) if f.metadata}
    fields["name"] = (
        Annotated[str, Field(pattern=r"^[A-Za-z0-9_-]{1,40}$")],
        Field("cell", description=q["name"]["doc"]),
    )
    fields["seed"] = (_number(int, q["seed"]), Field(0, description=q["seed"]["doc"]))
    fields["stages"] = (
        Annotated[list[Literal[m.STAGES]], Field(min_length=1)],  # type: ignore[valid-type]
        Field(description=q["stages"]["doc"]),
    )
    return create_model("CellConfig", __base__=_Strict, __doc__=m.Cell.__doc__, **fields)


#: The pydantic model of a whole file (its JSON schema is ``servocell schema --json``).
CellConfig = _root_model()


def _to_cell(cfg: BaseModel) -> m.Cell:
    sections = {}
    for name, cls in m.SECTIONS.items():
        given = getattr(cfg, name)
        values = {}
        for f in dataclasses.fields(cls):
            key = file_name(f)
            if key in given.model_fields_set:
                values[f.name] = to_si(f, _tupled(getattr(given, key)))
        sections[name] = cls(**values)
    return m.Cell(
        name=cfg.name, seed=cfg.seed, stages=tuple(dict.fromkeys(cfg.stages)), **sections
    )


def _tupled(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_tupled(v) for v in value)
    return value


#: The command a cell runs with, as the refusal of a xacro model names it.
RUN_COMMAND = "servocell run CELL.toml"

#: Keys of the configuration files before the typed cell, and where they went.
MOVED = {
    "camera.frames_to_average": "camera_adjustment.noise_study_frames and "
    "tool_manipulation.noise_study_frames",
    "tool": "tool_manipulation",
    "joint_loop.robot": "tool_robot.model",
    "joint_loop.robot_file": "tool_robot.model",
    "joint_loop.tau_s": "control.tau_in_s",
    "camera_adjustment.wn_rad_s": "control.wn_rad_s",
    "camera_adjustment.tau_in_s": "control.tau_in_s",
    "pipeline.baseline_m": "stereo.baseline_m",
    "pipeline.compliance_deg": "disturbances.camera_joint_deg",
    "pipeline.tool_disturbance_deg": "disturbances.tool_joint_deg",
    "pipeline.frame_rate_hz": "camera.frame_rate_hz",
    "pipeline.feature_threshold_px": "goals.feature_threshold_px",
    "pipeline.wn_rad_s": "control.wn_rad_s",
    "pipeline.zeta": "control.zeta",
    "pipeline.hand_eye_error_mm": "hand_eye.error_mm",
    "pipeline.hand_eye_error_deg": "hand_eye.error_deg",
    "vs_6dof.frames_averaged": "camera.frames_averaged",
    "vs_6dof.sigma_grey": "camera.read_noise_grey",
    "vs_6dof.latency_frames": "camera.latency_frames",
    "iso9283.target_ap_mm": "goals.iso_ap_mm",
    "iso9283.target_rp_mm": "goals.iso_rp_mm",
}


def _describe_error(err: dict[str, Any]) -> ConfigError:
    loc = ".".join(str(p) for p in err["loc"])
    field = loc or "config"
    if err["type"] == "extra_forbidden":
        moved = MOVED.get(loc) or MOVED.get(loc.split(".")[0] if "." not in loc else "")
        if moved:
            return ConfigError(field, f"no such field (it moved to {moved})", err.get("input"))
    expected = {
        "missing": "a value (the field is required)",
        "extra_forbidden": "no such field (check the spelling against `servocell schema`)",
    }.get(err["type"], err["msg"][0].lower() + err["msg"][1:] if err["msg"] else "a valid value")
    return ConfigError(field, expected, err.get("input", "nothing"))


def parse_cell(
    data: Any,
    *,
    allow_xacro: bool = False,
    command: str = RUN_COMMAND,
    check_files: bool = True,
) -> m.Cell:
    """Validate an already-parsed configuration (a dict) into a :class:`Cell`.

    Parameters
    ----------
    data : dict
        The file's tables.
    allow_xacro : bool
        Accept a ``*.xacro`` robot model (:func:`check_cell`): the choice of whoever
        runs the cell, never of the file.
    command : str
        The command whose ``--allow-xacro`` the refusal of a xacro model names.
    check_files : bool
        Open and check the files the cell names (``hand_eye.file``, robot model
        files; :func:`check_cell`) and take the camera's values from ``camera.file``
        or ``stereo.file`` (:func:`with_files`). ``False`` validates the schema, types, ranges and
        cross-field rules only, opening and stat'ing nothing: for a file that is only
        described (the run's record of its parameters, :mod:`servocell.config.record`),
        never run.

    Raises
    ------
    ConfigError
        Naming the first invalid field by its dotted file path.
    """
    if not isinstance(data, dict):
        raise ConfigError("config", "a table of fields", type(data).__name__)
    try:
        cfg = CellConfig.model_validate(data)
    except ValidationError as exc:
        raise _describe_error(exc.errors(include_url=False)[0]) from None
    _refuse_given_twice(cfg)
    cell = _to_cell(cfg)
    if check_files:
        cell = with_files(cell)
    check_cell(cell, allow_xacro=allow_xacro, command=command, check_files=check_files)
    return cell


#: The ``[camera]`` keys a calibration file (``camera.file``, ``stereo.file``) sets.
FILE_CAMERA_KEYS = ("resolution_px", "fu_m", "fv_m", "principal_point_px", "skew", "distortion")

#: The path fields of a cell file, ``(section, key)``: relative to the file's folder.
PATH_FIELDS = (
    ("camera_robot", "model"),
    ("tool_robot", "model"),
    ("camera", "file"),
    ("stereo", "file"),
    ("hand_eye", "file"),
)

#: The suffixes of a robot ``model`` that is a file (anything else is a built-in name).
ROBOT_FILE_SUFFIXES = (".toml", ".urdf", ".xacro")


def _refuse_given_twice(cfg: BaseModel) -> None:
    """A value given both by a calibration file and beside it is refused, naming both."""
    hand_eye = cfg.hand_eye.model_fields_set
    if "file" in hand_eye and hand_eye & {"xyz_m", "rpy_deg"}:
        raise ConfigError(
            "hand_eye.file",
            "a file or hand_eye.xyz_m / rpy_deg, not both (the file gives the mounting)",
            cfg.hand_eye.file,
        )
    camera, stereo = cfg.camera.model_fields_set, cfg.stereo.model_fields_set
    # with a file the focal lengths and the width give the angle of view
    beside = [f"camera.{k}" for k in (*FILE_CAMERA_KEYS, "angle_of_view_deg") if k in camera]
    if "file" in stereo:
        both = ["stereo.baseline_m"] * ("baseline_m" in stereo)
        both += ["camera.file"] * ("file" in camera) + beside
        if both:
            raise ConfigError(
                "stereo.file",
                f"a stereo calibration file or {', '.join(both)}, not both (the file gives "
                "the baseline and both cameras)",
                cfg.stereo.file,
            )
    if "file" in camera and beside:
        raise ConfigError(
            "camera.file",
            f"a calibration file or {', '.join(beside)}, not both (the file gives them)",
            cfg.camera.file,
        )


def resolve_paths(data: Any, base_dir: Path | str) -> Any:
    """The file tables with each relative path field joined to ``base_dir`` (a copy).

    The path fields are :data:`PATH_FIELDS` (a robot ``model`` only when it names a
    file: a :data:`ROBOT_FILE_SUFFIXES` suffix); absolute paths and values that are no
    string are left as they are (the schema refuses the latter).

    Parameters
    ----------
    data : dict
        A cell file's tables, as parsed.
    base_dir : path-like
        The folder of the file the tables were read from.
    """
    if not isinstance(data, dict):
        return data
    out = dict(data)
    for section, key in PATH_FIELDS:
        table = out.get(section)
        value = table.get(key) if isinstance(table, dict) else None
        if not isinstance(value, str) or not value or Path(value).is_absolute():
            continue
        if key == "model" and Path(value).suffix not in ROBOT_FILE_SUFFIXES:
            continue
        out[section] = {**table, key: str(Path(base_dir) / value)}
    return out


def load_cell(path: Path | str, *, allow_xacro: bool = False) -> m.Cell:
    """Read and validate a TOML cell file (see :func:`parse_cell`).

    Its relative paths (robot model files, ``camera.file``, ``stereo.file``,
    ``hand_eye.file``) are relative to the file's folder (:func:`resolve_paths`); the
    cell holds them resolved.
    """
    data = read_toml(path, "CONFIG", error=ConfigError, readable="a readable UTF-8 TOML file")
    return parse_cell(resolve_paths(data, Path(path).resolve().parent), allow_xacro=allow_xacro)


def _load_file(field: str, what: str, load: Any, path: str) -> Any:
    """``load(path)``, its error re-raised as the cell field's (the file's key kept)."""
    if not path:
        raise ConfigError(field, f"a {what} file path", path)
    try:
        return load(path)
    except InputError as err:
        from servocell.camera.calibration_text import shown

        where = shown(path) if err.field == "path" else err.field
        # the file's key and range in the message, the user's field as the field
        raise ConfigError(
            field, f"a usable {what} file ({where}: {err.expected})", err.got
        ) from None


def with_files(cell: m.Cell) -> m.Cell:
    """The cell with the values its calibration files give (``stereo.file``, ``camera.file``).

    ``load_cell`` and ``parse_cell`` apply it; a cell built in Python that names a file
    needs it before it runs (:func:`check_cell` refuses one whose fields are not the
    file's). The focal lengths are the file's (px) times ``camera.pixel_pitch_m``,
    held to the ranges of ``camera.fu_m`` and ``camera.fv_m``.

    Raises
    ------
    ConfigError
        ``camera.file`` / ``stereo.file`` for a file refused (its key in the message),
        ``camera.pixel_pitch_m`` when it is unset.
    """
    from servocell.camera.calibration_text import shown
    from servocell.camera.cell_calibration import load_cell_camera, load_cell_stereo

    cam, changes = cell.camera, {}
    if cell.stereo.file is not None:
        source, path = "stereo.file", cell.stereo.file
        rig = _load_file(source, "stereo calibration", load_cell_stereo, path)
        got, changes["stereo.baseline_m"] = rig.camera, rig.baseline_m
    elif cam.file is not None:
        source, path = "camera.file", cam.file
        got = _load_file(source, "calibration", load_cell_camera, path)
    else:
        return cell
    pitch = cam.pixel_pitch_m
    if pitch is None:
        raise ConfigError(
            "camera.pixel_pitch_m",
            f"a pixel pitch, m: {source} gives the focal lengths in px (fu_m = fx * "
            "pixel_pitch_m, fv_m = fy * pixel_pitch_m)",
            Described("nothing"),
        )
    for name, px, key in (("fx", got.fx_px, "fu_m"), ("fy", got.fy_px, "fv_m")):
        rng = declared_range(m.Camera, key, "camera")
        if px * pitch not in rng:
            raise ConfigError(
                source,
                f"a focal length {name} of {shown(path)} that, times camera.pixel_pitch_m "
                f"= {pitch:g} m, is {rng.describe()}",
                Described(f"{name} = {px:g} px: {px * pitch:g} m"),
            )
    changes.update(
        {
            "camera.resolution_px": got.resolution_px,
            "camera.fu_m": got.fx_px * pitch,
            "camera.fv_m": got.fy_px * pitch,
            "camera.principal_point_px": got.principal_point_px,
            "camera.skew": got.skew_px,
            "camera.distortion": got.distortion,
        }
    )
    return cell.replace(**changes)


def xacro_refused(command: str) -> str:
    """Why a cell's *.xacro robot model is refused without the opt-in of ``command``."""
    return (
        "a built-in model, a DH table *.toml or a plain *.urdf file: a *.xacro file is a "
        "program that runs code from the file, expanded only when whoever runs the cell "
        f"says so (`{command} --allow-xacro`); or expand it yourself "
        "(`xacro FILE.xacro > FILE.urdf`) and name the *.urdf"
    )


def to_file_dict(cell: m.Cell) -> dict[str, Any]:
    """The cell as the file's tables (file names and units; ``None`` fields left out)."""
    out: dict[str, Any] = {"name": cell.name, "seed": cell.seed, "stages": list(cell.stages)}
    for name in m.SECTIONS:
        sec = getattr(cell, name)
        table = {}
        for f in dataclasses.fields(sec):
            value = getattr(sec, f.name)
            if f.name in _given_by_a_file(cell, name):
                continue  # written once: by the file
            if value is not None:
                table[file_name(f)] = file_value(from_si(f, value))
        out[name] = table
    return out


def _given_by_a_file(cell: m.Cell, section: str) -> tuple[str, ...]:
    """The fields (cell names) of ``section`` that a calibration file of the cell gives."""
    if section == "hand_eye" and cell.hand_eye.file is not None:
        return ("xyz_m", "rpy_rad")
    if section == "camera" and (cell.camera.file or cell.stereo.file) is not None:
        return FILE_CAMERA_KEYS
    if section == "stereo" and cell.stereo.file is not None:
        return ("baseline_m",)
    return ()


def _path(section: str, cls: type, name: str) -> str:
    f = next(f for f in dataclasses.fields(cls) if f.name == name)
    return f"{section}.{file_name(f)}"


def _not_collinear(points: tuple, field: str, count: str) -> None:
    p = np.asarray(points, float)
    if np.linalg.matrix_rank(p - p.mean(axis=0), tol=1e-6) < 2:
        raise ConfigError(field, f"{count} points not on one line", [list(r) for r in points])


def check_cell(
    cell: m.Cell,
    *,
    allow_xacro: bool = False,
    command: str = RUN_COMMAND,
    check_files: bool = True,
) -> None:
    """The cross-field checks that need no robot or camera model.

    Parameters
    ----------
    cell : Cell
    allow_xacro : bool
        Accept a ``*.xacro`` robot model (``camera_robot.model``, ``tool_robot.model``).
        Without it one is refused: a xacro file is a program, and expanding it runs
        code from the file (confined: :mod:`servocell.robots.xacro_sandbox`).
    command : str
        The command whose ``--allow-xacro`` that refusal names (``servocell sweep
        SWEEP.toml`` for a sweep's cell).
    check_files : bool
        Load ``hand_eye.file``, ``camera.file`` and ``stereo.file`` (the camera's
        fields must be the file's: :func:`with_files`) and require the robot model
        files to exist. ``False`` checks only what the text says (a model file's
        suffix), opening nothing.

    Raises
    ------
    ConfigError
        Naming the field (dotted file path).
    """
    if cell.hand_eye.file is not None and check_files:
        from servocell.camera.hand_eye_file import load_hand_eye

        _load_file("hand_eye.file", "hand-eye calibration", load_hand_eye, cell.hand_eye.file)
    if check_files and with_files(cell) != cell:
        source = "stereo.file" if cell.stereo.file is not None else "camera.file"
        raise ConfigError(
            source,
            "a cell whose camera fields are the file's (load_cell applies the file; a cell "
            "built in Python: servocell.config.file.with_files(cell))",
            getattr(cell, source.split(".")[0]).file,
        )
    cam = cell.camera
    if cam.pixel_pitch_m is not None and cam.angle_of_view_rad is not None:
        raise ConfigError(
            "camera.angle_of_view_deg",
            "unset when camera.pixel_pitch_m is set (the pitch, resolution and fu_m "
            "give the angle of view)",
            f"{math.degrees(cam.angle_of_view_rad):g} with pixel_pitch_m = {cam.pixel_pitch_m:g}",
        )
    if cam.principal_point_px is not None:
        w, h = cam.resolution_px
        u0, v0 = cam.principal_point_px
        if not (0 < u0 < w and 0 < v0 < h):
            raise ConfigError(
                "camera.principal_point_px", f"a point inside the {w} x {h} image", [u0, v0]
            )
    from servocell.robots.catalog import BUILTIN

    for section in ("camera_robot", "tool_robot"):
        spec = getattr(cell, section).model
        if spec not in BUILTIN:
            path = Path(spec)
            if path.suffix not in (".toml", ".urdf", ".xacro") or (
                check_files and not path.is_file()
            ):
                raise ConfigError(
                    f"{section}.model",
                    f"one of {', '.join(BUILTIN)} or an existing DH table *.toml or "
                    "*.urdf / *.xacro file (relative to the cell file)",
                    spec,
                )
            if path.suffix == ".xacro" and not allow_xacro:
                raise ConfigError(f"{section}.model", xacro_refused(command), spec)
        flange = getattr(cell, section).flange_link
        if flange is not None and Path(spec).suffix not in (".urdf", ".xacro"):
            raise ConfigError(
                f"{section}.flange_link",
                f"unset for {section}.model = {spec!r} (a built-in robot or DH table's "
                "flange is its last DH frame; flange_link names a link of a URDF file)",
                flange,
            )
        lim = getattr(cell, section).joint_limits_rad
        if lim is not None:
            for i, (lo, hi) in enumerate(lim):
                if not lo < hi:
                    raise ConfigError(
                        f"{section}.joint_limits_deg.{i}",
                        "lower < upper",
                        [math.degrees(lo), math.degrees(hi)],
                    )
    _not_collinear(cell.tool_robot.markers_m, "tool_robot.markers_m", "3 or more")
    _not_collinear(cell.reference.points_m, "reference.points_m", "4 or more")
    lo, hi = cell.lighting.noise_range_grey
    if not lo <= hi:
        raise ConfigError("lighting.noise_range_grey", "lowest <= highest", [lo, hi])
    lo, hi = cell.pipeline.elevation_range_rad
    if not lo < hi:
        raise ConfigError(
            "pipeline.elevation_range_deg",
            "lowest < highest",
            [math.degrees(lo), math.degrees(hi)],
        )
    t = cell.tool_manipulation
    if t.L_t_m >= t.L_m:
        raise ConfigError(
            "tool_manipulation.L_t_m", f"a tool shorter than L_m = {t.L_m:g}", t.L_t_m
        )
    c = cell.camera_adjustment
    if c.tau_out_s <= cell.control.tau_in_s:
        raise ConfigError(
            "camera_adjustment.tau_out_s",
            f"an outer loop slower than the inner one (> control.tau_in_s = "
            f"{cell.control.tau_in_s:g})",
            c.tau_out_s,
        )
    h = cell.vs_6dof.horizon_s
    if abs(round(h / 0.01) * 0.01 - h) > 1e-9:
        raise ConfigError("vs_6dof.horizon_s", "a multiple of 0.01 s", h)
