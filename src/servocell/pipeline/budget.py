"""Precision budget: what the camera allows, term by term, against the goal.

Terms (1-sigma; image coordinates in px, lengths in m unless the key says mm):

1. centroid std of one frame ``sigma_f`` (:func:`servocell.imaging.centroid_std` at
   the true pixel noise) and after averaging ``M`` frames, ``sigma_f / sqrt(M)``;
2. stereo at the working distance ``Z`` (the target's depth in the camera):
   depth ``sigma_Z = Z^2 sigma_d / (b fu)`` with the disparity std
   ``sigma_d = sqrt(2) sigma`` (two independent ``u``), lateral ``Z sigma / fu``
   for one image, ``Z sigma / (sqrt(2) fu)`` for the stereo pair (it averages both);
3. the tool pose measured from the three markers (triangulation + Kabsch),
   linearized: covariance ``A diag(sigma^2) A^T`` with ``A`` the finite-difference
   Jacobian of the pose estimate in the 12 image coordinates;
4. the loop's own filtering: the outer loop ``T_out`` (bandwidth ``wn``) low-passes
   the measurement (:func:`loop_noise_factor`). A sliding ``M``-frame mean at ``f``
   frames/s has the low-frequency noise density of the single frames,
   ``sigma_f^2 / f``, and ``integral |T_out(j 2 pi nu)|^2 d nu = wn / (4 zeta)``, so
   for small ``M`` a settled output has about ``wn / (4 zeta f)`` of one frame's
   variance whatever ``M``: the loop itself averages about ``4 zeta f / wn`` frames
   (20 with the defaults), and only a longer window averages more;
5. the stage-2 residual: the camera pose error left by stage 2 (its 16-feature
   estimate, filtered as in 4), frozen for stage 3, seen at the target;
6. the hand-eye calibration error: listed, with its size at the target. Stage 2
   removes it (the reference points are world-fixed, so the loop drives the *true*
   camera pose to the model's), so it does not enter the total.

The predicted tool error combines 3-4 (tool measurement, filtered) and 5 (camera
residual) in quadrature. The goal is allowed when twice the predicted RMS (about a
95 % bound) is within it.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from servocell import transforms as tr
from servocell.cell.scene import in_file_unit
from servocell.pipeline.scene import MARKER_BACKGROUND_GREY, MARKER_FOREGROUND_GREY, CellScene
from servocell.pipeline.sensing import centroid_sigma, features, marker_radius_px
from servocell.pipeline.stage2 import image_jacobian
from servocell.pipeline.stage3 import pose_jacobian_rank, tool_poses_from_features
from servocell.robots.ikine import pose_error

__all__ = [
    "budget_vs_distance",
    "depth_std",
    "lateral_std",
    "loop_noise_factor",
    "precision_budget",
    "tool_pose_covariance",
    "two_marker_case",
]


def depth_std(Z: float, sigma_px: float, baseline: float, fu_px: float) -> float:
    """Stereo depth std, m: ``Z^2 sqrt(2) sigma / (b fu)`` for centroid std ``sigma`` px."""
    return Z**2 * math.sqrt(2.0) * sigma_px / (baseline * fu_px)


def lateral_std(Z: float, sigma_px: float, fu_px: float, images: int = 2) -> float:
    """Lateral std, m, of a point at depth ``Z``: ``Z sigma / (fu sqrt(images))``.

    The stereo triangulation averages the two images' ``u`` (and ``v``), so with
    ``images = 2`` the lateral noise is that of one image over ``sqrt(2)``.
    """
    return Z * sigma_px / (fu_px * math.sqrt(images))


def loop_noise_factor(wn: float, zeta: float, frame_rate_hz: float, M: int = 1) -> float:
    """Variance ratio of the settled loop output to one frame's noise.

    The frames (independent, one per ``1 / f``) pass through the sliding ``M``-frame
    mean, are held over each frame, and the loop ``T_out`` filters them; the ratio is
    ``sum_n h[n]^2`` with ``h`` the sampled pulse response of that chain (the
    frame-pulse response of ``T_out``, ``s(n/f) - s((n-1)/f)`` with ``s`` its step
    response, convolved with the mean's ``1/M`` kernel). For ``M = 1`` and a loop much
    slower than the frames it tends to ``wn / (4 zeta f)``; for ``M`` far beyond the
    loop's ``4 zeta f / wn`` frames, to ``1 / M``.
    """
    return _loop_noise_factor(float(wn), float(zeta), float(frame_rate_hz), int(M))


# a pure function of four numbers that a budget asks for again at each radius and in
# every run of a Monte Carlo (a python-control step response each time: ~15 ms)
@functools.lru_cache(maxsize=256)
def _loop_noise_factor(wn: float, zeta: float, frame_rate_hz: float, M: int) -> float:
    import control as ct

    from servocell.control import youla

    dt = 1.0 / frame_rate_hz
    t_end = 20.0 / (min(zeta, 1.0) * wn) + (M + 2) * dt
    t = np.arange(0.0, t_end, dt)
    _, step = ct.step_response(youla.t_second_order(wn, zeta), t)
    g = np.diff(np.concatenate([[0.0], np.asarray(step).ravel()]))
    h = np.convolve(g, np.full(int(M), 1.0 / int(M)))
    return float(np.sum(h**2))


def tool_pose_covariance(
    scene: CellScene, T_world_camera: np.ndarray, T_tool: np.ndarray, sigma_px: np.ndarray
) -> np.ndarray:
    """Covariance (6, 6) of the tool pose estimate (position m, rotation vector rad).

    Linear propagation of independent centroid noise ``sigma_px`` (K,) per marker
    (each of its 4 coordinates) through triangulation and Kabsch.
    """
    pts = tr.apply(T_tool, scene.markers_in_tool)
    f0 = features(scene, T_world_camera, pts)
    h, n = 1e-4, f0.size
    step = h * np.eye(n)  # row i: h on feature i
    T = tool_poses_from_features(scene, T_world_camera, np.concatenate([f0 + step, f0 - step]))
    A = np.empty((6, n))
    for i in range(n):
        A[:, i] = (pose_error(T_tool, T[i]) - pose_error(T_tool, T[n + i])) / (2.0 * h)
    S = np.diag(np.repeat(np.asarray(sigma_px, float) ** 2, 4))
    return A @ S @ A.T


def two_marker_case(scene: CellScene) -> dict[str, Any]:
    """What two markers (the paper's) can and cannot give, against three.

    Returns the rank of the 6-DOF pose Jacobian of the triangulated markers with the
    first two and with all markers, the null direction for two (a rotation about
    their line), and the tool point's distance from that line (the radius of the
    circle on which two markers leave the tool point undetermined).
    """
    m = scene.markers_in_tool
    r2, s2 = pose_jacobian_rank(m[:2])
    r3, s3 = pose_jacobian_rank(m)
    line = m[1] - m[0]
    line /= np.linalg.norm(line)
    off = -m[0] - ((-m[0]) @ line) * line  # tool point (origin) minus its foot on the line
    return {
        "rank_two_markers": r2,
        "rank_three_markers": r3,
        "singular_values_two": [float(x) for x in s2],
        "singular_values_three": [float(x) for x in s3],
        "unobservable_two": "rotation about the line through the two markers",
        "tool_point_distance_from_line_m": float(np.linalg.norm(off)),
        "two_markers_can": (
            "position and direction of the marker line (5 DOF): the tool point only "
            "if it lies on that line, the tool axis only if it is that line"
        ),
        "two_markers_cannot": (
            "the roll about the marker line, hence the tool point off the line (it "
            "is anywhere on a circle of the distance above) and the full orientation"
        ),
    }


def precision_budget(
    scene: CellScene,
    M: int,
    sigma_grey: float,
    T_world_camera: np.ndarray,
    q_v: np.ndarray,
    *,
    final_position_error_m: float | None = None,
    final_orientation_error_deg: float | None = None,
) -> dict[str, Any]:
    """The budget at the chosen camera pose (keys carry their units).

    Parameters
    ----------
    scene : CellScene
    M : int
        Frames averaged.
    sigma_grey : float
        True pixel noise at the camera pose, grey levels.
    T_world_camera : (4, 4) ndarray
        Camera pose (model).
    q_v : (6,) ndarray
        Camera robot joints, rad.
    final_position_error_m, final_orientation_error_deg : float, optional
        The simulated result, compared with the goal when given.
    """
    fu, b = scene.fu_px, scene.stereo.baseline
    target = scene.tool_target
    p_c = tr.apply(tr.invert(T_world_camera), target[:3, 3])
    Z = float(p_c[2])
    # 1. centroids
    pts_tool = tr.apply(target, scene.markers_in_tool)
    r_tool = marker_radius_px(
        scene, T_world_camera, pts_tool, scene.cell.tool_robot.marker_radius_m
    )
    r_ref = marker_radius_px(
        scene, T_world_camera, scene.reference_points, scene.cell.reference.radius_m
    )
    sf_tool = centroid_sigma(scene, sigma_grey, r_tool)
    sf_ref = centroid_sigma(scene, sigma_grey, r_ref)
    sa_tool = sf_tool / math.sqrt(M)
    sa = float(np.mean(sa_tool))
    # 2. stereo
    sZ, sX = depth_std(Z, sa, b, fu), lateral_std(Z, sa, fu)
    # 3. tool pose per (averaged) measurement
    C_meas = tool_pose_covariance(scene, T_world_camera, target, sa_tool)
    pos_meas = math.sqrt(np.trace(C_meas[:3, :3]))
    ang_meas = math.sqrt(np.trace(C_meas[3:, 3:]))
    # 4. loop filtering, in units of one frame's variance (= M times the averaged one)
    k = loop_noise_factor(
        scene.cell.control.wn_rad_s, scene.cell.control.zeta, scene.cell.camera.frame_rate_hz, M
    )
    pos_tool = pos_meas * math.sqrt(k * M)
    ang_tool = ang_meas * math.sqrt(k * M)
    # 5. stage-2 residual: camera pose from the 16 features, filtered, seen at the target
    J = image_jacobian(scene, q_v)
    Jp = np.linalg.pinv(J)
    C_q = Jp @ np.diag(np.repeat(sf_ref**2, 4)) @ Jp.T * k
    robot, X = scene.camera_robot, scene.T_flange_camera
    G = np.empty((3, 6))
    h = 1e-6
    for j in range(6):
        dq = np.zeros(6)
        dq[j] = h
        G[:, j] = (
            tr.apply(robot.fkine(q_v + dq) @ X, p_c) - tr.apply(robot.fkine(q_v - dq) @ X, p_c)
        ) / (2 * h)
    Jw = robot.jacobian(q_v)[3:]
    pos_cam = math.sqrt(np.trace(G @ C_q @ G.T))
    ang_cam = math.sqrt(np.trace(Jw @ C_q @ Jw.T))
    cam_pos_at_camera = math.sqrt(
        np.trace(robot.jacobian(q_v)[:3] @ C_q @ robot.jacobian(q_v)[:3].T)
    )
    # 6. hand-eye
    he_at_target = scene.cell.hand_eye.error_m + scene.cell.hand_eye.error_rad * Z
    pos_total = math.hypot(pos_tool, pos_cam)
    ang_total = math.hypot(ang_tool, ang_cam)
    goal_p, goal_a = (
        scene.cell.goals.position_m,
        in_file_unit(scene.cell.goals.orientation_rad, "deg"),
    )
    allows_p = 2.0 * pos_total <= goal_p
    allows_a = 2.0 * math.degrees(ang_total) <= goal_a
    out: dict[str, Any] = {
        "pixel_noise_grey": float(sigma_grey),
        "frames_averaged": int(M),
        "working_distance_m": Z,
        "fu_px": fu,
        "baseline_m": b,
        "tool_marker_radius_px": float(np.mean(r_tool)),
        "centroid_std_frame_px": float(np.mean(sf_tool)),
        "centroid_std_averaged_px": sa,
        "reference_centroid_std_averaged_px": float(np.mean(sf_ref) / math.sqrt(M)),
        "disparity_std_px": math.sqrt(2.0) * sa,
        "stereo_depth_std_mm": sZ * 1e3,
        "stereo_lateral_std_mm": sX * 1e3,
        "tool_measurement_position_std_mm": pos_meas * 1e3,
        "tool_measurement_orientation_std_deg": math.degrees(ang_meas),
        "loop_variance_factor": k,
        "loop_frames_averaged": 1.0 / k,
        "tool_filtered_position_std_mm": pos_tool * 1e3,
        "tool_filtered_orientation_std_deg": math.degrees(ang_tool),
        "stage2_residual_camera_position_std_mm": cam_pos_at_camera * 1e3,
        "stage2_residual_at_target_position_std_mm": pos_cam * 1e3,
        "stage2_residual_orientation_std_deg": math.degrees(ang_cam),
        "hand_eye_error_mm": in_file_unit(scene.cell.hand_eye.error_m, "mm"),
        "hand_eye_error_deg": in_file_unit(scene.cell.hand_eye.error_rad, "deg"),
        "hand_eye_error_at_target_mm": he_at_target * 1e3,
        "hand_eye_removed_by_stage2": True,
        "predicted_tool_position_std_mm": pos_total * 1e3,
        "predicted_tool_orientation_std_deg": math.degrees(ang_total),
        "goal_position_mm": in_file_unit(scene.cell.goals.position_m, "mm"),
        "goal_orientation_deg": goal_a,
        "budget_allows_goal": bool(allows_p and allows_a),
        "budget_allows_position": bool(allows_p),
        "budget_allows_orientation": bool(allows_a),
    }
    if final_position_error_m is not None and final_orientation_error_deg is not None:
        out["final_position_error_mm"] = final_position_error_m * 1e3
        out["final_orientation_error_deg"] = final_orientation_error_deg
        out["goal_met"] = bool(
            final_position_error_m <= goal_p and final_orientation_error_deg <= goal_a
        )
    return out


def budget_vs_distance(
    scene: CellScene,
    az_deg: float,
    el_deg: float,
    radii_m=(0.35, 0.5, 0.75, 1.0, 1.25, 1.5),
) -> list[dict[str, Any]]:
    """The predicted tool error if the camera looked from farther along the same direction.

    At each radius: the noise field's sigma there, ``M`` for the feature threshold
    (smallest reference-marker image), and the budget's predicted tool position and
    orientation std. Radii the camera robot cannot reach are left out. This is how
    the budget shows where the default camera (fu = 369.5 px, b = 0.12 m) stops
    allowing the goal.
    """
    from servocell.errors import UnreachablePoseError
    from servocell.imaging import images_required_for_centroid
    from servocell.pipeline.scene import viewpoint_pose

    rows = []
    for R in radii_m:
        T = viewpoint_pose(scene.square_centre, R, math.radians(az_deg), math.radians(el_deg))
        try:
            sols = scene.camera_robot.ikine(
                T @ tr.invert(scene.T_flange_camera), q_ref=scene.camera_home
            )
        except UnreachablePoseError:
            continue
        if len(sols) == 0:
            continue
        sigma = scene.pixel_noise(T)
        r_min = float(
            np.min(
                marker_radius_px(scene, T, scene.reference_points, scene.cell.reference.radius_m)
            )
        )
        M = images_required_for_centroid(
            sigma,
            scene.cell.goals.feature_threshold_px,
            MARKER_FOREGROUND_GREY - MARKER_BACKGROUND_GREY,
            r_min,
            background=MARKER_BACKGROUND_GREY,
        )
        b = precision_budget(scene, M, sigma, T, sols[0])
        rows.append(
            {
                "radius_m": R,
                "working_distance_m": b["working_distance_m"],
                "pixel_noise_grey": sigma,
                "frames_averaged": M,
                "stereo_depth_std_mm": b["stereo_depth_std_mm"],
                "predicted_tool_position_std_mm": b["predicted_tool_position_std_mm"],
                "predicted_tool_orientation_std_deg": b["predicted_tool_orientation_std_deg"],
                "budget_allows_goal": b["budget_allows_goal"],
            }
        )
    return rows
