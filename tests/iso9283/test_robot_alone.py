"""The robot alone on the ISO 9283 cube: calibration of the joint noise, determinism, the model."""

import control as ct
import numpy as np
import pytest

from servocell.errors import InputError
from servocell.geometry import move_duration, quintic
from servocell.iso9283 import cycle_plan, pose_characteristics, test_cube
from servocell.iso9283.robot_alone import (
    ABB_IRB4600_RP_M,
    CALIBRATION_DEFAULTS,
    RobotAlone,
    after_calibration,
    calibrate_joint_noise,
    configured_error,
    joint_loop_filter,
    joint_response,
    run_robot_alone,
)
from servocell.pipeline.scene import default_scene
from servocell.scenarios.robot_calibration import PARAMS as CALIBRATION_SCENARIO


@pytest.fixture(scope="module")
def setup():
    scene = default_scene()
    T = scene.tool_target
    cube = test_cube(T[:3, 3], 0.3, T[:3, :3], axes=scene.tool_base[:3, :3])
    return scene, cube, cube.joint_solutions(scene.tool_robot)


def test_calibration_defaults_are_the_calibration_scenarios():
    for key, value in CALIBRATION_DEFAULTS.items():
        assert CALIBRATION_SCENARIO[key] == value, key


def test_calibrated_joint_noise_gives_the_makers_rp_in_simulated_studies(setup):
    scene, _, q = setup
    true, model = after_calibration(scene.tool_robot, 3, measure_tool_point=True)
    cell = calibrate_joint_noise(RobotAlone(true, model), q, ABB_IRB4600_RP_M)
    sigma, res = cell.joint_sigma_rad, cell.encoder_resolution_rad
    assert np.all(sigma == sigma[0]) and 1e-6 < sigma[0] < 1e-4
    # independent of the linearization behind the calibration: the nonlinear FK of the
    # joint draws (uniform within a count, Gaussian noise), 300 studies of 30 per pose
    rng = np.random.default_rng(99)
    rp = []
    for qk in q:
        qa = (
            qk
            + rng.uniform(-0.5, 0.5, (300, 30, 6)) * res
            + rng.standard_normal((300, 30, 6)) * sigma
        )
        x = true.fkine(qa)[..., :3, 3]
        rp.append([pose_characteristics(xi, np.zeros(3)).RP_l for xi in x])
    rp = np.array(rp)
    se = rp.std(ddof=1) / np.sqrt(rp.size)
    assert abs(rp.mean() / ABB_IRB4600_RP_M - 1) < 0.02
    assert abs(rp.mean() - ABB_IRB4600_RP_M) < 4 * se + 0.003 * ABB_IRB4600_RP_M


def test_a_perfect_robot_attains_every_pose_exactly(setup):
    scene, cube, _ = setup
    r = scene.tool_robot
    cell = RobotAlone(r, r, encoder_resolution_rad=np.zeros(6))
    st = run_robot_alone(cell, cycle_plan(cube, cycles=3, speed_fractions=(1.0,)), 0)
    for pc in st.characteristics:
        assert pc.AP_p < 1e-9 and pc.RP_l < 1e-12 and abs(pc.AP_a) < 1e-9 and pc.RP_c < 1e-12


def test_backlash_moves_ap_and_makes_vap_but_no_rp(setup):
    scene, cube, q = setup
    r = scene.tool_robot
    b = np.full(6, 2e-4)
    cell = RobotAlone(r, r, encoder_resolution_rad=np.zeros(6), backlash_rad=b)
    plan = cycle_plan(cube, cycles=3, speed_fractions=(1.0,), multidirectional=True)
    st = run_robot_alone(cell, plan, 0)
    assert max(pc.RP_l for pc in st.characteristics) < 1e-12
    assert min(pc.AP_p for pc in st.characteristics) > 1e-5
    # P1 reached from +x, +y, +z of the cube: the link trails against each approach
    k = 0
    bary = []
    for j in range(3):
        T_pre = cube.poses[k].copy()
        T_pre[:3, 3] += plan.approach_distance * cube.axes[:, j]
        q_pre = r.ikine(T_pre, q_ref=q[k])[0]
        bary.append(r.fkine(q[k] - b * np.sign(q[k] - q_pre))[:3, 3])
    bary = np.array(bary)
    expect = max(np.linalg.norm(a - c) for a in bary for c in bary)
    assert st.vap_m[k] == pytest.approx(expect, rel=1e-9)


def test_study_is_deterministic_under_its_seed_and_times_add_up(setup):
    scene, cube, q = setup
    true, model = configured_error(scene.tool_robot, 4)
    cell = calibrate_joint_noise(RobotAlone(true, model), q)
    plan = cycle_plan(cube, cycles=5, speed_fractions=(1.0, 0.1))
    a, b = run_robot_alone(cell, plan, 11), run_robot_alone(cell, plan, 11)
    c = run_robot_alone(cell, plan, 12)
    np.testing.assert_array_equal(a.positions, b.positions)
    assert a.summary() == b.summary()
    assert not np.allclose(a.positions, c.positions)
    assert a.summary()["mean_AP_p_m"] > 1e-4  # an uncalibrated 1 mm / 0.1 deg robot
    for f in plan.speed_fractions:
        np.testing.assert_allclose(a.cycle_time_s[f], a.move_s[f] + a.stabilization_time_s[f])
    # P1 is reached from P2 (the cycle is closed)
    q_cmd = _commands(cell, cube)
    v = cell.rated_speed_rad_s
    assert a.move_s[0.1][0] == pytest.approx(move_duration(q_cmd[1], q_cmd[0], 0.1 * v))


def _commands(cell, cube):
    ref, q = None, {}
    for i in (0, 4, 3, 2, 1):
        q[i] = ref = cell.command(cube.poses[i], q_ref=ref)
    return q


def test_joint_response_matches_python_control_and_ends_at_the_command(setup):
    scene, _, q = setup
    cell = RobotAlone(scene.tool_robot, scene.tool_robot)
    t, qt, move = joint_response(cell, q[1], q[0], 0.5)
    tau = cell.tau_in_s
    T_in = ct.tf([3 * tau, 1], np.polymul(np.polymul([tau, 1], [tau, 1]), [tau, 1]))
    ref = quintic(q[1], q[0], move, t)[0]
    for j in (0, 2, 4):
        y = ct.forced_response(T_in, t, ref[:, j] - q[1][j]).outputs + q[1][j]
        np.testing.assert_allclose(qt[:, j], y, atol=1e-9)
    np.testing.assert_allclose(qt[-1], q[0], atol=1e-9)


def test_joint_loop_filter_is_computed_once_read_only_with_unit_dc_gain():
    b, a = joint_loop_filter(0.01, 1e-3)
    again = joint_loop_filter(0.01, 1e-3)
    assert again[0] is b and again[1] is a  # cached: 55 legs in the scenario share it
    assert not b.flags.writeable and not a.flags.writeable
    assert b.shape == (4,) and a.shape == (4,) and a[0] == 1.0
    # T_in(0) = 1: the discrete filter passes a constant unchanged
    assert np.sum(b) / np.sum(a) == pytest.approx(1.0, rel=1e-9)
    assert joint_loop_filter(0.02, 1e-3)[0] is not b


def test_bad_input_raises_input_errors(setup):
    scene, cube, q = setup
    r = scene.tool_robot
    with pytest.raises(InputError, match="joint_sigma_rad"):
        RobotAlone(r, r, joint_sigma_rad=-np.ones(6))
    with pytest.raises(InputError, match="target_rp_m"):
        calibrate_joint_noise(RobotAlone(r, r, encoder_resolution_rad=np.full(6, 1e-3)), q)
    with pytest.raises(InputError, match="seed"):
        run_robot_alone(RobotAlone(r, r), cycle_plan(cube, cycles=2), -1)
    with pytest.raises(InputError, match="calibration"):
        after_calibration(r, 0, bogus=1)
