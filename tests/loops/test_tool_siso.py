"""The SISO tool-manipulation loops (Section 7) as diagrams, against independent references.

References: the geometry of Eqs. 72-73 in closed form, python-control responses of
the linear parts, and the numbers of the hand-written loop the diagrams replace
(``reference/tool_reference.json``, made by ``reference/make_tool_reference.py``).
"""

import json
from pathlib import Path

import control as ct
import numpy as np
import pytest

from servocell import sim
from servocell.control import youla
from servocell.errors import InputError
from servocell.loops.camera_measurement import CameraMeasurement
from servocell.loops.tool_siso import (
    ToolCell,
    tool_angle_from_image,
    tool_feature,
    tool_loop,
    visible_intervals,
)
from servocell.metrics import step_metrics

D2R = np.pi / 180.0
REFERENCE = json.loads((Path(__file__).parent / "reference" / "tool_reference.json").read_text())
CONTROLLERS = ("feedforward_feedback", "feedback_only", "feedforward_only", "switching")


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


def _close(traj, runs, b, c, atol):
    for key in ("q_mf", "q_R", "u", "w"):
        want = np.array(runs[key])
        scale = np.max(np.abs(want)) + 1e-300
        np.testing.assert_allclose(
            traj.outputs[key][b], want, rtol=0, atol=atol * scale, err_msg=f"{c} {key}"
        )


GROUPS = [CONTROLLERS[:3], CONTROLLERS[3:]]  # fixed feedforward (one diagram), switching


@pytest.mark.parametrize("case", ["scenario1", "scenario2"])
@pytest.mark.parametrize("group", GROUPS, ids=["fixed", "switching"])
def test_the_diagrams_give_the_hand_written_loops_numbers(case, group):
    """Measured: within 8e-16 of each output's range (the same RK4 on the same model)."""
    ref, s = REFERENCE["cases"][case], REFERENCE["settings"]
    n = len(group)
    cell = ToolCell(ref["q_v_deg"] * D2R, np.full(n, ref["d_deg"] * D2R), s["target_deg"] * D2R)
    loop = tool_loop(cell, s["wn_rad_s"], s["zeta"], group)
    traj = sim.simulate(loop, s["horizon_s"], s["dt_s"], output_dt=s["output_dt_s"])
    assert traj.engine != "numpy"  # every block has a symbolic form
    np.testing.assert_allclose(traj.t, ref["t"], atol=1e-12)
    for b, c in enumerate(group):
        _close(traj, ref["runs"][c], b, c, 1e-12)


def test_the_averaging_camera_gives_the_hand_written_loops_numbers():
    """Noise-free frames at 50 Hz, M = 4 (block means), Scenario 2: the old
    ``AveragedToolLoop``'s numbers, every controller (frames out of view discarded)."""
    ref = REFERENCE["averaged"]
    case = REFERENCE["cases"][ref["case"]]
    for group in GROUPS:
        n = len(group)
        cell = ToolCell(case["q_v_deg"] * D2R, np.full(n, case["d_deg"] * D2R), 50 * D2R)
        cam = CameraMeasurement(ref["frame_rate_hz"], ref["frames"], 0.0, name="frames")
        loop = tool_loop(cell, 10.0, 1.0, group, observer_time=ref["observer_time_s"], camera=cam)
        traj = sim.simulate(loop, 1.0, 5e-4, output_dt=1e-2, seed=np.arange(n))
        for b, c in enumerate(group):
            _close(traj, ref["runs"][c], b, c, 1e-12)  # measured: 6e-16
        # the tool starts out of view: the switch was exercised
        assert np.all(traj.outputs["in_view"][:, 0] == 0.0)


def test_estimate_equals_measurement_without_disturbance():
    cell = ToolCell(-5 * D2R, np.zeros(2), 50 * D2R)
    loop = tool_loop(cell, 10.0, [1.0, 0.7], ["feedforward_feedback", "feedback_only"])
    traj = sim.simulate(loop, 1.0, 5e-4, output_dt=1e-3)
    u = cell.feature(traj.outputs["q_mf"], cell.q_v[:, None])
    np.testing.assert_allclose(traj.outputs["u"], u, atol=1e-15)


def test_feedforward_alone_is_the_inner_loops_step_response():
    """Open loop: q_m is T_in's step response to q_ff (python-control, exact
    matrix exponential), and the tool ends at target + d (Eq. 70)."""
    cell = ToolCell(-65 * D2R, np.array([0.0, 15 * D2R]), 50 * D2R)
    traj = sim.simulate(tool_loop(cell, 10.0, 1.0, "feedforward_only"), 1.0, 5e-4, output_dt=1e-3)
    step = ct.step_response(youla.inner_loop(0.01), traj.t).outputs * cell.feedforward[0]
    # RK4 at dt = tau_in_s / 20: measured 3.3e-7 of the step
    np.testing.assert_allclose(traj.outputs["q"], [step, step], rtol=0, atol=1e-6 * step[-1])
    np.testing.assert_allclose(traj.outputs["q_mf"][:, -1] / D2R, [50.0, 65.0], atol=1e-6)


def test_switching_feedforward_is_the_prefiltered_step_without_disturbance():
    """In view and without d, the switching loop's feedback sees no error: the tool
    follows P(s) T_in(s) q_ff with P = 1/(3 tau s + 1) (python-control), which does
    not overshoot, where T_in's own step overshoots by 24.9 %."""
    tau = 0.01
    cell = ToolCell(-5 * D2R, np.zeros(1), 50 * D2R, tau_in_s=tau)
    traj = sim.simulate(tool_loop(cell, 10.0, 1.0, "switching"), 0.5, 5e-4, output_dt=1e-3)
    t_in = youla.inner_loop(tau)
    pre = ct.tf([1.0], [3 * tau, 1.0])
    want = ct.step_response(pre * t_in, traj.t).outputs * cell.feedforward[0]
    # measured: 7e-8 of the step (RK4)
    np.testing.assert_allclose(traj.outputs["q_mf"][0], want, rtol=0, atol=1e-6 * want[-1])
    np.testing.assert_allclose(traj.outputs["d_hat"][0], 0.0, atol=1e-12)
    assert np.max(traj.outputs["q_mf"][0]) <= cell.feedforward[0] * (1 + 1e-9)
    info = ct.step_info(t_in)
    assert info["Overshoot"] == pytest.approx(24.9, abs=0.05)


@pytest.mark.parametrize("controller", ["feedback_only", "feedforward_feedback"])
def test_the_switch_into_view_is_bumpless(controller):
    """Over the step where the tool comes into view, q_R changes no more than the
    largest step-to-step change in the 50 ms before it."""
    cell = ToolCell(-65 * D2R, np.array([15 * D2R]), 50 * D2R)
    traj = sim.simulate(tool_loop(cell, 10.0, 1.0, controller), 1.0, 5e-4)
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
    loop = tool_loop(cell, 10.0, 1.0, "feedback_only", blend_time=1e-4)
    traj = sim.simulate(loop, 0.25, 5e-5)
    seen = traj.outputs["in_view"][0]
    k = int(np.argmax(seen > 0.5))
    dq = np.abs(np.diff(traj.outputs["q_R"][0]))
    steps_50ms = round(0.05 / 5e-5)
    # ~2x the largest earlier change: the bumpless criterion fails without the blend
    assert dq[k - 1 : k + 3].max() > 1.5 * dq[max(0, k - 1 - steps_50ms) : k - 1].max()


def test_switching_controller_beats_the_papers_design_in_scenario_2():
    m = {}
    for group in (["feedforward_feedback", "feedback_only"], ["switching"]):
        cell = ToolCell(-65 * D2R, np.full(len(group), 15 * D2R), 50 * D2R)
        traj = sim.simulate(tool_loop(cell, 10.0, 1.0, group), 2.0, 5e-4, output_dt=1e-3)
        for b, c in enumerate(group):
            m[c] = step_metrics(traj.t, traj.outputs["q_mf"][b], 50 * D2R)
    assert m["switching"]["overshoot_pct"] < m["feedforward_feedback"]["overshoot_pct"] / 2
    assert m["switching"]["settling_time_s"] < min(
        m["feedforward_feedback"]["settling_time_s"], m["feedback_only"]["settling_time_s"]
    )


def test_the_tool_loop_over_the_real_joint_1_equals_t_in_with_an_exact_model():
    """The option beside T_in: IRB 4600 joint 1 (others held) through the joint loop
    with the exact model is T_in, so the tool moves as with T_in; unknown friction
    makes it depart."""
    from servocell.loops.joint import single_joint_loop, youla_joint_controller
    from servocell.loops.robot_plant import JointFriction, RobotPlant
    from servocell.robots.models.irb4600 import irb4600_dynamics

    dyn = irb4600_dynamics()
    hold = np.deg2rad([0.0, 20.0, -10.0, 0.0, 30.0, 0.0])
    g = youla_joint_controller(0.01)
    cell = ToolCell(-65 * D2R, np.array([15 * D2R]), 50 * D2R)

    def run(plant):
        inner = None if plant is None else single_joint_loop(plant, dyn, g, 0, hold)
        loop = tool_loop(cell, 10.0, 1.0, "feedforward_feedback", inner=inner)
        return sim.simulate(loop, 0.4, 5e-4, output_dt=1e-3)

    t_in, real = run(None), run(RobotPlant(dyn))
    assert t_in.outputs["in_view"][0, 0] == 0.0 and t_in.outputs["in_view"][0, -1] == 1.0
    scale = np.max(np.abs(t_in.outputs["q_mf"]))
    # measured: 5e-16 of the range
    np.testing.assert_allclose(
        real.outputs["q_mf"], t_in.outputs["q_mf"], rtol=0, atol=1e-10 * scale
    )
    friction = JointFriction(np.full(6, 60.0), np.full(6, 150.0))
    rough = run(RobotPlant(dyn, friction=friction))
    gap = np.max(np.abs(rough.outputs["q_mf"] - t_in.outputs["q_mf"]))  # measured 2.6e-3 scale
    assert 1e-4 * scale < gap < 0.05 * scale


def test_bad_arguments():
    with pytest.raises(InputError, match="L_t"):
        ToolCell(0.0, np.zeros(1), 0.5, L_t=2.0)
    cell = ToolCell(0.0, np.zeros(2), 0.5)
    with pytest.raises(InputError, match="controller"):
        tool_loop(cell, 10.0, 1.0, "pid")
    with pytest.raises(InputError, match="controller"):
        tool_loop(cell, 10.0, 1.0, ["switching", "feedback_only"])
    with pytest.raises(InputError, match="zeta"):
        tool_loop(cell, 10.0, [1.0, 1.0, 1.0])
    with pytest.raises(InputError, match="observer_time"):
        tool_loop(cell, 10.0, 1.0, "switching", observer_time=-1.0)
