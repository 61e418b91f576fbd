"""The whole procedure: determinism with the seed, the registered scenario."""

from __future__ import annotations

import json

import pytest

from servocell.pipeline.run import run_pipeline


@pytest.fixture(scope="module")
def result():
    return run_pipeline(seed=123)


def test_deterministic_with_seed(result):
    again = run_pipeline(seed=123)
    assert json.dumps(result.metrics, sort_keys=True) == json.dumps(again.metrics, sort_keys=True)
    assert result.metrics["seed"] == 123


def test_metrics_present_and_goal(result):
    m = result.metrics
    for key in (
        "stage1_pose_q_deg",
        "stage1_images_to_average",
        "stage1_time_s",
        "stage1_energy_j",
        "stage2_reference_error_px",
        "stage2_camera_pose_error_mm",
        "stage2_camera_pose_error_deg",
        "stage3_tool_position_error_m",
        "stage3_tool_orientation_error_deg",
        "stage1_duration_s",
        "stage2_duration_s",
        "stage3_duration_s",
        "budget",
        "goal_met",
    ):
        assert key in m
    json.dumps(m)
    assert len(m["stage1_pose_q_deg"]) == 6
    assert m["stage2_camera_pose_error_mm"] < m["stage2_initial_camera_pose_error_mm"]
    assert m["goal_met"] == (
        m["stage3_tool_position_error_m"] * 1e3 <= 0.1
        and m["stage3_tool_orientation_error_deg"] <= 0.05
    )


def test_scenario_registered():
    import servocell.scenarios.pipeline  # noqa: F401  (registers until __init__ imports it)
    from servocell.scenarios.registry import get

    sc = get("pipeline")
    assert sc.params["seed"] == 20261213


def test_batched_cells_equal_single_runs(result):
    # a Monte Carlo batch gives each cell what its own run gives (per-run streams)
    from servocell.pipeline.run import run_cells

    cells = run_cells(seeds=[123, 7])
    m = result.metrics
    for key, value in cells[0].items():
        if key != "goal_met":
            assert value == pytest.approx(m[key], rel=1e-9, abs=1e-15), key
    assert cells[0]["goal_met"] == m["goal_met"]
    assert cells[1]["stage3_tool_position_error_m"] != cells[0]["stage3_tool_position_error_m"]


def test_cells_do_not_depend_on_the_stage1_workers():
    # stage 1 of four cells on two forked workers: the same cells as in this process,
    # in the seeds' order
    from servocell.pipeline.run import run_cells

    seeds = [123, 7, 31, 5]
    assert run_cells(seeds=seeds, workers=2) == run_cells(seeds=seeds, workers=1)
