"""Every stage runs with a URDF robot (issue 27, item 1), on short horizons.

The robot is the UR5 of examples/robots/ur5 (a published URDF: general joint
placements, axes along y and z, two leaf links). The cell is examples/ur5_cell.toml
with the tool robot (or the camera robot, for the camera stage) replaced by it.
"""

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest

from servocell.config import ConfigError, check_cell, load_cell
from servocell.pipeline.scene import cell_scene
from servocell.preflight import preflight
from servocell.robots import load_urdf
from servocell.userrun import scenarios_for

ROOT = Path(__file__).resolve().parents[1]
URDF = str(ROOT / "examples" / "robots" / "ur5" / "ur5_robot.urdf")

#: Short horizons (each stage's test well under 30 s on one core).
SHORT = {
    "target.start_offset_m": (0.0, 0.0, 0.05),
    "camera.frame_rate_hz": 50.0,
    "pipeline.stage2_horizon_s": 0.3,
    "pipeline.stage3_settle_s": 0.3,
    "camera_adjustment.horizon_s": 0.5,
    "camera_adjustment.zetas": (1.0,),
    "camera_adjustment.zeta_sweep": (1.0,),
    "camera_adjustment.noise_study_frames": (1,),
    "camera_adjustment.inner_loop": "joint",
    "tool_manipulation.horizon_s": 0.5,
    "tool_manipulation.zetas": (1.0,),
    "tool_manipulation.noise_study_frames": (1,),
    "tool_manipulation.inner_loop": "joint",
    "joint_loop.horizon_s": 0.3,
    "vs_6dof.horizon_s": 0.5,
    "iso9283.cells": 1,
    "iso9283.cycles": 2,
    "iso9283.cube_size_m": 0.1,
    "iso9283.stage3_settle_s": 0.2,
}


@pytest.fixture(scope="module")
def cell():
    base = load_cell(ROOT / "examples" / "ur5_cell.toml")
    return base.replace(**{"tool_robot.model": URDF, **SHORT})


def _run(cell, stage: str, **changes):
    c = cell.replace(stages=(stage,), **changes)
    check_cell(c)
    preflight(c)
    (scenario,) = scenarios_for(c)
    try:
        return scenario().metrics
    finally:
        plt.close("all")


def _finite(metrics) -> bool:
    """Every number in the metrics is finite (none is NaN or inf)."""
    if isinstance(metrics, dict):
        return all(_finite(v) for v in metrics.values())
    if isinstance(metrics, list | tuple):
        return all(_finite(v) for v in metrics)
    if isinstance(metrics, float):
        return bool(np.isfinite(metrics))
    return True


def test_the_scene_robot_carries_the_cells_base_and_tool_point(cell):
    """A URDF robot's base and tool were dropped (a dataclass replace of a Pinocchio model)."""
    scene = cell_scene(cell)
    robot = scene.tool_robot
    bare = load_urdf(URDF)
    q = np.array([0.3, -1.1, 1.4, -0.6, 1.2, 0.4])
    expected = scene.tool_base @ bare.fkine(q) @ scene.tool_flange_tool
    np.testing.assert_allclose(robot.fkine(q), expected, atol=1e-12)
    # and the cell's target is reachable by it (the preflight asked today: it was not)
    q_t = robot.ikine(scene.tool_target)[0]
    np.testing.assert_allclose(robot.fkine(q_t), scene.tool_target, atol=1e-9)


def test_the_pipeline_runs_with_a_urdf_tool_robot(cell):
    m = _run(cell, "pipeline")
    assert _finite(m)
    # servoed from the 0.05 m start offset to within 1 mm in the short 0.3 s settle
    assert abs(m["stage3_tool_position_error_m"]) < 1e-3


def test_vs_6dof_runs_with_a_urdf_tool_robot(cell):
    m = _run(cell, "vs_6dof")
    assert _finite(m) and m["runs"]


def test_vs_6dof_runs_with_a_urdf_camera_robot(cell):
    """Eye-in-hand on the URDF (vs_6dof refused it: "robot: expected a DHRobot")."""
    # the UR5 reaches ~0.85 m: its base 0.6 m from the stage-1 start viewpoint
    m = _run(
        cell,
        "vs_6dof",
        **{
            "camera_robot.model": URDF,
            "camera_robot.base_xyz_m": (0.75, -0.4, 0.2),
            "camera_robot.payload_kg": 1.0,
        },
    )
    assert _finite(m) and m["runs"]


def test_iso9283_runs_with_a_urdf_tool_robot_and_calibrates_it(cell):
    m = _run(cell, "iso9283")
    assert _finite(m)
    # the calibrated side is the URDF placement-error calibration
    assert set(m["verdict"]) == {"robot alone", "robot alone, calibrated", "visual servoing"}


def test_joint_loop_runs_with_a_urdf_robot(cell):
    m = _run(cell, "joint_loop")
    assert _finite(m) and m["runs"]


def test_tool_manipulation_joint_inner_loop_runs_with_a_urdf_tool_robot(cell):
    m = _run(cell, "tool_manipulation")
    assert _finite(m) and m["runs"]


def test_camera_adjustment_joint_inner_loop_runs_with_a_urdf_camera_robot(cell):
    m = _run(cell, "camera_adjustment", **{"camera_robot.model": URDF})
    assert _finite(m) and m["runs"]


def test_the_flange_link_names_another_leaf_of_the_urdf(cell):
    """ee_link (the UR's other leaf) is turned from tool0: the tool point moves with it."""
    c = cell.replace(**{"tool_robot.flange_link": "ee_link"})
    check_cell(c)
    preflight(c)
    a, b = cell_scene(cell).tool_robot, cell_scene(c).tool_robot
    assert (a.tip, b.tip) == ("tool0", "ee_link")
    q = np.array([0.3, -1.1, 1.4, -0.6, 1.2, 0.4])
    assert not np.allclose(a.fkine(q), b.fkine(q), atol=1e-6)


def test_a_flange_link_on_a_built_in_robot_is_refused(cell):
    c = cell.replace(**{"camera_robot.flange_link": "tool0"})
    with pytest.raises(ConfigError) as info:
        check_cell(c)
    assert info.value.field == "camera_robot.flange_link"
    assert "irb4600" in info.value.expected


def test_an_unknown_flange_link_is_refused_before_anything_runs(cell):
    c = cell.replace(stages=("pipeline",), **{"tool_robot.flange_link": "gripper"})
    with pytest.raises(ConfigError) as info:
        preflight(c)
    assert info.value.field == "tool_robot.flange_link"
    assert "tool0" in info.value.expected and info.value.got == "gripper"


def test_a_flange_link_no_joint_moves_is_refused(cell):
    c = cell.replace(stages=("pipeline",), **{"tool_robot.flange_link": "base_link"})
    with pytest.raises(ConfigError) as info:
        preflight(c)
    assert info.value.field == "tool_robot.flange_link"
    assert "every joint" in info.value.expected


@pytest.mark.parametrize(
    ("stage", "field"),
    [
        ("joint_loop", "tool_robot.flange_link"),
        ("camera_adjustment", "camera_robot.flange_link"),
        ("tool_manipulation", "tool_robot.flange_link"),
        ("pipeline", "camera_robot.flange_link"),
        ("pipeline", "tool_robot.flange_link"),
        ("vs_6dof", "tool_robot.flange_link"),
        ("iso9283", "tool_robot.flange_link"),
    ],
)
def test_the_flange_link_reaches_every_stage_that_builds_the_robot(cell, stage, field):
    """Its parameters (SISO, joint loop) or the scene's robot (6-DOF) follow the field.

    (tests/cell/test_field_coverage.py cannot set it on its built-in robots.)
    """
    from servocell.scenarios.cell_stages import stage_params

    base = cell.replace(**{"camera_robot.model": URDF})
    changed = base.replace(**{field: "ee_link"})
    if stage in ("joint_loop", "camera_adjustment", "tool_manipulation"):
        p0, p1 = stage_params(base, stage), stage_params(changed, stage)
        assert p0 != p1 and "ee_link" in p1.values()
    else:
        which = field.split("_")[0]
        robots = [getattr(cell_scene(c), f"{which}_robot") for c in (base, changed)]
        assert [r.tip for r in robots] == ["tool0", "ee_link"]


def test_a_prismatic_joint_is_refused_before_anything_runs(cell, tmp_path):
    text = (
        Path(URDF)
        .read_text(encoding="utf-8")
        .replace(
            '<joint name="elbow_joint" type="revolute">',
            '<joint name="elbow_joint" type="prismatic">',
        )
    )
    path = tmp_path / "ur5_prismatic.urdf"
    path.write_text(text, encoding="utf-8")
    c = cell.replace(stages=("vs_6dof",), **{"tool_robot.model": str(path)})
    with pytest.raises(ConfigError) as info:
        preflight(c)
    assert info.value.field == "tool_robot.model"
    assert f"{path}: joint elbow_joint is prismatic" in str(info.value.got)
