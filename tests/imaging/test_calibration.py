"""Checkerboard corners, Zhang calibration, stereo baseline and hand-eye (OpenCV)."""

import numpy as np
import pytest

from imaging.imaging_scenes import CAMERA
from servocell import transforms
from servocell.errors import InputError
from servocell.imaging import Checkerboard, add_noise, render_checkerboard
from servocell.imaging.calibration import (
    calibrate_camera,
    detect_corners,
    hand_eye,
    look_at,
)
from servocell.scenarios import camera_calibration
from servocell.scenarios.registry import get

BOARD = Checkerboard()


def _view(rng):
    return camera_calibration._random_view(rng, CAMERA)


def test_corner_order_follows_the_board_under_any_roll():
    # OpenCV may return the grid from either end; detect_corners restores the order
    centre = np.array([0.15, 0.105, 0.0])
    for roll in np.deg2rad([0.0, 90.0, 180.0, 270.0, 135.0]):
        T = transforms.invert(look_at(centre + np.array([0.02, -0.03, -0.55]), centre, roll))
        image = render_checkerboard(CAMERA, T, BOARD, blur_px=0.7)
        corners = detect_corners(image, BOARD)
        truth = CAMERA.project(transforms.apply(T, BOARD.object_points()))
        assert corners is not None
        # a wrong order would be off by whole squares (tens of px)
        assert np.max(np.linalg.norm(corners - truth, axis=1)) < 0.3


def test_no_board_gives_none():
    assert detect_corners(np.full((480, 640), 100.0), BOARD) is None


def test_zhang_calibration_accuracy():
    # 16 noisy views; focal within 0.5 %, centre within 1 px (requirement)
    rng = np.random.default_rng(3)
    views = [_view(rng) for _ in range(16)]
    images = [
        add_noise(render_checkerboard(CAMERA, T, BOARD, blur_px=0.7), 2.0, rng) for T in views
    ]
    cal = calibrate_camera(images, BOARD)
    est = cal.camera
    assert len(cal.used) == 16
    assert abs(est.fu / CAMERA.fu - 1.0) < 0.005
    assert abs(est.fv / CAMERA.fv - 1.0) < 0.005
    assert np.hypot(est.u0 - CAMERA.u0, est.v0 - CAMERA.v0) < 1.0
    assert cal.rms_px < 0.2
    assert est.distortion[0] == pytest.approx(CAMERA.distortion[0], abs=0.02)
    # the board poses are recovered too
    for T_est, T in zip(cal.T_camera_board, views, strict=True):
        assert np.linalg.norm(T_est[:3, 3] - T[:3, 3]) < 3e-3


def test_calibration_needs_views():
    with pytest.raises(InputError, match="images"):
        calibrate_camera([np.full((480, 640), 100.0)] * 3, BOARD)


def test_hand_eye_recovers_a_known_mounting():
    # exact poses: AX = XB holds exactly, the solver must return the mounting
    rng = np.random.default_rng(0)
    X = camera_calibration.T_FLANGE_CAMERA
    T_base_target = transforms.homogeneous(transforms.rotx(np.pi), [1.3, 0.0, 0.3])
    flange, target = [], []
    for _ in range(8):
        axis = rng.normal(size=3)
        R = _axis_angle(axis / np.linalg.norm(axis), rng.uniform(0.2, 0.8))
        T_bf = transforms.homogeneous(R, rng.uniform([1.0, -0.3, 0.8], [1.5, 0.3, 1.2]))
        flange.append(T_bf)
        target.append(transforms.invert(T_bf @ X) @ T_base_target)
    X_est = hand_eye(flange, target)
    assert np.allclose(X_est, X, atol=1e-6)
    with pytest.raises(InputError):
        hand_eye(flange[:2], target[:2])


def _axis_angle(axis, angle):
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def test_scenario_camera_calibration():
    m = get("camera-calibration")(views=16, stereo_views=6, hand_eye_views=8).metrics
    for key in ("fu", "fv"):
        assert abs(m["estimated"][key] / m["true"][key] - 1.0) < 0.005
    assert m["centre_error_px"] < 1.0
    assert m["images"] == 16 and m["rms_px"] < 0.2
    assert len(m["distortion_true"]) == len(m["distortion_estimated"]) == 5
    assert abs(m["baseline_error_mm"]) < 2.0
    assert m["hand_eye_error_mm"] < 3.0 and m["hand_eye_error_deg"] < 0.3
    assert m["hand_eye_views"] == 8
