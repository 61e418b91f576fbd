"""The inner joint loop (Figure 10) against analytic results and an adaptive solver."""

import control as ct
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from servocell.control import youla
from servocell.loops.joint import NonlinearInterface, youla_joint_controller
from servocell.loops.joint_systems import InnerJointLoop, JointController
from servocell.loops.reference import QuinticReference, StepReference
from servocell.loops.robot_plant import JointElasticity, JointFriction, RobotPlant
from servocell.robots.models.irb4600 import irb4600_dynamics
from servocell.sim.integrate import simulate

TAU = 0.01
Q_R = np.deg2rad([[30.0, 60.0, -45.0, 15.0, 45.0, 90.0]])


@pytest.fixture(scope="module")
def dyn():
    return irb4600_dynamics()


def make_loop(plant, nominal, reference, **kw):
    limit = kw.pop("torque_limit", None)
    return InnerJointLoop(
        plant,
        NonlinearInterface(nominal, limit),
        JointController.from_tf(youla_joint_controller(TAU), plant.n),
        reference,
        **kw,
    )


def test_exact_model_gives_the_designed_closed_loop_per_joint(dyn):
    loop = make_loop(RobotPlant(dyn), dyn, StepReference(Q_R))
    traj = simulate(loop, loop.initial_state(np.zeros((1, 6))), 0.3, 2.5e-4, output_dt=1e-3)
    unit = ct.step_response(youla.t_double_integrator(TAU), traj.t).outputs
    expected = unit[:, None] * Q_R[0]
    assert np.max(np.abs(traj.outputs["q_link"][0] - expected)) < 1e-6


def test_fixed_step_loop_matches_dop853(dyn):
    loop = make_loop(RobotPlant(dyn), dyn, StepReference(Q_R))
    x0 = loop.initial_state(np.zeros((1, 6)))
    traj = simulate(loop, x0, 0.2, 2.5e-4, output_dt=1e-3)
    ref = solve_ivp(
        lambda t, x: loop.derivatives(t, x[None])[0],
        (0.0, 0.2),
        x0[0],
        method="DOP853",
        rtol=1e-10,
        atol=1e-12,
        t_eval=traj.t,
    )
    assert np.max(np.abs(traj.x[0, :, :6] - ref.y[:6].T)) < 1e-6


def test_constant_torque_disturbance_leaves_the_analytic_offset(dyn):
    """No integrator in G: at rest q = q_R + 3 tau^2 M(q)^-1 d (derived in docs)."""
    d = np.array([200.0, -300.0, 100.0, 20.0, -10.0, 5.0])
    plant = RobotPlant(dyn, disturbance=lambda t: d)
    loop = make_loop(plant, dyn, StepReference(Q_R))
    traj = simulate(loop, loop.initial_state(Q_R), 1.0, 5e-4)
    q_end = traj.outputs["q_link"][0, -1]
    predicted = Q_R[0] + 3 * TAU**2 * np.linalg.solve(dyn.M(q_end), d)
    np.testing.assert_allclose(q_end, predicted, atol=1e-9)
    assert np.max(np.abs(q_end - Q_R[0])) > 1e-5  # the offset is really there


def test_saturation_respects_the_limit_and_the_loop_stays_stable(dyn):
    limit = dyn.params.rated_torque
    for aw in (False, True):
        loop = make_loop(
            RobotPlant(dyn), dyn, StepReference(Q_R), torque_limit=limit, anti_windup=aw
        )
        traj = simulate(loop, loop.initial_state(np.zeros((1, 6))), 0.5, 5e-4)
        assert traj.stable.all()
        assert np.all(np.abs(traj.outputs["u"][0]) <= limit * (1 + 1e-12))


def test_mismatch_and_friction_still_converge(dyn):
    from servocell.robots.dynamics import Dynamics
    from servocell.scenarios.fig11 import MISMATCH_PARAMS as P
    from servocell.scenarios.fig11 import _scaled

    true = Dynamics(dyn.robot, _scaled(dyn.params, 1.2))
    friction = JointFriction(np.array(P["viscous_nm_s_rad"]), np.array(P["coulomb_nm"]))
    loop = make_loop(RobotPlant(true, friction=friction), dyn, StepReference(Q_R))
    traj = simulate(loop, loop.initial_state(np.zeros((1, 6))), 0.6, 2.5e-4)
    assert traj.stable.all()
    err = np.abs(traj.outputs["q_link"][0] - Q_R[0])
    # settled into the 2 % band within 0.1 s despite the model error
    assert np.all(err[traj.t >= 0.1] <= 0.02 * np.abs(Q_R[0]))


def test_elastic_joints_lag_by_the_gravity_deflection(dyn):
    k = np.array([1e7, 1e7, 5e6, 5e5, 5e5, 1e5])
    el = JointElasticity(k, np.array([1e4, 1e4, 5e3, 300.0, 300.0, 50.0]), np.zeros(6))
    plant = RobotPlant(dyn, elasticity=el)
    loop = make_loop(plant, dyn, StepReference(Q_R))
    traj = simulate(loop, loop.initial_state(Q_R), 0.5, 1e-4)
    assert traj.stable.all()
    q_link = traj.outputs["q_link"][0, -1]
    q_motor = traj.outputs["q"][0, -1]
    gravity = plant._link.gravity(q_link)
    # the spring carries the link's gravity load, the encoders see the motor side
    np.testing.assert_allclose(q_motor - q_link, gravity / k, atol=1e-8)
    assert np.max(np.abs(gravity / k)) > 1e-4  # a deflection the encoders cannot see
    # the motor side holds q_R up to the small offset of a gravity term evaluated at the
    # motor angle instead of the link angle (3 tau^2 M^-1 dg, about 1e-7 rad here)
    np.testing.assert_allclose(q_motor, Q_R[0], atol=1e-6)


def test_quintic_reference_end_points_and_peak_speed():
    ref = QuinticReference(np.zeros((1, 2)), np.array([[1.0, -2.0]]), 0.5)
    np.testing.assert_allclose(ref(0.0), [[0.0, 0.0]])
    np.testing.assert_allclose(ref(0.5), [[1.0, -2.0]])
    np.testing.assert_allclose(ref(0.25), [[0.5, -1.0]])
    h = 1e-6
    speed = (ref(0.25 + h) - ref(0.25 - h)) / (2 * h)
    np.testing.assert_allclose(np.abs(speed), ref.peak_speed(), rtol=1e-6)


def test_sampled_loop_converges_to_the_continuous_one_as_the_rate_rises(dyn):
    from servocell.loops.joint_systems import SampledInnerJointLoop
    from servocell.sim.lti import DiscreteLTIBlock

    g = youla_joint_controller(TAU)
    cont = make_loop(RobotPlant(dyn), dyn, StepReference(Q_R))
    ref = simulate(cont, cont.initial_state(np.zeros((1, 6))), 0.2, 1e-4, output_dt=1e-3)
    errs = []
    for period in (1e-3, 2e-4):
        loop = SampledInnerJointLoop(
            RobotPlant(dyn),
            NonlinearInterface(dyn),
            DiscreteLTIBlock.from_tf(g, period),
            StepReference(Q_R),
        )
        traj = simulate(loop, loop.initial_state(np.zeros((1, 6))), 0.2, 1e-4, output_dt=1e-3)
        assert traj.mode == "sampled" and traj.stable.all()
        errs.append(np.max(np.abs(traj.outputs["q_link"][0] - ref.outputs["q_link"][0])))
    # sample-and-hold plus Tustin: the gap shrinks at least linearly with the period
    assert errs[1] < errs[0] / 4
    assert errs[0] > 1e-3  # at 1 kHz the sampled loop is visibly different
