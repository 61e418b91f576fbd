"""Run a user configuration (``servocell run CONFIG.toml --out DIR``).

Each stage of the configuration becomes an unregistered
:class:`~servocell.scenarios.registry.Scenario` built from the same run functions
as the paper's scenarios, with the user's parameters, so the outputs (figures,
``metrics.json`` under ``<name>-<stage>``, the report) have the same shape.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

from servocell._validate import joint_angles_within
from servocell.config import CellConfig, ConfigError
from servocell.cost import DEFAULT_MAX_HOURS, Cost, check_cost
from servocell.errors import Described
from servocell.scenarios import (
    camera_adjustment,
    fig11,
    iso9283,
    joint_loop_robot,
    pipeline,
    tool_manipulation,
)
from servocell.scenarios.registry import Scenario

#: The robots ``joint_loop.robot`` names (their joint limits bound the joint angles).
ROBOTS = {
    "irb4600": "servocell.robots.models.irb4600:irb4600",
    "ur5": "servocell.robots.models.ur5:ur5",
}

#: Frames a pipeline measurement may average (stage 1's M); more is not a cell.
MAX_FRAMES_PER_MEASUREMENT = 100_000
#: Frames the pipeline's outer loop may take to settle (its noise budget's horizon).
MAX_SETTLING_FRAMES = 100_000


def _joint_loop(cfg: CellConfig) -> dict[str, Any]:
    j = cfg.joint_loop
    return {
        **fig11.FIG11_PARAMS,
        "robot": j.robot_file if j.robot_file is not None else j.robot,
        "q_start_deg": list(j.q_start_deg),
        "q_target_deg": list(j.q_target_deg),
        "tau_s": j.tau_s,
        "horizon_s": j.horizon_s,
        "quintic_duration_s": j.quintic_duration_s,
        "quintic_horizon_s": j.quintic_duration_s + j.horizon_s,
        "saturated_horizon_s": max(3.0, j.horizon_s),
        "torque_limit_factor": j.torque_limit_factor,
    }


def _camera_adjustment(cfg: CellConfig) -> dict[str, Any]:
    c, cam = cfg.camera_adjustment, cfg.camera
    return {
        **camera_adjustment.COMMON,
        "phi_deg": c.phi_deg,
        "d_deg": c.d_deg,
        "figure": f"{cfg.name} (user configuration)",
        "fu_m": cam.fu_m,
        "angle_of_view_deg": cam.angle_of_view_deg,
        "tau_in_s": c.tau_in_s,
        "tau_out_s": c.tau_out_s,
        "wn_rad_s": c.wn_rad_s,
        "horizon_s": c.horizon_s,
        "zetas": list(c.zetas),
        "zeta_sweep": list(c.zeta_sweep),
        "noise_frame_sigma_m": cam.frame_noise_m,
        "noise_frame_rate_hz": cam.frame_rate_hz,
        "noise_frames": list(cam.frames_to_average),
        "noise_zetas": sorted(set(c.zetas))[:3],
        "noise_horizon_s": c.horizon_s + 1.0,
        "noise_window_s": min(2.0, c.horizon_s),
        "seed": cfg.seed,
    }


def _tool(cfg: CellConfig) -> dict[str, Any]:
    t, cam = cfg.tool, cfg.camera
    return {
        **tool_manipulation.COMMON,
        **tool_manipulation.NOISE,
        "q_v_deg": t.q_v_deg,
        "d_deg": t.d_deg,
        "target_deg": t.target_deg,
        "figures": [f"{cfg.name} (user configuration)", "tip-x"],
        "noise": True,
        "fu_m": cam.fu_m,
        "angle_of_view_deg": cam.angle_of_view_deg,
        "L_m": t.L_m,
        "L_t_m": t.L_t_m,
        "tau_in_s": t.tau_in_s,
        "wn_rad_s": t.wn_rad_s,
        "zetas": list(t.zetas),
        "controllers": list(t.controllers),
        "horizon_s": t.horizon_s,
        "noise_frame_sigma_m": cam.frame_noise_m,
        "noise_frame_rate_hz": cam.frame_rate_hz,
        "noise_frames": list(cam.frames_to_average),
        "noise_zeta": t.zetas[0],
        "noise_horizon_s": t.horizon_s + 1.0,
        "seed": cfg.seed,
    }


def _pipeline(cfg: CellConfig) -> dict[str, Any]:
    return {**pipeline.PARAMS, "seed": cfg.seed, **cfg.pipeline.model_dump(exclude_none=True)}


def _vs_6dof(cfg: CellConfig) -> dict[str, Any]:
    from servocell.scenarios import vs_6dof

    return {
        **vs_6dof.VS_6DOF_PARAMS,
        "seed": cfg.seed,
        **cfg.vs_6dof.model_dump(exclude_none=True),
    }


def _iso9283(cfg: CellConfig) -> dict[str, Any]:
    # the cell's uncertainties come from the pipeline section (scene overrides)
    return {
        **_pipeline(cfg),
        **iso9283.PARAMS,
        "seed": cfg.seed,
        **cfg.pipeline.model_dump(exclude_none=True),
        **cfg.iso9283.model_dump(),
    }


def _runner(stage: str, sid: str, cfg: CellConfig):
    def run(p: Mapping[str, Any]):
        if stage == "joint_loop":
            if p.get("robot", "irb4600") != "irb4600":
                return joint_loop_robot.run_joint_loop(p)
            return fig11.run_fig11.run(p)  # the registered Scenario wraps the function
        if stage == "camera_adjustment":
            return camera_adjustment.run_case(p, sid)
        if stage == "pipeline":
            return pipeline.run.run(p)
        if stage == "vs_6dof":
            from servocell.scenarios import vs_6dof

            # the cell of the [pipeline] section: the same robots, cameras and layout
            return vs_6dof.compare_laws(p, scene=pipeline.scene_from_params(_pipeline(cfg)))
        if stage == "iso9283":
            return iso9283.run.run(p)
        return tool_manipulation.run_tool(p, sid)

    if stage == next((s for s in cfg.stages if s in ("pipeline", "vs_6dof", "iso9283")), None):
        from servocell.pipeline.layout_figure import with_layout  # the first 6-DOF stage draws it

        return with_layout(run, lambda: pipeline.scene_from_params(_pipeline(cfg)))
    return run


_PARAMS = {
    "joint_loop": _joint_loop,
    "camera_adjustment": _camera_adjustment,
    "tool_manipulation": _tool,
    "pipeline": _pipeline,
    "vs_6dof": _vs_6dof,
    "iso9283": _iso9283,
}


def scenarios_for(cfg: CellConfig) -> list[Scenario]:
    """The stages of a configuration as scenarios with ids ``<name>-<stage>``."""
    out = []
    for stage in dict.fromkeys(cfg.stages):  # a stage named twice runs once
        sid = f"{cfg.name}-{stage.replace('_', '-')}"
        params = MappingProxyType(_PARAMS[stage](cfg))
        out.append(
            Scenario(
                sid, f"{cfg.name}: {stage.replace('_', ' ')}", params, _runner(stage, sid, cfg)
            )
        )
    return out


def checked_scenarios(cfg: CellConfig, max_hours: float = DEFAULT_MAX_HOURS) -> list[Scenario]:
    """:func:`scenarios_for` after :func:`preflight` and the cost cap (nothing is run).

    Raises
    ------
    ConfigError
        A field the stages cannot run with.
    InputError
        ``--max-hours`` (or the memory): the estimate of :func:`run_cost` is over the cap.
    """
    preflight(cfg)
    check_cost(run_cost(cfg), max_hours)
    return scenarios_for(cfg)


def preflight(cfg: CellConfig) -> None:
    """The checks that need the models, for every stage, before any stage runs.

    - the camera's frame period is a whole multiple of the camera and tool stages'
      integration step (their sampled-data runs need it);
    - the joint angles are inside the robot's joint limits;
    - the pipeline's outer loop can be designed and settles within
      :data:`MAX_SETTLING_FRAMES` frames, its stage-1 start viewpoint is reachable
      and visible, and the frames it must average are not absurd.

    Raises
    ------
    ConfigError
        Naming the field.
    """
    stages = set(cfg.stages)
    for stage, common in (
        ("camera_adjustment", camera_adjustment.COMMON),
        ("tool_manipulation", tool_manipulation.COMMON),
    ):
        if stage not in stages:
            continue
        dt = common["dt_s"]
        steps = 1.0 / (cfg.camera.frame_rate_hz * dt)
        if round(steps) < 1 or not math.isclose(round(steps), steps, rel_tol=1e-9):
            raise ConfigError(
                "camera.frame_rate_hz",
                f"a frame period that is a whole multiple of the {dt * 1e3:g} ms simulation "
                f"step ({1 / dt:g} / k Hz: {1 / dt:g}, {0.5 / dt:g}, ..., 100, 50, ...)",
                cfg.camera.frame_rate_hz,
            )
    if "joint_loop" in stages:
        _check_joint_limits(cfg)
    if "pipeline" in stages or "iso9283" in stages:
        _check_pipeline(cfg)


def _robot(name: str):
    import importlib

    module, _, attr = ROBOTS[name].partition(":")
    return getattr(importlib.import_module(module), attr)()


def _check_joint_limits(cfg: CellConfig) -> None:
    import numpy as np

    j = cfg.joint_loop
    if j.robot_file is not None:
        from servocell.errors import InputError
        from servocell.robots.catalog import load_robot

        try:
            robot = load_robot(j.robot_file)[0]
        except InputError as err:
            raise ConfigError("joint_loop.robot_file", "a readable robot file", str(err)) from None
        name = j.robot_file
    else:
        robot, name = _robot(j.robot), j.robot
    angles = {key: getattr(j, key) for key in ("q_start_deg", "q_target_deg")}
    joint_angles_within("joint_loop", angles, np.rad2deg(robot.qlim), name, ConfigError)


def _check_pipeline(cfg: CellConfig) -> None:
    import numpy as np

    from servocell.errors import ServocellError
    from servocell.pipeline.cascade import outer_controller
    from servocell.pipeline.stage1 import evaluate_viewpoint

    scene = pipeline.scene_from_params(_pipeline(cfg))
    try:
        outer_controller(scene.tau_in, scene.wn, scene.zeta)
    except (ServocellError, ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        raise ConfigError(
            "pipeline.wn_rad_s",
            f"an outer loop the Youla design can build (with zeta = {scene.zeta:g}, "
            f"tau_in = {scene.tau_in:g} s)",
            f"{scene.wn:g} ({exc})",
        ) from None
    # the noise budget integrates the loop's step response over 20 / (min(zeta, 1) wn)
    # at the frame rate (pipeline.budget.loop_noise_factor), once per viewpoint: a loop
    # that slow (wn 0.01 rad/s at 1 kHz took 3 minutes) is no servoing loop
    frames = 20.0 / (min(scene.zeta, 1.0) * scene.wn) * scene.frame_rate_hz
    if not frames <= MAX_SETTLING_FRAMES:
        raise ConfigError(
            "pipeline.wn_rad_s",
            f"an outer loop settling within {MAX_SETTLING_FRAMES:,} frames "
            "(20 / (min(zeta, 1) wn) x frame_rate_hz)",
            Described(
                f"{scene.wn:g} rad/s with zeta = {scene.zeta:g} at {scene.frame_rate_hz:g} Hz "
                f"({frames:.3g} frames)"
            ),
        )
    az, el = scene.start_view_deg
    vp = evaluate_viewpoint(scene, az, el, np.random.default_rng(cfg.seed), picture=False)
    if not vp.admissible:
        raise ConfigError(
            "pipeline.sphere_radius_m",
            f"a radius whose stage-1 start viewpoint (az, el) = ({az:g}, {el:g}) deg the "
            "camera robot reaches with the markers in view",
            scene.sphere_radius,
        )
    if not vp.M <= MAX_FRAMES_PER_MEASUREMENT:
        raise ConfigError(
            "pipeline.feature_threshold_px",
            f"a threshold reached by averaging at most {MAX_FRAMES_PER_MEASUREMENT:,} frames",
            f"{scene.feature_threshold_px:g} px (about {vp.M:.3g} frames at the start view)",
        )


# CPU seconds per integration step of one simulation of B runs, c0 + c1 B, from the
# default stages timed on one core of a shared 2-core machine (joint loop 13 s for
# 38,000 steps; camera adjustment 5 s for 20,000; tool 14 s for 10,000)
_STEP_COST = {
    "joint_loop": (4e-4, 0.0),
    "camera_adjustment": (2.5e-4, 1e-6),
    "tool_manipulation": (1.5e-3, 6e-6),
    "pipeline": (2e-3, 0.0),
    # vs-6dof: two numpy simulations of 24 runs (12-21 s for 2 x 2500 steps measured)
    "vs_6dof": (5e-4, 1.2e-4),
    # iso9283: 300 stage-3 runs of 1,500 steps in 1.6 s, 30 in 0.23 s (compiled, warm)
    "iso9283": (1.5e-4, 4e-6),
}


def _simulations(cfg: CellConfig, stage: str) -> list[tuple[float, int]]:
    """(integration steps, batch) of each simulation a stage runs."""
    cam = cfg.camera
    if stage == "joint_loop":
        p = _joint_loop(cfg)
        dt = p["dt_s"]
        horizons = [p["horizon_s"], p["horizon_s"], p["quintic_horizon_s"]]
        horizons += [p["saturated_horizon_s"]] * 2
        return [(h / dt, 1) for h in horizons]
    if stage == "camera_adjustment":
        p = _camera_adjustment(cfg)
        dt, n = p["dt_s"], len(p["zetas"]) + len(p["zeta_sweep"])
        noise = len(p["noise_frames"]) * len(p["noise_zetas"])
        return [(p["horizon_s"] / dt, n)] * 2 + [(p["noise_horizon_s"] / dt, noise)]
    if stage == "tool_manipulation":
        p = _tool(cfg)
        dt = p["dt_s"]
        runs = len(p["zetas"]) * len(p["controllers"])
        noise = len(cam.frames_to_average) * len(p["controllers"])
        return [(p["horizon_s"] / dt, runs), (p["noise_horizon_s"] / dt, noise)]
    if stage == "vs_6dof":
        p = _vs_6dof(cfg)
        return [(p["horizon_s"] / p["dt_s"], 24)] * 2
    p = _pipeline(cfg)
    rate = p.get("frame_rate_hz", 50.0)
    dt = (1.0 / rate) / max(1, math.ceil((1.0 / rate) / 1e-3 - 1e-9))  # cascade.time_grid
    if stage == "iso9283":
        q = _iso9283(cfg)
        runs = q["cells"] * q["cycles"]
        # stage 2 for all cells, then one stage-3 batch per pose (move about 0.5 s)
        return [(q["stage2_horizon_s"] / dt, q["cells"])] + [
            ((q["stage3_settle_s"] + 0.6) / dt, runs)
        ] * 5
    return [(p["stage2_horizon_s"] / dt, 1), ((p["stage3_settle_s"] + 2.0) / dt, 1)]


def run_cost(cfg: CellConfig) -> Cost:
    """Estimated CPU time and largest recording of a configuration's stages.

    Steps x runs of every simulation at a per-step cost calibrated on the default
    stages (:data:`_STEP_COST`); memory: each simulation's output points (1 ms apart)
    x runs x 64 bytes.
    """
    steps = seconds = memory = 0.0
    parts = []
    for stage in dict.fromkeys(cfg.stages):
        c0, c1 = _STEP_COST[stage]
        sims = _simulations(cfg, stage)
        n = sum(k * b for k, b in sims)
        steps += n
        seconds += sum(k * (c0 + c1 * b) for k, b in sims)
        memory = max([memory] + [k * b * 64.0 for k, b in sims])
        parts.append(f"{stage} {n:.3g}")
    return Cost(steps, seconds, memory, ", ".join(parts), "stages")
