"""Scenario vs-6dof: the classical 6-DOF visual-servoing laws against the Youla cascade.

Stage 2 (eye-in-hand: the camera robot servoes on the four reference points) and
stage 3 (eye-to-hand: the static stereo camera watches the three tool markers, the
tool robot moves) of the default cell (:func:`servocell.pipeline.scene.default_scene`),
each law the outer loop of :func:`servocell.loops.vs_6dof.vs_cell_diagram` over the
IRB 4600's inner joint loops (rigid plant, nominal model exact, Figure 10 Youla joint
controllers), sampled at the camera's 50 fps with per-frame centroid noise, the mean of
``M`` frames, one frame of processing latency, a distorting lens undistorted before
the law, joint-limit and rated-speed clamping of the joint rates. A user's cell
sets the frame rate (any: the steps follow the frame period, :func:`on_frame_grid`)
and the latency (``latency_frames``, 0 .. 10).

Laws: IBVS with the current, desired and mean interaction matrices, each with a
constant and ViSP's adaptive gain; PBVS with the camera-frame and the target-frame
translation; 2.5D; the paper's Youla outer loop (``G_out`` on the joint-space error
through the image or pose Jacobian, :mod:`servocell.pipeline.cascade`; in stage 3 with
its feedforward quintic).

Gain rule (one for every classical law): its gain is scaled so that its initial
commanded peak joint speed ``max_j |qd_j(0)|`` (noise-free, at the start pose) equals
the Youla design's peak joint speed on the same task: ``wn / e * ||J^+ e(0)||_inf``
for stage 2 (the peak of the critically damped ``T_out`` response ``wn^2 t e^(-wn t)``
per joint), the feedforward quintic's peak ``1.875 |dq|_inf / T`` for stage 3. The
adaptive gain has ``gain_zero = 4 gain_inf`` and ``lambda(||e1(0)||_inf) = 1.5
gain_inf``, then the same scaling. The smooth-start variants (ViSP's continuous
sequencing, ``mu = 4 lambda``) keep the constant-gain law's ``lambda``: they start from
zero speed, so the rule's initial speed is not theirs. The Youla design keeps the paper's
``wn``, ``zeta``.

Measured on the TRUE pose (never the law's estimate): stage 2 the camera against the
models' goal pose (which the reference features encode), stage 3 the tool point
against its target. Convergence: the 2 % settling time of :mod:`servocell.metrics` on
the position and on the orientation error (the later of the two; a pure rotation
has no position distance). Straightness: the largest distance of the camera centre
(tool point) from the start-end segment over the segment's length. Retreat: the
pure rotations about the optical axis (90 and 180 deg) of stage 2, the largest
backward displacement of the camera centre along the goal's optical axis.

A run that diverges is a result: its markers passing behind the camera end it at that
frame (:class:`servocell.loops.vs_6dof.StereoFeatureCamera`), its record says when and
why, the others run on. The case seen: IBVS with ``L(s*)`` from the 180 deg rotation
about the optical axis commands a pure forward translation (Chaumette 1998), so the
camera drives at the target; the frame mean's delay decides whether it stops in front
(about 12 mm from the markers at M = 4) or passes them (M = 16 at 50 Hz, 0.46 s).

What is cut to fit the time budget: one seed, one start pose per stage (plus the two
rotations of stage 2; none in stage 3), a 2.5 s horizon, the smooth start on two laws
only, IBVS on the stereo pair only (no mono PnP variant).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from servocell import sim
from servocell import transforms as tr
from servocell.camera.models import StereoCamera
from servocell.control.eye_in_hand import EyeInHand
from servocell.control.eye_to_hand import EyeToHand
from servocell.control.gain import AdaptiveGain
from servocell.control.joint_rates import JointLimits
from servocell.geometry import move_duration
from servocell.loops.joint import RobotPlant, inner_joint_loop, youla_joint_controller
from servocell.loops.vs_6dof import (
    StereoFeatureCamera,
    StereoHybrid,
    StereoIBVS,
    StereoPBVS,
    YoulaImageLaw,
    YoulaPoseLaw,
    stereo_features,
    true_pose_function,
    vs_cell_diagram,
)
from servocell.metrics import step_metrics
from servocell.pipeline.cascade import outer_controller, time_grid
from servocell.pipeline.scene import (
    camera_rng,
    default_scene,
    stereo_with,
    true_camera,
    true_mounting,
    viewpoint_pose,
)
from servocell.pipeline.sensing import centroid_sigma, marker_radius_px
from servocell.robots.dynamic_params import with_payload
from servocell.robots.dynamics import Dynamics
from servocell.scenarios._plot import COLORS, figure
from servocell.scenarios.registry import ScenarioResult, register

_DEG = math.pi / 180.0

VS_6DOF_PARAMS: dict[str, Any] = {
    # stage-2 goal: the scene's stage-1 start viewpoint (azimuth, elevation), deg
    "view_deg": [180.0, 45.0],
    # stage-2 start: the goal camera moved by this (goal camera frame), mm, and rotated
    # by this rotation vector (goal camera frame), deg
    "stage2_offset_mm": [40.0, -30.0, -50.0],
    "stage2_rotation_deg": [6.0, -8.0, 25.0],
    # stage-2 pure rotations about the optical axis, deg
    "retreat_deg": [90.0, 180.0],
    # stage-3 start: tool point minus target (world), mm, and rotation (world), deg
    "stage3_offset_mm": [30.0, -25.0, 50.0],
    "stage3_rotation_deg": [0.0, 0.0, 20.0],
    "frames_averaged": 4,
    "sigma_grey": 4.0,
    # radial-tangential coefficients (k1, k2, p1, p2, k3) of the lens, undistorted
    # before every law
    "distortion": [-0.08, 0.012, 0.0, 0.0, 0.0],
    "latency_frames": 1,
    "joint_margin_deg": 2.0,
    "horizon_s": 2.5,
    "dt_s": 1e-3,
    "output_dt_s": 0.01,
    "tail_s": 0.3,
    # initial errors below these are not distances to settle
    "settle_floor_mm": 1.0,
    "settle_floor_deg": 0.1,
    "seed": 18,
}

#: mu / lambda of the smooth-start laws (ViSP's continuous sequencing).
SMOOTH_START_RATIO = 4.0

#: The laws in report order: (label, family, options).
LAWS: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("ibvs-current", "ibvs", {"depth": "current"}),
    ("ibvs-desired", "ibvs", {"depth": "desired"}),
    ("ibvs-mean", "ibvs", {"depth": "mean"}),
    ("ibvs-current-adaptive", "ibvs", {"depth": "current", "adaptive": True}),
    ("ibvs-desired-adaptive", "ibvs", {"depth": "desired", "adaptive": True}),
    ("ibvs-mean-adaptive", "ibvs", {"depth": "mean", "adaptive": True}),
    ("pbvs-camera", "pbvs", {"translation": "camera"}),
    ("pbvs-target", "pbvs", {"translation": "target"}),
    ("2.5d", "hybrid", {}),
    ("ibvs-current-smooth", "ibvs", {"depth": "current", "smooth": True}),
    ("pbvs-camera-smooth", "pbvs", {"translation": "camera", "smooth": True}),
    ("youla", "youla", {}),
)


def _law(family: str, opts: dict[str, Any], stereo, points, T_desired):
    if family == "ibvs":
        return StereoIBVS(stereo, points, T_desired, 1.0, depth=opts["depth"])
    if family == "pbvs":
        return StereoPBVS(stereo, points, T_desired, 1.0, translation=opts["translation"])
    return StereoHybrid(stereo, points, T_desired, 1.0)


def _scaled(law, opts, s0, q0, cell: EyeInHand | EyeToHand, v0: float):
    """The law with its gain set by the rule: initial peak joint speed ``v0`` rad/s."""
    e1 = law.e1(0.0, s0, q0)
    qd_unit = np.linalg.pinv(cell.camera_jacobian(q0)) @ e1  # qd for lambda = 1 (sign aside)
    lam = v0 / float(np.max(np.abs(qd_unit)))
    if opts.get("smooth"):
        # the constant-gain law's lambda with the smooth start on: v(0) = 0, so the
        # rule's initial speed is not its peak; this variant shows what the smooth start
        # alone changes
        return dataclasses.replace(law, gain=lam, smooth_start_mu=SMOOTH_START_RATIO * lam)
    if not opts.get("adaptive"):
        return law.with_gain(lam)
    # lambda(x0) = 1.5 c with gain_zero = 4 c: a exp(-b x0) = c / 2, a = 3 c -> b = ln 6 / x0
    x0 = float(np.max(np.abs(e1)))
    c = lam / 1.5
    return law.with_gain(AdaptiveGain(4.0 * c, c, 3.0 * c * math.log(6.0) / x0))


def _stereo(scene, distortion) -> tuple[StereoCamera, StereoCamera]:
    """The true camera (distorting lens) and the law's model (undistorted features)."""

    cam = scene.stereo.camera
    true = StereoCamera(
        dataclasses.replace(cam, distortion=tuple(float(d) for d in distortion)),
        scene.stereo.baseline,
    )
    return true, scene.stereo


def _pose_offset(offset_mm, rot_deg) -> np.ndarray:
    R = Rotation.from_rotvec(np.asarray(rot_deg, float) * _DEG).as_matrix()
    return tr.homogeneous(R, np.asarray(offset_mm, float) * 1e-3)


def _setup(p: Mapping[str, Any], scene=None, dynamic_params=None) -> dict[str, Any]:
    scene = default_scene() if scene is None else scene
    # each robot's own (unloaded) parameters unless the caller gives one set for both
    cam_params, tool_params = (
        (scene.robot_params("camera"), scene.robot_params("tool"))
        if dynamic_params is None
        else (dynamic_params, dynamic_params)
    )
    if p.get("payloads"):  # a user's cell: each robot carries its payload (scene's masses)
        cam_params = with_payload(cam_params, scene.camera_payload_kg)
        tool_params = with_payload(tool_params, scene.tool_payload_kg)
    rng = np.random.default_rng(p["seed"])
    true_st, law_st = _stereo(scene, p["distortion"])
    if p.get("calibration_error"):  # a user's cell: the true camera is off the calibration
        v = true_camera(scene, camera_rng(np.random.SeedSequence(p["seed"])))
        v[5:10] = np.asarray(p["distortion"], float)
        true_st = stereo_with(true_st, v)
    return {
        "scene": scene,
        "rng": rng,
        "dyn_params": {"camera": cam_params, "tool": tool_params},
        "true_stereo": true_st,
        "stereo": law_st,
    }


def _grey(p: Mapping[str, Any], scene, T_world_camera: np.ndarray) -> float:
    """Pixel noise std (grey levels) of the frames taken at a camera pose.

    A user's cell (``p["lighting"]``): the sensor's read noise and the scene's
    lighting at that pose, as the pipeline's pictures have it
    (:meth:`~servocell.pipeline.scene.CellScene.pixel_noise`). The registered
    scenario keeps its fixed ``sigma_grey``.
    """
    return scene.pixel_noise(T_world_camera) if p.get("lighting") else p["sigma_grey"]


def _stage2(p, env):
    scene, rng, st = env["scene"], env["rng"], env["stereo"]
    robot = scene.camera_robot
    az, el = p["view_deg"]
    T_goal = viewpoint_pose(scene.square_centre, scene.sphere_radius, az * _DEG, el * _DEG)
    X = np.asarray(scene.T_flange_camera, float)
    q_goal = robot.ikine(T_goal @ tr.invert(X), q_ref=scene.camera_home)[0]
    T_wo = tr.homogeneous(None, scene.square_centre)
    points = scene.reference_points - scene.square_centre
    model = EyeInHand(robot, X, T_wo)
    delta = rng.uniform(-1.0, 1.0, 6) * scene.compliance_deg * _DEG
    true = EyeInHand(robot, true_mounting(scene, rng), T_wo)
    T_start = T_goal @ _pose_offset(p["stage2_offset_mm"], p["stage2_rotation_deg"])
    q_start = robot.ikine(T_start @ tr.invert(X), q_ref=q_goal)[0]
    starts = {"offset": q_start}
    for ang in p["retreat_deg"]:
        starts[f"rot{ang:g}"] = q_goal + np.array([0, 0, 0, 0, 0, ang * _DEG])
    T_desired = model.relative_pose(q_goal)
    s_star = stereo_features(st, tr.apply(T_desired, points))
    r_px = marker_radius_px(scene, T_goal, scene.reference_points, scene.reference_radius)
    sigma = np.repeat(centroid_sigma(scene, _grey(p, scene, T_goal), r_px), 4)
    rated = np.asarray(env["dyn_params"]["camera"].rated_speed)
    runs, ff = [], []
    for start, q0 in starts.items():
        s0 = stereo_features(st, tr.apply(model.relative_pose(q0), points))
        move_s = move_duration(q0, q_goal, rated)
        v0 = 1.875 * float(np.max(np.abs(q_goal - q0))) / move_s
        for label, family, opts in LAWS:
            if family == "youla":
                law = YoulaImageLaw(model, st, points, q0, q_goal, move_s)
            else:
                law = _scaled(_law(family, opts, st, points, T_desired), opts, s0, q0, model, v0)
            runs.append({"start": start, "law": label, "q0": q0, "law_obj": law, "v0": v0})
            ff.append((q0, move_s))
    return {
        "model": model,
        "true_pose": true_pose_function(true, delta),
        "points": points,
        "sigma": sigma,
        "runs": runs,
        "q_goal": q_goal,
        "q_ff": (
            np.array([f[0] for f in ff]),
            np.array([q_goal] * len(runs)),
            np.array([f[1] for f in ff]),
        ),
        "goal_pose": T_goal,
        "robot": "camera",
        "measure_pose": lambda q: true.camera_pose(q + delta),
        "s_star": s_star,
        "joint_error": delta,
    }


def _stage3(p, env):
    scene, rng, st = env["scene"], env["rng"], env["stereo"]
    robot = scene.tool_robot
    az, el = p["view_deg"]
    T_wc = viewpoint_pose(scene.square_centre, scene.sphere_radius, az * _DEG, el * _DEG)
    points = scene.markers_in_tool
    model = EyeToHand(robot, T_wc, np.eye(4))
    d = rng.uniform(-1.0, 1.0, 6) * scene.tool_disturbance_deg * _DEG
    T_target = np.asarray(scene.tool_target, float)
    T_start = tr.homogeneous(
        Rotation.from_rotvec(np.asarray(p["stage3_rotation_deg"], float) * _DEG).as_matrix()
        @ T_target[:3, :3],
        T_target[:3, 3] + np.asarray(p["stage3_offset_mm"], float) * 1e-3,
    )
    q_neutral = np.array([0.0, 0.0, 0.0, 0.0, 45.0, 0.0]) * _DEG
    q0 = robot.ikine(T_start, q_ref=q_neutral)[0]
    q_goal = robot.ikine(T_target, q_ref=q0)[0]
    rated = np.asarray(env["dyn_params"]["tool"].rated_speed)
    move_s = move_duration(q0, q_goal, rated)
    v0 = 1.875 * float(np.max(np.abs(q_goal - q0))) / move_s
    T_desired = tr.invert(T_wc) @ T_target
    r_px = marker_radius_px(scene, T_wc, tr.apply(T_target, points), scene.tool_marker_radius)
    sigma = np.repeat(centroid_sigma(scene, _grey(p, scene, T_wc), r_px), 4)
    s0 = stereo_features(st, tr.apply(model.relative_pose(q0), points))
    runs = []
    for label, family, opts in LAWS:
        if family == "youla":
            law = YoulaPoseLaw(st, points, robot, T_wc, q0, q_goal, move_s)
        else:
            law = _scaled(_law(family, opts, st, points, T_desired), opts, s0, q0, model, v0)
        runs.append({"start": "offset", "law": label, "q0": q0, "law_obj": law, "v0": v0})
    n = len(runs)
    return {
        "model": model,
        "true_pose": true_pose_function(model, d),
        "points": points,
        "sigma": sigma,
        "runs": runs,
        "q_goal": q_goal,
        "q_ff": (np.array([q0] * n), np.array([q_goal] * n), move_s),
        "goal_pose": T_target,
        "robot": "tool",
        "measure_pose": lambda q: robot.fkine(q + d),
        "s_star": stereo_features(st, tr.apply(T_desired, points)),
        "joint_error": d,
    }


def _simulation(p, env, stage) -> tuple[sim.Diagram, dict[str, Any]]:
    """The stage's diagram and the arguments of its :func:`servocell.sim.simulate` call."""
    robot = stage["model"].robot
    dyn = Dynamics(robot, env["dyn_params"][stage["robot"]])
    period = 1.0 / env["scene"].frame_rate_hz
    camera = StereoFeatureCamera(
        stage["true_pose"],
        env["true_stereo"],
        stage["points"],
        stage["sigma"],
        p["frames_averaged"],
        period,
        latency_frames=p["latency_frames"],
    )
    params = dyn.params
    limits = JointLimits(robot.qlim, params.rated_speed, margin=p["joint_margin_deg"] * _DEG)
    laws = [r["law_obj"] for r in stage["runs"]]
    scene = env["scene"]
    start, goal, dur = stage["q_ff"]
    diagram = vs_cell_diagram(
        inner_joint_loop(RobotPlant(dyn), dyn, youla_joint_controller(scene.tau_in)),
        camera,
        laws,
        stage["model"],
        limits,
        outer_controller(scene.tau_in, scene.wn, scene.zeta),
        start,
        goal,
        dur,
    )
    q0 = np.array([r["q0"] for r in stage["runs"]])
    n = len(laws)
    return diagram, {
        "t_final": p["horizon_s"],
        "dt": p["dt_s"],
        "output_dt": p["output_dt_s"],
        "params": {"joint_loop.plant.q0": q0},
        "x0": {"integ": q0},
        "seed": np.arange(n) + 1000 * int(p["seed"]),
        # the camera, the laws and the joint-rate map are Python (discrete, at the
        # frame rate); the joint loops and the plant between frames run compiled
        "engine": "hybrid",
    }


def _simulate(p, env, stage):
    diagram, kw = _simulation(p, env, stage)
    return sim.simulate(diagram, **kw)


def _straightness(path: np.ndarray, floor_m: float) -> float | None:
    """Largest distance from the start-end segment over its length; None below ``floor_m``."""
    a, b = path[0], path[-1]
    L = float(np.linalg.norm(b - a))
    if L < floor_m:
        return None
    u = (b - a) / L
    d = path - a
    off = d - np.outer(d @ u, u)
    return float(np.max(np.linalg.norm(off, axis=1)) / L)


def _alive_samples(traj, b: int) -> int:
    """How many recorded samples of run ``b`` precede its divergence (all of a stable run).

    A diverged run is frozen at the instant it diverged (:mod:`servocell.sim.integrate`):
    its later samples repeat that state, which no cell would hold, so the metrics and
    figures stop at that instant.
    """
    if traj.stable[b]:
        return len(traj.t)
    return int(np.searchsorted(traj.t, traj.diverged_at[b], side="right"))


def _divergence_reason(stage, q_last: np.ndarray, true_stereo: StereoCamera) -> str:
    """Why a run diverged, from its last (frozen) link angles: what the camera saw there."""
    pc = tr.apply(stage["true_pose"](q_last), stage["points"])
    if np.any(pc[:, 2] <= 0.0):
        return "the markers passed behind the camera"
    if not np.all(true_stereo.in_view(pc)):
        return "the markers left the camera's field (beyond the lens model's fold)"
    return "the state became non-finite or unbounded"


def _unstable_keys(env, stage, traj, b: int) -> dict[str, Any]:
    """The keys only an unstable run's record has: when it diverged and why."""
    if traj.stable[b]:
        return {}
    q_last = traj.outputs["q_link"][b][_alive_samples(traj, b) - 1]
    return {
        "diverged_at_s": float(traj.diverged_at[b]),
        "unstable_reason": _divergence_reason(stage, q_last, env["true_stereo"]),
    }


#: The run metrics that need the whole horizon (None for a run that diverged).
_WHOLE_HORIZON = (
    "final_error_mm",
    "final_error_deg",
    "rms_tail_position_error_mm",
    "rms_tail_orientation_error_deg",
    "straightness",
)


def _run_metrics(p, env, stage, traj, b, eye_in_hand: bool) -> dict[str, Any]:
    run = stage["runs"][b]
    # a diverged run's record stops at the instant it diverged (a stable run: all of it)
    n = _alive_samples(traj, b)
    t = traj.t[:n]
    q = traj.outputs["q_link"][b][:n]
    # every sample at once: the batched kinematics do the same operations per sample
    T = stage["measure_pose"](q)
    G = stage["goal_pose"]
    pos = np.linalg.norm(T[:, :3, 3] - G[:3, 3], axis=1) * 1e3
    ang = np.degrees(tr.rotation_angles(T[:, :3, :3], G[:3, :3]))
    stable = bool(traj.stable[b]) and bool(np.all(np.isfinite(pos)))
    mp = step_metrics(t, pos, 0.0)
    ma = step_metrics(t, ang, 0.0)
    # a component starting below the floor is no distance to settle (the pure
    # rotations start with the sub-millimetre compliance and mounting error only)
    checks = [
        m
        for m, e0, floor in (
            (mp, pos[0], p["settle_floor_mm"]),
            (ma, ang[0], p["settle_floor_deg"]),
        )
        if e0 > floor
    ]
    settled = stable and all(m["settled"] for m in checks)
    settling = max(m["settling_time_s"] for m in checks) if settled and checks else None
    tail = t >= t[-1] - p["tail_s"]
    dyn_params = env["dyn_params"][stage["robot"]]
    qd, u = traj.outputs["qd"][b][:n], traj.outputs["u"][b][:n]
    peak_speed = np.max(np.abs(qd), axis=0)
    peak_torque = np.max(np.abs(u), axis=0)
    axis = G[:3, 2]
    back = -((T[:, :3, 3] - G[:3, 3]) @ axis) * 1e3
    out = {
        "stage": 2 if eye_in_hand else 3,
        "start": run["start"],
        "law": run["law"],
        "stable": stable,
        "settled": settled,
        "settling_time_s": settling,
        "overshoot_pct": None,
        "initial_position_error_mm": float(pos[0]),
        "initial_orientation_error_deg": float(ang[0]),
        "final_error_mm": float(pos[-1]),
        "final_error_deg": float(ang[-1]),
        "rms_tail_position_error_mm": float(np.sqrt(np.mean(pos[tail] ** 2))),
        "rms_tail_orientation_error_deg": float(np.sqrt(np.mean(ang[tail] ** 2))),
        "left_view": bool(np.any(traj.outputs["in_view"][b][:n] < 0.5)),
        "straightness": _straightness(T[:, :3, 3], p["settle_floor_mm"] * 1e-3),
        "retreat_mm": float(max(0.0, np.max(back))) if run["start"] != "offset" else None,
        "peak_joint_speed_rad_s": peak_speed.tolist(),
        "peak_speed_over_rated": float(np.max(peak_speed / dyn_params.rated_speed)),
        "peak_torque_nm": peak_torque.tolist(),
        "peak_torque_over_rated": float(np.max(peak_torque / dyn_params.rated_torque)),
        "gain_rule_joint_speed_rad_s": float(run["v0"]),
        # what the law commanded at the first frame (noisy features): the rule's check
        "peak_commanded_joint_speed_rad_s": float(np.max(np.abs(traj.outputs["qd_cmd"][b][:n]))),
        "initial_commanded_peak_joint_speed_rad_s": float(
            np.max(np.abs(traj.outputs["qd_cmd"][b, 0]))
        ),
        "min_clamp_scale": float(np.min(traj.outputs["scale"][b][:n])),
    }
    if not stable:
        # what only a whole horizon measures is None for a run that diverged
        for key in _WHOLE_HORIZON:
            out[key] = None
        out |= _unstable_keys(env, stage, traj, b)
    gain = getattr(run["law_obj"], "gain", None)
    if isinstance(gain, AdaptiveGain):
        out["gain"] = {
            "gain_zero": gain.gain_zero,
            "gain_inf": gain.gain_inf,
            "slope_zero": gain.slope_zero,
        }
    else:
        out["gain"] = gain
    if stable and "overshoot_pct" in mp and mp["overshoot_pct"] is not None and pos[0] > 1e-6:
        out["overshoot_pct"] = mp["overshoot_pct"]
    out["position_error_mm"] = pos
    out["orientation_error_deg"] = ang
    out["backward_mm"] = back
    return out


def _verdict(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The comparison computed from the runs: per stage, then the rotations."""
    out: dict[str, Any] = {}
    for stage in (2, 3):
        main = [r for r in runs if r["stage"] == stage and r["start"] == "offset"]
        classical = [r for r in main if r["law"] != "youla"]
        ok = [r for r in main if r["settled"] and not r["left_view"]]
        youla = next(r for r in main if r["law"] == "youla")
        fastest = min(ok, key=lambda r: r["settling_time_s"]) if ok else None
        t_y = youla["settling_time_s"] if youla in ok else math.inf
        # the tail of a diverged run is no precision (None): the stable runs rank
        steady = [r for r in main if r["stable"]]
        out[f"stage{stage}"] = {
            "settled": [r["law"] for r in ok],
            "not_settled_or_left_view": [r["law"] for r in main if r not in ok],
            "fastest": None if fastest is None else fastest["law"],
            "fastest_settling_time_s": None if fastest is None else fastest["settling_time_s"],
            "youla_settling_time_s": youla["settling_time_s"],
            "laws_faster_than_youla": [r["law"] for r in ok if r["settling_time_s"] < t_y],
            "most_precise": (
                min(steady, key=lambda r: r["rms_tail_position_error_mm"])["law"]
                if steady
                else None
            ),
            "rms_tail_position_error_mm_range": (
                [
                    min(r["rms_tail_position_error_mm"] for r in steady),
                    max(r["rms_tail_position_error_mm"] for r in steady),
                ]
                if steady
                else None
            ),
            "youla_peak_torque_over_rated": youla["peak_torque_over_rated"],
            "classical_peak_torque_over_rated_min": min(
                r["peak_torque_over_rated"] for r in classical
            ),
            "youla_lowest_peak_torque": all(
                youla["peak_torque_over_rated"] < r["peak_torque_over_rated"] for r in classical
            ),
            "classical_over_rated_torque": [
                r["law"] for r in classical if r["peak_torque_over_rated"] > 1.0
            ],
            "straightest": min(main, key=lambda r: r["straightness"] or math.inf)["law"],
        }
    rotations: dict[str, Any] = {}
    for r in runs:
        if r["start"] == "offset":
            continue
        rotations.setdefault(r["start"], {})[r["law"]] = {
            "retreat_mm": r["retreat_mm"],
            "settled": r["settled"],
            "final_error_deg": r["final_error_deg"],
        }
    out["rotations"] = rotations
    out["retreat_over_10mm"] = {
        k: [law for law, v in d.items() if v["retreat_mm"] > 10.0] for k, d in rotations.items()
    }
    out["rotation_settled"] = {
        k: [law for law, v in d.items() if v["settled"]] for k, d in rotations.items()
    }
    unstable = [
        {k: r.get(k) for k in ("stage", "start", "law", "diverged_at_s", "unstable_reason")}
        for r in runs
        if not r["stable"]
    ]
    if unstable:  # only then (a stable comparison's verdict has no such key)
        out["unstable"] = unstable
    return out


def on_frame_grid(p: Mapping[str, Any], frame_rate_hz: float) -> dict[str, float]:
    """``dt_s``, ``output_dt_s`` and ``horizon_s`` of ``p`` fitted to the frame period.

    Any frame rate runs: the step shrinks to a whole fraction of the frame period,
    the output spacing and the horizon become whole steps (the pipeline's
    :func:`~servocell.pipeline.cascade.time_grid`); 50 and 100 Hz keep 1 ms.
    """
    dt, out, horizon = time_grid(1.0 / frame_rate_hz, p["dt_s"], p["output_dt_s"], p["horizon_s"])
    return {"dt_s": dt, "output_dt_s": out, "horizon_s": horizon}


@register(
    "vs-6dof",
    "6-DOF IBVS/PBVS/2.5D against the Youla cascade on the dynamic cell (stages 2 and 3)",
    VS_6DOF_PARAMS,
    paper="Section 3 against Sections 6-7 (ours: issue 18)",
)
def run_vs_6dof(p: Mapping[str, Any]) -> ScenarioResult:
    """Both stages, every law, one simulate call per stage, on the default cell."""
    return compare_laws(p)


def compare_laws(
    p: Mapping[str, Any], scene=None, dynamic_params=None, *, replay: bool = False
) -> ScenarioResult:
    """The comparison on any cell (what a configuration stage calls).

    Parameters
    ----------
    p : mapping
        The keys of :data:`VS_6DOF_PARAMS`.
    scene : CellScene, optional
        The cell (default :func:`servocell.pipeline.scene.default_scene`); both robots
        must share ``dynamic_params``.
    dynamic_params : DynamicParams, optional
        The robots' dynamics (plant and nominal model; rated speeds and torques);
        default the IRB 4600's estimate.
    replay : bool
        Also the 3-D replay's data (file ``replay.json``, :func:`replay_of`): each
        law's run from the offset start of both stages, from the simulations' own
        outputs (nothing random is drawn: the metrics are the same).
    """
    env = _setup(p, scene, dynamic_params)
    p = {**p, **on_frame_grid(p, env["scene"].frame_rate_hz)}
    results = {}
    runs: list[dict[str, Any]] = []
    for key, build, eih in (("stage2", _stage2, True), ("stage3", _stage3, False)):
        stage = build(p, env)
        traj = _simulate(p, env, stage)
        stage_runs = [_run_metrics(p, env, stage, traj, b, eih) for b in range(len(stage["runs"]))]
        results[key] = (stage, traj, stage_runs)
        runs += stage_runs
    figures = {}
    for key, (stage, traj, stage_runs) in results.items():
        figures[f"{key}-image"] = _plot_image(stage, traj, stage_runs, key)
        figures[f"{key}"] = _plot_comparison(traj, stage_runs, key)
    clean = [
        {
            k: v
            for k, v in r.items()
            if k not in ("position_error_mm", "orientation_error_deg", "backward_mm")
        }
        for r in runs
    ]
    metrics = {
        "runs": clean,
        "verdict": _verdict(clean),
        "gain_rule": "initial peak commanded joint speed = the Youla design's peak joint speed "
        "(stage 2: wn/e ||J^+ e(0)||_inf; stage 3: the feedforward quintic's peak)",
        "frames_averaged": p["frames_averaged"],
        "frame_rate_hz": env["scene"].frame_rate_hz,
        "horizon_s": p["horizon_s"],
        "dt_s": p["dt_s"],
        "mode": "sampled-data (camera, law and joint-rate blocks at the frame rate; "
        "RK4 on the plant and the joint loops)",
    }
    result = ScenarioResult(metrics, figures)
    if replay:
        from servocell import replay as rp

        result.files.update(rp.replay_files(lambda: replay_of(env, results)))
    return result


#: Frames of each law's run in the replay (48 runs: the file stays about 4 MB).
REPLAY_FRAMES = 60


def replay_of(env: Mapping[str, Any], results: Mapping[str, Any]) -> dict[str, Any]:
    """The 3-D replay (:mod:`servocell.replay`) of each law's runs.

    Every run: each law from the offset start of both stages, and from stage 2's
    pure rotations about the optical axis (``retreat_deg``, the retreat problem).

    Stage 2 moves the camera robot (its true joints, the model's plus the compliance;
    the true camera pose) with the tool robot parked at stage 3's start; stage 3 moves
    the tool robot (true joints) under the camera held at the stage's viewpoint. The
    markers' flags are the true (distorting) stereo pair's view; the run's own flag
    (``in_view``: every feature seen) is kept in stage 3. A run that diverged (a
    joint not finite) is left out.
    """
    from servocell import replay as rp

    scene = env["scene"]
    st2, st3 = results["stage2"][0], results["stage3"][0]
    park = np.asarray(st3["runs"][0]["q0"], float)
    clips = []
    for key, (stage, traj, _) in results.items():
        idx = rp.subsample(len(traj.t), REPLAY_FRAMES)
        t = traj.t[idx]
        for b, run in enumerate(stage["runs"]):
            q = traj.outputs["q_link"][b][idx] + stage["joint_error"]
            if not np.all(np.isfinite(q)):
                continue
            if key == "stage2":
                q_cam, q_tool = q, rp.held(park, len(t))
                T_cam = stage["measure_pose"](traj.outputs["q_link"][b][idx])
                final, flags, what = scene.tool_robot.fkine(park)[:3, 3], None, "eye-in-hand"
            else:
                q_cam, q_tool = rp.held(st2["q_goal"], len(t)), q
                T_cam = rp.held(st2["goal_pose"], len(t))
                final = stage["measure_pose"](traj.outputs["q_link"][b][-1])[:3, 3]
                flags = (traj.outputs["in_view"][b][idx] > 0.5).astype(int).tolist()
                what = "eye-to-hand"
            start = "" if run["start"] == "offset" else f" from {run['start']}"
            name = f"{key.replace('stage', 'stage ')}: {run['law']}{start}"
            clips.append(
                rp.make_clip(
                    scene,
                    name,
                    [(f"{name} ({what})", 0.0, float(t[-1]))],
                    t,
                    q_cam,
                    q_tool,
                    T_cam,
                    final,
                    tool_in_view=flags,
                    stereo=env["true_stereo"],
                )
            )
    return rp.scene_replay(scene, clips, st2["q_goal"], park)


def _plot_image(stage, traj, runs, key):
    main = [i for i, r in enumerate(runs) if r["start"] == "offset"]
    fig, ax = figure(2, (len(main) + 1) // 2, width=13.0, height=2.6)
    s_star = stage["s_star"].reshape(-1, 4)
    for a, i in zip(ax, main, strict=False):
        # a diverged run's path stops where it diverged (later samples repeat that state)
        n = _alive_samples(traj, i)
        s = traj.outputs["s"][i][:n].reshape(n, -1, 4)
        for k in range(s.shape[1]):
            a.plot(s[:, k, 0], s[:, k, 1], color=COLORS[k % len(COLORS)], lw=0.8)
            a.plot(s[0, k, 0], s[0, k, 1], "o", color=COLORS[k % len(COLORS)], ms=3)
            a.plot(s_star[k, 0], s_star[k, 1], "x", color="k", ms=5)
        a.set_title(runs[i]["law"] + ("" if runs[i]["stable"] else " (unstable)"), fontsize=8)
        a.invert_yaxis()
        a.set_aspect("equal", adjustable="datalim")
        a.tick_params(labelsize=6)
    fig.suptitle(
        f"vs-6dof {key}: measured left-image feature paths (undistorted; o start, x goal), px",
        fontsize=9,
    )
    fig.tight_layout()
    return fig


def _plot_comparison(traj, runs, key):
    main = [r for r in runs if r["start"] == "offset"]
    rot = [r for r in runs if r["start"] == "rot180"]
    fig, ax = figure(4 if rot else 3, height=2.4)
    for k, r in enumerate(main):
        style = "-" if k < 6 else "--" if k < 9 else ":"
        c = COLORS[k % len(COLORS)]
        # a diverged run's curves stop at the instant it diverged
        pos = np.maximum(r["position_error_mm"], 1e-4)
        t = traj.t[: len(pos)]
        label = r["law"] + ("" if r["stable"] else " (unstable)")
        ax[0].semilogy(t, pos, style, color=c, lw=0.9, label=label)
        ang = np.maximum(r["orientation_error_deg"], 1e-5)
        ax[1].semilogy(t, ang, style, color=c, lw=0.9)
    ax[0].set_ylabel("position error (mm)")
    ax[1].set_ylabel("orientation error (deg)")
    ax[1].set_xlabel("time (s)")
    ax[0].legend(fontsize=6, ncol=5)
    x = np.arange(len(main))
    speed = [r["peak_speed_over_rated"] for r in main]
    torque = [r["peak_torque_over_rated"] for r in main]
    ax[2].bar(x - 0.2, speed, 0.4, label="peak joint speed / rated")
    ax[2].bar(x + 0.2, torque, 0.4, label="peak joint torque / rated")
    ax[2].axhline(1.0, color="k", lw=0.6)
    ax[2].set_xticks(x, [r["law"] for r in main], rotation=30, fontsize=6)
    ax[2].legend(fontsize=6)
    if rot:
        for k, r in enumerate(rot):
            style = "-" if k < 6 else "--" if k < 9 else ":"
            back = r["backward_mm"]
            ax[3].plot(traj.t[: len(back)], back, style, color=COLORS[k % len(COLORS)], lw=0.9)
        ax[3].set_ylabel("retreat (mm; < 0 advance)")
        ax[3].set_xlabel("time (s): 180 deg about the optical axis (colours as above)")
    ax[0].set_title(f"vs-6dof {key}: true pose error (noise, M-frame mean, latency)", fontsize=9)
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    return fig
