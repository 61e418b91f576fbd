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
frame (:class:`servocell.loops.stereo_camera.StereoFeatureCamera`), its record says when and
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
from servocell.cell.scene import in_file_unit, time_grid
from servocell.cell.stage_specs import VS6DofSpec
from servocell.control.eye_in_hand import EyeInHand
from servocell.control.eye_to_hand import EyeToHand
from servocell.control.gain import AdaptiveGain
from servocell.control.joint_rates import JointLimits
from servocell.geometry import move_duration
from servocell.loops.joint import inner_joint_loop, youla_joint_controller
from servocell.loops.robot_plant import RobotPlant
from servocell.loops.stereo_camera import StereoFeatureCamera
from servocell.loops.stereo_geometry import stereo_features, true_pose_function
from servocell.loops.vs_6dof import vs_cell_diagram
from servocell.loops.vs_laws import (
    StereoHybrid,
    StereoIBVS,
    StereoPBVS,
    YoulaImageLaw,
    YoulaPoseLaw,
)
from servocell.pipeline.cascade import outer_controller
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
from servocell.scenarios._vs_6dof_metrics import run_metrics, verdict
from servocell.scenarios._vs_6dof_plots import plot_comparison, plot_image
from servocell.scenarios._vs_6dof_replay import replay_of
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
    # the grid's step and output spacing before the frame period shrinks them, and the
    # tail of the reported RMS: the stage spec's constants (servocell.cell.stage_specs)
    "dt_s": VS6DofSpec.DT_MAX_S,
    "output_dt_s": VS6DofSpec.OUTPUT_DT_S,
    "tail_s": VS6DofSpec.tail_s,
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


def pose_offset(offset_m, rotvec_rad) -> np.ndarray:
    """The pose (4, 4) moved by ``offset_m`` (3,), m, and rotated by ``rotvec_rad`` (3,), rad."""
    R = Rotation.from_rotvec(np.asarray(rotvec_rad, float)).as_matrix()
    return tr.homogeneous(R, np.asarray(offset_m, float))


def stage3_start(spec: VS6DofSpec, T_target: np.ndarray) -> np.ndarray:
    """Stage 3's start pose (4, 4): the target moved by the spec's offset and rotation (world)."""
    R = Rotation.from_rotvec(np.asarray(spec.stage3_rotation_rad, float)).as_matrix()
    return tr.homogeneous(
        R @ T_target[:3, :3], T_target[:3, 3] + np.asarray(spec.stage3_offset_m, float)
    )


def _setup(p: VS6DofSpec, scene=None, dynamic_params=None) -> dict[str, Any]:
    scene = default_scene() if scene is None else scene
    # each robot's own (unloaded) parameters unless the caller gives one set for both
    cam_params, tool_params = (
        (scene.robot_params("camera"), scene.robot_params("tool"))
        if dynamic_params is None
        else (dynamic_params, dynamic_params)
    )
    if p.payloads:  # a user's cell: each robot carries its payload (scene's masses)
        cam_params = with_payload(cam_params, scene.cell.camera_robot.payload_kg)
        tool_params = with_payload(tool_params, scene.cell.tool_robot.payload_kg)
    rng = np.random.default_rng(p.seed)
    true_st, law_st = _stereo(scene, p.distortion)
    if p.calibration_error:  # a user's cell: the true camera is off the calibration
        v = true_camera(scene, camera_rng(np.random.SeedSequence(p.seed)))
        v[5:10] = np.asarray(p.distortion, float)
        true_st = stereo_with(true_st, v)
    return {
        "scene": scene,
        "rng": rng,
        "dyn_params": {"camera": cam_params, "tool": tool_params},
        "true_stereo": true_st,
        "stereo": law_st,
    }


def _grey(p: VS6DofSpec, scene, T_world_camera: np.ndarray) -> float:
    """Pixel noise std (grey levels) of the frames taken at a camera pose.

    A user's cell (``p.lighting``): the sensor's read noise and the scene's
    lighting at that pose, as the pipeline's pictures have it
    (:meth:`~servocell.pipeline.scene.CellScene.pixel_noise`). The registered
    scenario keeps its fixed ``read_noise_grey`` (the paper's ``sigma_grey``).
    """
    return scene.pixel_noise(T_world_camera) if p.lighting else p.read_noise_grey


def _stage2(p, env):
    scene, rng, st = env["scene"], env["rng"], env["stereo"]
    robot = scene.camera_robot
    az, el = p.start_view_rad
    T_goal = viewpoint_pose(scene.square_centre, scene.cell.pipeline.sphere_radius_m, az, el)
    X = np.asarray(scene.T_flange_camera, float)
    q_goal = robot.ikine(T_goal @ tr.invert(X), q_ref=scene.camera_home)[0]
    T_wo = tr.homogeneous(None, scene.square_centre)
    points = scene.reference_points - scene.square_centre
    model = EyeInHand(robot, X, T_wo)
    delta = rng.uniform(-1.0, 1.0, 6) * scene.cell.disturbances.camera_joint_rad
    true = EyeInHand(robot, true_mounting(scene, rng), T_wo)
    T_start = T_goal @ pose_offset(p.stage2_offset_m, p.stage2_rotation_rad)
    q_start = robot.ikine(T_start @ tr.invert(X), q_ref=q_goal)[0]
    starts = {"offset": q_start}
    for ang in p.retreat_rad:
        starts[f"rot{in_file_unit(ang, 'deg'):g}"] = q_goal + np.array([0, 0, 0, 0, 0, ang])
    T_desired = model.relative_pose(q_goal)
    s_star = stereo_features(st, tr.apply(T_desired, points))
    r_px = marker_radius_px(scene, T_goal, scene.reference_points, scene.cell.reference.radius_m)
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
    az, el = p.start_view_rad
    T_wc = viewpoint_pose(scene.square_centre, scene.cell.pipeline.sphere_radius_m, az, el)
    points = scene.markers_in_tool
    model = EyeToHand(robot, T_wc, np.eye(4))
    d = rng.uniform(-1.0, 1.0, 6) * scene.cell.disturbances.tool_joint_rad
    T_target = np.asarray(scene.tool_target, float)
    T_start = stage3_start(p, T_target)
    q_neutral = np.array([0.0, 0.0, 0.0, 0.0, 45.0, 0.0]) * _DEG
    q0 = robot.ikine(T_start, q_ref=q_neutral)[0]
    q_goal = robot.ikine(T_target, q_ref=q0)[0]
    rated = np.asarray(env["dyn_params"]["tool"].rated_speed)
    move_s = move_duration(q0, q_goal, rated)
    v0 = 1.875 * float(np.max(np.abs(q_goal - q0))) / move_s
    T_desired = tr.invert(T_wc) @ T_target
    r_px = marker_radius_px(
        scene, T_wc, tr.apply(T_target, points), scene.cell.tool_robot.marker_radius_m
    )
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
    period = 1.0 / env["scene"].cell.camera.frame_rate_hz
    camera = StereoFeatureCamera(
        stage["true_pose"],
        env["true_stereo"],
        stage["points"],
        stage["sigma"],
        p.frames_averaged,
        period,
        latency_frames=p.latency_frames,
    )
    params = dyn.params
    limits = JointLimits(robot.qlim, params.rated_speed, margin=p.joint_margin_rad)
    laws = [r["law_obj"] for r in stage["runs"]]
    scene = env["scene"]
    start, goal, dur = stage["q_ff"]
    diagram = vs_cell_diagram(
        inner_joint_loop(
            RobotPlant(dyn), dyn, youla_joint_controller(scene.cell.control.tau_in_s)
        ),
        camera,
        laws,
        stage["model"],
        limits,
        outer_controller(
            scene.cell.control.tau_in_s, scene.cell.control.wn_rad_s, scene.cell.control.zeta
        ),
        start,
        goal,
        dur,
    )
    q0 = np.array([r["q0"] for r in stage["runs"]])
    n = len(laws)
    return diagram, {
        "t_final": p.horizon_s,
        "dt": p.dt_s,
        "output_dt": p.output_dt_s,
        "params": {"joint_loop.plant.q0": q0},
        "x0": {"integ": q0},
        "seed": np.arange(n) + 1000 * int(p.seed),
        # the camera, the laws and the joint-rate map are Python (discrete, at the
        # frame rate); the joint loops and the plant between frames run compiled
        "engine": "hybrid",
    }


def _simulate(p, env, stage):
    diagram, kw = _simulation(p, env, stage)
    return sim.simulate(diagram, **kw)


def on_frame_grid(p: VS6DofSpec, frame_rate_hz: float) -> VS6DofSpec:
    """``p`` with ``dt_s``, ``output_dt_s`` and ``horizon_s`` fitted to the frame period.

    Any frame rate runs: the step shrinks to a whole fraction of the frame period,
    the output spacing and the horizon become whole steps
    (:func:`~servocell.cell.scene.time_grid`); 50 and 100 Hz keep 1 ms.
    """
    dt, out, horizon = time_grid(1.0 / frame_rate_hz, p.dt_s, p.output_dt_s, p.horizon_s)
    return p.replace(dt_s=dt, output_dt_s=out, horizon_s=horizon)


@register(
    "vs-6dof",
    "6-DOF IBVS/PBVS/2.5D against the Youla cascade on the dynamic cell (stages 2 and 3)",
    VS_6DOF_PARAMS,
    paper="Section 3 against Sections 6-7 (ours: issue 18)",
)
def run_vs_6dof(p: Mapping[str, Any]) -> ScenarioResult:
    """Both stages, every law, one simulate call per stage, on the default cell."""
    return compare_laws(VS6DofSpec.from_mapping(p))


def compare_laws(
    p: VS6DofSpec, scene=None, dynamic_params=None, *, replay: bool = False
) -> ScenarioResult:
    """The comparison on any cell (what a configuration stage calls).

    Parameters
    ----------
    p : VS6DofSpec
        The stage's spec (the registered scenario's: ``from_mapping(VS_6DOF_PARAMS)``).
    scene : CellScene, optional
        The cell (default :func:`servocell.pipeline.scene.default_scene`); both robots
        must share ``dynamic_params``.
    dynamic_params : DynamicParams, optional
        The robots' dynamics (plant and nominal model; rated speeds and torques);
        default the IRB 4600's estimate.
    replay : bool
        Also the 3-D replay's data (file ``replay.json``,
        :func:`~servocell.scenarios._vs_6dof_replay.replay_of`): each
        law's run from the offset start of both stages, from the simulations' own
        outputs (nothing random is drawn: the metrics are the same).
    """
    env = _setup(p, scene, dynamic_params)
    p = on_frame_grid(p, env["scene"].cell.camera.frame_rate_hz)
    results = {}
    runs: list[dict[str, Any]] = []
    for key, build, eih in (("stage2", _stage2, True), ("stage3", _stage3, False)):
        stage = build(p, env)
        traj = _simulate(p, env, stage)
        stage_runs = [run_metrics(p, env, stage, traj, b, eih) for b in range(len(stage["runs"]))]
        results[key] = (stage, traj, stage_runs)
        runs += stage_runs
    figures = {}
    for key, (stage, traj, stage_runs) in results.items():
        figures[f"{key}-image"] = plot_image(stage, traj, stage_runs, key)
        figures[f"{key}"] = plot_comparison(traj, stage_runs, key)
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
        "verdict": verdict(clean),
        "gain_rule": "initial peak commanded joint speed = the Youla design's peak joint speed "
        "(stage 2: wn/e ||J^+ e(0)||_inf; stage 3: the feedforward quintic's peak)",
        "frames_averaged": p.frames_averaged,
        "frame_rate_hz": env["scene"].cell.camera.frame_rate_hz,
        "horizon_s": p.horizon_s,
        "dt_s": p.dt_s,
        "mode": "sampled-data (camera, law and joint-rate blocks at the frame rate; "
        "RK4 on the plant and the joint loops)",
    }
    result = ScenarioResult(metrics, figures)
    if replay:
        from servocell import replay as rp

        result.files.update(rp.replay_files(lambda: replay_of(env, results)))
    return result
