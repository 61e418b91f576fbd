"""Every 6-DOF stage's poses are checked for reach before anything runs (issue 27, item 4).

Before: iso9283's cube poses were solved only after stage 2 of every drawn cell had
run (``test cube pose P4 ... pose out of reach`` naming no field), and vs_6dof's own
start poses (``vs_6dof.stage*_offset_mm``) were never checked before its run.
"""

from __future__ import annotations

import time

import pytest
from typer.testing import CliRunner

from servocell.cli import app
from servocell.config import ConfigError, parse_config
from servocell.preflight import preflight

runner = CliRunner()


@pytest.mark.parametrize(
    ("data", "field", "fragments"),
    [
        (  # the cube's centre (the target) is reached; its pose P4 is not
            {
                "stages": ["iso9283"],
                "iso9283": {"cube_size_m": 1.0},
                "tool_robot": {"base_xyz_m": [2.6, 0.0, 0.0]},
            },
            "iso9283.cube_size_m",
            ("ISO 9283 test cube pose P4", "tool_robot.base_xyz_m", "pose out of reach"),
        ),
        (  # the target and target.start_offset_m are reached; vs_6dof's own start is not
            {
                "stages": ["vs_6dof"],
                "vs_6dof": {"stage3_offset_mm": [-500.0, 0.0, 0.0]},
                "tool_robot": {"base_xyz_m": [2.9, 0.0, 0.0]},
            },
            "vs_6dof.stage3_offset_mm",
            ("vs_6dof stage-3 start (tool robot)", "tool_robot.base_xyz_m"),
        ),
    ],
)
def test_a_stage_pose_out_of_reach_is_refused_up_front_naming_its_fields(data, field, fragments):
    with pytest.raises(ConfigError) as info:
        preflight(parse_config(data))
    assert info.value.field == field, str(info.value)
    for fragment in fragments:
        assert fragment in str(info.value), str(info.value)


def test_an_unreachable_cube_writes_nothing_and_exits_2(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(
        'stages = ["iso9283"]\n[tool_robot]\nbase_xyz_m = [2.6, 0.0, 0.0]\n'
        "[iso9283]\ncube_size_m = 1.0\ncells = 1\ncycles = 2\n"
    )
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2, result.output
    assert "iso9283.cube_size_m" in result.output and "Traceback" not in result.output
    assert not (tmp_path / "out").exists()


def test_the_reach_checks_are_cheap_and_pass_the_default_cell():
    cell = parse_config({"stages": ["pipeline", "vs_6dof", "iso9283"]})
    preflight(cell)  # warm: the robots' and scene's first build is paid once
    start = time.perf_counter()
    preflight(cell)
    assert time.perf_counter() - start < 2.0
