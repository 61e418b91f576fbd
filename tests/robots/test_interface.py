"""One robot interface (servocell.robots.interface.Robot) for DH and URDF robots.

Issue 27, item 1: what every stage asks of a robot works the same for a built-in
robot, a DH table and a URDF (general joint placements, axes along y and z).
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from servocell.control.eye_in_hand import EyeInHand
from servocell.errors import InputError
from servocell.pipeline import symbolic_geometry as sg
from servocell.pipeline.cascade import robot_key
from servocell.robots import calibration as cal
from servocell.robots import irb4600, load_dh_table, load_urdf, ur5
from servocell.robots.interface import ROBOT_METHODS, Robot
from servocell.robots.jacobian import geometric_jacobian
from servocell.transforms import homogeneous, rotx, rotz

ROOT = Path(__file__).resolve().parents[2]
UR5_URDF = ROOT / "examples" / "robots" / "ur5" / "ur5_robot.urdf"
DATA = Path(__file__).resolve().parent / "data"

BASE = homogeneous(rotz(np.pi) @ rotx(0.1), [1.8, 0.1, 0.2])
TOOL = homogeneous(rotx(0.3), [0.01, 0.0, 0.15])


@pytest.fixture(scope="module")
def urdf():
    return load_urdf(UR5_URDF)


def _q(seed: int, n: int = 6, count: int = 8) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-np.pi, np.pi, (count, n))


def test_every_kind_of_robot_satisfies_the_interface(urdf, tmp_path):
    table = tmp_path / "arm.toml"
    table.write_text(
        'name = "arm"\n'
        + "".join(
            f"[[joint]]\nd_m = {d}\na_m = {a}\nalpha_deg = {al}\n"
            for d, a, al in ((0.3, 0.0, 90), (0.0, 0.4, 0), (0.0, 0.3, 0))
        ),
        encoding="utf-8",
    )
    robots = [irb4600(), ur5(), load_dh_table(table)[0], urdf]
    for robot in robots:
        assert isinstance(robot, Robot)
        assert all(hasattr(robot, m) for m in ROBOT_METHODS)
    assert [r.source for r in robots] == ["built-in", "built-in", str(table), str(UR5_URDF)]
    assert urdf.name == "ur5"  # the URDF's robot name


def test_the_urdf_frames_give_the_jacobian_as_a_dh_robots_do(urdf):
    """fkine_all's frames: joint i turns about z of frame i - 1 (the DH convention)."""
    robot = urdf.with_base(BASE).with_tool(TOOL)
    for q in _q(1):
        frames = robot.fkine_all(q)
        np.testing.assert_allclose(frames[-1] @ TOOL, robot.fkine(q), atol=1e-13)
        J = geometric_jacobian(frames, robot.fkine(q)[:3, 3])
        np.testing.assert_allclose(J, robot.jacobian(q), atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-6.0, 6.0), min_size=6, max_size=6))
def test_the_urdf_jacobian_is_the_derivative_of_its_forward_kinematics(q):
    robot = load_urdf(UR5_URDF, base=BASE, tool=TOOL)
    q = np.asarray(q)
    J, h = robot.jacobian(q), 1e-6
    for j in range(6):
        dq = np.zeros(6)
        dq[j] = h
        Tp, Tm = robot.fkine(q + dq), robot.fkine(q - dq)
        np.testing.assert_allclose((Tp[:3, 3] - Tm[:3, 3]) / (2 * h), J[:3, j], atol=1e-8)


@pytest.mark.parametrize("kind", ["dh", "urdf"])
def test_the_symbolic_kinematics_are_the_numeric_ones(kind, urdf):
    robot = (ur5() if kind == "dh" else urdf).with_base(BASE).with_tool(TOOL)
    q = ca.SX.sym("q", 6)
    F = ca.Function("f", [q], [sg.fkine(robot, q), sg.jacobian(robot, q)])
    for qk in _q(2):
        T, J = (np.array(x) for x in F(qk))
        np.testing.assert_allclose(T, robot.fkine(qk), atol=1e-12)
        np.testing.assert_allclose(J, robot.jacobian(qk), atol=1e-12)


@pytest.mark.parametrize("kind", ["dh", "urdf"])
def test_copies_change_base_tool_and_limits(kind, urdf):
    bare = ur5() if kind == "dh" else urdf
    lim = np.tile([-2.0, 2.5], (6, 1))
    robot = bare.with_base(BASE).with_tool(TOOL).with_qlim(lim)
    np.testing.assert_array_equal(robot.qlim, lim)
    np.testing.assert_array_equal(robot.base, BASE)
    # base and tool are still those given after the limits changed
    for q in _q(3):
        expected = BASE @ bare.with_base(np.eye(4)).fkine(q) @ TOOL
        np.testing.assert_allclose(robot.fkine(q), expected, atol=1e-12)
    assert robot.within_limits(np.full(6, 2.4)) and not robot.within_limits(np.full(6, 2.6))
    assert robot.name == bare.name and robot.source == bare.source


@pytest.mark.parametrize("kind", ["dh", "urdf"])
def test_the_structure_key_follows_the_kinematics(kind, urdf):
    bare = ur5() if kind == "dh" else urdf
    a, b = bare.with_base(BASE), bare.with_base(BASE)
    assert robot_key(a) == robot_key(b)
    assert robot_key(a) != robot_key(bare.with_base(np.eye(4)))
    assert robot_key(a) != robot_key(a.with_tool(TOOL))


def test_ik_solutions_say_how_they_were_found(urdf):
    dh, ur = ur5().with_base(BASE), urdf.with_base(BASE).with_tool(TOOL)
    for robot, method, complete in ((dh, "analytic-ur", True), (ur, "numeric-multistart", False)):
        T = robot.fkine(np.array([0.3, -1.0, 1.2, -0.5, 1.0, 0.2]))
        sols = robot.ik_solutions(T, q_ref=np.zeros(6))
        assert (sols.method, sols.complete) == (method, complete) and len(sols) >= 1
        for q in sols.q:
            np.testing.assert_allclose(robot.fkine(q), T, atol=1e-8)
        # the signature the preflight's reach checks use
        q = robot.ikine(T, q_ref=sols.q[0])[0]
        np.testing.assert_allclose(q, sols.q[0], atol=1e-8)


def test_the_flange_is_tool0_among_the_urs_two_leaves(urdf):
    assert urdf.tip == "tool0"
    assert load_urdf(UR5_URDF, tip="ee_link").tip == "ee_link"


def test_the_flange_is_the_one_leaf_of_a_chain():
    assert load_urdf(DATA / "two_link.urdf").tip == "tip"


def test_several_leaves_without_tool0_are_refused_listing_them(tmp_path):
    text = UR5_URDF.read_text(encoding="utf-8").replace('"tool0"', '"flange"')
    path = tmp_path / "ur5_no_tool0.urdf"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(InputError) as info:
        load_urdf(path, tip_field="tool_robot.flange_link")
    assert info.value.field == "tool_robot.flange_link"
    assert "ee_link" in info.value.expected and "flange" in info.value.expected


def test_eye_in_hand_takes_a_urdf_robot_and_refuses_a_non_robot(urdf):
    robot = urdf.with_base(BASE)
    e = EyeInHand(robot, TOOL, np.eye(4))
    q = np.array([0.3, -1.0, 1.2, -0.5, 1.0, 0.2])
    np.testing.assert_allclose(e.camera_pose(q), robot.fkine(q) @ TOOL, atol=1e-13)
    assert e.camera_jacobian(q).shape == (6, 6)
    with pytest.raises(InputError, match="robot: expected a robot"):
        EyeInHand("ur5", TOOL, np.eye(4))


def test_a_urdf_robot_is_calibrated_by_its_placement_errors(urdf):
    robot = urdf.with_base(BASE).with_tool(TOOL)
    point = TOOL[:3, 3]
    true = cal.perturbed(robot, 5, 1e-3, np.deg2rad(0.1))
    q = cal.random_configurations(robot, 60, 6)
    measured = cal.measure(true, q, 1e-5, 7, tool_point=point)
    result = cal.calibrate(robot, q, measured, tool_point=point)
    q_test = cal.random_configurations(robot, 40, 8)
    before = cal.rms_position_error(true, robot, q_test, point)
    after = cal.rms_position_error(true, result.robot, q_test, point)
    assert before > 1e-3 and after < 3e-5  # mm before, a few noise levels after
    # of the 36 placement errors, those positions cannot see (a turn about a joint's
    # own axis is a joint offset, ...) are fixed at nominal
    assert 18 < result.identifiability.rank < 36
    assert result.robot.source == robot.source


@pytest.mark.parametrize("kind", ["dh", "urdf"])
def test_a_joint_offset_shifts_the_forward_kinematics(kind, urdf):
    robot = (ur5() if kind == "dh" else urdf).with_base(BASE)
    d0 = np.array([0.01, -0.02, 0.005, 0.0, 0.01, 0.02])
    off = cal.joint_offset(robot, d0)
    for q in _q(9):
        np.testing.assert_allclose(off.fkine(q), robot.fkine(q + d0), atol=1e-12)
