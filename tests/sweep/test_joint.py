"""The fig11-mismatch sweep's chunk against each run alone, with its own true robot.

The chunk is one batch with per-run link scales (parameters of one compiled build);
the reference builds each run's true robot by hand (scaled links, its own Pinocchio
model) and simulates it alone on the numpy engine.
"""

import numpy as np

from servocell import sim
from servocell.loops.joint import inner_joint_loop, youla_joint_controller
from servocell.loops.robot_plant import RobotPlant
from servocell.metrics import step_metrics
from servocell.robots.dynamics import DynamicParams, Dynamics, LinkInertia
from servocell.robots.models.irb4600 import irb4600, irb4600_dynamic_params
from servocell.sweep import joint


def _reference_run(settings, factors):
    """One run alone, its true robot built by hand, on the numpy engine."""
    nominal = irb4600_dynamic_params()
    links = tuple(
        LinkInertia(lk.mass * f, lk.com, lk.inertia * f)
        for lk, f in zip(nominal.links, factors, strict=True)
    )
    true = Dynamics(irb4600(), DynamicParams(links, nominal.actuators, nominal.gravity))
    q_target = np.deg2rad(settings.q_target_deg)
    nominal_dyn = Dynamics(irb4600(), nominal)
    loop = inner_joint_loop(
        RobotPlant(true), nominal_dyn, youla_joint_controller(settings.tau_in_s)
    )
    cell = sim.Diagram(
        [sim.Step(q_target, name="ref"), loop],
        [("ref.y", "joint_loop.q_R")],
        outputs={"q_link": "joint_loop.q_link"},
    )
    traj = sim.simulate(
        cell, settings.horizon_s, settings.dt_s, output_dt=settings.output_dt_s,
        params={"joint_loop.plant.q0": np.deg2rad(np.asarray(settings.q_start_deg, float))},
        engine="numpy",
    )  # fmt: skip
    q = traj.outputs["q_link"][0]
    per_joint = [step_metrics(traj.t, q[:, j], q_target[j]) for j in range(6)]
    return {
        "final_error_rad": max(abs(m["final_error"]) for m in per_joint),
        "overshoot_pct": max(m["overshoot_pct"] for m in per_joint),
        "settling_time_s": max(m["settling_time_s"] for m in per_joint),
    }


def test_each_run_matches_the_run_alone_with_its_own_true_robot():
    settings = joint.JointSettings(horizon_s=0.3)
    params = {"mass_factor": np.array([0.8, 1.25])}
    links = np.array([[1.1, 0.9, 1.0, 1.05, 0.95, 1.2], [0.9, 1.1, 1.0, 0.95, 1.05, 0.8]])
    for i in range(6):
        params[f"link{i + 1}_mass_factor"] = links[:, i]
    got = joint.evaluate(settings, params, [np.random.default_rng(b) for b in range(2)])
    assert got["stable"].all()
    for b in range(2):
        ref = _reference_run(settings, params["mass_factor"][b] * links[b])
        for key, value in ref.items():
            np.testing.assert_allclose(got[key][b], value, rtol=1e-9, err_msg=key)
