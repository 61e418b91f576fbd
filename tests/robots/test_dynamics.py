"""Tests of servocell.robots.dynamics against independent checks.

Independent means: hand-written Euler-Lagrange equations, the DH forward
kinematics of ``dh.py`` (not Pinocchio's), finite differences, and physics
invariants (energy conservation, skew symmetry of dM/dt - 2C).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from servocell.errors import InputError
from servocell.robots.dh import DHLink, DHRobot
from servocell.robots.dynamics import (
    Actuator,
    DynamicParams,
    Dynamics,
    LinkInertia,
    build_pinocchio_model,
    with_payload,
)
from servocell.robots.models.irb4600 import (
    ESTIMATED_CATALOGUE_MASS_KG,
    ESTIMATED_FIXED_BASE_MASS_KG,
    PAYLOAD_KG,
    irb4600,
    irb4600_dynamic_params,
    irb4600_dynamics,
)

G0 = 9.81


def _random_q(robot: DHRobot, rng: np.random.Generator, size=None) -> np.ndarray:
    lo, hi = robot.qlim.T
    shape = (robot.n,) if size is None else (size, robot.n)
    return rng.uniform(np.maximum(lo, -np.pi), np.minimum(hi, np.pi), shape)


def _rot(axis: str, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    R = {
        "x": [[1, 0, 0], [0, c, -s], [0, s, c]],
        "y": [[c, 0, s], [0, 1, 0], [-s, 0, c]],
        "z": [[c, -s, 0], [s, c, 0], [0, 0, 1]],
    }[axis]
    return np.array(R, dtype=float)


@pytest.fixture(scope="module")
def irb() -> Dynamics:
    return irb4600_dynamics(PAYLOAD_KG)


def _com_world(dyn: Dynamics, q: np.ndarray) -> np.ndarray:
    """Link centres of mass in the world, (n, 3), from dh.py's fkine_all (not Pinocchio)."""
    T = dyn.robot.fkine_all(q)[1:]
    return np.array(
        [Ti[:3, :3] @ lk.com + Ti[:3, 3] for Ti, lk in zip(T, dyn.params.links, strict=True)]
    )


# -- model construction -------------------------------------------------------------------


def test_pinocchio_frames_reproduce_dh_fkine_all():
    rng = np.random.default_rng(1)
    base = np.eye(4)
    base[:3, :3] = _rot("z", 0.4) @ _rot("x", 0.2)
    base[:3, 3] = [0.3, -1.2, 0.1]
    tool = np.eye(4)
    tool[:3, :3] = _rot("y", 0.3)
    tool[:3, 3] = [0.01, 0.02, 0.2]
    # Calibrated links may carry Hayati's beta (here on the parallel axes 2-3 and one more).
    nominal = irb4600(base)
    betas = (0.0, 0.01, -0.02, 0.0, 0.003, 0.0)
    links = tuple(
        dataclasses.replace(lk, beta=b) for lk, b in zip(nominal.links, betas, strict=True)
    )
    robot = dataclasses.replace(nominal, links=links, tool=tool)
    dyn = Dynamics(robot, irb4600_dynamic_params())
    model, data = dyn.model, dyn.data
    ids = [model.getFrameId(f"dh{i}") for i in range(robot.n + 1)]
    for q in _random_q(robot, rng, 20):
        pin.framesForwardKinematics(model, data, q)
        want = robot.fkine_all(q)
        for i, fid in enumerate(ids):
            np.testing.assert_allclose(data.oMf[fid].homogeneous, want[i], atol=1e-12)
        # Joint i frame is DH frame i-1 rotated by theta_i = q_i + offset_i about z_{i-1}.
        p = robot.dh_array()
        for i in range(robot.n):
            Rz = np.eye(4)
            Rz[:3, :3] = _rot("z", q[i] + p[i, 3])
            np.testing.assert_allclose(data.oMi[i + 1].homogeneous, want[i] @ Rz, atol=1e-12)
        tid = model.getFrameId("tool")
        np.testing.assert_allclose(data.oMf[tid].homogeneous, robot.fkine(q), atol=1e-12)


def test_link_com_placed_in_dh_frame(irb):
    # Pinocchio's centre of mass of the whole robot against the DH-frame coms.
    rng = np.random.default_rng(2)
    masses = np.array([lk.mass for lk in irb.params.links])
    for q in _random_q(irb.robot, rng, 5):
        want = masses @ _com_world(irb, q) / masses.sum()
        got = pin.centerOfMass(irb.model, irb.data, q)
        np.testing.assert_allclose(got, want, atol=1e-12)


def test_link_inertia_rotated_into_joint_frame():
    # One link whose frame i is rotated against joint frame i (alpha = 90 deg, a, d != 0):
    # its kinetic energy for a unit joint rate must equal the hand value
    # 0.5 (m |w x c|^2 + w^T I_world w) with c, I taken from the DH frame.
    link = DHLink(d=0.3, a=0.5, alpha=np.pi / 2, offset=0.2)
    robot = DHRobot((link,))
    inertia = np.array([[0.4, 0.05, 0.02], [0.05, 0.3, -0.03], [0.02, -0.03, 0.2]])
    com = np.array([0.1, -0.2, 0.3])
    params = DynamicParams((LinkInertia(7.0, com, inertia),), (Actuator(1.0),))
    dyn = Dynamics(robot, params)
    q = np.array([0.7])
    T1 = robot.fkine_all(q)[1]
    R, c = T1[:3, :3], T1[:3, :3] @ com + T1[:3, 3]
    w = np.array([0.0, 0.0, 1.0])  # joint 1 turns about z_0 of the base
    want = 7.0 * np.sum(np.cross(w, c) ** 2) + w @ R @ inertia @ R.T @ w
    np.testing.assert_allclose(dyn.M(q)[0, 0], want, rtol=1e-13)


def test_armature_and_informational_fields():
    params = irb4600_dynamic_params()
    model = build_pinocchio_model(irb4600(), params)
    r = params.gear_ratios
    Jm = np.array([a.rotor_inertia for a in params.actuators])
    Bm = np.array([a.motor_damping for a in params.actuators])
    np.testing.assert_allclose(model.armature, r**2 * Jm, rtol=1e-15)
    np.testing.assert_allclose(model.damping, r**2 * Bm, rtol=1e-15)
    np.testing.assert_allclose(model.gravity.linear, [0, 0, -G0])
    assert model.nq == model.nv == 6


# -- M, h, C, forward ---------------------------------------------------------------------


def test_M_symmetric_positive_definite(irb):
    rng = np.random.default_rng(3)
    for q in _random_q(irb.robot, rng, 50):
        M = irb.M(q)
        assert M.shape == (6, 6)
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0.0


def test_reflected_inertia_and_damping_exact():
    rng = np.random.default_rng(4)
    params = irb4600_dynamic_params()
    bare = DynamicParams(
        params.links,
        tuple(
            dataclasses.replace(a, rotor_inertia=0.0, motor_damping=0.0) for a in params.actuators
        ),
        params.gravity,
    )
    robot = irb4600()
    full, rigid = Dynamics(robot, params), Dynamics(robot, bare)
    r = params.gear_ratios
    Jm = np.array([a.rotor_inertia for a in params.actuators])
    Bm = np.array([a.motor_damping for a in params.actuators])
    for q in _random_q(robot, rng, 10):
        qd = rng.normal(size=6)
        np.testing.assert_allclose(full.M(q) - rigid.M(q), np.diag(r**2 * Jm), atol=1e-12)
        np.testing.assert_allclose(full.h(q, qd) - rigid.h(q, qd), r**2 * Bm * qd, atol=1e-10)
        np.testing.assert_allclose(full.gravity(q), rigid.gravity(q), atol=1e-12)


def _two_link(offsets=(0.3, -0.5)):
    """Planar two-link arm in the vertical x-y plane (joint axes along z, gravity -y)."""
    l1, l2, lc1, lc2 = 0.8, 0.6, 0.35, 0.25
    m1, m2, I1, I2 = 3.0, 2.0, 0.11, 0.07
    r, Jm, Bm = (50.0, 30.0), (2e-4, 1e-4), (1e-3, 2e-3)
    robot = DHRobot(
        (DHLink(0.0, l1, 0.0, offsets[0]), DHLink(0.0, l2, 0.0, offsets[1])), name="2R"
    )
    # com in DH frame i, which sits at the link's far end: x = -(l - lc).
    links = (
        LinkInertia(m1, (lc1 - l1, 0.0, 0.0), np.diag([0.0, I1, I1])),
        LinkInertia(m2, (lc2 - l2, 0.0, 0.0), np.diag([0.0, I2, I2])),
    )
    acts = tuple(Actuator(ri, ji, bi) for ri, ji, bi in zip(r, Jm, Bm, strict=True))
    params = DynamicParams(links, acts, (0.0, -G0, 0.0))
    const = dict(l1=l1, lc1=lc1, lc2=lc2, m1=m1, m2=m2, I1=I1, I2=I2)
    J = np.array([ri**2 * ji for ri, ji in zip(r, Jm, strict=True)])
    B = np.array([ri**2 * bi for ri, bi in zip(r, Bm, strict=True)])
    return Dynamics(robot, params), const, J, B, np.array(offsets)


def test_two_link_against_euler_lagrange():
    dyn, k, J, B, off = _two_link()
    l1, lc1, lc2, m1, m2, I1, I2 = (k[x] for x in ("l1", "lc1", "lc2", "m1", "m2", "I1", "I2"))
    rng = np.random.default_rng(5)
    for _ in range(20):
        q, qd = rng.uniform(-np.pi, np.pi, 2), rng.normal(size=2) * 2
        t1, t2 = q + off  # the DH angles
        c2, s2 = np.cos(t2), np.sin(t2)
        # Lagrangian of two rods in a vertical plane (e.g. Spong, Robot Modeling and Control).
        M = np.array(
            [
                [m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + I1 + I2,
                 m2 * (lc2**2 + l1 * lc2 * c2) + I2],
                [m2 * (lc2**2 + l1 * lc2 * c2) + I2, m2 * lc2**2 + I2],
            ]
        )  # fmt: skip
        hh = -m2 * l1 * lc2 * s2
        Cqd = np.array([hh * (2 * qd[0] * qd[1] + qd[1] ** 2), -hh * qd[0] ** 2])
        g = np.array(
            [
                (m1 * lc1 + m2 * l1) * G0 * np.cos(t1) + m2 * lc2 * G0 * np.cos(t1 + t2),
                m2 * lc2 * G0 * np.cos(t1 + t2),
            ]
        )
        np.testing.assert_allclose(dyn.M(q), M + np.diag(J), atol=1e-10)
        np.testing.assert_allclose(dyn.gravity(q), g, atol=1e-10)
        np.testing.assert_allclose(dyn.coriolis_matrix(q, qd) @ qd, Cqd, atol=1e-10)
        np.testing.assert_allclose(dyn.h(q, qd), Cqd + B * qd + g, atol=1e-10)
        u = rng.normal(size=2) * 10
        qdd = np.linalg.solve(M + np.diag(J), u - Cqd - B * qd - g)
        np.testing.assert_allclose(dyn.forward(q, qd, u), qdd, atol=1e-10)


def test_forward_matches_aba_and_solve(irb):
    rng = np.random.default_rng(6)
    for q in _random_q(irb.robot, rng, 20):
        qd, u = rng.normal(size=6), rng.normal(size=6) * 100
        via_solve = np.linalg.solve(irb.M(q), u - irb.h(q, qd))
        np.testing.assert_allclose(irb.forward(q, qd, u), via_solve, rtol=1e-10, atol=1e-10)
        aba = pin.aba(irb.model, irb.model.createData(), q, qd, u - irb.B * qd)
        np.testing.assert_allclose(irb.forward(q, qd, u), aba, rtol=1e-12, atol=1e-12)
        # inverse is the exact inverse of forward (feedback linearization, Eq. 23).
        np.testing.assert_allclose(irb.inverse(q, qd, irb.forward(q, qd, u)), u, atol=1e-8)


def test_coriolis_skew_symmetry_and_h(irb):
    # dM/dt - 2C is skew symmetric; dM/dt by central differences along qd.
    rng = np.random.default_rng(7)
    eps = 1e-6
    for q in _random_q(irb.robot, rng, 5):
        qd = rng.normal(size=6)
        Mdot = (irb.M(q + eps * qd) - irb.M(q - eps * qd)) / (2 * eps)
        N = Mdot - 2 * irb.coriolis_matrix(q, qd)
        np.testing.assert_allclose(N + N.T, 0.0, atol=1e-6 * np.abs(Mdot).max())
        C = irb.coriolis_matrix(q, qd)
        np.testing.assert_allclose(
            irb.h(q, qd), C @ qd + irb.B * qd + irb.gravity(q), rtol=1e-10, atol=1e-9
        )


def test_gravity_equals_moment_of_link_weights(irb):
    # g_j(q) = -sum_i z_{j-1} . ((c_i - o_{j-1}) x m_i g), from dh.py frames only.
    rng = np.random.default_rng(8)
    masses = np.array([lk.mass for lk in irb.params.links])
    grav = irb.params.gravity
    for q in [np.zeros(6), *_random_q(irb.robot, rng, 5)]:
        T = irb.robot.fkine_all(q)
        c = _com_world(irb, q)
        want = np.array(
            [
                -sum(
                    T[j][:3, 2] @ np.cross(c[i] - T[j][:3, 3], masses[i] * grav)
                    for i in range(j, 6)
                )
                for j in range(6)
            ]
        )
        np.testing.assert_allclose(irb.gravity(q), want, rtol=1e-12, atol=1e-9)


def test_gravity_joint2_at_zero_by_hand():
    # At q = 0 the lower arm is vertical and the upper arm points along +x; axis 2 is
    # the world y axis through (0.175, 0, 0.495). A weight m g at world x has moment
    # m g (x - 0.175) about +y, and g_2 = -(that sum). Coms: link 2 (0.175, 0, 0.495 + 0.9
    # - 0.48); link 3 at frame 3 (0.175, 0, 1.57) + R3 (-0.1, 0, -0.12) = x 0.055; link 4
    # at the wrist centre x 1.135 - 0.48; link 5 x 1.135 + 0.03; link 6 x 1.27 - 0.02;
    # payload 60 kg at the flange, x 1.27.
    dyn = irb4600_dynamics(PAYLOAD_KG)
    m = [lk.mass for lk in irb4600_dynamic_params().links]
    x = {1: 0.175, 2: 0.055, 3: 1.135 - 0.48, 4: 1.135 + 0.03, 5: 1.27 - 0.02}
    moment = sum(m[i] * (x[i] - 0.175) for i in x) + PAYLOAD_KG * (1.27 - 0.175)
    assert dyn.gravity(np.zeros(6))[1] == pytest.approx(-G0 * moment, rel=1e-12)


def test_gravity_invariant_under_base_rotation():
    # Rotating the base and the gravity vector together changes nothing.
    rng = np.random.default_rng(9)
    base = np.eye(4)
    base[:3, :3] = _rot("x", 0.7) @ _rot("z", -0.3)
    base[:3, 3] = [1.0, 2.0, 3.0]
    p = irb4600_dynamic_params()
    tilted = DynamicParams(p.links, p.actuators, base[:3, :3] @ p.gravity)
    a, b = irb4600_dynamics(params=p), irb4600_dynamics(base=base, params=tilted)
    for q in _random_q(a.robot, rng, 5):
        qd = rng.normal(size=6)
        np.testing.assert_allclose(a.h(q, qd), b.h(q, qd), atol=1e-9)
        np.testing.assert_allclose(a.M(q), b.M(q), atol=1e-11)


# -- energy -------------------------------------------------------------------------------


def test_energy_conserved_unactuated_undamped():
    p = irb4600_dynamic_params(PAYLOAD_KG)
    undamped = DynamicParams(
        p.links, tuple(dataclasses.replace(a, motor_damping=0.0) for a in p.actuators), p.gravity
    )
    dyn = irb4600_dynamics(params=undamped)
    u = np.zeros(6)
    q0 = np.array([0.3, 0.4, -0.6, 0.8, 0.5, -0.2])
    qd0 = np.array([0.5, -0.3, 0.4, 1.0, -0.8, 1.5])

    def rhs(_t, x):
        return np.concatenate([x[6:], dyn.forward(x[:6], x[6:], u)])

    sol = solve_ivp(
        rhs, (0.0, 1.0), np.concatenate([q0, qd0]), method="DOP853", rtol=1e-10, atol=1e-10
    )
    assert sol.success
    E = np.array([dyn.energy(x[:6], x[6:]) for x in sol.y.T[:: max(1, sol.y.shape[1] // 50)]])
    E = np.append(E, dyn.energy(sol.y[:6, -1], sol.y[6:, -1]))
    # The motion is not trivial: the arm falls, kinetic and potential energy trade.
    assert np.ptp(sol.y[1]) > 0.1
    scale = abs(dyn.kinetic_energy(q0, qd0)) + abs(dyn.potential_energy(q0))
    assert np.abs(E - E[0]).max() / scale < 1e-6
    # Our own potential: -sum m g . c with coms from dh.py, equal to Pinocchio's.
    m = np.array([lk.mass for lk in dyn.params.links])
    own = -float(m @ (_com_world(dyn, q0) @ dyn.params.gravity))
    assert dyn.potential_energy(q0) == pytest.approx(own, rel=1e-12)


def test_damping_dissipates_energy(irb):
    # dE/dt = -qd^T B qd for u = 0 (the reflected damping is a pure loss).
    rng = np.random.default_rng(10)
    q, qd = _random_q(irb.robot, rng), rng.normal(size=6)
    qdd = irb.forward(q, qd, np.zeros(6))
    dt = 1e-6
    dE = (irb.energy(q + dt * qd, qd + dt * qdd) - irb.energy(q - dt * qd, qd - dt * qdd)) / (
        2 * dt
    )
    assert dE == pytest.approx(-qd @ (irb.B * qd), rel=1e-5)


# -- batched API --------------------------------------------------------------------------


def test_batched_equals_loop(irb):
    rng = np.random.default_rng(11)
    Q = _random_q(irb.robot, rng, 7)
    Qd, U = rng.normal(size=(7, 6)), rng.normal(size=(7, 6)) * 50
    Mb, hb = irb.M_batch(Q), irb.h_batch(Q, Qd)
    fb, gb = irb.forward_batch(Q, Qd, U), irb.gravity_batch(Q)
    ib = irb.inverse_batch(Q, Qd, fb)
    assert Mb.shape == (7, 6, 6) and hb.shape == fb.shape == gb.shape == (7, 6)
    for k in range(7):
        np.testing.assert_array_equal(Mb[k], irb.M(Q[k]))
        np.testing.assert_array_equal(hb[k], irb.h(Q[k], Qd[k]))
        np.testing.assert_array_equal(fb[k], irb.forward(Q[k], Qd[k], U[k]))
        np.testing.assert_array_equal(gb[k], irb.gravity(Q[k]))
        np.testing.assert_allclose(ib[k], U[k], atol=1e-8)
    # Non-contiguous input (a column slice) is accepted.
    wide = np.concatenate([Q, Q], axis=1)[:, ::2]
    np.testing.assert_allclose(irb.h_batch(wide, Qd), irb.h_batch(np.ascontiguousarray(wide), Qd))


def test_results_are_not_views_of_pinocchio_data(irb):
    # The simulator keeps returned arrays; a later call must not overwrite them.
    q, qd, u = np.full(6, 0.2), np.ones(6), np.ones(6)
    M, h, f, g = irb.M(q), irb.h(q, qd), irb.forward(q, qd, u), irb.gravity(q)
    C = irb.coriolis_matrix(q, qd)
    saved = [x.copy() for x in (M, h, f, g, C)]
    q2 = q + 0.5
    irb.M(q2), irb.h(q2, qd), irb.forward(q2, qd, u), irb.gravity(q2), irb.coriolis_matrix(q2, qd)
    for x, y in zip((M, h, f, g, C), saved, strict=True):
        np.testing.assert_array_equal(x, y)


# -- estimated IRB 4600 parameters --------------------------------------------------------


def test_irb4600_estimated_parameters_plausible():
    p = irb4600_dynamic_params()
    assert p.total_mass + ESTIMATED_FIXED_BASE_MASS_KG == pytest.approx(
        ESTIMATED_CATALOGUE_MASS_KG
    )
    assert 412.0 <= ESTIMATED_CATALOGUE_MASS_KG <= 435.0
    assert np.all((p.gear_ratios >= 50) & (p.gear_ratios <= 250))
    np.testing.assert_allclose(np.rad2deg(p.rated_speed), [175, 175, 175, 250, 250, 360])
    # Worst-case static gravity torque with the rated payload stays below the rated torque.
    dyn = irb4600_dynamics(PAYLOAD_KG)
    Q = _random_q(dyn.robot, np.random.default_rng(12), 2000)
    assert np.all(np.abs(dyn.gravity_batch(Q)).max(axis=0) < p.rated_torque)
    with_load = irb4600_dynamic_params(PAYLOAD_KG)
    assert with_load.total_mass == pytest.approx(p.total_mass + PAYLOAD_KG)


def test_with_payload_parallel_axis():
    # A point payload on the last link equals an extra body at the same place.
    dyn, *_ = _two_link()
    p = dyn.params
    loaded = Dynamics(dyn.robot, with_payload(p, 1.5, (0.1, 0.05, 0.0)))
    model = build_pinocchio_model(dyn.robot, p)
    # DH frame 2 sits at x = a_2 in joint frame 2 (alpha = d = 0).
    flange = pin.SE3(np.eye(3), np.array([dyn.robot.links[1].a, 0.0, 0.0]))
    point = pin.Inertia(1.5, np.array([0.1, 0.05, 0.0]), np.zeros((3, 3)))
    model.appendBodyToJoint(2, point, flange)
    data = model.createData()
    q, qd = np.array([0.4, -1.1]), np.array([0.3, 0.7])
    np.testing.assert_allclose(loaded.M(q), pin.crba(model, data, q), atol=1e-12)
    np.testing.assert_allclose(
        loaded.h(q, qd), pin.nonLinearEffects(model, data, q, qd) + dyn.B * qd, atol=1e-12
    )
    assert with_payload(p, 0.0) is p


# -- bad input ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda d: d.M(np.zeros(5)), "q"),
        (lambda d: d.M([0, 0, np.nan, 0, 0, 0]), "q"),
        (lambda d: d.M(["a"] * 6), "q"),
        (lambda d: d.h(np.zeros(6), np.full(6, np.inf)), "qd"),
        (lambda d: d.forward(np.zeros(6), np.zeros(6), np.zeros(7)), "u"),
        (lambda d: d.forward(np.zeros(6), np.zeros(6), [0, 0, 0, 0, 0, -np.inf]), "u"),
        (lambda d: d.M_batch(np.zeros(6)), "q"),
        (lambda d: d.h_batch(np.zeros((3, 6)), np.zeros((2, 6))), "qd"),
        (lambda d: d.forward_batch(np.zeros((2, 6)), np.zeros((2, 6)), np.zeros((2, 5))), "u"),
    ],
)
def test_bad_call_input_raises(irb, call, field):
    with pytest.raises(InputError) as err:
        call(irb)
    assert err.value.field == field


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: LinkInertia(-1.0), "mass"),
        (lambda: LinkInertia(1.0, com=(0, 0)), "com"),
        (lambda: LinkInertia(1.0, inertia=np.diag([1.0, 1.0, 3.0])), "inertia"),
        (lambda: LinkInertia(1.0, inertia=[[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]), "inertia"),
        (lambda: Actuator(0.0), "gear_ratio"),
        (lambda: Actuator(100.0, rotor_inertia=-1e-4), "rotor_inertia"),
        (lambda: Actuator(100.0, motor_damping=np.nan), "motor_damping"),
        (lambda: Actuator(100.0, rated_torque=0.0), "rated_torque"),
        (lambda: DynamicParams((LinkInertia(1.0),), ()), "actuators"),
        (lambda: DynamicParams((LinkInertia(1.0),), (Actuator(1.0),), (0, -9.81)), "gravity"),
        (
            lambda: Dynamics(irb4600(), DynamicParams((LinkInertia(1.0),), (Actuator(1.0),))),
            "params",
        ),
        (lambda: build_pinocchio_model("robot", irb4600_dynamic_params()), "robot"),
    ],
)
def test_bad_parameters_raise(make, field):
    with pytest.raises(InputError) as err:
        make()
    assert err.value.field == field


def test_params_are_frozen():
    lk = LinkInertia(1.0, (0, 0, 0.1), np.eye(3) * 0.01)
    with pytest.raises(dataclasses.FrozenInstanceError):
        lk.mass = 2.0  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        lk.com[0] = 1.0
