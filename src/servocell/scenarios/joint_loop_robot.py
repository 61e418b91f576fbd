"""The inner joint loop of Figure 10 on any robot with dynamics (user configurations).

``servocell run`` uses this for ``tool_robot.model = "ur5"`` or a robot file (a DH
table with inertias, a URDF): the step through Eq. 32, a quintic trajectory and the
step with the actuators saturated at ``torque_limit_factor`` times their rating,
built from the same loop classes as scenario ``fig11`` (which stays the paper's
IRB 4600 case). Metrics per joint as in ``fig11``; the final tool pose is compared
with the forward kinematics of the target.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from servocell import sim
from servocell.errors import InputError
from servocell.loops.robot_plant import RobotPlant
from servocell.robots.catalog import load_robot
from servocell.robots.dynamic_params import with_payload
from servocell.robots.dynamics import Dynamics
from servocell.scenarios.fig11 import joint_loop, joint_runs, plot_move, simulate_joint_loop
from servocell.scenarios.registry import ScenarioResult
from servocell.transforms import rotation_angle

_DEG = np.pi / 180.0


def _robot(p: Mapping[str, Any]):
    """The robot of ``p["robot"]`` with ``p``'s payload and joint limits, and its dynamics.

    ``p["robot_field"]`` names the configuration field errors refer to (default
    ``tool_robot.model``).
    """
    field = p.get("robot_field", "tool_robot.model")
    try:
        # a cell's robot (or code's): check_cell refused a xacro model unless the
        # runner allowed it
        robot, params = load_robot(
            p["robot"],
            allow_xacro=True,
            flange_link=p.get("flange_link"),
            flange_field=field.rsplit(".", 1)[0] + ".flange_link",
        )
    except InputError as err:
        if err.field in ("robot", "path"):
            raise InputError(field, err.expected, err.got) from None
        raise
    if params is None:
        raise InputError(field, "a robot with link masses (dynamics)", f"{p['robot']}: none")
    n = len(p["q_target_deg"])
    if robot.n != n:
        raise InputError(field, f"a {n}-joint robot (q_start_deg, q_target_deg)", f"{robot.n}")
    if p.get("joint_limits_deg") is not None:
        lim = np.deg2rad(np.asarray(p["joint_limits_deg"], dtype=float))
        robot = robot.with_qlim(lim)
    params = with_payload(params, float(p.get("payload_kg", 0.0)))
    for key in ("q_start_deg", "q_target_deg"):
        q = np.deg2rad(np.asarray(p[key], dtype=float))
        if not robot.within_limits(q):
            lim = np.round(np.rad2deg(robot.qlim), 1).tolist()
            raise InputError(
                f"joint_loop.{key}", f"angles within {robot.name}'s limits {lim}", p[key]
            )
    return robot, Dynamics(robot, params)


def run_joint_loop(p: Mapping[str, Any]) -> ScenarioResult:
    """Step, quintic and saturated step of the joint loop on ``p["robot"]``.

    The Figure 11 runs (:mod:`servocell.scenarios.fig11`: the same diagram, metrics
    and figure) on another robot.
    """
    robot, dyn = _robot(p)
    start = np.deg2rad(np.asarray(p["q_start_deg"], dtype=float))
    q_target = np.deg2rad(np.asarray(p["q_target_deg"], dtype=float))
    plant = RobotPlant(dyn)
    rated = dyn.params.rated_torque
    limit = p["torque_limit_factor"] * rated if np.all(np.isfinite(rated)) else None
    step = sim.Step(q_target, name="ref")
    quintic = sim.Quintic(start, q_target, p["quintic_duration_s"], name="ref")
    trajs = {
        "step": simulate_joint_loop(joint_loop(plant, dyn, p), p, step, p["horizon_s"]),
        "quintic": simulate_joint_loop(
            joint_loop(plant, dyn, p), p, quintic, p["quintic_horizon_s"]
        ),
    }
    if limit is not None:
        trajs["step_saturated"] = simulate_joint_loop(
            joint_loop(plant, dyn, p, torque_limit=limit), p, step, p["saturated_horizon_s"]
        )
    target_pose = robot.fkine(q_target)
    runs, variants = [], {}
    for name, traj in trajs.items():
        runs += joint_runs(traj, q_target, dyn, {"variant": name})
        T_end = robot.fkine(traj.outputs["q_link"][0, -1])
        variants[name] = {
            "final_position_error_m": float(np.linalg.norm(T_end[:3, 3] - target_pose[:3, 3])),
            "final_orientation_error_deg": float(
                rotation_angle(T_end[:3, :3], target_pose[:3, :3]) / _DEG
            ),
        }
    metrics = {
        "robot": robot.name,
        "runs": runs,
        **variants["step"],
        "variants": variants,
        "torque_limit_nm": None if limit is None else limit.tolist(),
        "mode": trajs["step"].mode,
        "dt_s": p["dt_s"],
    }
    title = f"{robot.name}: joint step through Eq. 32, tau = {p['tau_in_s']:g} s"
    return ScenarioResult(metrics, {"": plot_move(trajs["step"], q_target, title, robot)})
