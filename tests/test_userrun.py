"""Checks of a run configuration against the models, and its cost, before anything runs."""

from __future__ import annotations

import time

import pytest
from typer.testing import CliRunner

from servocell.cli import app
from servocell.config import ConfigError, parse_config
from servocell.errors import InputError
from servocell.preflight import preflight
from servocell.userrun import checked_scenarios, run_cost, scenarios_for

runner = CliRunner()


@pytest.mark.parametrize(
    ("data", "field", "fragment"),
    [
        (
            {"stages": ["joint_loop"], "joint_loop": {"q_target_deg": [1e6, 0, 0, 0, 0, 0]}},
            "joint_loop.q_target_deg.0",
            "less than or equal to 720",
        ),
        (
            {"stages": ["joint_loop"], "joint_loop": {"q_target_deg": [0, 0, 0, 0, 200, 0]}},
            "joint_loop.q_target_deg",
            "joint limits (joint 5",
        ),
        (
            {"stages": ["joint_loop"], "tool_robot": {"joint_limits_deg": [[-10, 10]] * 6}},
            "joint_loop.q_target_deg",
            "joint limits (joint 1",
        ),
        (
            {
                "stages": ["pipeline"],
                "control": {"wn_rad_s": 0.01},
                "camera": {"frame_rate_hz": 1e3},
            },
            "control.wn_rad_s",
            "settling within 100,000 frames",
        ),
        (
            {"stages": ["pipeline"], "pipeline": {"sphere_radius_m": 0.06}},
            "reference.points_m",
            "in view of both cameras from the stage-1 start viewpoint",
        ),
        (
            {"stages": ["pipeline"], "pipeline": {"start_view_deg": [180.0, 80.0]}},
            "pipeline.start_view_deg",
            "an elevation within pipeline.elevation_range_deg = [25, 60]",
        ),
        (
            {"stages": ["pipeline"], "camera_robot": {"base_xyz_m": [-3.0, 0.0, 0.0]}},
            "pipeline.start_view_deg",
            "camera robot (irb4600) reaches",
        ),
        (
            {"stages": ["iso9283"], "target": {"xyz_m": [9.0, 0.0, 0.7]}},
            "target.xyz_m",
            "tool robot (irb4600, base at [2.5, 0.0, 0.0] m) reaches",
        ),
        (
            {"stages": ["vs_6dof"], "target": {"start_offset_m": [0.0, 0.0, 3.0]}},
            "target.start_offset_m",
            "reaches within its joint limits",
        ),
        (
            {
                "stages": ["pipeline"],
                "tool_robot": {
                    "markers_m": [[0.04, 0.0, 0.14], [-0.02, 0.035, 0.14], [-0.025, -0.03, -0.6]]
                },
            },
            "tool_robot.markers_m",
            "some stage-1 viewpoint sees with the reference markers",
        ),
        (
            {"stages": ["pipeline"], "tool_robot": {"model": "no_such_robot"}},
            "tool_robot.model",
            "one of irb4600, ur5",
        ),
    ],
)
def test_preflight_refuses_what_the_models_cannot_run(data, field, fragment):
    with pytest.raises(ConfigError) as info:
        preflight(parse_config(data))
    assert info.value.field == field and fragment in str(info.value), str(info.value)


@pytest.mark.parametrize("rate", [30.0, 33.0, 60.0, 100.0, 400.0])
def test_any_frame_rate_gives_steps_on_the_frames_and_output_grid(rate):
    """dt divides the output step, which divides the frame period (issue 15, item 3)."""
    from servocell.scenarios.cell_stages import stage_params

    cell = parse_config({"stages": ["camera_adjustment"], "camera": {"frame_rate_hz": rate}})
    preflight(cell)
    p = stage_params(cell, "camera_adjustment")
    dt, out, period = p["dt_s"], p["output_dt_s"], 1.0 / rate
    assert dt <= 5e-4 * (1 + 1e-12) and p["frame_rate_hz"] == rate
    for whole, part in ((out, dt), (period, out), (p["horizon_s"], out)):
        k = whole / part
        assert abs(k - round(k)) < 1e-9 and round(k) >= 1, (whole, part)
    if rate in (50.0, 100.0):  # the paper's grid is kept where it fits
        assert (dt, out) == (5e-4, 1e-3)


def test_a_30_hz_camera_runs_the_sampled_stage(tmp_path):
    import json

    path = tmp_path / "c.toml"
    path.write_text(
        'name = "c30"\nstages = ["camera_adjustment"]\n[camera]\nframe_rate_hz = 30.0\n'
        "[camera_adjustment]\nzetas = [1.0]\nzeta_sweep = [1.0]\nhorizon_s = 1.0\n"
        "noise_study_frames = [1, 4]\n"
    )
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    assert result.exit_code == 0, result.output
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())["c30-camera-adjustment"]
    noisy = m["noise_runs"]
    assert {r["frame_rate_hz"] for r in noisy} == {30.0}
    assert all(r["stable"] for r in m["runs"])


def test_a_bad_later_stage_writes_nothing_of_the_good_earlier_one(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(
        'stages = ["camera_adjustment", "tool_manipulation"]\n'
        "[camera_adjustment]\nzetas = [1.0]\nzeta_sweep = [1.0]\n"
        "[tool_manipulation]\nL_m = 0.1\n"
    )
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and "tool_manipulation.L_t_m" in result.output
    assert not (tmp_path / "out").exists()


def test_the_cost_cap_refuses_with_the_estimate_and_names_the_flag(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text('stages = ["joint_loop"]\n')
    result = runner.invoke(
        app, ["run", str(path), "--out", str(tmp_path / "o"), "--max-hours", "0.0001"]
    )
    assert result.exit_code == 2, result.output
    text = " ".join(result.output.split())
    assert "--max-hours: expected a run estimated within the cap of 0.0001 h" in text
    assert "integration steps x samples" in text and "joint_loop" in text
    assert not (tmp_path / "o").exists()
    bad = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "o"), "--max-hours", "-1"])
    assert bad.exit_code == 2 and "--max-hours: expected a positive number" in bad.output


def test_the_estimate_is_within_a_factor_of_a_few_of_the_run():
    """Estimate vs measured wall time of a short camera-adjustment stage.

    Timed on its second run: the estimate prices the simulation steps, not the
    one-time C build of a new diagram (30-60 s with an empty cache; 18.7 s measured
    against an estimate of 2.0 s on a loaded machine), which a first run pays."""
    import matplotlib.pyplot as plt

    cfg = parse_config(
        {
            "stages": ["camera_adjustment"],
            "camera_adjustment": {
                "zetas": [1.0, 0.7],
                "zeta_sweep": [0.8, 1.0],
                "horizon_s": 1,
                "noise_study_frames": [1, 4],
            },
        }
    )
    (sc,) = checked_scenarios(cfg)
    sc()  # builds (or loads) the compiled diagrams
    plt.close("all")
    t0 = time.perf_counter()
    sc()
    measured = time.perf_counter() - t0
    plt.close("all")
    estimate = run_cost(cfg).seconds
    assert 0.2 < estimate / measured < 5.0, (estimate, measured)


def test_a_pipeline_without_figures_is_priced_as_a_sweep_runs_it():
    """A sweep's pipeline run (no figures, no replay) against its estimate, in CPU time.

    The estimate once priced every run with the figures (3.7 s): the budget study of
    22,528 runs printed 23.2 h for runs of about 0.3 s. Timed on a second run (the
    first pays the C builds); CPU time of the process, so a loaded machine's waits do
    not count."""
    cfg = parse_config({"stages": ["pipeline"]})
    sweep_estimate = run_cost(cfg, figures=False).seconds
    assert run_cost(cfg).seconds > sweep_estimate  # the figures cost extra
    (sc,) = scenarios_for(cfg, figures=False)
    sc()
    t0 = time.process_time()
    sc()
    measured = time.process_time() - t0
    assert 1 / 3 < sweep_estimate / measured < 3.0, (sweep_estimate, measured)


def test_cost_cap_is_one_for_run_and_sweep():
    from servocell.cost import DEFAULT_MAX_HOURS, Cost, check_cost

    with pytest.raises(InputError, match="--max-hours"):
        check_cost(Cost(1e12, 3600 * DEFAULT_MAX_HOURS * 1.01, 0.0, "x", "y"))
    check_cost(Cost(1e12, 3600 * DEFAULT_MAX_HOURS * 0.99, 0.0, "x", "y"))
    with pytest.raises(InputError, match=r"^y: expected a run that fits in memory"):
        check_cost(Cost(1.0, 1.0, 1e18, "x", "y"))


def test_iso9283_stage_runs_the_scenario_with_the_cells_uncertainties():
    import matplotlib.pyplot as plt

    cfg = parse_config(
        {
            "stages": ["iso9283"],
            "disturbances": {"tool_joint_deg": 0.2},
            "iso9283": {"cells": 2, "cycles": 3, "calibrated_side": False},
        }
    )
    (sc,) = checked_scenarios(cfg)
    assert sc.id == "cell-iso9283"
    small = run_cost(cfg)
    big = run_cost(parse_config({"stages": ["iso9283"], "iso9283": {"cells": 20, "cycles": 30}}))
    assert big.seconds > 10 * small.seconds > 0  # the stage-3 batches grow with cells x cycles
    m = sc().metrics
    plt.close("all")
    assert m["cells"] == 2 and m["cycles"] == 3
    assert set(m["cell0"]) == {"robot alone", "visual servoing"}
    assert max(m["monte_carlo"]["d0_max_deg"]) <= 0.2  # the cell's disturbance


def test_a_hand_eye_file_gives_the_mounting_the_report_shows(tmp_path):
    """The stages mount the camera at the file's pose; the record says so, in file keys."""
    import shutil
    from pathlib import Path

    import numpy as np
    from scipy.spatial.transform import Rotation

    from servocell.config import load_cell
    from servocell.config.record import file_values

    data = Path(__file__).parent / "camera" / "data" / "hand_eye.yml"
    shutil.copy(data, tmp_path / "he.yml")
    (tmp_path / "cell.toml").write_text('stages = ["pipeline"]\n[hand_eye]\nfile = "he.yml"\n')
    values = file_values(load_cell(tmp_path / "cell.toml"))
    assert values["hand_eye.xyz_m"] == {"value": [0.001, -0.002, 0.081], "file": "hand_eye.file"}
    rpy = np.radians(values["hand_eye.rpy_deg"]["value"])
    R = Rotation.from_euler("xyz", rpy).as_matrix()
    # the file's rotation, as OpenCV wrote it (R_cam2gripper, row by row)
    R_file = np.array(
        [[0.9998339894915752, -0.017497426768280488, -0.0050826679853662139],
         [0.017452167204014265, 0.99980882658757675, -0.0088165830941496336],
         [0.0052359638314195796, 0.0087264158771845016, 0.99994821583354732]]
    )  # fmt: skip
    np.testing.assert_allclose(R, R_file, atol=1e-9)
