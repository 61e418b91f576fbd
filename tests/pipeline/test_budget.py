"""Precision budget formulas against Monte-Carlo triangulation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from servocell import transforms as tr
from servocell.pipeline.budget import (
    depth_std,
    lateral_std,
    loop_noise_factor,
    precision_budget,
    tool_pose_covariance,
)
from servocell.pipeline.scene import default_scene, viewpoint_pose
from servocell.pipeline.sensing import features, triangulate
from servocell.pipeline.stage3 import tool_pose_from_features
from servocell.robots.ikine import pose_error

_DEG = math.pi / 180.0


def test_depth_and_lateral_std_monte_carlo():
    sc = default_scene()
    rng = np.random.default_rng(9)
    Z, sigma = 0.4, 0.05
    T = np.eye(4)
    f0 = features(sc, T, np.array([[0.0, 0.0, Z]]))
    n = 20000
    noisy = f0 + sigma * rng.standard_normal((n, 4))
    pts = np.array([triangulate(sc, T, f)[0] for f in noisy])
    sZ = depth_std(Z, sigma, sc.stereo.baseline, sc.fu_px)
    # lateral: the triangulation averages the two images (x from u_l + u_r, y from v_l, v_r)
    assert np.std(pts[:, 2]) == pytest.approx(sZ, rel=0.05)
    assert np.std(pts[:, 0]) == pytest.approx(lateral_std(Z, sigma, sc.fu_px), rel=0.05)
    assert np.std(pts[:, 1]) == pytest.approx(lateral_std(Z, sigma, sc.fu_px), rel=0.05)


def test_tool_pose_covariance_monte_carlo():
    sc = default_scene()
    T_cam = viewpoint_pose(
        sc.square_centre, sc.cell.pipeline.sphere_radius_m, 180 * _DEG, 45 * _DEG
    )
    T_tool = sc.tool_target
    sig = np.array([0.02, 0.02, 0.02])
    C = tool_pose_covariance(sc, T_cam, T_tool, sig)
    f0 = features(sc, T_cam, tr.apply(T_tool, sc.markers_in_tool))
    rng = np.random.default_rng(10)
    errs = np.array(
        [
            pose_error(
                T_tool, tool_pose_from_features(sc, T_cam, f0 + 0.02 * rng.standard_normal(12))
            )
            for _ in range(4000)
        ]
    )
    assert np.trace(np.cov(errs[:, :3].T)) == pytest.approx(np.trace(C[:3, :3]), rel=0.08)
    assert np.trace(np.cov(errs[:, 3:].T)) == pytest.approx(np.trace(C[3:, 3:]), rel=0.08)


def test_loop_factor_limits():
    # slow loop, single frames: wn / (4 zeta f)
    assert loop_noise_factor(10.0, 1.0, 500.0) == pytest.approx(10.0 / 2000.0, rel=0.02)
    assert loop_noise_factor(10.0, 1.0, 50.0) == pytest.approx(0.05, rel=0.1)
    # a window far longer than the loop's memory: 1 / M
    assert loop_noise_factor(10.0, 1.0, 50.0, 400) == pytest.approx(1.0 / 400, rel=0.1)


def test_loop_factor_against_simulated_stage3_floor():
    # the stage-3 noise floor (RMS of the settled error) is what the budget predicts
    from servocell.pipeline.stage3 import run_stage3

    sc = default_scene()
    T_cam = viewpoint_pose(
        sc.square_centre, sc.cell.pipeline.sphere_radius_m, 180 * _DEG, 45 * _DEG
    )
    q = sc.camera_robot.ikine(T_cam @ tr.invert(sc.T_flange_camera), q_ref=sc.camera_home)[0]
    b = precision_budget(sc, 1, 6.0, T_cam, q)
    rms = []
    # the default horizon (one compiled build with the pipeline's), its last second
    # settled (the feedback starts 0.2 s in, wn = 10 rad/s); 12 cells x 1 s of tail
    for seed in range(12):
        r = run_stage3(sc, T_cam, T_cam, 1, 6.0, np.random.default_rng(seed), tail_s=1.0)
        rms.append(r.rms_position_error_m**2)
    measured = math.sqrt(np.mean(rms)) * 1e3
    assert measured == pytest.approx(b["tool_filtered_position_std_mm"], rel=0.25)


def test_budget_keys_and_goal_logic():
    sc = default_scene()
    T_cam = viewpoint_pose(
        sc.square_centre, sc.cell.pipeline.sphere_radius_m, 180 * _DEG, 45 * _DEG
    )
    q = sc.camera_robot.ikine(T_cam @ tr.invert(sc.T_flange_camera), q_ref=sc.camera_home)[0]
    b = precision_budget(
        sc, 2, 4.0, T_cam, q, final_position_error_m=2e-4, final_orientation_error_deg=0.01
    )
    assert b["goal_met"] is False  # 0.2 mm > 0.1 mm
    assert b["centroid_std_averaged_px"] == pytest.approx(
        b["centroid_std_frame_px"] / math.sqrt(2)
    )
    assert b["stereo_depth_std_mm"] > b["stereo_lateral_std_mm"]
    # a far camera cannot allow the goal: the budget says so
    far = viewpoint_pose(sc.square_centre, 1.2, 180 * _DEG, 45 * _DEG)
    qf = sc.camera_robot.ikine(far @ tr.invert(sc.T_flange_camera), q_ref=sc.camera_home)[0]
    bf = precision_budget(sc, 1, 8.0, far, qf)
    assert bf["predicted_tool_position_std_mm"] > b["predicted_tool_position_std_mm"]
