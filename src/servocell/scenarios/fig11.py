"""Figure 11: the inner joint loop moves the IRB 4600 from q = 0 to q_R.

Scenarios
---------
fig11
    The paper's unsaturated step through Eq. 32 (tau = 0.01 s), beside it a quintic
    joint trajectory of a stated duration and the step with actuator saturation
    (anti-windup on). Peak speeds and torques are reported against the rated ones.
fig11-mismatch
    The same step with the true robot's link masses and inertias off by +-20 % and
    joint friction that the nominal model does not know.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from servocell import sim
from servocell.cell.stage_specs import JointLoopSpec
from servocell.loops.joint import (
    inner_joint_loop,
    sampled_inner_joint_loop,
    youla_joint_controller,
)
from servocell.loops.robot_plant import JointFriction, RobotPlant
from servocell.metrics import step_metrics
from servocell.robots.dynamics import DynamicParams, Dynamics, LinkInertia
from servocell.robots.models.irb4600 import irb4600, irb4600_dynamic_params
from servocell.scenarios._plot import COLORS, figure
from servocell.scenarios.registry import ScenarioResult, register
from servocell.sim.trajectory import Trajectory
from servocell.transforms import rotation_angle

_DEG = np.pi / 180.0

PAPER_TARGET_POSITION_M = (1.7157, 1.0191, 0.7518)

FIG11_PARAMS: dict[str, Any] = {
    "q_start_deg": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    "q_target_deg": [30.0, 60.0, -45.0, 15.0, 45.0, 90.0],
    "tau_in_s": 0.01,
    "horizon_s": 1.0,
    # the method's steps: the stage spec's constants (servocell.cell.stage_specs)
    "dt_s": JointLoopSpec.dt_s,
    "output_dt_s": JointLoopSpec.output_dt_s,
    "quintic_duration_s": 0.8,
    "quintic_horizon_s": 1.5,
    "saturated_horizon_s": 3.0,
    "torque_limit_factor": 1.0,
    # sampled-data variant: encoders, Tustin controller and held torque at this rate
    "sample_period_s": JointLoopSpec.sample_period_s,
}


def _scaled(params: DynamicParams, factor: float) -> DynamicParams:
    links = tuple(
        LinkInertia(lk.mass * factor, lk.com, lk.inertia * factor) for lk in params.links
    )
    return DynamicParams(links, params.actuators, params.gravity)


def simulate_joint_loop(
    loop: sim.Diagram,
    q_start_rad: Sequence[float],
    reference: sim.Block,
    horizon: float,
    params: Mapping[str, Any] | None = None,
    *,
    dt_s: float,
    output_dt_s: float,
) -> Trajectory:
    """The joint loop driven by a reference source, from rest at ``q_start_rad`` (n,), rad.

    RK4 steps of ``dt_s`` over ``horizon`` s, outputs every ``output_dt_s``.
    """
    cell = sim.Diagram(
        [reference, loop],
        [("ref.y", f"{loop.name}.q_R")],
        outputs={k: f"{loop.name}.{k}" for k in loop.outputs},
        name="fig11",
    )
    q0 = np.asarray(q_start_rad, dtype=float)
    return sim.simulate(
        cell,
        horizon,
        dt_s,
        output_dt=output_dt_s,
        params={f"{loop.name}.plant.q0": q0, **(params or {})},
    )


def _one(traj: Trajectory, b: int) -> Trajectory:
    """Run ``b`` of a batch as a batch of one."""
    return replace(
        traj,
        x=traj.x[b : b + 1],
        outputs={k: v[b : b + 1] for k, v in traj.outputs.items()},
        stable=traj.stable[b : b + 1],
        diverged_at=traj.diverged_at[b : b + 1],
    )


def joint_loop(plant: RobotPlant, nominal: Dynamics, tau_in_s: float, **options) -> sim.Diagram:
    """The Figure 10 loop with the Youla joint controller of time constant ``tau_in_s`` (s)."""
    return inner_joint_loop(plant, nominal, youla_joint_controller(tau_in_s), **options)


def simulate_spec(
    spec: JointLoopSpec, loop: sim.Diagram, reference: sim.Block, horizon: float
) -> Trajectory:
    """:func:`simulate_joint_loop` from ``spec``'s start, step and output sample."""
    return simulate_joint_loop(
        loop,
        spec.q_start_rad,
        reference,
        horizon,
        dt_s=spec.dt_s,
        output_dt_s=spec.output_dt_s,
    )


def joint_runs(
    traj: Trajectory, q_target: np.ndarray, nominal: Dynamics, label: dict[str, Any]
) -> list[dict[str, Any]]:
    """One ``runs`` row per joint: step metrics, peak speed and torque against rated."""
    runs = []
    q = traj.outputs["q_link"][0]
    rated_speed = nominal.params.rated_speed
    rated_torque = nominal.params.rated_torque
    for j in range(q.shape[1]):
        m = step_metrics(traj.t, q[:, j], q_target[j])
        peak_speed = float(np.max(np.abs(traj.outputs["qd"][0, :, j])))
        peak_torque = float(np.max(np.abs(traj.outputs["u"][0, :, j])))
        runs.append(
            {
                **label,
                "joint": j + 1,
                "overshoot_pct": m["overshoot_pct"],
                "settling_time_s": m["settling_time_s"],
                "settled": m["settled"],
                "rise_time_s": m["rise_time_s"],
                "final_error_rad": m["final_error"],
                "stable": bool(traj.stable[0]) and m["stable"],
                "peak_speed_rad_s": peak_speed,
                "rated_speed_rad_s": float(rated_speed[j]),
                "peak_torque_nm": peak_torque,
                "rated_torque_nm": float(rated_torque[j]),
            }
        )
    return runs


def _pose_errors(traj: Trajectory, target_pose: np.ndarray) -> dict[str, float]:
    T_end = irb4600().fkine(traj.outputs["q_link"][0, -1])
    return {
        "final_position_error_m": float(
            np.linalg.norm(T_end[:3, 3] - np.asarray(PAPER_TARGET_POSITION_M))
        ),
        "final_position_error_vs_fk_m": float(np.linalg.norm(T_end[:3, 3] - target_pose[:3, 3])),
        "final_orientation_error_deg": float(
            rotation_angle(T_end[:3, :3], target_pose[:3, :3]) / _DEG
        ),
    }


def plot_move(traj: Trajectory, q_target: np.ndarray, title: str, robot=None):
    """Joint angles, tool position and approach vector of a move (default robot: IRB 4600)."""
    robot = irb4600() if robot is None else robot
    q = traj.outputs["q_link"][0]
    poses = robot.fkine(q)
    target = robot.fkine(q_target)
    fig, ax = figure(3, height=2.7)
    for j in range(q.shape[1]):
        c = COLORS[j % len(COLORS)]
        ax[0].plot(traj.t, q[:, j] / _DEG, color=c, label=f"q{j + 1}")
        ax[0].axhline(q_target[j] / _DEG, color=c, ls="--", lw=0.8)
    ax[0].set_ylabel("joint angle (deg)")
    ax[0].legend(ncol=6, fontsize=7, loc="lower right")
    for k, name in enumerate("XYZ"):
        c = COLORS[k]
        ax[1].plot(traj.t, poses[:, k, 3], color=c, label=name)
        ax[1].axhline(target[k, 3], color=c, ls="--", lw=0.8)
    ax[1].set_ylabel("end-effector position (m)")
    ax[1].legend(ncol=3, fontsize=7)
    for k, name in enumerate("xyz"):
        c = COLORS[k]
        ax[2].plot(traj.t, poses[:, k, 2], color=c, label=f"a_{name}")
        ax[2].axhline(target[k, 2], color=c, ls="--", lw=0.8)
    ax[2].set_ylabel("approach vector a")
    ax[2].set_xlabel("time (s)")
    ax[2].legend(ncol=3, fontsize=7)
    ax[0].set_title(title, fontsize=9)
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    return fig


#: legend text of each variant (the metrics keep the short names)
_VARIANT_LABELS = {
    "step": "step (Eq. 32)",
    "quintic": "quintic trajectory",
    "step_saturated": "step, torque saturated",
    "step_saturated_aw": "step, saturated, Hanus anti-windup",
    "step_sampled": "step, sampled 1 kHz (Tustin)",
}


def _plot_variants(trajs: dict[str, Trajectory], q_target: np.ndarray, joint: int):
    fig, ax = figure(2, height=2.7)
    styles = {
        "step": "-",
        "quintic": "--",
        "step_saturated": ":",
        "step_saturated_aw": "-.",
        "step_sampled": (0, (1, 1)),
    }
    for name, traj in trajs.items():
        q, u = traj.outputs["q_link"][0, :, joint], traj.outputs["u"][0, :, joint]
        label = _VARIANT_LABELS[name]
        ax[0].plot(traj.t, q / _DEG, linestyle=styles[name], label=label)
        ax[1].plot(traj.t, np.abs(u) + 1e-9, linestyle=styles[name], label=label)
    ax[0].axhline(q_target[joint] / _DEG, color="k", lw=0.6, ls="--")
    ax[0].set_ylabel(f"q{joint + 1} (deg)")
    ax[1].set_yscale("log")
    ax[1].set_ylabel(f"|u{joint + 1}| (N m)")
    ax[1].set_xlabel("time (s)")
    ax[0].legend(fontsize=7)
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    return fig


@register(
    "fig11",
    "Inner joint loop: IRB 4600 from q = 0 to q_R (step, quintic, saturated)",
    FIG11_PARAMS,
    paper="Section 5, Figures 10-11, Eqs. 19-36",
)
def run_fig11(p: Mapping[str, Any]) -> ScenarioResult:
    """The paper's step, a quintic trajectory and the saturated step.

    ``p``: the flat parameters of :data:`FIG11_PARAMS` (a
    :class:`~servocell.cell.stage_specs.JointLoopSpec`; its robot fields are not read:
    the paper's IRB 4600).
    """
    spec = JointLoopSpec.from_mapping(p)
    dyn = Dynamics(irb4600(), irb4600_dynamic_params())
    q_target = np.asarray(spec.q_target_rad, dtype=float)
    target_pose = irb4600().fkine(q_target)
    plant = RobotPlant(dyn)
    limit = spec.torque_limit_factor * dyn.params.rated_torque
    step, start = sim.Step(q_target, name="ref"), np.asarray(spec.q_start_rad, dtype=float)
    quintic = sim.Quintic(start, q_target, spec.quintic_duration_s, name="ref")
    tau, saturated = spec.tau_in_s, spec.saturated_horizon_s
    trajs = {
        "step": simulate_spec(spec, joint_loop(plant, dyn, tau), step, spec.horizon_s),
        "quintic": simulate_spec(
            spec, joint_loop(plant, dyn, tau), quintic, spec.quintic_horizon_s
        ),
        # G has no integrator, so plain clipping cannot wind up; Hanus' conditioned
        # form is run beside it because it is the textbook anti-windup for biproper G.
        "step_saturated": simulate_spec(
            spec, joint_loop(plant, dyn, tau, torque_limit=limit), step, saturated
        ),
        "step_saturated_aw": simulate_spec(
            spec,
            joint_loop(plant, dyn, tau, torque_limit=limit, anti_windup=True),
            step,
            saturated,
        ),
    }
    sampled = sampled_inner_joint_loop(
        plant, dyn, youla_joint_controller(tau), spec.sample_period_s
    )
    trajs["step_sampled"] = simulate_spec(spec, sampled, step, spec.horizon_s)
    runs: list[dict[str, Any]] = []
    variants: dict[str, Any] = {}
    for name, traj in trajs.items():
        runs += joint_runs(traj, q_target, dyn, {"variant": name})
        variants[name] = _pose_errors(traj, target_pose)
    step = variants["step"]
    metrics = {
        "runs": runs,
        "final_position_error_m": step["final_position_error_m"],
        "final_orientation_error_deg": step["final_orientation_error_deg"],
        "variants": variants,
        "quintic_duration_s": spec.quintic_duration_s,
        "torque_limit_nm": limit.tolist(),
        "mode": trajs["step"].mode,
        "sampled_variant": {
            "mode": trajs["step_sampled"].mode,
            "period_s": spec.sample_period_s,
            "controller_discretization": "tustin",
            "max_joint_difference_from_continuous_rad": float(
                np.max(
                    np.abs(
                        trajs["step_sampled"].outputs["q_link"] - trajs["step"].outputs["q_link"]
                    )
                )
            ),
        },
        "dt_s": spec.dt_s,
        "dynamic_model": "estimated IRB 4600-60/2.05 (servocell.robots.models.irb4600)",
    }
    figures = {
        "": plot_move(trajs["step"], q_target, "Figure 11: step through Eq. 32, tau = 0.01 s"),
        "variants": _plot_variants(trajs, q_target, joint=1),
        # the loop these runs simulate, as wired (servocell.loops.joint.inner_joint_loop)
        "diagram": joint_loop(plant, dyn, tau).draw(),
    }
    return ScenarioResult(metrics, figures)


MISMATCH_PARAMS: dict[str, Any] = {
    **{k: FIG11_PARAMS[k] for k in ("q_start_deg", "q_target_deg", "tau_in_s", "dt_s")},
    "output_dt_s": 1e-3,
    "horizon_s": 1.5,
    "mass_factors": [0.8, 1.2],
    # joint-side friction unknown to the nominal model
    "viscous_nm_s_rad": [60.0, 60.0, 40.0, 10.0, 10.0, 5.0],
    "coulomb_nm": [150.0, 200.0, 100.0, 20.0, 20.0, 10.0],
}


@register(
    "fig11-mismatch",
    "Inner joint loop with link masses and inertias off by +-20 % and unknown friction",
    MISMATCH_PARAMS,
    paper="Section 2.4 (uncertainties as disturbances), Figure 10",
)
def run_fig11_mismatch(p: Mapping[str, Any]) -> ScenarioResult:
    """The Figure 11 step on true robots that differ from the nominal model."""
    nominal = Dynamics(irb4600(), irb4600_dynamic_params())
    q_target = np.deg2rad(np.asarray(p["q_target_deg"], dtype=float))
    target_pose = irb4600().fkine(q_target)
    friction = JointFriction(
        np.asarray(p["viscous_nm_s_rad"], dtype=float), np.asarray(p["coulomb_nm"], dtype=float)
    )
    runs: list[dict[str, Any]] = []
    cases: dict[str, Any] = {}
    trajs = {}
    # one batch: each run's true robot scales every link's mass and inertia
    factors = np.asarray(p["mass_factors"], dtype=float)
    scales = np.repeat(factors[:, None], nominal.n, axis=1)
    plant = RobotPlant(nominal, friction=friction)
    batch = simulate_joint_loop(
        joint_loop(plant, nominal, p["tau_in_s"]),
        np.deg2rad(np.asarray(p["q_start_deg"], dtype=float)),
        sim.Step(q_target, name="ref"),
        p["horizon_s"],
        {"joint_loop.plant.mass_scale": scales, "joint_loop.plant.inertia_scale": scales},
        dt_s=p["dt_s"],
        output_dt_s=p["output_dt_s"],
    )
    for b, factor in enumerate(p["mass_factors"]):
        traj = _one(batch, b)
        label = {"mass_factor": factor, "friction": True}
        rows = joint_runs(traj, q_target, nominal, label)
        runs += rows
        settle = [r["settling_time_s"] for r in rows]
        cases[f"mass_x{factor:g}"] = {
            **_pose_errors(traj, target_pose),
            "all_settled": all(r["settled"] for r in rows),
            "slowest_settling_time_s": None if None in settle else max(settle),
            "stable": bool(traj.stable[0]),
        }
        trajs[factor] = traj
    fig, ax = figure(2, height=2.7)
    for i, (factor, traj) in enumerate(trajs.items()):
        err = (traj.outputs["q_link"][0] - q_target) / _DEG
        for j in range(err.shape[1]):
            ax[i].plot(traj.t, np.abs(err[:, j]) + 1e-12, color=COLORS[j], label=f"q{j + 1}")
        ax[i].set_yscale("log")
        ax[i].set_ylabel("|q - q_R| (deg)")
        ax[i].set_title(f"true link masses and inertias x{factor:g}, unknown friction", fontsize=9)
        ax[i].grid(alpha=0.3)
    ax[0].legend(ncol=6, fontsize=7)
    ax[-1].set_xlabel("time (s)")
    fig.tight_layout()
    return ScenarioResult({"runs": runs, "cases": cases, "mode": "continuous"}, {"": fig})
