"""examples/ur5_cell.toml: a cell that is not the paper's validates, passes the preflight, runs."""

import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest

from servocell.cell.scene import angle_of_view
from servocell.config import check_cell, load_cell
from servocell.preflight import preflight
from servocell.userrun import scenarios_for

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "ur5_cell.toml"

#: UR5 reach from the shoulder axis (UR5 technical specification: 850 mm)
UR5_REACH_M = 0.85


@pytest.fixture(scope="module")
def cell():
    return load_cell(EXAMPLE)


def test_it_is_the_cell_the_file_says(cell):
    assert cell.tool_robot.model == "ur5" and cell.camera_robot.model == "irb4600"
    assert cell.camera.resolution_px == (1920, 1080)
    assert cell.camera.fu_m == pytest.approx(8e-3) and cell.camera.frame_rate_hz == 30.0
    base_distance = np.linalg.norm(
        np.subtract(cell.tool_robot.base_xyz_m, cell.camera_robot.base_xyz_m)
    )
    assert base_distance == pytest.approx(1.8)
    # IMX290 with an 8 mm lens: 1920 x 2.9 um = 5.568 mm wide, 2 atan(2.784 / 8) = 38.38 deg
    assert math.degrees(angle_of_view(cell.camera)) == pytest.approx(38.376, abs=1e-3)
    # the target and the tool start are within the UR5's published reach of its base
    for offset in ((0.0, 0.0, 0.0), cell.target.start_offset_m):
        point = np.add(cell.target.xyz_m, offset)
        assert np.linalg.norm(point - np.asarray(cell.tool_robot.base_xyz_m)) < UR5_REACH_M


def test_it_validates_and_passes_the_preflight(cell):
    check_cell(cell)
    preflight(cell)  # raises ConfigError naming the field otherwise


def test_the_preflight_refuses_the_papers_viewpoint_sphere_with_this_lens(cell):
    """The narrow 38 deg view from 0.35 m does not show all four markers in both cameras."""
    from servocell.config import ConfigError

    with pytest.raises(ConfigError) as info:
        preflight(cell.replace(**{"pipeline.sphere_radius_m": 0.35}))
    assert info.value.field == "reference.points_m"


def test_the_pipeline_stage_runs_and_meets_the_goal(cell):
    (scenario,) = scenarios_for(cell.replace(stages=("pipeline",)))
    try:
        metrics = scenario().metrics
    finally:
        plt.close("all")
    assert not metrics["stage3_start_in_view"] and metrics["stage3_entered_view_s"] > 0
    # the goal of the file (0.1 mm, 0.05 deg) from the final errors, not the stage's own flag
    assert abs(metrics["stage3_tool_position_error_m"]) <= cell.goals.position_m
    assert abs(metrics["stage3_tool_orientation_error_deg"]) <= math.degrees(
        cell.goals.orientation_rad
    )
