"""URDF and xacro robots: FK, Jacobian and dynamics against closed forms and a DH twin."""

from pathlib import Path

import numpy as np
import pytest

from servocell.errors import InputError, UnreachablePoseError
from servocell.robots import DHLink, DHRobot, ikine_all, irb4600, load_robot, load_urdf, ur5
from servocell.robots.dynamics import Actuator, DynamicParams, Dynamics, LinkInertia

DATA = Path(__file__).parent / "data"
URDF = DATA / "two_link.urdf"
XACRO = DATA / "two_link.urdf.xacro"
L1, L2, H = 0.6, 0.4, 0.5  # link lengths and shoulder height of the test arm, m
M1, M2, C1, C2 = 2.0, 1.0, 0.3, 0.2  # masses (kg) and com distances (m)


def _tip(q):
    """Closed form: rotation about +y by q takes x to (cos q, 0, -sin q)."""
    q1, q12 = q[0], q[0] + q[1]
    return np.array(
        [L1 * np.cos(q1) + L2 * np.cos(q12), 0.0, H - L1 * np.sin(q1) - L2 * np.sin(q12)]
    )


def _gravity(q, g=9.81):
    """dV/dq of V = g (m1 z1 + m2 z2): the torque that holds the arm still."""
    c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
    return np.array([-g * (M1 * C1 * c1 + M2 * (L1 * c1 + C2 * c12)), -g * M2 * C2 * c12])


@pytest.fixture(scope="module")
def arm():
    return load_urdf(URDF)


def test_fkine_and_jacobian_against_the_closed_form(arm):
    rng = np.random.default_rng(3)
    for q in rng.uniform(-3, 3, size=(5, 2)):
        T = arm.fkine(q)
        np.testing.assert_allclose(T[:3, 3], _tip(q), atol=1e-14)
        J = arm.jacobian(q)
        h = 1e-6
        num = np.column_stack([(_tip(q + h * e) - _tip(q - h * e)) / (2 * h) for e in np.eye(2)])
        np.testing.assert_allclose(J[:3], num, atol=1e-8)
        np.testing.assert_allclose(J[3:], [[0, 0], [1, 1], [0, 0]], atol=1e-15)
    batch = rng.uniform(-3, 3, size=(2, 3, 2))
    assert arm.fkine(batch).shape == (2, 3, 4, 4) and arm.jacobian(batch).shape == (2, 3, 6, 2)


def test_xacro_expands_to_the_same_robot_and_takes_args(arm):
    q = np.array([0.3, -1.1])
    np.testing.assert_allclose(
        load_urdf(XACRO, allow_xacro=True).fkine(q), arm.fkine(q), atol=1e-15
    )
    longer = load_urdf(XACRO, xacro_args={"l2": "0.5"}, allow_xacro=True)
    np.testing.assert_allclose(longer.fkine(np.zeros(2))[:3, 3], [L1 + 0.5, 0.0, H], atol=1e-15)


def test_xacro_with_ros_packages_and_meshes(tmp_path):
    """$(find pkg) includes resolve from `packages`; package:// meshes are never opened."""
    pkg = tmp_path / "src" / "my_arm_description"
    pkg.mkdir(parents=True)
    (pkg / "arm.xacro").write_text(XACRO.read_text())
    top = tmp_path / "cell.urdf.xacro"
    top.write_text(
        '<?xml version="1.0"?>\n<robot name="cell" xmlns:xacro="http://www.ros.org/wiki/xacro">'
        '<xacro:include filename="$(find my_arm_description)/arm.xacro"/>'
        '<link name="camera"><visual><geometry>'
        '<mesh filename="package://not_installed_pkg/meshes/camera.stl"/>'
        "</geometry></visual></link>"
        '<joint name="camera_mount" type="fixed"><parent link="tip"/><child link="camera"/>'
        "</joint></robot>"
    )
    robot = load_urdf(top, tip="camera", packages={"my_arm_description": pkg}, allow_xacro=True)
    q = np.array([0.2, 0.3])
    np.testing.assert_allclose(robot.fkine(q)[:3, 3], _tip(q), atol=1e-14)


def test_base_and_tool_are_applied():
    base = np.eye(4)
    base[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    base[:3, 3] = [1.0, 2.0, 0.0]
    tool = np.eye(4)
    tool[0, 3] = 0.1
    r = load_urdf(URDF, base=base, tool=tool)
    q = np.array([0.4, 0.2])
    ref = load_urdf(URDF).fkine(q) @ tool
    np.testing.assert_allclose(r.fkine(q), base @ ref, atol=1e-14)


def test_dynamics_from_the_urdf_match_the_closed_form_and_a_dh_twin(arm):
    dyn = Dynamics(arm, arm.dynamic_params())
    rng = np.random.default_rng(4)
    # DH twin: joint axes z_{i-1} must be the URDF's y axes: base rotated by Rx(-90 deg)
    # (y_urdf -> z), links along x; com and inertia re-expressed in the DH frames.
    Rx = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])  # Rx(-90 deg)
    base = np.eye(4)
    base[:3, :3] = Rx
    base[2, 3] = H
    lks = (DHLink(0.0, L1, 0.0, 0.0, (-3, 3)), DHLink(0.0, L2, 0.0, 0.0, (-3, 3)))
    twin = DHRobot(lks, base=base)
    I1 = Rx.T @ np.diag([0.001, 0.06, 0.06]) @ Rx
    I2 = Rx.T @ np.diag([0.0005, 0.0133, 0.0133]) @ Rx
    # DH frame i sits at the far end of link i: the com is (c - l) along x
    params = DynamicParams(
        (LinkInertia(M1, (C1 - L1, 0, 0), I1), LinkInertia(M2, (C2 - L2, 0, 0), I2)),
        (Actuator(1.0), Actuator(1.0)),
    )
    twin_dyn = Dynamics(twin, params)
    for q in rng.uniform(-3, 3, size=(4, 2)):
        np.testing.assert_allclose(twin.fkine(q)[:3, 3], _tip(q), atol=1e-14)
        np.testing.assert_allclose(dyn.gravity(q), _gravity(q), atol=1e-12)
        np.testing.assert_allclose(dyn.M(q), twin_dyn.M(q), atol=1e-12)
        qd = rng.uniform(-1, 1, 2)
        np.testing.assert_allclose(dyn.h(q, qd), twin_dyn.h(q, qd), atol=1e-12)
    np.testing.assert_array_equal(arm.dynamic_params().rated_torque, [80.0, 40.0])


def _three_link(tmp_path) -> Path:
    """The test arm with a third pitch joint at its tip and a 0.1 m hand after it."""
    text = URDF.read_text()
    wrist = """
  <link name="hand"><inertial><mass value="0.5"/>
    <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>
  <link name="palm"/>
  <joint name="wrist" type="revolute"><parent link="tip"/><child link="hand"/>
    <axis xyz="0 1 0"/><limit lower="-3.0" upper="3.0" effort="10" velocity="4.0"/></joint>
  <joint name="palm_joint" type="fixed"><parent link="hand"/><child link="palm"/>
    <origin xyz="0.1 0 0"/></joint>
</robot>"""
    path = tmp_path / "three_link.urdf"
    path.write_text(text.replace("</robot>", wrist))
    return path


def test_numeric_ik_finds_both_elbows_and_says_it_is_numeric(arm, tmp_path):
    robot = load_urdf(_three_link(tmp_path))
    assert robot.tip == "palm" and robot.n == 3
    q = np.array([0.5, 0.9, -0.6])
    T = robot.fkine(q)
    res = ikine_all(robot, T)
    assert res.method == "numeric-multistart" and not res.complete
    # closed form of the planar 3R pose (x, z, pitch): wrist point, then two elbows
    phi = q.sum()
    wx, wz = T[0, 3] - 0.1 * np.cos(phi), H - T[2, 3] - 0.1 * np.sin(phi)
    c2 = (wx**2 + wz**2 - L1**2 - L2**2) / (2 * L1 * L2)
    ref = []
    for q2 in (np.arccos(c2), -np.arccos(c2)):
        q1 = np.arctan2(wz, wx) - np.arctan2(L2 * np.sin(q2), L1 + L2 * np.cos(q2))
        ref.append([q1, q2, phi - q1 - q2])
    ref = np.angle(np.exp(1j * np.array(ref)))
    assert len(res) == 2
    found = np.angle(np.exp(1j * res.q))
    assert np.abs(found[:, None] - ref[None]).max(axis=2).min(axis=1).max() < 1e-8
    # the 2R arm: a full pose fixes q1 + q2, so one solution, found from every start
    one = ikine_all(arm, arm.fkine(q[:2]))
    assert len(one) == 1 and np.allclose(one.q[0], q[:2], atol=1e-8)
    with pytest.raises(UnreachablePoseError):
        far = np.eye(4)
        far[:3, 3] = [3.0, 0.0, 0.0]
        arm.ikine(far)


def test_built_in_dh_tables_match_the_ros_urdf_geometry():
    """The IRB 4600 and UR5 DH models against ROS-I's URDF geometry, through Pinocchio."""
    rng = np.random.default_rng(6)
    q = rng.uniform(-3, 3, size=(10, 6))
    irb = load_urdf(DATA / "irb4600_kinematics.urdf.xacro", allow_xacro=True)  # tip: tool0
    np.testing.assert_allclose(irb.fkine(q), irb4600().fkine(q), rtol=0, atol=1e-14)
    np.testing.assert_allclose(irb.jacobian(q), irb4600().jacobian(q), rtol=0, atol=1e-14)
    rz_pi = np.diag([-1.0, -1.0, 1.0, 1.0])  # ROS's base_link -> base (the DH base)
    ur = load_urdf(DATA / "ur5_kinematics.urdf", base=rz_pi)
    np.testing.assert_allclose(ur.fkine(q), ur5().fkine(q), rtol=0, atol=1e-14)
    np.testing.assert_allclose(ur.jacobian(q), ur5().jacobian(q), rtol=0, atol=1e-14)
    assert load_robot(DATA / "ur5_kinematics.urdf")[1] is None  # no masses: kinematics only


def test_ur5_dynamics_through_the_urdf_equal_the_dh_build():
    """Same links, two model builders: the DH one and the URDF one (6 joints)."""
    import pinocchio as pin

    from servocell.robots.models.ur5 import ur5_dynamic_params, ur5_dynamics

    rz_pi = np.diag([-1.0, -1.0, 1.0, 1.0])
    urdf = load_urdf(DATA / "ur5_kinematics.urdf", base=rz_pi)
    dh_params = ur5_dynamic_params()
    # each link's DH frame is fixed in its URDF joint frame: X = oMi^-1 T_dh at any q
    data = urdf.model.createData()
    pin.forwardKinematics(urdf.model, data, np.zeros(6))
    frames = ur5().fkine_all(np.zeros(6))
    links = []
    for j, lk in enumerate(dh_params.links, start=1):
        X = np.linalg.inv(data.oMi[j].homogeneous) @ frames[j]
        R, p = X[:3, :3], X[:3, 3]
        links.append(LinkInertia(lk.mass, R @ lk.com + p, R @ lk.inertia @ R.T))
    params = DynamicParams(tuple(links), dh_params.actuators, dh_params.gravity)
    ours, ref = Dynamics(urdf, params), ur5_dynamics()
    rng = np.random.default_rng(7)
    for q in rng.uniform(-3, 3, size=(4, 6)):
        qd = rng.uniform(-1, 1, 6)
        np.testing.assert_allclose(ours.M(q), ref.M(q), rtol=0, atol=1e-12)
        np.testing.assert_allclose(ours.h(q, qd), ref.h(q, qd), rtol=0, atol=1e-11)


def test_load_robot_reads_urdf_and_builtins():
    robot, params = load_robot(URDF)
    assert robot.n == 2 and params is not None and params.total_mass == pytest.approx(3.0)
    ur, p = load_robot("ur5")
    assert ur.name == "Universal Robots UR5" and p.n == 6
    with pytest.raises(InputError, match=r"^robot: expected one of irb4600, ur5"):
        load_robot("kuka.step")


def test_refusals_name_the_file_and_the_joint(tmp_path):
    with pytest.raises(InputError) as err:
        load_urdf(tmp_path / "missing.urdf")
    assert err.value.field == "path"
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(InputError) as err:
        load_urdf(bad)
    assert err.value.field == str(bad)
    cont = tmp_path / "continuous.urdf"
    cont.write_text(
        URDF.read_text().replace('name="elbow" type="revolute"', 'name="elbow" type="continuous"')
    )
    with pytest.raises(InputError) as err:
        load_urdf(cont)
    assert err.value.field == f"{cont}: joint elbow"
    with pytest.raises(InputError) as err:
        load_urdf(URDF, tip="hand")
    assert err.value.field == "tip" and "tip" in err.value.expected
    massless = tmp_path / "massless.urdf"
    text = URDF.read_text()
    start = text.index("<inertial>", text.index('<link name="link2">'))
    massless.write_text(text[:start] + text[text.index("</inertial>", start) + 11 :])
    robot = load_urdf(massless)
    assert robot.fkine(np.zeros(2)).shape == (4, 4)  # the kinematics still work
    with pytest.raises(InputError) as err:
        robot.dynamic_params()
    assert err.value.field == f"{massless}: link after joint elbow"
    bad_xacro = tmp_path / "bad.xacro"
    bad_xacro.write_text(XACRO.read_text().replace("${l1 / 2}", "${undefined_name}"))
    with pytest.raises(InputError) as err:
        load_urdf(bad_xacro, allow_xacro=True)
    assert err.value.field == str(bad_xacro)
