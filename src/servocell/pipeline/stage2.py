"""Stage 2, camera movement adjustment (paper Section 4.3, Figure 7), 6 DOF.

Moving to the stage-1 pose ``q_v`` leaves an error: the camera robot's true joints
are its model joints plus a seeded joint-compliance error ``delta`` (uniform in
+-0.1 deg per joint), and the true hand-eye mounting differs from the calibrated
one. The four reference points have known world positions, so the models predict
their image coordinates at ``q_v``: ``p_R`` (the target generator of Figure 9). The
camera measures them (M-frame averaging) and a cascaded loop drives the measured
coordinates to ``p_R``:

- inner loops: the joint loops as their designed closed loops ``T_in``;
- outer loop: image-Jacobian decoupling. ``J = dp/dq`` at ``q_v`` (central finite
  differences of the kinematic and camera models), ``e_q = J^+ (p_R - p_hat)``;
  per joint the model-linearization Youla controller with ``C1 = 1``
  (:mod:`servocell.pipeline.cascade`). Near ``q_v``, ``p_hat ~ p_R + J (q - q_v +
  delta_eq)`` so ``e_q ~ -(q - q_v + delta_eq)``: six identical SISO loops on
  ``T_in``, each the paper's Section 6.3 design with the linearization gain
  absorbed by ``J^+``.

Features: both images' 16 coordinates (4 points x (u_l, v_l, u_r, v_r)) rather
than the left image's 8. One image sees the square's depth and the camera's tilt
only through the perspective of a 0.1 m square at 0.35 m; the second image adds the
disparity, which measures depth directly, and doubles the measurements. Measured
at the default stage-1 pose (``run_pipeline`` metrics): condition number 115 for
the 16 x 6 joint Jacobian against 136 for the 8 x 6 one (52 against 60 in the
camera's twist), and a smallest singular value 1.65 times larger, so the noise of
the worst-observed direction is 1.65 times smaller. The gain is mostly the larger
singular values, less the conditioning. :func:`image_jacobian` gives both and
``Stage2Result`` reports both condition numbers.

Because the references are world-fixed, the loop
also removes the hand-eye calibration error: it drives the *true* camera pose to
the model's ``FK(q_v) X_model``, whatever the joint or mounting error.

Sensor timing as in stage 3: one frame per period, sliding mean of the last ``M``
frames, one frame of processing latency.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from servocell import transforms as tr
from servocell.pipeline.cascade import Cascade, time_grid
from servocell.pipeline.scene import CellScene
from servocell.pipeline.sensing import LEFT, centroid_sigma, features, marker_radius_px
from servocell.sim.integrate import simulate

__all__ = ["Stage2Result", "image_jacobian", "run_stage2", "twist_jacobian"]

_DEG = np.pi / 180.0


@dataclass
class Stage2Result:
    """Stage 2 outcome.

    Attributes
    ----------
    t : (K,) ndarray, s
    position_error_mm, orientation_error_deg : (K,) ndarray
        True camera pose against the model's ``FK(q_v) X_model``.
    reference_error_px : (K,) ndarray
        RMS over the used coordinates of the noise-free true image of the reference
        points minus ``p_R``, px.
    final_position_error_mm, final_orientation_error_deg, final_reference_error_px : float
    initial_position_error_mm, initial_orientation_error_deg : float
    q_camera : (6,) ndarray
        Camera robot's model joints at the end (held in stage 3), rad.
    T_camera_true, T_camera_model : (4, 4) ndarray
        True camera pose at the end; the model's pose (stage 3 uses it).
    compliance_deg : (6,) ndarray
    cond_16, cond_8 : float
        Condition numbers of the 16 x 6 and 8 x 6 image Jacobians in the joints.
    cond_twist_16, cond_twist_8 : float
        The same in the camera's twist (metres and radians; no robot in between).
    frame_sigma_px : (4,) ndarray
        Per-frame centroid std of each reference marker, px.
    features_used : int
    duration_s : float
    """

    t: np.ndarray
    position_error_mm: np.ndarray
    orientation_error_deg: np.ndarray
    reference_error_px: np.ndarray
    final_position_error_mm: float
    final_orientation_error_deg: float
    final_reference_error_px: float
    initial_position_error_mm: float
    initial_orientation_error_deg: float
    q_camera: np.ndarray
    T_camera_true: np.ndarray
    T_camera_model: np.ndarray
    compliance_deg: np.ndarray
    cond_16: float
    cond_8: float
    cond_twist_16: float
    cond_twist_8: float
    frame_sigma_px: np.ndarray
    features_used: int
    duration_s: float


def image_jacobian(scene: CellScene, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """``dp/dq`` (16, 6), px/rad, of the reference points' stereo features at ``q``.

    Central differences of the model (nominal kinematics, calibrated mounting).
    Rows in the order of :func:`servocell.pipeline.sensing.features`.
    """
    robot, X = scene.camera_robot, scene.T_flange_camera
    J = np.empty((4 * len(scene.reference_points), 6))
    for j in range(6):
        dq = np.zeros(6)
        dq[j] = h
        fp = features(scene, robot.fkine(q + dq) @ X, scene.reference_points)
        fm = features(scene, robot.fkine(q - dq) @ X, scene.reference_points)
        J[:, j] = (fp - fm) / (2.0 * h)
    return J


def twist_jacobian(scene: CellScene, T_world_camera: np.ndarray, h: float = 1e-7) -> np.ndarray:
    """``dp/d(twist)`` (16, 6) of the reference features in the camera's own twist.

    Columns: translation (px/m) then rotation (px/rad) of the camera, in its frame;
    the joint-free conditioning of the 16 (or, rows ``LEFT(4)``, 8) features.
    """
    from scipy.spatial.transform import Rotation

    J = np.empty((16, 6))
    for j in range(6):
        cols = []
        for sign in (1.0, -1.0):
            xi = np.zeros(6)
            xi[j] = sign * h
            dT = tr.homogeneous(Rotation.from_rotvec(xi[3:]).as_matrix(), xi[:3])
            cols.append(features(scene, T_world_camera @ dT, scene.reference_points))
        J[:, j] = (cols[0] - cols[1]) / (2.0 * h)
    return J


def run_stage2(
    scene: CellScene,
    q_v: np.ndarray,
    M: int,
    sigma_grey: float,
    T_flange_camera_true: np.ndarray,
    rng: np.random.Generator,
    *,
    noise: bool = True,
    use_both_images: bool = True,
    horizon_s: float = 2.0,
    dt: float = 1e-3,
    output_dt: float = 0.01,
    compliance: np.ndarray | None = None,
) -> Stage2Result:
    """Remove the camera pose error left by stage 1.

    Parameters
    ----------
    scene : CellScene
    q_v : (6,) ndarray
        Stage 1's camera joints, rad.
    M : int
        Frames averaged.
    sigma_grey : float
        True pixel noise at the camera pose, grey levels.
    T_flange_camera_true : (4, 4) ndarray
        The true hand-eye mounting (:func:`servocell.pipeline.scene.true_mounting`).
    rng : numpy.random.Generator
        Draws the compliance error (unless given) and the image noise.
    noise : bool
        False: noise-free features.
    use_both_images : bool
        16 coordinates (default) or the left image's 8.
    horizon_s, dt, output_dt : float
        Simulation horizon, step and output spacing, s.
    compliance : (6,) ndarray, optional
        Joint error, rad; default uniform in +-``compliance_deg``.
    """
    robot, X_model = scene.camera_robot, scene.T_flange_camera
    q_v = np.asarray(q_v, float)
    delta = (
        rng.uniform(-1.0, 1.0, 6) * scene.compliance_deg * _DEG
        if compliance is None
        else np.asarray(compliance, float)
    )
    refs = scene.reference_points
    T_model = robot.fkine(q_v) @ X_model
    p_R = features(scene, T_model, refs)
    J16 = image_jacobian(scene, q_v)
    rows = np.arange(16) if use_both_images else LEFT(4)
    J = J16[rows]
    J_pinv = np.linalg.pinv(J)
    Jt = twist_jacobian(scene, T_model)
    r_px = marker_radius_px(scene, T_model, refs, scene.reference_radius)
    sig_px = centroid_sigma(scene, sigma_grey, r_px)
    sig_feat = np.repeat(sig_px, 4)[rows]
    window: deque[np.ndarray] = deque(maxlen=max(1, int(M)))
    pending = {"e": np.zeros(6)}

    def true_pose(q_model: np.ndarray) -> np.ndarray:
        return robot.fkine(q_model + delta) @ T_flange_camera_true

    def measure(t: float, q_model: np.ndarray, _q_R: np.ndarray) -> np.ndarray:
        p = features(scene, true_pose(q_model), refs)[rows]
        if noise:
            p = p + sig_feat * rng.standard_normal(p.shape)
        window.append(p)
        e_q = J_pinv @ (p_R[rows] - np.mean(window, axis=0))
        out, pending["e"] = pending["e"], e_q
        return out

    period = 1.0 / scene.frame_rate_hz
    dt, output_dt, horizon_s = time_grid(period, dt, output_dt, horizon_s)
    loop = Cascade(scene.tau_in, scene.wn, scene.zeta, period, q_v, lambda t: q_v, measure)
    traj = simulate(loop, loop.initial_state(), horizon_s, dt, output_dt=output_dt)
    q = traj.outputs["q"][0]
    pos, ang, img = [], [], []
    for qk in q:
        T = true_pose(qk)
        pos.append(np.linalg.norm(T[:3, 3] - T_model[:3, 3]) * 1e3)
        ang.append(np.degrees(tr.rotation_angle(T[:3, :3], T_model[:3, :3])))
        img.append(np.sqrt(np.mean((features(scene, T, refs)[rows] - p_R[rows]) ** 2)))
    pos, ang, img = np.array(pos), np.array(ang), np.array(img)
    q_end = traj.outputs["q_R"][0][-1]
    return Stage2Result(
        t=traj.t,
        position_error_mm=pos,
        orientation_error_deg=ang,
        reference_error_px=img,
        final_position_error_mm=float(pos[-1]),
        final_orientation_error_deg=float(ang[-1]),
        final_reference_error_px=float(img[-1]),
        initial_position_error_mm=float(pos[0]),
        initial_orientation_error_deg=float(ang[0]),
        q_camera=q_end,
        T_camera_true=true_pose(q[-1]),
        T_camera_model=T_model,
        compliance_deg=np.degrees(delta),
        cond_16=float(np.linalg.cond(J16)),
        cond_8=float(np.linalg.cond(J16[LEFT(4)])),
        cond_twist_16=float(np.linalg.cond(Jt)),
        cond_twist_8=float(np.linalg.cond(Jt[LEFT(4)])),
        frame_sigma_px=sig_px,
        features_used=len(rows),
        duration_s=float(traj.t[-1]),
    )
