"""Stage 3, tool manipulation (paper Section 4.4, Figure 8; Section 7 extended to 6 DOF).

The camera is static (its pose after stage 2). The tool robot's true joints are
its model joints plus a seeded disturbance ``d`` (uniform in +-0.5 deg per joint):
everything the joint loops do not compensate (Figure 8's ``d_qm``).

Controller (per joint, :mod:`servocell.pipeline.cascade`; the inner loops are the
tool robot's real joint loops on the robot plant, or ``T_in`` with
``inner="designed"``):

- feedforward: ``q_ff(t)``, a quintic joint move at the rated axis speeds from the
  start joints to the inverse kinematics of the target (nominal kinematics);
- feedback: the stereo camera triangulates the three tool markers (features
  averaged over the last ``M`` frames), a pose fit gives the tool pose, the
  camera's model pose (``FK(q_v)`` times the calibrated mounting, which
  stage 2 made true) puts it in the world; the pose error to the reference
  ``FK(q_ff(t))`` goes to joint coordinates through the tool robot's Jacobian
  inverse and into the Youla model-linearization controller (``C1 = 1``);
- feature estimation (Figure 22): while any marker is outside either image the
  measured pose is replaced by the model's estimate ``FK(q_model)`` (the joints the
  loop commands, without ``d``); when all markers come into view the measurement
  takes over through a bumpless blend ``e = w e_meas + (1 - w) e_est``, ``w``
  ramping from 0 to 1 over ``blend_time`` (as :mod:`servocell.loops.tool_siso`).

Design choice (a deviation from the paper's SISO Figure 8, said here): the
feedback's reference is the feedforward's *planned* pose ``FK(q_ff(t))``, which
ends at the target, rather than the target itself from t = 0. With the target as
reference, feedback and feedforward both push the whole 0.3 m move and overshoot
(the paper's Section 7.3 remark on Figures 25-26); with the planned pose the
feedback acts only on what the feedforward cannot know (``d``), and the two no
longer double-count.

Sensor timing: one frame per period; the feature is the mean of the last ``M``
frames in view (a sliding window, so the error updates at the frame rate with the
averaging latency ``(M - 1) / (2 f)``) and it reaches the controller
``latency_frames`` frames later (processing; the cell's ``camera.latency_frames``).
The sensor path is the discrete block
:class:`~servocell.pipeline.measurement.ToolPoseError` in the diagram of
:func:`stage3_diagram`.

Pose fit: the SVD-based Kabsch fit has no symbolic form, so the default is a
linearized pose solve (three Gauss-Newton steps from the model's estimate
``FK(q_model)``, :func:`~servocell.pipeline.symbolic_geometry.linearized_pose`),
which compiles; ``pose_solver="kabsch"`` keeps the SVD fit (numpy engine).
Measured on a noisy stage 3 run (M = 1, 3 grey levels, seed 9 of
``tests/pipeline/test_stage3.py``, which bounds it by 1e-9 m): the tool
positions of the two differ by at most 2.6e-13 m, against a noise floor of 7.6e-6 m
RMS; the compiled and numpy engines by 8.9e-16 m.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from servocell import sim
from servocell import transforms as tr
from servocell.geometry import kabsch_stack, move_duration
from servocell.pipeline.cascade import (
    cell_cascade,
    cell_key,
    reused,
    robot_key,
    simulate_batch,
)
from servocell.pipeline.measurement import ToolPoseError
from servocell.pipeline.scene import CellScene
from servocell.pipeline.sensing import centroid_sigma, marker_radius_px
from servocell.pipeline.stage2 import stage_draws

__all__ = [
    "Stage3Result",
    "pose_jacobian_rank",
    "run_stage3",
    "run_stage3_batch",
    "stage3_diagram",
    "tool_move",
    "tool_pose_from_features",
    "tool_poses_from_features",
]

_DEG = np.pi / 180.0


@dataclass
class Stage3Result:
    """Stage 3 outcome.

    Attributes
    ----------
    t : (K,) ndarray, s
    position_error_m : (K,) ndarray
        True tool-point distance to the target, m.
    orientation_error_deg : (K,) ndarray
        True tool rotation angle to the target, deg.
    in_view : (K,) ndarray of bool
        All markers seen by both cameras.
    blend : (K,) ndarray
        Bumpless-switch weight ``w`` held at each sample.
    final_position_error_m, final_orientation_error_deg : float
        At the end of the horizon.
    rms_position_error_m, rms_orientation_error_deg : float
        RMS over the last ``tail_s`` of the horizon (the noise floor).
    disturbance_deg : (6,) ndarray
    start_in_view : bool
    entered_view_s : float or None
        First time all markers are in view.
    move_s : float
        Feedforward move duration, s.
    duration_s : float
        Horizon (move + settling), s.
    centroid_noise_px : (K_markers,) ndarray
        Per-frame centroid std of each tool marker at the target, px.
    tool_positions : (K, 3) ndarray
        True tool-point position at each sample, world, m.
    final_tool_pose : (4, 4) ndarray
        True tool pose at the end of the horizon, world, m.
    inner_loop : str
        ``"joints"`` or ``"designed"``.
    engine : str
        The simulator's engine.
    q_true : (K, 6) ndarray
        The tool robot's true joints at each sample (with the disturbance), rad.
    """

    t: np.ndarray
    position_error_m: np.ndarray
    orientation_error_deg: np.ndarray
    in_view: np.ndarray
    blend: np.ndarray
    final_position_error_m: float
    final_orientation_error_deg: float
    rms_position_error_m: float
    rms_orientation_error_deg: float
    disturbance_deg: np.ndarray
    start_in_view: bool
    entered_view_s: float | None
    move_s: float
    duration_s: float
    centroid_noise_px: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tool_positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    final_tool_pose: np.ndarray = field(default_factory=lambda: np.eye(4))
    inner_loop: str = "joints"
    engine: str = "numpy"
    q_true: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))


def tool_pose_from_features(
    scene: CellScene, T_world_camera: np.ndarray, feats: np.ndarray
) -> np.ndarray:
    """Tool-point pose (4, 4) in the world from the markers' stereo features (4K,) px."""
    return tool_poses_from_features(scene, T_world_camera, np.asarray(feats, float)[None])[0]


def tool_poses_from_features(
    scene: CellScene, T_world_camera: np.ndarray, feats: np.ndarray
) -> np.ndarray:
    """:func:`tool_pose_from_features` of a stack of feature vectors (B, 4K) px: (B, 4, 4).

    One triangulation of every point (element-wise, the same bits as point sets one
    by one) and :func:`~servocell.geometry.kabsch_stack`; each set goes to the world
    as :func:`~servocell.pipeline.sensing.triangulate` moves it.
    """
    f = np.asarray(feats, float)
    points = f.reshape(-1, 4)  # per point u_l v_l u_r v_r
    pts = scene.stereo.triangulate(points[:, :2], points[:, 2:]).reshape(len(f), -1, 3)
    world = np.array([tr.apply(T_world_camera, p) for p in pts])
    return kabsch_stack(scene.markers_in_tool, world)


def pose_jacobian_rank(points_tool: np.ndarray, tol: float = 1e-9) -> tuple[int, np.ndarray]:
    """Rank and singular values of d(marker positions)/d(tool pose twist).

    For markers ``m_i`` (N, 3) in the tool frame (tool at the identity), a small
    twist ``(v, w)`` moves them by ``v + w x m_i``: the (3N, 6) Jacobian rows are
    ``[I, -[m_i]x]``. Rank 6: the pose is observable from the markers; with two
    markers the rank is 5 (the roll about their line is not).
    """
    rows = []
    for m in np.asarray(points_tool, float):
        skew = np.array([[0.0, -m[2], m[1]], [m[2], 0.0, -m[0]], [-m[1], m[0], 0.0]])
        rows.append(np.hstack([np.eye(3), -skew]))
    J = np.vstack(rows)
    s = np.linalg.svd(J, compute_uv=False)
    return int(np.sum(s > tol * s[0])), s


def tool_move(scene: CellScene, start_offset: np.ndarray | None = None):
    """The feedforward move: start and end joints (6,) rad and its duration, s.

    The start is the elbow-up solution nearest a neutral pose (wrist flipped as
    little as possible), the end the solution of the target nearest the start; the
    duration of a synchronized quintic at the rated axis speeds.
    """
    robot = scene.tool_robot
    T_start = np.array(scene.tool_target, float)
    T_start[:3, 3] += scene.cell.target.start_offset_m if start_offset is None else start_offset
    q_neutral = np.array([0.0, 0.0, 0.0, 0.0, 45.0, 0.0]) * _DEG
    q0 = robot.ikine(T_start, q_ref=q_neutral)[0]
    q1 = robot.ikine(scene.tool_target, q_ref=q0)[0]
    return q0, q1, move_duration(q0, q1, scene.rated_speed("tool"))


def stage3_diagram(
    scene: CellScene,
    frames_max: int,
    move_s: float,
    *,
    inner: str | None = None,
    pose_solver: str = "linearized",
) -> sim.Diagram:
    """The stage 3 loop: the tool robot's cascade closed through :class:`ToolPoseError`.

    Blocks ``plan`` (the quintic ``q_ff``, parameters ``plan.start``,
    ``plan.target``) feeding the measurement's reference, and inside ``cascade``:
    ``ff`` (the same quintic as feedforward), ``inner``, ``outer`` and ``camera``.
    """
    inner = scene.cell.control.inner_loop if inner is None else inner
    key = (
        "stage3",
        robot_key(scene.tool_robot),
        repr(scene.stereo),
        np.asarray(scene.markers_in_tool, float).tobytes(),
        int(frames_max),
        float(move_s),
        *cell_key(scene.cell, inner),
        scene.cell.control.blend_time_s,
        pose_solver,
        # the tool dynamics are built into the diagram (cell_cascade's dynamics=)
        scene.cell.tool_robot.model,
        scene.cell.tool_robot.payload_kg,
    )

    def build() -> sim.Diagram:
        period = 1.0 / scene.cell.camera.frame_rate_hz
        meas = ToolPoseError(
            scene.tool_robot,
            scene.stereo,
            scene.markers_in_tool,
            frames_max,
            period,
            scene.cell.control.blend_time_s,
            pose_solver=pose_solver,
            lens=scene.cell.camera.distortion,
            latency_frames=scene.cell.camera.latency_frames,
            name="camera",
        )
        zeros = np.zeros(6)
        loop = cell_cascade(
            meas,
            sim.Quintic(zeros, zeros, move_s, name="ff"),
            scene.cell,
            inner=inner,
            dynamics=scene.tool_dynamics,
            name="cascade",
        )
        return sim.Diagram(
            [sim.Quintic(zeros, zeros, move_s, name="plan"), loop],
            [("plan.y", "cascade.q_ref")],
            outputs={k: f"cascade.{k}" for k in loop.outputs},
            name="stage3",
        )

    return reused(key, build)


def run_stage3_batch(
    scene: CellScene,
    T_world_camera_model: np.ndarray,
    T_world_camera_true: np.ndarray,
    M: np.ndarray,
    sigma_grey: np.ndarray,
    disturbance: np.ndarray,
    seeds: np.ndarray,
    *,
    scales: np.ndarray | None = None,
    noise: bool = True,
    start_offset: np.ndarray | None = None,
    settle_s: float = 2.0,
    dt: float = 1e-3,
    output_dt: float = 0.01,
    tail_s: float = 0.5,
    inner: str | None = None,
    pose_solver: str = "linearized",
    engine: str = "auto",
    threads: int = 1,
    camera: np.ndarray | None = None,
) -> list[Stage3Result]:
    """Stage 3 for ``B`` cells at once (one simulation of the batch).

    Parameters
    ----------
    scene : CellScene
    T_world_camera_model, T_world_camera_true : (B, 4, 4) ndarray
        Each cell's camera pose as the models give it, and its true pose.
    M : (B,) ints
    sigma_grey : (B,) ndarray
    disturbance : (B, 6) ndarray
        Joint disturbances, rad.
    seeds : (B,) ints
    scales : (B, 2, 6) ndarray, optional
        True link mass and inertia factors (default 1).
    noise, start_offset, settle_s, dt, output_dt, tail_s, inner :
        As :func:`run_stage3`.
    pose_solver : {"linearized", "kabsch"}
        The tool pose fit (:class:`~servocell.pipeline.measurement.ToolPoseError`).
    threads : int
        Threads the compiled batch runs on (:func:`servocell.sim.simulate`; the same
        results for any number).
    camera : (B, 10) or (10,) ndarray, optional
        Each cell's true camera (:func:`servocell.pipeline.scene.true_camera`); default
        the calibrated lens.
    """
    robot = scene.tool_robot
    Tm = np.atleast_3d(np.asarray(T_world_camera_model, float)).reshape(-1, 4, 4)
    B = Tm.shape[0]
    Tt = np.broadcast_to(np.asarray(T_world_camera_true, float), (B, 4, 4))
    sigma_grey = np.broadcast_to(np.asarray(sigma_grey, float), (B,))
    d = np.broadcast_to(np.asarray(disturbance, float), (B, 6))
    inner = scene.cell.control.inner_loop if inner is None else inner
    q0, q1, move_s = tool_move(scene, start_offset)
    markers = scene.markers_in_tool
    T_target = scene.tool_target
    # per-frame centroid noise: the markers' image size at the target (it changes
    # little over the final approach, where precision matters)
    pts_target = tr.apply(T_target, markers)
    # once per distinct camera: a batch of cells x cycles repeats each cell's
    sig_of: dict[bytes, np.ndarray] = {}
    keys = [s.tobytes() + T.tobytes() for s, T in zip(sigma_grey, Tt, strict=True)]
    for key, s, T in zip(keys, sigma_grey, Tt, strict=True):
        if key not in sig_of:
            radius = marker_radius_px(scene, T, pts_target, scene.cell.tool_robot.marker_radius_m)
            sig_of[key] = centroid_sigma(scene, s, radius)
    sig_px = np.array([sig_of[key] for key in keys])
    params = {
        "plan.start": q0,
        "plan.target": q1,
        "cascade.ff.start": q0,
        "cascade.ff.target": q1,
        "cascade.camera.d": d,
        "cascade.camera.camera_true": Tt,
        "cascade.camera.camera_model": Tm,
    }
    traj, q_all = simulate_batch(
        scene.cell,
        lambda frames: stage3_diagram(scene, frames, move_s, inner=inner, pose_solver=pose_solver),
        frames=M,
        centroid_noise_px=sig_px,
        noise=noise,
        inner=inner,
        q0=np.broadcast_to(q0, (B, 6)),
        params=params,
        scales=scales,
        camera=camera,
        horizon_s=move_s + settle_s,
        dt=dt,
        output_dt=output_dt,
        seeds=seeds,
        engine=engine,
        threads=threads,
        prefix="cascade.",
    )
    period = 1.0 / scene.cell.camera.frame_rate_hz
    t = traj.t
    tail = t >= t[-1] - tail_s
    results = []
    # the whole batch at once (the same elementwise kinematics as run by run)
    T_batch = robot.fkine(q_all + d[:, None, :])
    ang_batch = tr.rotation_angles(T_batch[..., :3, :3], T_target[:3, :3])
    for b in range(B):
        T_all = T_batch[b]
        pos_err = np.linalg.norm(T_all[:, :3, 3] - T_target[:3, 3], axis=1)
        ang_err = ang_batch[b]
        vis = traj.outputs["camera_in_view"][b] > 0.5
        # the block outputs the frame whose error it applies, latency_frames old
        lag = scene.cell.camera.latency_frames * period
        entered = float(t[np.argmax(vis)]) - lag if vis.any() else None
        results.append(
            Stage3Result(
                t=t,
                position_error_m=pos_err,
                orientation_error_deg=np.degrees(ang_err),
                in_view=vis,
                blend=traj.outputs["camera_blend"][b],
                final_position_error_m=float(pos_err[-1]),
                final_orientation_error_deg=float(np.degrees(ang_err[-1])),
                rms_position_error_m=float(np.sqrt(np.mean(pos_err[tail] ** 2))),
                rms_orientation_error_deg=float(np.degrees(np.sqrt(np.mean(ang_err[tail] ** 2)))),
                disturbance_deg=np.degrees(d[b]),
                start_in_view=bool(_in_view(scene, Tt[b], tr.apply(T_all[0], markers))),
                entered_view_s=entered,
                move_s=move_s,
                duration_s=float(t[-1]),
                centroid_noise_px=sig_px[b],
                tool_positions=T_all[:, :3, 3],
                final_tool_pose=T_all[-1],
                inner_loop=inner,
                engine=traj.engine,
                q_true=q_all[b] + d[b],
            )
        )
    return results


def _in_view(scene: CellScene, T_world_camera: np.ndarray, points: np.ndarray) -> bool:
    pc = tr.apply(tr.invert(T_world_camera), points)
    return bool(np.all(scene.stereo.in_view(pc)))


def run_stage3(
    scene: CellScene,
    T_world_camera_model: np.ndarray,
    T_world_camera_true: np.ndarray,
    M: int,
    sigma_grey: float,
    rng: np.random.Generator | None,
    *,
    noise: bool = True,
    start_offset: np.ndarray | None = None,
    settle_s: float = 2.0,
    dt: float = 1e-3,
    output_dt: float = 0.01,
    tail_s: float = 0.5,
    disturbance: np.ndarray | None = None,
    inner: str | None = None,
    pose_solver: str = "linearized",
    engine: str = "auto",
    camera: np.ndarray | None = None,
) -> Stage3Result:
    """Drive the tool from its start to the target with feedforward plus visual feedback.

    Parameters
    ----------
    scene : CellScene
    T_world_camera_model : (4, 4) ndarray
        Camera pose the models give (stage 2's reference), used to put the
        triangulated markers in the world.
    T_world_camera_true : (4, 4) ndarray
        The camera's true pose (after stage 2), used to generate the images.
    M : int
        Frames averaged (sliding window).
    sigma_grey : float
        True pixel noise at the camera pose, grey levels (8-bit).
    rng : numpy.random.Generator or None
        Draws, in this order, the joint disturbance (unless given), the true link
        factors (:func:`servocell.pipeline.stage2.link_scales`) and the noise
        seed (:func:`servocell.pipeline.stage2.stage_draws`). None: the model is exact
        and the seed 0 (give ``disturbance``).
    noise : bool
        False: noise-free features (for a tight convergence check).
    start_offset : (3,) ndarray, optional
        Tool start minus target, world, m; default the scene's.
    settle_s : float
        Time after the feedforward move, s.
    dt, output_dt : float
        Integration step and output spacing, s.
    tail_s : float
        Window for the RMS noise floor, s.
    disturbance : (6,) ndarray, optional
        Joint disturbance, rad; default uniform in +-``tool_disturbance_deg``.
    inner : {"joints", "designed"}, optional
        The inner loops (default ``scene.cell.control.inner_loop``).
    engine : {"auto", "compiled", "numpy"}
        :func:`servocell.sim.simulate`'s engine.
    pose_solver : {"linearized", "kabsch"}
    camera : (10,) ndarray, optional
        The true camera (:func:`servocell.pipeline.scene.true_camera`); default the
        calibrated lens.

    Returns
    -------
    Stage3Result
    """
    d, scales, seed = stage_draws(
        scene, rng, scene.cell.disturbances.tool_joint_rad, disturbance, "disturbance"
    )
    return run_stage3_batch(
        scene,
        np.asarray(T_world_camera_model, float)[None],
        np.asarray(T_world_camera_true, float)[None],
        [M],
        [sigma_grey],
        d[None],
        [seed],
        scales=scales[None],
        noise=noise,
        start_offset=start_offset,
        settle_s=settle_s,
        dt=dt,
        output_dt=output_dt,
        tail_s=tail_s,
        inner=inner,
        pose_solver=pose_solver,
        engine=engine,
        camera=None if camera is None else np.asarray(camera, float)[None],
    )[0]
