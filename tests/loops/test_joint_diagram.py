"""The inner joint loop wired from blocks against the hand-written loop classes."""

import control as ct
import numpy as np
import pytest

from servocell import sim
from servocell.control import youla
from servocell.loops.joint import (
    NonlinearInterface,
    inner_joint_loop,
    sampled_inner_joint_loop,
    youla_joint_controller,
)
from servocell.loops.joint_systems import InnerJointLoop, JointController, SampledInnerJointLoop
from servocell.loops.reference import StepReference
from servocell.loops.robot_plant import JointElasticity, JointFriction, RobotPlant
from servocell.robots.models.irb4600 import irb4600_dynamics
from servocell.sim.integrate import simulate as simulate_class
from servocell.sim.lti import DiscreteLTIBlock

TAU = 0.01
Q_R = np.deg2rad([30.0, 60.0, -45.0, 15.0, 45.0, 90.0])
Q0 = np.deg2rad([0.0, 10.0, -5.0, 0.0, 20.0, 0.0])


@pytest.fixture(scope="module")
def dyn():
    return irb4600_dynamics()


def run_diagram(loop, horizon, dt):
    cell = sim.Diagram(
        [sim.Step(Q_R, name="ref"), loop],
        [("ref.y", "joint_loop.q_R")],
        outputs={k: f"joint_loop.{k}" for k in loop.outputs},
    )
    return sim.simulate(cell, horizon, dt, output_dt=1e-3, params={"joint_loop.plant.q0": Q0})


def friction():
    return JointFriction(np.full(6, 20.0), np.full(6, 30.0))


def elasticity():
    k = np.array([1e7, 1e7, 5e6, 5e5, 5e5, 1e5])
    return JointElasticity(k, np.array([1e4, 1e4, 5e3, 300.0, 300.0, 50.0]), np.full(6, 1e-5))


@pytest.mark.parametrize(
    ("plant_kw", "options"),
    [
        ({}, {}),
        ({"friction": True}, {}),
        ({"elasticity": True}, {}),
        ({}, {"torque_limit": True}),
        ({}, {"torque_limit": True, "anti_windup": True}),
    ],
)
def test_diagram_loop_equals_the_loop_class(dyn, plant_kw, options):
    plant = RobotPlant(
        dyn,
        friction=friction() if plant_kw.get("friction") else None,
        elasticity=elasticity() if plant_kw.get("elasticity") else None,
        disturbance=lambda t: np.full(6, 50.0 * np.sin(20 * t)),
    )
    limit = 0.5 * dyn.params.rated_torque if options.get("torque_limit") else None
    aw = bool(options.get("anti_windup"))
    dt = 1e-4 if plant_kw.get("elasticity") else 2.5e-4
    g = youla_joint_controller(TAU)
    diagram = run_diagram(
        inner_joint_loop(plant, dyn, g, torque_limit=limit, anti_windup=aw), 0.15, dt
    )
    cls = InnerJointLoop(
        plant,
        NonlinearInterface(dyn, limit),
        JointController.from_tf(g, 6),
        StepReference(Q_R[None]),
        anti_windup=aw,
    )
    ref = simulate_class(cls, cls.initial_state(Q0[None]), 0.15, dt, output_dt=1e-3)
    for key in ("q", "q_link", "qd", "u", "v", "e"):
        scale = np.max(np.abs(ref.outputs[key])) + 1.0
        np.testing.assert_allclose(
            diagram.outputs[key], ref.outputs[key], rtol=0, atol=1e-12 * scale, err_msg=key
        )


def test_sampled_diagram_equals_the_sampled_loop_class(dyn):
    g = youla_joint_controller(TAU)
    plant = RobotPlant(dyn)
    diagram = run_diagram(sampled_inner_joint_loop(plant, dyn, g, 1e-3), 0.2, 2.5e-4)
    cls = SampledInnerJointLoop(
        plant, NonlinearInterface(dyn), DiscreteLTIBlock.from_tf(g, 1e-3), StepReference(Q_R[None])
    )
    ref = simulate_class(cls, cls.initial_state(Q0[None]), 0.2, 2.5e-4, output_dt=1e-3)
    assert diagram.mode == "sampled"
    for key in ("q", "q_link", "qd", "u"):
        scale = np.max(np.abs(ref.outputs[key])) + 1.0
        np.testing.assert_allclose(
            diagram.outputs[key], ref.outputs[key], rtol=0, atol=1e-12 * scale, err_msg=key
        )


def test_linearized_joint_loop_is_the_designed_t_on_every_joint(dyn):
    # exact nominal model: feedback linearization makes the loop T = (3 tau s + 1)/(tau s + 1)^3
    loop = inner_joint_loop(RobotPlant(dyn), dyn, youla_joint_controller(TAU))
    top = sim.Diagram([loop], inputs={"q_R": "joint_loop.q_R"}, outputs={"q": "joint_loop.q"})
    lin = sim.linearize(top, params={"joint_loop.plant.q0": Q0}, u0={"q_R": Q0})
    T = youla.t_double_integrator(TAU)
    w = np.logspace(0, 3.5, 12)
    resp = lin(1j * w)  # (6, 6, len(w))
    want = T(1j * w)
    for j in range(6):
        np.testing.assert_allclose(resp[j, j], want, rtol=1e-7)
        off = np.delete(resp[j], j, axis=0)
        assert np.max(np.abs(off)) < 1e-7
    np.testing.assert_allclose(ct.dcgain(lin), np.eye(6), atol=1e-7)


def test_joint_loop_diagram_draws(dyn):
    fig = inner_joint_loop(RobotPlant(dyn), dyn, youla_joint_controller(TAU)).draw()
    names = {t.get_text() for t in fig.axes[0].texts}
    assert {"err", "ctrl", "interface", "plant"} <= names


def test_single_joint_loop_link_scales_are_the_scaled_robot_and_q_rate_its_speed():
    """``link_scales`` gives the plant of a hand-scaled model; ``q_rate`` is dq/dt."""
    from servocell.errors import InputError
    from servocell.loops.joint import single_joint_loop
    from servocell.robots.dynamics import DynamicParams, Dynamics, LinkInertia

    dyn = irb4600_dynamics()
    g = youla_joint_controller(TAU)
    scales = np.array([[0.9, 1.1, 1.05, 0.95, 1.0, 1.08], [1.1, 0.92, 1.0, 1.04, 0.97, 1.0]])
    p = dyn.params
    links = tuple(
        LinkInertia(lk.mass * m, lk.com, lk.inertia * j)
        for lk, m, j in zip(p.links, scales[0], scales[1], strict=True)
    )
    true = Dynamics(dyn.robot, DynamicParams(links, p.actuators, p.gravity))

    def run(inner):
        step = sim.Diagram(
            [inner],
            inputs={"q_R": "inner.q_R"},
            outputs={"q": "inner.q", "q_rate": "inner.q_rate"},
        )
        return sim.simulate(step, 0.04, 5e-4, inputs={"q_R": 0.3}, engine="numpy")

    scaled = run(single_joint_loop(RobotPlant(dyn), dyn, g, 0, Q0, link_scales=scales))
    by_hand = run(single_joint_loop(RobotPlant(true), dyn, g, 0, Q0))
    np.testing.assert_allclose(scaled.outputs["q"], by_hand.outputs["q"], rtol=0, atol=1e-12)
    exact = run(single_joint_loop(RobotPlant(dyn), dyn, g, 0, Q0))
    assert np.max(np.abs(scaled.outputs["q"] - exact.outputs["q"])) > 1e-6  # the error shows
    q, rate = scaled.outputs["q"][0], scaled.outputs["q_rate"][0]
    # central differences (the ends are one-sided); measured 0.38 % of the peak rate
    centred = np.gradient(q, scaled.t)[1:-1]
    np.testing.assert_allclose(centred, rate[1:-1], rtol=0, atol=1e-2 * np.max(rate))
    with pytest.raises(InputError, match="link_scales"):
        single_joint_loop(RobotPlant(dyn), dyn, g, 0, Q0, link_scales=np.ones((2, 5)))
