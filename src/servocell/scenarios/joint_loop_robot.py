"""The inner joint loop of Figure 10 on any robot with dynamics (user configurations).

``servocell run`` uses this for ``tool_robot.model = "ur5"`` or a robot file (a DH
table with inertias, a URDF): the step through Eq. 32, a quintic trajectory and the
step with the actuators saturated at ``torque_limit_factor`` times their rating,
built from the same loop classes as scenario ``fig11`` (which stays the paper's
IRB 4600 case). Metrics per joint as in ``fig11``; the final tool pose is compared
with the forward kinematics of the target.
"""

from __future__ import annotations

import numpy as np

from servocell import sim
from servocell.cell.scene import in_file_unit
from servocell.cell.stage_specs import JointLoopSpec
from servocell.errors import InputError
from servocell.loops.robot_plant import RobotPlant
from servocell.robots.catalog import load_robot
from servocell.robots.dynamic_params import with_payload
from servocell.robots.dynamics import Dynamics
from servocell.scenarios.fig11 import joint_loop, joint_runs, plot_move, simulate_spec
from servocell.scenarios.registry import ScenarioResult
from servocell.transforms import rotation_angle

_DEG = np.pi / 180.0


#: The cell field a robot the joint loop cannot run names (the spec's ``model``).
_ROBOT_FIELD = "tool_robot.model"


def _robot(spec: JointLoopSpec):
    """The robot of ``spec.model`` with the spec's payload and joint limits, and its dynamics."""
    field = _ROBOT_FIELD
    try:
        # a cell's robot (or code's): check_cell refused a xacro model unless the
        # runner allowed it
        robot, params = load_robot(
            spec.model,
            allow_xacro=True,
            flange_link=spec.flange_link,
            flange_field=field.rsplit(".", 1)[0] + ".flange_link",
        )
    except InputError as err:
        if err.field in ("robot", "path"):
            raise InputError(field, err.expected, err.got) from None
        raise
    if params is None:
        raise InputError(field, "a robot with link masses (dynamics)", f"{spec.model}: none")
    n = len(spec.q_target_rad)
    if robot.n != n:
        raise InputError(field, f"a {n}-joint robot (q_start_deg, q_target_deg)", f"{robot.n}")
    if spec.joint_limits_rad is not None:
        robot = robot.with_qlim(np.asarray(spec.joint_limits_rad, dtype=float))
    params = with_payload(params, float(spec.payload_kg))
    for key in ("q_start_rad", "q_target_rad"):
        q = np.asarray(getattr(spec, key), dtype=float)
        if not robot.within_limits(q):
            lim = np.round(np.rad2deg(robot.qlim), 1).tolist()
            # named and shown as in the file (degrees)
            raise InputError(
                f"joint_loop.{key.removesuffix('_rad')}_deg",
                f"angles within {robot.name}'s limits {lim}",
                [in_file_unit(x, "deg") for x in q.tolist()],
            )
    return robot, Dynamics(robot, params)


def run_joint_loop(spec: JointLoopSpec) -> ScenarioResult:
    """Step, quintic and saturated step of the joint loop of ``spec`` on ``spec.model``.

    The Figure 11 runs (:mod:`servocell.scenarios.fig11`: the same diagram, metrics
    and figure) on another robot.
    """
    robot, dyn = _robot(spec)
    start = np.asarray(spec.q_start_rad, dtype=float)
    q_target = np.asarray(spec.q_target_rad, dtype=float)
    plant = RobotPlant(dyn)
    rated = dyn.params.rated_torque
    limit = spec.torque_limit_factor * rated if np.all(np.isfinite(rated)) else None
    step = sim.Step(q_target, name="ref")
    quintic = sim.Quintic(start, q_target, spec.quintic_duration_s, name="ref")
    tau = spec.tau_in_s
    trajs = {
        "step": simulate_spec(spec, joint_loop(plant, dyn, tau), step, spec.horizon_s),
        "quintic": simulate_spec(
            spec, joint_loop(plant, dyn, tau), quintic, spec.quintic_horizon_s
        ),
    }
    if limit is not None:
        trajs["step_saturated"] = simulate_spec(
            spec,
            joint_loop(plant, dyn, tau, torque_limit=limit),
            step,
            spec.saturated_horizon_s,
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
        "dt_s": spec.dt_s,
    }
    title = f"{robot.name}: joint step through Eq. 32, tau = {tau:g} s"
    return ScenarioResult(metrics, {"": plot_move(trajs["step"], q_target, title, robot)})
