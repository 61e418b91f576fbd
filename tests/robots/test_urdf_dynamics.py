"""SymbolicDynamics of URDF robots against Pinocchio (issue 27, item 1).

A URDF's joint placements are general frames and its axes any unit vector: the
compiled engine's symbolic RNEA/CRBA read them from the Pinocchio model. Checked on
random states, ``||ours - pin|| / ||pin|| <= 1e-9`` for M (crba), h
(nonLinearEffects + B qd), qdd (aba) and the inverse dynamics, for the published
UR5 URDF (axes along y and z, a base turned by the cell) and for a variant whose
joint axes are unaligned (Pinocchio's ``JointModelRevoluteUnaligned``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from servocell.errors import InputError
from servocell.robots.catalog import load_robot, load_six_joint_robot
from servocell.robots.dynamic_params import Actuator, DynamicParams
from servocell.robots.dynamics import Dynamics
from servocell.robots.symbolic_dynamics import SymbolicDynamics
from servocell.transforms import homogeneous, rotx, roty, rotz

UR5 = Path(__file__).resolve().parents[2] / "examples" / "robots" / "ur5" / "ur5_robot.urdf"
N_STATES = 300
TOL = 1e-9

#: Unit axes replacing the UR5's (joint name -> axis): none along x, y or z.
UNALIGNED = {
    "shoulder_lift_joint": (0.0, 0.8, 0.6),
    "elbow_joint": (0.1, 0.99, 0.0),
    "wrist_2_joint": (0.36, 0.0, 0.48),  # not unit: the URDF's axis is normalized
}


def _unaligned_urdf(tmp_path: Path) -> Path:
    text = UR5.read_text(encoding="utf-8")
    for joint, (x, y, z) in UNALIGNED.items():
        head = text.index(f'<joint name="{joint}" type="revolute">')
        start = text.index("<axis xyz=", head)
        end = text.index("/>", start) + 2
        text = text[:start] + f'<axis xyz="{x} {y} {z}"/>' + text[end:]
    path = tmp_path / "ur5_unaligned.urdf"
    path.write_text(text, encoding="utf-8")
    return path


def _with_drives(params: DynamicParams) -> DynamicParams:
    """Gear-reflected rotors and damping on every joint (both terms exercised)."""
    acts = tuple(
        Actuator(100.0, 2e-5, 1e-4, a.rated_torque, a.rated_speed) for a in params.actuators
    )
    return DynamicParams(params.links, acts, np.array([0.3, -0.5, -9.7]))


def _rel(ours: np.ndarray, ref: np.ndarray) -> np.ndarray:
    axes = tuple(range(1, ref.ndim))
    return np.sqrt(((ours - ref) ** 2).sum(axes) / (ref**2).sum(axes))


def _robot(kind: str, tmp_path: Path):
    path = UR5 if kind == "ur5" else _unaligned_urdf(tmp_path)
    robot, params = load_robot(path)
    # a cell's base (turned and lifted) folded into the first placement
    base = homogeneous(rotz(2.6) @ roty(-0.35) @ rotx(0.17), [1.8, 0.2, 0.3])
    return robot.with_base(base), _with_drives(params)


def test_the_unaligned_variant_has_unaligned_joints(tmp_path):
    robot, _ = _robot("unaligned", tmp_path)
    kinds = [robot.model.joints[j].shortname() for j in range(1, 7)]
    assert kinds.count("JointModelRevoluteUnaligned") == len(UNALIGNED)


@pytest.mark.parametrize("kind", ["ur5", "unaligned"])
def test_symbolic_dynamics_of_a_urdf_robot_against_pinocchio(kind, tmp_path):
    robot, params = _robot(kind, tmp_path)
    dyn = Dynamics(robot, params)
    F = SymbolicDynamics(dyn).functions()
    n = robot.n
    rng = np.random.default_rng(27)
    q = rng.uniform(-np.pi, np.pi, (N_STATES, n))
    qd = rng.uniform(-2.0, 2.0, (N_STATES, n))
    u = rng.normal(0.0, 20.0, (N_STATES, n))
    ms = rng.uniform(0.8, 1.2, n)
    js = rng.uniform(0.8, 1.2, n)
    MS, JS = np.tile(ms, (N_STATES, 1)).T, np.tile(js, (N_STATES, 1)).T
    # the reference: Pinocchio on the model with the scaled parameters
    from servocell.robots.dynamic_params import LinkInertia

    scaled = DynamicParams(
        tuple(
            LinkInertia(lk.mass * a, lk.com, lk.inertia * b)
            for lk, a, b in zip(params.links, ms, js, strict=True)
        ),
        params.actuators,
        params.gravity,
    )
    ref = Dynamics(robot, scaled)
    M = np.array(F["M"].map(N_STATES)(q.T, MS, JS)).reshape(n, N_STATES, n).transpose(1, 0, 2)
    h = np.array(F["h"].map(N_STATES)(q.T, qd.T, MS, JS)).T
    qdd = np.array(F["forward"].map(N_STATES)(q.T, qd.T, u.T, MS, JS)).T
    tau = np.array(F["inverse"].map(N_STATES)(q.T, qd.T, qdd.T, MS, JS)).T
    assert _rel(M, ref.M_batch(q)).max() <= TOL
    assert _rel(h, ref.h_batch(q, qd)).max() <= TOL
    assert _rel(qdd, ref.forward_batch(q, qd, u)).max() <= TOL
    assert _rel(tau, ref.inverse_batch(q, qd, qdd)).max() <= TOL


def test_a_six_joint_stage_takes_unaligned_revolute_joints(tmp_path):
    robot, params = load_six_joint_robot(_unaligned_urdf(tmp_path), "tool_robot.model")
    assert robot.n == 6 and params.n == 6


def _with_joint_type(tmp_path: Path, joint: str, kind: str, extra: str = "") -> Path:
    text = UR5.read_text(encoding="utf-8")
    text = text.replace(
        f'<joint name="{joint}" type="revolute">', f'<joint name="{joint}" type="{kind}">'
    )
    path = tmp_path / f"ur5_{kind}.urdf"
    path.write_text(text + extra, encoding="utf-8")
    return path


def test_a_prismatic_joint_is_refused_by_a_six_joint_stage_naming_file_and_joint(tmp_path):
    path = _with_joint_type(tmp_path, "elbow_joint", "prismatic")
    with pytest.raises(InputError) as info:
        load_six_joint_robot(path, "tool_robot.model")
    assert info.value.field == "tool_robot.model"
    assert str(path) in str(info.value.got) and "elbow_joint is prismatic" in str(info.value.got)


def test_a_continuous_joint_is_refused_naming_the_joint(tmp_path):
    path = _with_joint_type(tmp_path, "wrist_3_joint", "continuous")
    with pytest.raises(InputError) as info:
        load_six_joint_robot(path, "camera_robot.model")
    assert info.value.field == "camera_robot.model"
    assert "wrist_3_joint" in info.value.expected + str(info.value.got)
