"""Every stage spec field is a cell field path (or a declared method constant), issue 26.

The paths are checked against the dataclass fields of :mod:`servocell.cell.model`
(walked, not looked up on an instance), and a field taken from one path as it
stands must keep that field's name and hold its value unchanged, on the default
cell and on a cell where that field alone was changed.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from servocell.cell import Cell
from servocell.cell.model import SECTIONS, STAGES
from servocell.cell.specs import StageSpec, cell_paths, cell_value, method_reason
from servocell.cell.stage_specs import STAGE_SPECS, Iso9283Spec, JointLoopSpec, PipelineSpec
from servocell.errors import InputError
from servocell.scenarios.cell_stages import UNUSED, stage_params, stage_spec

SPECS = sorted(STAGE_SPECS.items())


def _cell_paths() -> set[str]:
    """Every field path of the cell data model: ``seed``, ``camera.frame_noise_m``, ..."""
    paths = set()
    for f in dataclasses.fields(Cell):
        if f.name in SECTIONS:
            paths |= {f"{f.name}.{g.name}" for g in dataclasses.fields(SECTIONS[f.name])}
        else:
            paths.add(f.name)
    return paths


PATHS = _cell_paths()


def _as_is(f: dataclasses.Field) -> bool:
    """A field that is one cell field's value as it stands (no rule of the method)."""
    return len(cell_paths(f)) == 1 and method_reason(f) is None


def _other(value):
    """A value of the same type that differs from ``value`` (``None``: no such value here)."""
    if isinstance(value, bool):
        return not value
    if isinstance(value, (int, float)):
        return value * 1.5 + 1
    if isinstance(value, str):
        return value + "-other"
    if isinstance(value, tuple) and value:
        return (_other(value[0]), *value[1:])
    return None


@pytest.mark.parametrize(("stage", "spec"), SPECS)
def test_every_spec_field_is_a_cell_field_path_or_a_method_constant(stage, spec):
    assert spec.STAGE == stage and stage in STAGES
    for f in dataclasses.fields(spec):
        paths, why = cell_paths(f), method_reason(f)
        assert paths or why, f"{spec.__name__}.{f.name}: neither a cell path nor a method constant"
        for path in paths:
            assert path in PATHS, f"{spec.__name__}.{f.name}: {path} is no Cell field"
        if why is not None:
            assert why.strip(), f"{spec.__name__}.{f.name}: an empty reason"
        if not paths:  # a method constant carries its value
            assert f.default is not dataclasses.MISSING, f"{spec.__name__}.{f.name}"
        if _as_is(f):  # one name per quantity: the cell's
            assert f.name == paths[0].rsplit(".", 1)[-1], (spec.__name__, f.name, paths[0])


@pytest.mark.parametrize(("stage", "spec"), SPECS)
def test_a_field_from_one_cell_field_holds_its_value(stage, spec):
    base = Cell()
    built = spec.from_cell(base)
    assert stage_spec(base, stage) == built
    checked = 0
    for f in dataclasses.fields(spec):
        if not _as_is(f):
            continue
        (path,) = cell_paths(f)
        assert getattr(built, f.name) == cell_value(base, path), (f.name, path)
        other = _other(cell_value(base, path))
        if other is None:
            continue
        changed = spec.from_cell(base.replace(**{path: other}))
        assert getattr(changed, f.name) == other, (f.name, path)
        checked += 1
    assert checked >= 3  # the check ran on the stage's fields


@pytest.mark.parametrize(("stage", "spec"), SPECS)
def test_the_record_is_json_and_gives_the_spec_back(stage, spec):
    built = spec.from_cell(Cell())
    record = built.as_record()
    assert record == stage_params(Cell(), stage)
    assert json.loads(json.dumps(record)) == record
    assert spec.from_mapping(record) == built
    assert spec.from_mapping(json.loads(json.dumps(record))) == built
    with pytest.raises(dataclasses.FrozenInstanceError):
        built.seed = 1  # type: ignore[misc]


def test_a_mapping_left_short_takes_the_default_cells_values():
    spec = Iso9283Spec.from_mapping({"cells": 2})
    assert spec == Iso9283Spec.from_cell(Cell()).replace(cells=2)
    # a field derived by a rule of the method has no default: it must be given
    with pytest.raises(InputError, match="quintic_horizon_s"):
        JointLoopSpec.from_mapping({})


def test_file_unit_keys_are_converted_as_the_run_functions_did():
    deg = [30.0, 60.0, -45.0, 15.0, 45.0, 90.0]
    spec = JointLoopSpec.from_mapping(
        {"q_target_deg": deg, "quintic_horizon_s": 1.5, "saturated_horizon_s": 3.0}
    )
    assert np.array_equal(np.asarray(spec.q_target_rad), np.deg2rad(deg))  # same bits
    iso = Iso9283Spec.from_mapping({"target_ap_mm": 0.1, "rated_rp_mm": 0.06})
    assert iso.iso_ap_m == 0.1 * 1e-3 and iso.rated_rp_m == 0.06 * 1e-3
    assert isinstance(PipelineSpec.from_mapping({"stage2_horizon_s": 2}).stage2_horizon_s, float)


def test_an_unknown_key_is_refused_with_the_expected_keys():
    with pytest.raises(InputError) as err:
        PipelineSpec.from_mapping({"seed": 1, "stage2_horizon": 2.0})
    assert "stage2_horizon" in err.value.field
    assert err.value.expected == f"one of {sorted(PipelineSpec.field_names())}"
    with pytest.raises(InputError, match=r"renamed to tau_in_s"):
        JointLoopSpec.from_mapping({"tau_s": 0.01})
    with pytest.raises(InputError, match="one key for the field"):
        Iso9283Spec.from_mapping({"iso_ap_m": 1e-4, "target_ap_mm": 0.1})
    with pytest.raises(InputError) as err:
        PipelineSpec.from_cell(Cell()).replace(seed=2, horizon_s=1.0)
    assert err.value.got == ["horizon_s"]
    assert PipelineSpec.from_cell(Cell()).replace(seed=2).seed == 2


def test_the_base_class_has_no_fields():
    assert dataclasses.fields(StageSpec) == ()


#: Fields a spec holds only to check them before the run: UNUSED lists what leaves the
#: results unchanged (the field-coverage test), and these do.
CHECKED_ONLY = {("joint_loop", "tool_robot.joint_limits_rad")}


#: Cell fields (or whole sections) a spec reads only under a setting the default cell
#: lacks: UNUSED lists them (the field-coverage test changes them on the default cell),
#: and the spec must then ignore them. (stage, path or section) -> (a field of it, a
#: value, the setting that makes the stage read it).
READ_WHEN = {
    ("camera_adjustment", "camera.resolution_px"): (
        "camera.resolution_px",
        (640, 480),
        {"camera.pixel_pitch_m": 5e-6},
    ),
    ("camera_adjustment", "camera_robot"): (
        "camera_robot.payload_kg",
        3.5,
        {"camera_adjustment.inner_loop": "joint"},
    ),
    ("camera_adjustment", "disturbances"): (
        "disturbances.link_mass_error",
        0.05,
        {"camera_adjustment.inner_loop": "joint"},
    ),
    ("tool_manipulation", "camera.resolution_px"): (
        "camera.resolution_px",
        (640, 480),
        {"camera.pixel_pitch_m": 5e-6},
    ),
    ("tool_manipulation", "tool_robot"): (
        "tool_robot.payload_kg",
        3.5,
        {"tool_manipulation.inner_loop": "joint"},
    ),
    ("tool_manipulation", "disturbances"): (
        "disturbances.link_mass_error",
        0.05,
        {"tool_manipulation.inner_loop": "joint"},
    ),
}


#: Cell fields a spec reads for its figures' titles only (UNUSED: not a model quantity).
TITLE_ONLY = {"name"}


def _read_when(stage: str, path: str) -> bool:
    return (stage, path) in READ_WHEN or (stage, path.split(".")[0]) in READ_WHEN


@pytest.mark.parametrize(("stage", "listed"), sorted(READ_WHEN))
def test_a_field_read_under_a_setting_is_ignored_without_it(stage, listed):
    field, value, setting = READ_WHEN[(stage, listed)]
    assert listed in UNUSED[stage]  # not stale
    spec = STAGE_SPECS[stage]
    base = Cell()
    assert spec.from_cell(base.replace(**{field: value})) == spec.from_cell(base)
    on = base.replace(**setting)
    assert spec.from_cell(on.replace(**{field: value})) != spec.from_cell(on)


@pytest.mark.parametrize(("stage", "spec"), SPECS)
def test_no_field_a_spec_reads_is_listed_unused(stage, spec):
    """The spec and :data:`UNUSED` agree: a cell field the stage's spec is built from is used."""
    unused = UNUSED[stage]
    assert all(path in unused for s, path in CHECKED_ONLY if s == stage)  # not stale
    for f in dataclasses.fields(spec):
        for path in set(cell_paths(f)) - {p for s, p in CHECKED_ONLY if s == stage}:
            if _read_when(stage, path) or path in TITLE_ONLY:
                continue
            section = path.split(".")[0]
            assert path not in unused and (section not in unused or "." not in path), (
                f"{spec.__name__}.{f.name} reads {path}, listed unused for {stage}"
            )
