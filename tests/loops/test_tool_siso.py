"""The SISO tool-manipulation loops (Section 7) against analytic results."""

import numpy as np
import pytest

from servocell.control import youla
from servocell.errors import InputError
from servocell.loops.tool_siso import (
    ToolCell,
    ToolLoop,
    tool_angle_from_image,
    tool_feature,
    visible_intervals,
)
from servocell.sim.integrate import simulate

D2R = np.pi / 180.0


def test_visible_interval_matches_the_papers_geometry():
    (interval,) = visible_intervals(-65 * D2R, 120 * D2R, 1.0, 0.135)
    np.testing.assert_allclose(np.array(interval) / D2R, [35.21, 134.79], atol=5e-3)
    assert visible_intervals(-5 * D2R, 120 * D2R, 1.0, 0.135) == [(-np.pi, np.pi)]


def test_eq72_is_the_tangent_of_the_bearing_and_inverts():
    q = np.linspace(-3.0, 3.0, 61)
    # near the tangent ray (cos q = L_t / L) the two intersections merge: leave it out
    q = q[np.abs(np.abs(q) - np.arccos(0.135)) > 0.1]
    t = np.tan(-0.3)
    Q = 0.135 * np.sin(q) / (1.0 - 0.135 * np.cos(q))
    np.testing.assert_allclose(
        tool_feature(q, -0.3, 2.8e-3, 1.0, 0.135), 2.8e-3 * (Q + t) / (1 - Q * t)
    )
    u = tool_feature(q, -0.3, 2.8e-3, 1.0, 0.135)
    back = tool_angle_from_image(u, -0.3, 2.8e-3, 1.0, 0.135, near=q + 0.02)
    np.testing.assert_allclose(back, q, atol=1e-9)


def test_linearization_gain_is_the_slope_of_eq72():
    h = 1e-7
    slope = (
        tool_feature(h, -0.2, 2.8e-3, 1.0, 0.135) - tool_feature(-h, -0.2, 2.8e-3, 1.0, 0.135)
    ) / (2 * h)
    assert youla.tool_linearization_gain(2.8e-3, 1.0, 0.135, -0.2) == pytest.approx(
        slope, rel=1e-7
    )


def test_estimate_equals_measurement_without_disturbance():
    cell = ToolCell(-5 * D2R, np.zeros(2), 50 * D2R)
    loop = ToolLoop(cell, 10.0, np.array([1.0, 0.7]), ("feedforward_feedback", "feedback_only"))
    traj = simulate(loop, loop.initial_state(), 1.0, 5e-4, output_dt=1e-3)
    np.testing.assert_allclose(traj.outputs["u"], cell.feature(traj.outputs["q_mf"]), atol=1e-15)


def test_feedforward_alone_reaches_the_target_without_disturbance():
    cell = ToolCell(-65 * D2R, np.array([0.0, 15 * D2R]), 50 * D2R)
    loop = ToolLoop(cell, 10.0, np.ones(2), ("feedforward_only",))
    traj = simulate(loop, loop.initial_state(), 1.0, 5e-4)
    q_end = traj.outputs["q_mf"][:, -1] / D2R
    np.testing.assert_allclose(q_end, [50.0, 65.0], atol=1e-6)  # open loop keeps d


@pytest.mark.parametrize("controller", ["feedback_only", "feedforward_feedback"])
def test_the_switch_into_view_is_bumpless(controller):
    """Over the step where the tool comes into view, q_R changes no more than the
    largest step-to-step change in the 50 ms before it."""
    cell = ToolCell(-65 * D2R, np.array([15 * D2R]), 50 * D2R)
    loop = ToolLoop(cell, 10.0, np.array([1.0]), (controller,))
    traj = simulate(loop, loop.initial_state(), 1.0, 5e-4, output_dt=5e-4)
    seen = traj.outputs["in_view"][0]
    k = int(np.argmax(seen > 0.5))
    assert seen[0] == 0.0 and k > 0
    dq = np.abs(np.diff(traj.outputs["q_R"][0]))
    before = dq[max(0, k - 1 - 100) : k - 1]  # 50 ms of 0.5 ms steps
    assert dq[k - 1] <= before.max()
    assert traj.stable[0]


def test_a_hard_switch_would_jump():
    """The same check fails with a (nearly) instantaneous hand-over: the blend matters."""
    cell = ToolCell(-65 * D2R, np.array([15 * D2R]), 50 * D2R)
    loop = ToolLoop(cell, 10.0, np.array([1.0]), ("feedback_only",), blend_time=1e-4)
    traj = simulate(loop, loop.initial_state(), 0.25, 5e-5, output_dt=5e-5)
    seen = traj.outputs["in_view"][0]
    k = int(np.argmax(seen > 0.5))
    dq = np.abs(np.diff(traj.outputs["q_R"][0]))
    steps_50ms = round(0.05 / 5e-5)
    # ~2x the largest earlier change: the bumpless criterion fails without the blend
    assert dq[k - 1 : k + 3].max() > 1.5 * dq[max(0, k - 1 - steps_50ms) : k - 1].max()


def test_switching_controller_beats_the_papers_design_in_scenario_2():
    cell = ToolCell(-65 * D2R, np.full(3, 15 * D2R), 50 * D2R)
    ctrls = ("feedforward_feedback", "feedback_only", "switching")
    loop = ToolLoop(cell, 10.0, np.ones(3), ctrls)
    traj = simulate(loop, loop.initial_state(), 2.0, 5e-4, output_dt=1e-3)
    from servocell.metrics import step_metrics

    m = [step_metrics(traj.t, traj.outputs["q_mf"][b], 50 * D2R) for b in range(3)]
    assert m[2]["overshoot_pct"] < m[0]["overshoot_pct"] / 2
    assert m[2]["settling_time_s"] < min(m[0]["settling_time_s"], m[1]["settling_time_s"])


def test_bad_arguments():
    with pytest.raises(InputError, match="L_t"):
        ToolCell(0.0, np.zeros(1), 0.5, L_t=2.0)
    cell = ToolCell(0.0, np.zeros(2), 0.5)
    with pytest.raises(InputError, match="controller"):
        ToolLoop(cell, 10.0, np.ones(2), ("pid",))
