"""Verdicts and warnings of user stages, from their metrics (synthetic and limit cases)."""

from servocell.report.checks import stage_of, stage_verdicts, stage_warnings, summary_lines


def _kinds(findings):
    return [f.kind for f in findings]


def test_stage_of_reads_the_title_then_the_id():
    assert (
        stage_of("c-tool-manipulation", {"title": "c: tool manipulation"}) == "tool_manipulation"
    )
    assert stage_of("my-cell-vs-6dof", None) == "vs_6dof"
    assert stage_of("fig11", {"title": "Figure 11"}) is None


def test_torque_and_speed_above_rated_only_above():
    runs = [
        {
            "variant": "step",
            "joint": 1,
            "peak_torque_nm": 3001.0,
            "rated_torque_nm": 3000.0,
            "peak_speed_rad_s": 3.0,
            "rated_speed_rad_s": 3.05,
            "stable": True,
            "settled": True,
        },
        {
            "variant": "step",
            "joint": 2,
            "peak_torque_nm": -2999.0,
            "rated_torque_nm": 3000.0,
            "peak_speed_rad_s": 6.1,
            "rated_speed_rad_s": 3.05,
            "stable": True,
            "settled": True,
        },
    ]
    found = stage_warnings("c-joint-loop", "joint_loop", {}, {"runs": runs})
    assert _kinds(found) == ["torque_above_rated", "speed_above_rated"]
    torque, speed = found
    assert "1 of the 2 rows" in torque.message and "joint 1" in torque.message
    assert "1 x rated" in torque.message  # 3001 / 3000 = 1.0003 to 4 digits
    assert "joint 2" in speed.message and "2 x rated" in speed.message  # 6.1 / 3.05
    # the ratio form of vs-6dof
    ratio = {
        "runs": [{"law": "ibvs", "peak_torque_over_rated": 1.5, "peak_speed_over_rated": 1.0}]
    }
    assert _kinds(stage_warnings("c-vs-6dof", "vs_6dof", {}, ratio)) == ["torque_above_rated"]


def test_unstable_unsettled_and_left_view_are_separate():
    runs = [
        {"zeta": 0.3, "stable": False, "settled": False, "left_view": True},
        {"zeta": 0.7, "stable": True, "settled": False, "left_view": False},
        {"zeta": 1.0, "stable": True, "settled": True, "left_view": False},
    ]
    found = stage_warnings("c-camera-adjustment", "camera_adjustment", {}, {"runs": runs})
    assert _kinds(found) == ["unstable", "not_settled", "left_view"]
    assert "zeta 0.3" in found[0].message and "zeta 0.7" not in found[0].message
    # an unstable run is not also reported as "not settled"
    assert "zeta 0.7" in found[1].message and "zeta 0.3" not in found[1].message
    assert stage_warnings("c", None, {}, {"runs": [runs[2]]}) == []


def test_a_tool_never_in_view_is_warned_and_a_visible_one_is_not():
    run = {"controller": "feedback_only", "zeta": 1.0, "stable": True, "settled": True}
    blind = {"visibility_interval_deg": [], "runs": [{**run, "time_out_of_view_s": 0.501}]}
    found = stage_warnings("c-tool-manipulation", "tool_manipulation", {"horizon_s": 0.5}, blind)
    assert _kinds(found) == ["never_in_view", "never_in_view"]
    seen = {
        "visibility_interval_deg": [[35.2, 134.8]],
        "runs": [{**run, "time_out_of_view_s": 0.2}],
    }
    assert (
        stage_warnings("c-tool-manipulation", "tool_manipulation", {"horizon_s": 0.5}, seen) == []
    )


def test_pipeline_verdict_from_the_numbers_and_its_goals():
    budget = {"goal_position_mm": 0.1, "goal_orientation_deg": 0.05, "budget_allows_goal": True}
    ok = {
        "budget": budget,
        "stage3_tool_position_error_m": 9e-5,
        "stage3_tool_orientation_error_deg": 0.01,
        "stage3_entered_view_s": 0.2,
    }
    (v,) = stage_verdicts("pipeline", ok)
    assert v.met and "0.1 mm" in v.goal and "0.09 mm" in v.measured
    (v,) = stage_verdicts("pipeline", {**ok, "stage3_tool_orientation_error_deg": 0.06})
    assert not v.met
    (v,) = stage_verdicts("pipeline", {**ok, "stage3_tool_position_error_m": 1.1e-4})
    assert not v.met
    blind = {
        **ok,
        "stage3_entered_view_s": None,
        "budget": {**budget, "budget_allows_goal": False},
    }
    assert _kinds(stage_warnings("c-pipeline", "pipeline", {}, blind)) == [
        "never_in_view",
        "budget_short",
    ]
    assert stage_verdicts("camera_adjustment", ok) == []  # no goals there


def test_iso9283_verdict_per_side_names_the_failing_poses():
    verdict = {
        "visual servoing": {
            "target_AP_p_m": 1e-4,
            "target_RP_l_m": 5e-5,
            "poses": {
                "P1": {"AP_p_ok": True, "RP_l_ok": True},
                "P2": {"AP_p_ok": False, "RP_l_ok": True},
            },
            "met": False,
        }
    }
    (v,) = stage_verdicts("iso9283", {"verdict": verdict, "cells": 1})
    assert not v.met and "AP_p \u2264 0.1 mm" in v.goal and "failing: P2" in v.measured
    lines = summary_lines({"c-iso9283": ([v], [])})
    assert lines == [f"c-iso9283: goal NOT met: {v.goal} (reached {v.measured})"]


def test_joints_of_one_variant_are_listed_together():
    runs = [
        {"variant": v, "joint": j, "stable": True, "settled": v == "quintic"}
        for v in ("step", "quintic")
        for j in (1, 2, 3)
    ]
    (w,) = stage_warnings("c-joint-loop", "joint_loop", {}, {"runs": runs})
    assert w.kind == "not_settled"
    assert w.message.endswith(": variant step: joints 1, 2, 3")


def test_iso9283_cycles_without_the_tool_in_view_are_warned():
    metrics = {"cycles": 3, "monte_carlo": {"cycles_measured": [[3, 3, 3, 0, 1], [3] * 5]}}
    (w,) = stage_warnings("c-iso9283", "iso9283", {}, metrics)
    assert w.kind == "never_in_view"
    assert "in 5 of 30 cycles" in w.message
    assert w.message.endswith("cell 0 P4 (0 of 3 seen); cell 0 P5 (1 of 3 seen)")
    seen = {"cycles": 3, "monte_carlo": {"cycles_measured": [[3] * 5]}}
    assert stage_warnings("c-iso9283", "iso9283", {}, seen) == []
