"""The report tells the truth about the user's cell (issue 27, item 6).

Before: values were rounded (a principal point of 1223.5 px shown as 1224); nothing
said which stage read which field, nor warned of a field the file set that no stage
read; no robot was named; a loop whose error at the end of its horizon is above the
goal got no warning; the pipeline figure said "Cell of Figure 4" and "goal 0.1 mm"
on a user's cell with another goal.
"""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from typer.testing import CliRunner

from servocell.cli import app
from servocell.report.checks import stage_warnings

runner = CliRunner()

CELL = """name = "truths"
stages = ["camera_adjustment"]
[camera]
resolution_px = [2448, 2048]
pixel_pitch_m = 3.45e-6
principal_point_px = [1223.5, 1027.25]
[stereo]
baseline_m = 0.2
[tool_manipulation]
L_m = 1.0
[camera_adjustment]
zetas = [1.0]
zeta_sweep = [1.0]
horizon_s = 0.5
noise_study_frames = [1]
"""


@pytest.fixture(scope="module")
def ran(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("truths")
    (tmp / "c.toml").write_text(CELL)
    out = tmp / "out"
    result = runner.invoke(app, ["run", str(tmp / "c.toml"), "--out", str(out), "--jobs", "1"])
    assert result.exit_code == 0, result.output
    return result, out, (out / "report.html").read_text()


def test_values_the_file_wrote_are_shown_with_its_digits(ran):
    _, _, page = ran
    params = page[page.index('id="cell-parameters"') :]
    assert "[1223.5, 1027.25]" in params and "1224" not in params
    assert "3.45e-6" in params


@given(st.floats(allow_nan=False, allow_infinity=False))
def test_exact_text_reads_back_as_the_same_number(x):
    from servocell.report.format import format_exact

    assert float(format_exact(x)) == x or (x == 0 and format_exact(x) == "0")


def test_a_field_the_file_set_and_no_stage_read_is_warned(ran):
    result, _, page = ran
    for path in ("stereo.baseline_m", "tool_manipulation.L_m", "camera.principal_point_px"):
        assert f"sets {path}, which no stage of this run read" in page, path
        assert f"sets {path}, which no stage of this run read" in result.output, path
    # read by the stage: no warning
    assert "sets camera.pixel_pitch_m, which" not in page
    assert "sets camera_adjustment.zetas, which" not in page


def test_each_stage_lists_the_fields_it_read(ran):
    _, out, page = ran
    record = json.loads((out / "truths-camera-adjustment-fields.json").read_text())
    assert "camera.fu_m" in record["read"] and "camera.frame_rate_hz" in record["read"]
    assert "camera.distortion" in record["unused"] and "stereo.baseline_m" in record["unused"]
    section = page[page.index('<section id="stage-truths-camera-adjustment"') :]
    assert "Fields read by this stage" in section
    assert "<code>camera.frame_rate_hz</code>" in section


def test_each_robot_is_named_with_its_source():
    from servocell.config import parse_config
    from servocell.userrun import fields_record

    cell = parse_config({"stages": ["pipeline"], "tool_robot": {"model": "ur5"}})
    robots = fields_record(cell, "pipeline")["robots"]
    assert robots == {
        "camera_robot": {"name": "ABB IRB 4600-60/2.05", "source": "irb4600"},
        "tool_robot": {"name": "Universal Robots UR5", "source": "ur5"},
    }
    # a SISO stage over the designed loop reads no robot
    assert fields_record(cell, "camera_adjustment")["robots"] == {}


def _pipeline_metrics(tail_mm: float, tail_deg: float, goal_mm: float = 0.05) -> dict:
    return {
        "budget": {"goal_position_mm": goal_mm, "goal_orientation_deg": 0.05},
        "tail": {
            "fraction": 0.2,
            "stage2_camera_position_error_mm": 0.001,
            "stage2_camera_orientation_error_deg": 0.001,
            "stage2_reference_error_px": 0.001,
            "stage3_tool_position_error_mm": tail_mm,
            "stage3_tool_orientation_error_deg": tail_deg,
        },
    }


@given(
    st.floats(1e-6, 100.0),
    st.floats(1e-6, 1.0),
    st.floats(0.01, 10.0),
)
def test_the_tail_warning_is_raised_exactly_when_the_tail_is_above_the_goal(mm, deg, goal):
    found = stage_warnings("c-pipeline", "pipeline", {}, _pipeline_metrics(mm, deg, goal))
    tail = [w for w in found if w.kind == "not_settled"]
    assert bool(tail) == (mm > goal or deg > 0.05)
    if tail:
        assert "stage 3" in tail[0].message and "last 20 % of its horizon" in tail[0].message


def test_a_pipeline_not_settled_by_its_horizon_is_warned_with_the_users_goal():
    """One real pipeline run: stage 3 cut short, the user's goal in titles and warnings."""
    from servocell.config import parse_config
    from servocell.report.checks import stage_verdicts
    from servocell.userrun import checked_scenarios

    cell = parse_config(
        {
            "name": "short",
            "stages": ["pipeline"],
            "goals": {"position_mm": 0.05},
            "pipeline": {"stage2_horizon_s": 0.5, "stage3_settle_s": 0.1},
        }
    )
    (sc,) = checked_scenarios(cell)
    result = sc()
    assert "failed" not in result.metrics
    m = result.metrics
    assert math.isclose(m["tail"]["fraction"], 0.2)
    fig = result.figures[""]
    title = fig._suptitle.get_text()
    assert title.startswith("Cell short (seed") and "Figure 4" not in title
    legends = [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().texts]
    assert "goal 0.05 mm" in legends and "goal 0.1 mm" not in legends
    warnings = stage_warnings(sc.id, "pipeline", dict(sc.params), m)
    unsettled = [w for w in warnings if w.kind == "not_settled"]
    verdict = stage_verdicts("pipeline", m)
    tail_mm = m["tail"]["stage3_tool_position_error_mm"]
    # the warning says what the verdict's single final sample may hide
    assert bool(unsettled) == (
        tail_mm > 0.05 or m["tail"]["stage3_tool_orientation_error_deg"] > 0.05
    )
    assert unsettled, (tail_mm, verdict)
    assert "against the goal 0.05 mm" in unsettled[0].message


def test_camera_defaults_that_now_reach_a_stage_are_noted():
    """Issue 27: defaults the stages ignored before (distortion, read noise, latency)."""
    from servocell.report.truths import newly_read_defaults

    records = {
        "c-pipeline": {
            "stage": "pipeline",
            "read": ["camera.distortion", "camera.latency_frames"],
        },
        "c-camera-adjustment": {"stage": "camera_adjustment", "read": ["camera.latency_frames"]},
    }
    notes = newly_read_defaults({"camera": {"latency_frames": 2}}, records)
    # latency is the file's own value: no note; distortion's default reaches the pipeline
    assert len(notes) == 1 and notes[0].startswith("camera.distortion is not set")
    assert "reaches pipeline" in notes[0]
    both = newly_read_defaults({"camera": {}}, records)
    assert any("camera_adjustment, pipeline" in n for n in both) and len(both) == 2
    assert newly_read_defaults(None, records) == []
