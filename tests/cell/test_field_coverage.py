"""Every cell field reaches every stage that can use it (issue 15, item 5).

The fields come from the schema (:func:`servocell.config.fields.fields`); each is
changed alone to a valid nearby value (:func:`nearby`: a number x 1.1, another
choice, a list item changed, an unset field set), from a base cell with tiny study
settings. Per stage:

- SISO stages and the joint loop take only their parameters
  (:func:`~servocell.scenarios.cell_stages.stage_params`), so a field that leaves them unchanged
  cannot change the output; every field that changes them is run and the metrics
  compared exactly. A field changes the output <=> it is not in
  :data:`~servocell.scenarios.cell_stages.UNUSED` for the stage.
- The 6-DOF stages (seconds per run) take their parameters and the scene
  (:func:`~servocell.pipeline.scene.cell_scene`). One base run per stage on a scene that
  records which attributes the stage reads; a field is *read* by the stage if it
  changes its parameters or a scene attribute the stage read. Read <=> not listed
  unused. A few fields are then run and their output compared (short horizons).
- The union over the stages covers every field but the run-level ones
  (:data:`RUN_LEVEL`: they name and choose the stages, no stage reads them).
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import typing
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import pytest

from servocell.cell import Cell
from servocell.cell import model as m
from servocell.cell.model import STAGES
from servocell.cell.quantity import to_si
from servocell.cell.stage_specs import CameraAdjustmentSpec, JointLoopSpec, ToolManipulationSpec
from servocell.config import check_cell, parse_cell
from servocell.config.fields import fields
from servocell.config.file import to_file_dict, with_files
from servocell.pipeline.scene import CellScene, cell_scene
from servocell.scenarios.cell_stages import UNUSED, stage_params, stage_spec

# CasADi's interpreter, not generated C: every changed constant is a new build, and a C
# build takes 2-6 s (the interpreter gives the same results, slower per step)
# no C compiler (see above); the stages' figures skip their layout pass (metrics only)
pytestmark = [
    pytest.mark.filterwarnings("ignore::servocell.sim.codegen.CompilerFallbackWarning"),
    pytest.mark.usefixtures("interpreter_without_layout"),
]


SISO = ("joint_loop", "camera_adjustment", "tool_manipulation")
SIX_DOF = ("pipeline", "vs_6dof", "iso9283")

#: Fields of the run, not of a stage: the output names and which stages run.
RUN_LEVEL = frozenset({"name", "stages"})

#: Tiny study settings: short horizons, few dampings, few frames, one Monte Carlo cell.
TINY = {
    "joint_loop.horizon_s": 0.05,
    "joint_loop.quintic_duration_s": 0.05,
    # the reference point 5 deg inside the 120 deg view: the angle of view matters
    "camera_adjustment.phi_rad": math.radians(55.0),
    "camera_adjustment.horizon_s": 0.1,
    "camera_adjustment.zetas": (1.0, 0.7),
    "camera_adjustment.zeta_sweep": (0.9,),
    "camera_adjustment.noise_study_frames": (1, 4),
    "tool_manipulation.horizon_s": 0.1,
    "tool_manipulation.zetas": (1.0,),
    "tool_manipulation.controllers": ("feedforward_feedback", "switching"),
    "tool_manipulation.noise_study_frames": (2,),
    "pipeline.stage2_horizon_s": 0.1,
    "pipeline.stage3_settle_s": 0.1,
    "vs_6dof.horizon_s": 0.5,
    "iso9283.cells": 1,
    "iso9283.cycles": 2,
    "iso9283.stage3_settle_s": 0.2,
}
BASE = Cell().replace(**TINY)

#: Nearby values where the generic rule does not give a meaningful one (SI values).
SPECIAL: dict[str, Any] = {
    "name": "other",
    "stages": ("joint_loop",),
    "camera_robot.model": "ur5",
    "tool_robot.model": "ur5",
    "tool_robot.payload_kg": 1.0,
    # 1.1 x 2.5 m would put the target out of reach
    "tool_robot.base_xyz_m": (2.52, 0.0, 0.0),
    # 100 deg (by the angle or by the pitch): the SISO reference point at 55 deg starts
    # outside the view (x 1.1 changes nothing a stage reports while it stays inside)
    "camera.angle_of_view_rad": math.radians(100.0),
    "camera.pixel_pitch_m": 2.0 * 2.8e-3 * math.tan(math.radians(50.0)) / 1280,
    "camera.principal_point_px": (650.0, 520.0),
    "hand_eye.file": str(Path(__file__).parents[1] / "camera" / "data" / "hand_eye.yml"),
    "camera.file": str(Path(__file__).parents[1] / "camera" / "data" / "camera_info.yaml"),
    "stereo.file": str(Path(__file__).parents[1] / "camera" / "data" / "stereo.yml"),
}
#: A calibration file gives focal lengths in px: the cell needs the pitch beside it.
WITH_FILE_PITCH = {"camera.pixel_pitch_m": 7.4e-6}


def _field(path: str) -> dataclasses.Field:
    section, _, name = path.rpartition(".")
    cls = m.SECTIONS[section] if section else Cell
    return next(f for f in dataclasses.fields(cls) if f.name == name)


def _get(cell: Cell, path: str) -> Any:
    out: Any = cell
    for part in path.split(".") if path else ():
        out = getattr(out, part)
    return out


def _number(f: dataclasses.Field, v: float, integer: bool) -> float:
    """``v`` x 1.1 (an integer + 1; 0 -> 0.01), kept inside the field's range."""
    q = f.metadata["quantity"]
    lo = max((to_si(f, b) for b in (q["ge"], q["gt"]) if b is not None), default=-math.inf)
    hi = min((to_si(f, b) for b in (q["le"], q["lt"]) if b is not None), default=math.inf)
    for cand in (v + 1, v - 1) if integer else (v * 1.1, v / 1.1) if v else (0.01, -0.01):
        if lo < cand < hi or (cand in (lo, hi) and integer):
            return cand
    raise AssertionError(f"{f.name}: no nearby value of {v} in ({lo}, {hi})")


def _choices(tp: Any) -> tuple:
    if typing.get_origin(tp) is typing.Literal:
        return typing.get_args(tp)
    return sum((_choices(a) for a in typing.get_args(tp)), ())


def _limits(model: str) -> tuple[tuple[float, float], ...]:
    from servocell.robots.catalog import load_robot

    qlim = np.asarray(load_robot(model)[0].qlim, float)  # (6, 2) or (2, 6)
    rows = qlim if qlim.shape[-1] == 2 else qlim.T
    return tuple((float(a), float(b) * (0.9 if i == 0 else 1.0)) for i, (a, b) in enumerate(rows))


def nearby(cell: Cell, path: str) -> Any:
    """A valid value of ``path`` near the cell's (module docstring)."""
    if path in SPECIAL:
        return SPECIAL[path]
    f, v = _field(path), _get(cell, path)
    section, _, name = path.rpartition(".")
    cls = m.SECTIONS[section] if section else Cell
    tp = typing.get_type_hints(cls, vars(m))[name]
    if v is None:
        if name == "joint_limits_rad":
            return _limits(_get(cell, section).model)
        if name == "fv_m":
            return cell.camera.fu_m * 1.1
        raise AssertionError(f"{path}: unset by default, no value chosen for it")
    if isinstance(v, bool):
        return not v
    if isinstance(v, str):
        other = [c for c in _choices(tp) if c != v]
        assert other, f"{path}: no other choice"
        return other[0]
    if isinstance(v, (int, float)):
        return _number(f, v, isinstance(v, int))
    assert isinstance(v, tuple) and v, path
    first = v[0]
    if isinstance(first, str):  # a list of choices: another one first, or one fewer
        other = [c for c in _choices(tp) if c not in v]
        return (other[0], *v[1:]) if other else v[:-1]
    if isinstance(first, tuple):  # rows: the first row's first number
        return ((_number(f, first[0], isinstance(first[0], int)), *first[1:]), *v[1:])
    return (_number(f, first, isinstance(first, int)), *v[1:])


#: Fields only a URDF robot takes (refused with the base cell's built-in robots): their
#: reach of every stage is tested on a URDF cell in tests/test_urdf_stages.py.
URDF_ONLY = frozenset({"camera_robot.flange_link", "tool_robot.flange_link"})
PATHS = [info.cell_path for info in fields() if info.cell_path not in URDF_ONLY]


def _changed(path: str) -> Cell:
    """BASE with ``path`` changed; a calibration file's values taken (as load_cell does)."""
    if path in ("camera.file", "stereo.file"):
        return with_files(BASE.replace(**{path: nearby(BASE, path)}, **WITH_FILE_PITCH))
    return BASE.replace(**{path: nearby(BASE, path)})


CHANGED = {path: _changed(path) for path in PATHS}


def _listed_unused(stage: str, path: str) -> bool:
    unused = UNUSED[stage]
    return path in unused or path.split(".")[0] in unused


def _strip(value: Any) -> Any:
    """Metrics without the wall clock (the golden results drop the same keys)."""
    if isinstance(value, dict):
        return {k: _strip(v) for k, v in value.items() if k not in ("elapsed_s", "engine")}
    if isinstance(value, list):
        return [_strip(v) for v in value]
    return value


def _json(metrics: dict) -> str:
    return json.dumps(_strip(metrics), sort_keys=True, default=repr)


def _canonical(value: Any) -> Any:
    """Nested plain values of a scene attribute (arrays as lists: exact comparison)."""
    if isinstance(value, np.ndarray):
        return ("array", value.shape, value.tolist())
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        items = [(f.name, _canonical(getattr(value, f.name))) for f in dataclasses.fields(value)]
        return (type(value).__name__, *items)
    if isinstance(value, (list, tuple)):
        return tuple(_canonical(v) for v in value)
    if isinstance(value, float):
        return float(value)
    return value


#: The scene's derived objects (the cell itself is recorded field by field).
SCENE_FIELDS = [f.name for f in dataclasses.fields(CellScene) if f.name not in ("_cache", "cell")]


def _scene_values(cell: Cell) -> dict[str, Any]:
    scene = cell_scene(cell)
    return {name: _canonical(getattr(scene, name)) for name in SCENE_FIELDS}


def _params(cell: Cell, stage: str) -> dict[str, Any]:
    p = stage_params(cell, stage)
    if stage == "joint_loop":
        # the saturated step runs at least 3 s (a method constant); as long as the
        # step here: joint_loop.horizon_s still changes it, and the test stays short
        p["saturated_horizon_s"] = p["horizon_s"]
    return p


def _run_siso(stage: str, p: dict[str, Any]) -> dict:
    from servocell.scenarios import camera_adjustment, joint_loop_robot, tool_manipulation

    if stage == "joint_loop":
        r = joint_loop_robot.run_joint_loop(JointLoopSpec.from_mapping(p))
    elif stage == "camera_adjustment":
        r = camera_adjustment.run_case(
            CameraAdjustmentSpec.from_mapping(p), "cell-camera-adjustment"
        )
    else:
        r = tool_manipulation.run_tool(
            ToolManipulationSpec.from_mapping(p), "cell-tool-manipulation"
        )
    plt.close("all")
    return r.metrics


def test_nearby_values_are_valid_cells():
    """Every changed cell is a valid file (ranges, types, cross-field checks) and differs."""
    for path, cell in CHANGED.items():
        assert _get(cell, path) != _get(BASE, path), path
        parsed = parse_cell(to_file_dict(cell))  # ranges and types, as from a file
        assert _get(parsed, path) != _get(BASE, path), path
        check_cell(cell)


def test_unused_lists_name_cell_fields():
    """UNUSED names stages and cell sections / fields that exist (no stale entries)."""
    sections = {p.split(".")[0] for p in PATHS if "." in p}
    assert set(UNUSED) == set(STAGES)
    for stage, entries in UNUSED.items():
        for entry in entries:
            assert entry in PATHS or entry in sections, (stage, entry)
            assert entries[entry].strip(), (stage, entry)


@pytest.mark.parametrize("stage", SISO)
def test_siso_stage_output_changes_iff_field_used(stage):
    base_p = _params(BASE, stage)
    base = _json(_run_siso(stage, base_p))
    wrong = []
    for path in PATHS:
        p = _params(CHANGED[path], stage)
        changed = p != base_p and _json(_run_siso(stage, p)) != base
        if changed == _listed_unused(stage, path):
            wrong.append(
                f"{path}: changes the output but is listed unused"
                if changed
                else f"{path}: output unchanged but not listed unused"
            )
    assert not wrong, f"{stage}:\n" + "\n".join(wrong)


_READ: set[str] = set()
_READ_CELL: set[str] = set()


class _CellView:
    """A read-only view of a cell (or one of its sections) recording the field paths read."""

    __slots__ = ("_obj", "_path")

    def __init__(self, obj: Any, path: str = "") -> None:
        object.__setattr__(self, "_obj", obj)
        object.__setattr__(self, "_path", path)

    def __getattr__(self, name: str) -> Any:
        obj, path = object.__getattribute__(self, "_obj"), object.__getattribute__(self, "_path")
        value = getattr(obj, name)
        where = f"{path}.{name}" if path else name
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            return _CellView(value, where)
        # a method (Cell.replace, ...) reads the whole of what it is called on
        _READ_CELL.add(path if callable(value) else where)
        return value


class _RecordingScene(CellScene):
    """A CellScene that records which of its attributes, and which cell fields, a stage reads.

    Reads by :mod:`dataclasses` (``dataclasses.replace`` copying every field into a
    new scene, also a recording one) are not the stage's.
    """

    def __getattribute__(self, name: str) -> Any:
        value = object.__getattribute__(self, name)
        if not name.startswith("__") and sys._getframe(1).f_globals.get("__name__") != (
            "dataclasses"
        ):
            _READ.add(name)
            if name == "cell" and not isinstance(value, _CellView):
                return _CellView(value)
        return value


def _recording(scene: CellScene) -> _RecordingScene:
    return _RecordingScene(**{f.name: getattr(scene, f.name) for f in dataclasses.fields(scene)})


def _run_six_dof(stage: str, cell: Cell, scene: CellScene | None = None) -> dict:
    from servocell.scenarios import iso9283, pipeline, vs_6dof

    p = stage_spec(cell, stage)
    scene = cell_scene(cell) if scene is None else scene
    if stage == "pipeline":
        return pipeline.run_on(p, scene).metrics
    if stage == "vs_6dof":
        return vs_6dof.compare_laws(p, scene=scene).metrics
    return iso9283.run_on(p, scene).metrics


_BASE_RUNS: dict[str, tuple[str, frozenset[str], frozenset[str]]] = {}


def _base_run(stage: str) -> tuple[str, frozenset[str], frozenset[str]]:
    """The base output of a 6-DOF stage, the scene objects and the cell fields its run read."""
    if stage not in _BASE_RUNS:
        _READ.clear()
        _READ_CELL.clear()
        out = _json(_run_six_dof(stage, BASE, _recording(cell_scene(BASE))))
        _BASE_RUNS[stage] = out, frozenset(_READ & set(SCENE_FIELDS)), frozenset(_READ_CELL)
    return _BASE_RUNS[stage]


@pytest.mark.parametrize("stage", SIX_DOF)
def test_six_dof_stage_reads_field_iff_not_listed_unused(stage):
    _, read, read_cell = _base_run(stage)
    base_p, base_s = stage_params(BASE, stage), _scene_values(BASE)
    wrong = []
    for path in PATHS:
        cell = CHANGED[path]
        s = _scene_values(cell)
        via_scene = sorted(k for k in read if s[k] != base_s[k])
        via_cell = sorted(k for k in read_cell if _get(cell, k) != _get(BASE, k))
        via_params = sorted(k for k, v in stage_params(cell, stage).items() if base_p.get(k) != v)
        used = bool(via_scene or via_cell or via_params)
        if used == _listed_unused(stage, path):
            wrong.append(
                f"{path}: read ({via_params + via_scene + via_cell}) but listed unused"
                if used
                else f"{path}: not read but not listed unused"
            )
    assert not wrong, f"{stage}:\n" + "\n".join(wrong)


#: Fields run through a 6-DOF stage: their output must change (the input check says why).
OUTPUT_CHECKS = [
    ("pipeline", "camera.fu_m"),
    ("pipeline", "tool_robot.payload_kg"),  # the stage-3 diagram is rebuilt for it
    ("iso9283", "disturbances.tool_joint_rad"),
    # the real camera in the pipeline's images and measurement (issue 27, item 3)
    ("pipeline", "camera.distortion"),
    ("pipeline", "camera.read_noise_grey"),
    ("pipeline", "camera.latency_frames"),
    ("pipeline", "camera.calibration_error_pp_px"),
    ("pipeline", "lighting.noise_near_lamp_grey"),
    ("iso9283", "camera.distortion"),
    ("iso9283", "camera.read_noise_grey"),
    ("iso9283", "camera.latency_frames"),
    ("vs_6dof", "tool_robot.base_xyz_m"),
    ("vs_6dof", "hand_eye.error_m"),
    ("vs_6dof", "disturbances.tool_joint_rad"),
    ("vs_6dof", "control.wn_rad_s"),
    # the laws' frames see the lighting, and a true camera off its calibration
    ("vs_6dof", "lighting.noise_near_lamp_grey"),
    ("vs_6dof", "camera.calibration_error_pp_px"),
    ("vs_6dof", "camera.calibration_error_fu_rel"),
]


@pytest.mark.parametrize(("stage", "path"), OUTPUT_CHECKS)
def test_six_dof_output_changes(stage, path):
    assert not _listed_unused(stage, path)
    base = _base_run(stage)[0]
    assert _json(_run_six_dof(stage, CHANGED[path])) != base


def test_every_field_reaches_a_stage():
    """A field no stage uses is a defect (wire it or remove it)."""
    orphans = [
        p for p in PATHS if p not in RUN_LEVEL and all(_listed_unused(s, p) for s in STAGES)
    ]
    assert not orphans
    for p in RUN_LEVEL:
        assert all(_listed_unused(s, p) for s in STAGES), p
