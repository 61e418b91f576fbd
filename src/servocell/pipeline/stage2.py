"""Stage 2, camera movement adjustment (paper Section 4.3, Figure 7), 6 DOF.

Moving to the stage-1 pose ``q_v`` leaves an error: the camera robot's true joints
are its model joints plus a seeded joint-compliance error ``delta`` (uniform in
+-0.1 deg per joint), and the true hand-eye mounting differs from the calibrated
one. The four reference points have known world positions, so the models predict
their image coordinates at ``q_v``: ``p_R`` (the target generator of Figure 9). The
camera measures them (M-frame averaging) and a cascaded loop drives the measured
coordinates to ``p_R``:

- inner loops: the camera robot's real joint loops (Figure 10: the true robot,
  its link masses and inertias off the model's by up to ``link_mass_error``, under
  the interface built on the estimated model), or with ``inner="designed"`` their
  design ``T_in``;
- outer loop: image-Jacobian decoupling. ``J = dp/dq`` at ``q_v`` (central finite
  differences of the kinematic and camera models), ``e_q = J^+ (p_R - p_hat)``, a
  fixed pseudo-inverse; per joint the model-linearization Youla controller with
  ``C1 = 1`` (:mod:`servocell.pipeline.cascade`). Near ``q_v``, ``p_hat ~ p_R +
  J (q - q_v + delta_eq)`` so ``e_q ~ -(q - q_v + delta_eq)``: six identical SISO
  loops on ``T_in``, each the paper's Section 6.3 design with the linearization
  gain absorbed by ``J^+``.

The loop is a diagram (:func:`stage2_diagram`, built with
:func:`servocell.loops.cascade`) whose measurement is the discrete block
:class:`~servocell.pipeline.measurement.ReferenceImageError`; it compiles, and
:func:`run_stage2_batch` runs many cells in one simulation.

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
frames, ``latency_frames`` of processing latency (:mod:`servocell.pipeline.measurement`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from servocell import sim
from servocell import transforms as tr
from servocell.errors import InputError
from servocell.pipeline import symbolic_geometry as sg
from servocell.pipeline.cascade import (
    cell_cascade,
    cell_key,
    reused,
    robot_key,
    simulate_batch,
)
from servocell.pipeline.measurement import ReferenceImageError
from servocell.pipeline.scene import CellScene, camera_vector
from servocell.pipeline.sensing import LEFT, centroid_sigma, features, marker_radius_px

__all__ = [
    "Stage2Result",
    "image_jacobian",
    "run_stage2",
    "run_stage2_batch",
    "stage2_diagram",
    "stage_draws",
    "twist_jacobian",
]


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
    centroid_noise_px : (4,) ndarray
        Per-frame centroid std of each reference marker, px.
    features_used : int
    duration_s : float
    inner_loop : str
        ``"joints"`` (the real joint loops on the robot plant) or ``"designed"`` (T_in).
    engine : str
        The simulator's engine (``"c"``, ``"interpreter"``, ``"c+numpy"`` or ``"numpy"``).
    q_true : (K, 6) ndarray
        The camera robot's true joints at each sample (the model's plus the
        compliance), rad.
    camera_poses : (K, 4, 4) ndarray
        True camera pose at each sample, world, m.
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
    centroid_noise_px: np.ndarray
    features_used: int
    duration_s: float
    inner_loop: str = "joints"
    engine: str = "numpy"
    q_true: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    camera_poses: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 4)))


def _seen(scene: CellScene, camera: np.ndarray | None, T_world_camera: np.ndarray) -> np.ndarray:
    """Noise-free reference features (n, 16) as the estimator sees them from true poses.

    ``T_world_camera`` (n, 4, 4): through the true camera (10,) and undistorted with
    the calibration; ``camera`` None and no lens distortion: the pinhole features of
    :func:`features`. All poses' points go through the lens in one call: the same
    element-wise arithmetic as pose by pose, so the same bits.
    """
    n, refs = len(T_world_camera), scene.reference_points
    if camera is None and not any(scene.cell.camera.distortion):
        return np.array([features(scene, T, refs) for T in T_world_camera]).reshape(n, -1)
    cam = camera_vector(scene.lens.camera) if camera is None else camera
    pc = np.concatenate([tr.apply(tr.invert(T), refs) for T in T_world_camera])
    f = sg.lens_features(cam, scene.stereo.baseline, pc.T, symbolic=False)
    if any(scene.cell.camera.distortion):
        f = sg.undistort_features(camera_vector(scene.lens.camera), f)
    return f.reshape(n, -1)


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


def _rows(use_both_images: bool) -> np.ndarray:
    return np.arange(16) if use_both_images else LEFT(4)


def stage2_diagram(
    scene: CellScene, frames_max: int, *, use_both_images: bool = True, inner: str | None = None
) -> sim.Diagram:
    """The stage 2 loop: the camera robot's cascade closed through :class:`ReferenceImageError`.

    Blocks ``ff`` (the constant ``q_v``, parameter ``ff.value``), ``inner`` (joint
    loops or ``T_in``), ``outer`` and ``camera`` (the measurement, its parameters
    ``camera.*``). ``inner`` defaults to ``scene.cell.control.inner_loop``.
    """
    inner = scene.cell.control.inner_loop if inner is None else inner
    rows = _rows(use_both_images)
    key = (
        "stage2",
        robot_key(scene.camera_robot),
        repr(scene.stereo),
        len(scene.reference_points),
        rows.tobytes(),
        int(frames_max),
        *cell_key(scene.cell, inner),
        scene.cell.camera_robot.model,
        scene.cell.camera_robot.payload_kg,
    )

    def build() -> sim.Diagram:
        period = 1.0 / scene.cell.camera.frame_rate_hz
        meas = ReferenceImageError(
            scene.camera_robot,
            scene.stereo,
            len(scene.reference_points),
            rows,
            frames_max,
            period,
            lens=scene.cell.camera.distortion,
            latency_frames=scene.cell.camera.latency_frames,
            name="camera",
        )
        dyn = scene.camera_dynamics
        return cell_cascade(
            meas,
            sim.Constant(np.zeros(6), name="ff"),
            scene.cell,
            inner=inner,
            dynamics=dyn,
            name="stage2",
        )

    return reused(key, build)


def link_scales(scene: CellScene, rng: np.random.Generator | None, n: int = 6) -> np.ndarray:
    """The true robot's link mass and inertia factors (2, n): uniform in ``1 +- link_mass_error``.

    ``rng`` None: the model is exact (factors 1). The draws are taken whatever the
    error's size, so the draws after them (the noise seed) do not depend on it.
    """
    err = scene.cell.disturbances.link_mass_error
    if not (isinstance(err, int | float) and 0.0 <= err < 1.0):
        raise InputError("link_mass_error", "a fraction in [0, 1)", err)
    if rng is None:
        return np.ones((2, n))
    return 1.0 + err * rng.uniform(-1.0, 1.0, (2, n))


def stage_draws(
    scene: CellScene,
    rng: np.random.Generator | None,
    joint_error_rad: float,
    given: np.ndarray | None = None,
    given_name: str = "compliance",
) -> tuple[np.ndarray, np.ndarray, int]:
    """A 6-DOF stage's draws from its own stream, in the order stages 2 and 3 take them.

    The joint error (6,) rad, uniform in ``+-joint_error_rad`` per joint (unless
    ``given``), the true link factors (2, 6) (:func:`link_scales`), the noise seed.
    Every caller that must reproduce a stage's run (:func:`run_stage2`,
    :func:`~servocell.pipeline.stage3.run_stage3`, the batched cells of
    :mod:`servocell.pipeline.run` and :mod:`servocell.iso9283.monte_carlo`) draws here.

    Parameters
    ----------
    scene : CellScene
    rng : numpy.random.Generator or None
        None: the model is exact (factors 1) and the seed 0; ``given`` is then required.
    joint_error_rad : float
        Half-width of the joint error, rad.
    given : (6,) ndarray, optional
        The joint error, rad (nothing drawn for it).
    given_name : str
        The caller's name for ``given``, for the error when neither it nor ``rng`` is given.

    Returns
    -------
    joint_error : (6,) ndarray, rad
    scales : (2, 6) ndarray
    seed : int
    """
    if given is None:
        if rng is None:
            raise InputError("rng", f"a numpy Generator when no {given_name} is given", None)
        error = rng.uniform(-1.0, 1.0, 6) * joint_error_rad
    else:
        error = np.asarray(given, float)
    scales = link_scales(scene, rng)
    seed = 0 if rng is None else int(rng.integers(2**63 - 1))
    return error, scales, seed


def run_stage2_batch(
    scene: CellScene,
    q_v: np.ndarray,
    M: np.ndarray,
    sigma_grey: np.ndarray,
    T_flange_camera_true: np.ndarray,
    compliance: np.ndarray,
    seeds: np.ndarray,
    *,
    scales: np.ndarray | None = None,
    noise: bool = True,
    use_both_images: bool = True,
    horizon_s: float = 2.0,
    dt: float = 1e-3,
    output_dt: float = 0.01,
    inner: str | None = None,
    engine: str = "auto",
    threads: int = 1,
    camera: np.ndarray | None = None,
) -> list[Stage2Result]:
    """Stage 2 for ``B`` cells at once (one simulation of the batch).

    Parameters
    ----------
    scene : CellScene
    q_v : (B, 6) ndarray
        Each cell's stage-1 camera joints, rad.
    M : (B,) ints
        Frames averaged (sliding window).
    sigma_grey : (B,) ndarray
        True pixel noise at each camera pose, grey levels.
    T_flange_camera_true : (B, 4, 4) ndarray
        True hand-eye mountings.
    compliance : (B, 6) ndarray
        Joint errors, rad.
    seeds : (B,) ints
        The runs' noise seeds.
    scales : (B, 2, 6) ndarray, optional
        True link mass and inertia factors (default 1: the model is exact).
    noise, use_both_images, horizon_s, dt, output_dt, inner :
        As :func:`run_stage2`.
    threads : int
        Threads the compiled batch runs on (:func:`servocell.sim.simulate`; the same
        results for any number).
    camera : (B, 10) or (10,) ndarray, optional
        Each cell's true camera (:func:`servocell.pipeline.scene.true_camera`); default
        the calibrated lens (:attr:`CellScene.lens`).
    """
    robot, X_model = scene.camera_robot, scene.T_flange_camera
    q_v = np.atleast_2d(np.asarray(q_v, float))
    B = q_v.shape[0]
    sigma_grey = np.broadcast_to(np.asarray(sigma_grey, float), (B,))
    X_true = np.broadcast_to(np.asarray(T_flange_camera_true, float), (B, 4, 4))
    delta = np.broadcast_to(np.asarray(compliance, float), (B, 6))
    inner = scene.cell.control.inner_loop if inner is None else inner
    refs = scene.reference_points
    rows = _rows(use_both_images)
    T_model = np.array([robot.fkine(q) @ X_model for q in q_v])
    p_R = np.array([features(scene, T, refs) for T in T_model])
    J16 = np.array([image_jacobian(scene, q) for q in q_v])
    J_pinv = np.array([np.linalg.pinv(J[rows]) for J in J16])
    sig_px = np.array(
        [
            centroid_sigma(
                scene, s, marker_radius_px(scene, T, refs, scene.cell.reference.radius_m)
            )
            for s, T in zip(sigma_grey, T_model, strict=True)
        ]
    )
    params = {
        "ff.value": q_v,
        "camera.delta": delta,
        "camera.mounting": X_true,
        "camera.points": refs,
        "camera.p_ref": p_R[:, rows],
        "camera.J_pinv": J_pinv,
    }
    traj, q_all = simulate_batch(
        scene.cell,
        lambda frames: stage2_diagram(scene, frames, use_both_images=use_both_images, inner=inner),
        frames=M,
        centroid_noise_px=sig_px,
        rows=rows,
        noise=noise,
        inner=inner,
        q0=q_v,
        params=params,
        scales=scales,
        camera=camera,
        horizon_s=horizon_s,
        dt=dt,
        output_dt=output_dt,
        seeds=seeds,
        engine=engine,
        threads=threads,
    )
    cam = [None] * B if camera is None else np.broadcast_to(np.asarray(camera, float), (B, 10))
    results = []
    for b in range(B):
        T_ref = T_model[b]

        def true_pose(q, b=b):
            return robot.fkine(q + delta[b]) @ X_true[b]

        T_all = true_pose(q_all[b])
        pos = np.linalg.norm(T_all[:, :3, 3] - T_ref[:3, 3], axis=1) * 1e3
        ang = np.degrees([tr.rotation_angle(T[:3, :3], T_ref[:3, :3]) for T in T_all])
        img = np.sqrt(np.mean((_seen(scene, cam[b], T_all)[:, rows] - p_R[b, rows]) ** 2, axis=1))
        Jt = twist_jacobian(scene, T_ref)
        results.append(
            Stage2Result(
                t=traj.t,
                position_error_mm=pos,
                orientation_error_deg=ang,
                reference_error_px=img,
                final_position_error_mm=float(pos[-1]),
                final_orientation_error_deg=float(ang[-1]),
                final_reference_error_px=float(img[-1]),
                initial_position_error_mm=float(pos[0]),
                initial_orientation_error_deg=float(ang[0]),
                q_camera=traj.outputs["q_R"][b, -1],
                T_camera_true=T_all[-1],
                T_camera_model=T_ref,
                compliance_deg=np.degrees(delta[b]),
                cond_16=float(np.linalg.cond(J16[b])),
                cond_8=float(np.linalg.cond(J16[b][LEFT(4)])),
                cond_twist_16=float(np.linalg.cond(Jt)),
                cond_twist_8=float(np.linalg.cond(Jt[LEFT(4)])),
                centroid_noise_px=sig_px[b],
                features_used=len(rows),
                duration_s=float(traj.t[-1]),
                inner_loop=inner,
                engine=traj.engine,
                q_true=q_all[b] + delta[b],
                camera_poses=T_all,
            )
        )
    return results


def run_stage2(
    scene: CellScene,
    q_v: np.ndarray,
    M: int,
    sigma_grey: float,
    T_flange_camera_true: np.ndarray,
    rng: np.random.Generator | None,
    *,
    noise: bool = True,
    use_both_images: bool = True,
    horizon_s: float = 2.0,
    dt: float = 1e-3,
    output_dt: float = 0.01,
    compliance: np.ndarray | None = None,
    inner: str | None = None,
    engine: str = "auto",
    camera: np.ndarray | None = None,
) -> Stage2Result:
    """Remove the camera pose error left by stage 1 (one cell; :func:`run_stage2_batch`).

    Parameters
    ----------
    scene : CellScene
    q_v : (6,) ndarray
        Stage 1's camera joints, rad.
    M : int
        Frames averaged (sliding window).
    sigma_grey : float
        True pixel noise at the camera pose, grey levels.
    T_flange_camera_true : (4, 4) ndarray
        The true hand-eye mounting (:func:`servocell.pipeline.scene.true_mounting`).
    rng : numpy.random.Generator or None
        Draws, in this order, the compliance error (unless given), the true link
        mass and inertia factors (:func:`link_scales`) and the noise seed. None:
        the model is exact and the seed 0 (give ``compliance``).
    noise : bool
        False: noise-free features.
    use_both_images : bool
        16 coordinates (default) or the left image's 8.
    horizon_s, dt, output_dt : float
        Simulation horizon, step and output spacing, s.
    compliance : (6,) ndarray, optional
        Joint error, rad; default uniform in +-``compliance_deg``.
    inner : {"joints", "designed"}, optional
        The inner loops (default ``scene.cell.control.inner_loop``).
    engine : {"auto", "compiled", "numpy"}
        :func:`servocell.sim.simulate`'s engine.
    camera : (10,) ndarray, optional
        The true camera (:func:`servocell.pipeline.scene.true_camera`); default the
        calibrated lens.
    """
    delta, scales, seed = stage_draws(
        scene, rng, scene.cell.disturbances.camera_joint_rad, compliance, "compliance"
    )
    return run_stage2_batch(
        scene,
        np.asarray(q_v, float)[None],
        [M],
        [sigma_grey],
        np.asarray(T_flange_camera_true, float)[None],
        delta[None],
        [seed],
        scales=scales[None],
        noise=noise,
        use_both_images=use_both_images,
        horizon_s=horizon_s,
        dt=dt,
        output_dt=output_dt,
        inner=inner,
        engine=engine,
        camera=None if camera is None else np.asarray(camera, float)[None],
    )[0]
