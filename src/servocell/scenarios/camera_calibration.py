"""Camera calibration from rendered checkerboard views (Section 2.1).

Scenario ``camera-calibration``, three parts, all on rendered, noisy 8-bit images
(:func:`servocell.imaging.render_checkerboard` through the true camera's model,
distortion included):

1. **Intrinsics** (Zhang's method, ``cv2.calibrateCamera``): ``views`` seeded views
   of a 10x7 board (30 mm squares) from 0.36-0.6 m, tilted 15-50 deg, rolled
   +-30 deg, aimed up to 10 cm off the board centre (so the board reaches the
   image edges), rendered with a 0.7 px lens blur; estimated fu, fv, u0, v0 and
   distortion (k3 held at 0) against the truth.
2. **Stereo baseline** (``cv2.stereoCalibrate``, intrinsics fixed): a
   :class:`~servocell.camera.StereoCamera` of two such cameras ``baseline_m``
   apart (the paper's "left" camera at ``x = +b/2``); each camera is calibrated on
   its own images, then the pair.
3. **Hand-eye** (``cv2.calibrateHandEye``, Tsai-Lenz): the camera is mounted on
   the IRB 4600 flange by a known ``T_flange_camera``; the robot moves to random
   configurations inside its joint limits, drawn as random camera poses looking
   at a board on the table (tilt up to 35 deg, roll up to +-90 deg) solved by
   ``ikine`` (which returns only solutions inside ``qlim``); the board pose in each
   view comes from ``cv2.solvePnP`` with the *estimated* intrinsics of part 1, the
   flange pose from ``fkine``. The estimated mounting is compared with the true
   one.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import cv2
import numpy as np
from matplotlib.figure import Figure

from servocell import transforms
from servocell.camera import PinholeCamera, StereoCamera
from servocell.imaging import Checkerboard, add_noise, render_checkerboard
from servocell.imaging.calibration import (
    calibrate_camera,
    detect_corners,
    hand_eye,
    look_at,
    stereo_baseline,
)
from servocell.robots import irb4600
from servocell.scenarios.registry import ScenarioResult, register

PARAMS: dict[str, Any] = {
    "seed": 20261213,
    "views": 30,
    "stereo_views": 12,
    "hand_eye_views": 14,
    "sigma": 2.0,
    "baseline_m": 0.12,
    "fu": 600.0,
    "fv": 605.0,
    "u0": 322.0,
    "v0": 238.0,
    "distortion": [-0.2, 0.08, 0.001, -0.0005, 0.0],
}

BOARD = Checkerboard(squares=(10, 7), square=0.03)

#: Range of camera-to-board distances of the calibration views, m.
DISTANCE_M = (0.36, 0.6)

#: Lens blur (Gaussian point-spread function) of the rendered views, px.
BLUR_PX = 0.7

#: Camera mounting on the flange: 8 cm to the side, 10 cm forward, looking along the
#: flange z axis, turned 90 deg about it (what a bracket would give), m.
T_FLANGE_CAMERA = transforms.homogeneous(
    transforms.rotz(np.pi / 2) @ transforms.rotx(np.deg2rad(4.0)), [0.08, 0.0, 0.10]
)


def _camera(p: Mapping[str, Any]) -> PinholeCamera:
    return PinholeCamera(
        float(p["fu"]),
        float(p["fv"]),
        float(p["u0"]),
        float(p["v0"]),
        distortion=tuple(float(c) for c in p["distortion"]),
        image_size=(640, 480),
        unit="px",
    )


def _corners_inside(cam: PinholeCamera, T_camera_board: np.ndarray, margin: float = 15.0):
    pts = transforms.apply(T_camera_board, BOARD.outline())
    if np.any(pts[:, 2] <= 0.1):
        return False
    uv = cam.project(pts)
    w, h = cam.image_size
    return bool(
        np.all(uv[:, 0] > margin) and np.all(uv[:, 0] < w - margin)
        and np.all(uv[:, 1] > margin) and np.all(uv[:, 1] < h - margin)
    )  # fmt: skip


def _random_view(rng: np.random.Generator, cam: PinholeCamera, check=None) -> np.ndarray:
    """A random ``T_camera_board`` that sees the whole board from its front."""
    w, h = BOARD.squares[0] * BOARD.square, BOARD.squares[1] * BOARD.square
    centre = np.array([w / 2, h / 2, 0.0])
    for _ in range(2000):
        dist = rng.uniform(*DISTANCE_M)
        tilt = np.deg2rad(rng.uniform(15.0, 50.0))
        az = rng.uniform(0.0, 2.0 * np.pi)
        # the camera on the board's -z side (the board is seen from its front)
        eye = centre + dist * np.array(
            [np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), -np.cos(tilt)]
        )
        # aim off the centre so the board also covers the image edges
        target = centre + np.append(rng.uniform(-0.1, 0.1, 2), 0.0)
        T_board_camera = look_at(eye, target, rng.uniform(-0.5, 0.5))
        T = transforms.invert(T_board_camera)
        if _corners_inside(cam, T) and (check is None or check(T)):
            return T
    raise RuntimeError("no view of the board found")  # pragma: no cover


def _intrinsics(cam: PinholeCamera) -> dict[str, float]:
    return {"fu": cam.fu, "fv": cam.fv, "u0": cam.u0, "v0": cam.v0}


def _hand_eye(p, rng, cam_true, cam_est, sigma):
    robot = irb4600()
    # the board on a table in front of the robot, seen from its front from above
    T_world_board = transforms.homogeneous(transforms.rotx(np.pi), [1.35, 0.1, 0.35])
    centre = transforms.apply(T_world_board, np.array([0.15, 0.105, 0.0]))
    q_ref = robot.ikine(
        look_at(centre + np.array([0.0, 0.0, 0.6]), centre) @ transforms.invert(T_FLANGE_CAMERA)
    )[0]
    flange, target, errs = [], [], []
    obj = BOARD.object_points()
    tries = 0
    while len(flange) < int(p["hand_eye_views"]) and tries < 400:
        tries += 1
        # a random camera pose looking at the board (tilt up to 35 deg, any roll up to
        # +-90 deg: wide rotations between views observe the mounting's translation),
        # reached by a configuration inside the joint limits (ikine returns only those)
        tilt = np.deg2rad(rng.uniform(0.0, 35.0))
        az = rng.uniform(0.0, 2.0 * np.pi)
        up = np.array([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)])
        aim = centre + np.append(rng.uniform(-0.04, 0.04, 2), 0.0)
        T_world_cam = look_at(centre + rng.uniform(0.5, 0.7) * up, aim, rng.uniform(-1.5, 1.5))
        sols = robot.ikine(T_world_cam @ transforms.invert(T_FLANGE_CAMERA))
        if len(sols) == 0:
            continue
        q = sols[np.argmin(np.linalg.norm(sols - q_ref, axis=1))]
        T_wf = robot.fkine(q)
        T_cam_board = transforms.invert(T_wf @ T_FLANGE_CAMERA) @ T_world_board
        if not _corners_inside(cam_true, T_cam_board):
            continue
        clean = render_checkerboard(cam_true, T_cam_board, BOARD, blur_px=BLUR_PX)
        corners = detect_corners(add_noise(clean, sigma, rng), BOARD)
        if corners is None:
            continue
        ok, rvec, tvec = cv2.solvePnP(obj, corners, cam_est.matrix, np.asarray(cam_est.distortion))
        if not ok:
            continue
        R, _ = cv2.Rodrigues(rvec)
        T_est = transforms.homogeneous(R, tvec.ravel())
        errs.append(np.linalg.norm(T_est[:3, 3] - T_cam_board[:3, 3]))
        flange.append(T_wf)
        target.append(T_est)
    X = hand_eye(flange, target)
    err_mm = float(np.linalg.norm(X[:3, 3] - T_FLANGE_CAMERA[:3, 3]) * 1e3)
    err_deg = float(np.degrees(transforms.rotation_angle(X[:3, :3], T_FLANGE_CAMERA[:3, :3])))
    return {
        "hand_eye_views": len(flange),
        "hand_eye_error_mm": err_mm,
        "hand_eye_error_deg": err_deg,
        "hand_eye_estimated_translation_m": X[:3, 3].tolist(),
        "hand_eye_true_translation_m": T_FLANGE_CAMERA[:3, 3].tolist(),
        "hand_eye_pnp_position_error_rms_mm": float(np.sqrt(np.mean(np.square(errs))) * 1e3),
    }


@register(
    "camera-calibration",
    "Camera, stereo-baseline and hand-eye calibration from rendered checkerboards",
    PARAMS,
    paper="Section 2.1 (camera calibration); our own example with OpenCV",
)
def run(params: Mapping[str, Any]) -> ScenarioResult:
    """Run the calibration scenario; see the module docstring."""
    seed = int(params["seed"])
    sigma = float(params["sigma"])
    rng = np.random.default_rng(seed)
    cam = _camera(params)

    # 1. intrinsics
    views = [_random_view(rng, cam) for _ in range(int(params["views"]))]
    images = [
        add_noise(render_checkerboard(cam, T, BOARD, blur_px=BLUR_PX), sigma, rng) for T in views
    ]
    calib = calibrate_camera(images, BOARD)
    est = calib.camera
    true_i, est_i = _intrinsics(cam), _intrinsics(est)
    rel = {k: (est_i[k] - true_i[k]) / true_i[k] for k in ("fu", "fv")}
    centre_px = float(np.hypot(est.u0 - cam.u0, est.v0 - cam.v0))

    # 2. stereo
    b = float(params["baseline_m"])
    stereo = StereoCamera(cam, b)
    T_left_stereo = transforms.homogeneous(translation=-stereo.left_centre)
    T_right_stereo = transforms.homogeneous(translation=-stereo.right_centre)

    def both_see(T_stereo_board):
        return _corners_inside(cam, T_left_stereo @ T_stereo_board) and _corners_inside(
            cam, T_right_stereo @ T_stereo_board
        )

    pairs = [_random_view(rng, cam, both_see) for _ in range(int(params["stereo_views"]))]
    left = [
        add_noise(render_checkerboard(cam, T_left_stereo @ T, BOARD, blur_px=BLUR_PX), sigma, rng)
        for T in pairs
    ]
    right = [
        add_noise(render_checkerboard(cam, T_right_stereo @ T, BOARD, blur_px=BLUR_PX), sigma, rng)
        for T in pairs
    ]
    cal_l, cal_r = calibrate_camera(left, BOARD), calibrate_camera(right, BOARD)
    T_rl, stereo_rms = stereo_baseline(cal_l, cal_r, BOARD)
    T_rl_true = T_right_stereo @ transforms.invert(T_left_stereo)

    # 3. hand-eye
    he = _hand_eye(params, rng, cam, est, sigma)

    metrics = {
        "seed": seed,
        "sigma": sigma,
        "images": len(images),
        "images_used": len(calib.used),
        "true": true_i,
        "estimated": est_i,
        "focal_error_pct": {k: 100.0 * v for k, v in rel.items()},
        "centre_error_px": centre_px,
        "rms_px": calib.rms_px,
        "distortion_true": list(cam.distortion),
        "distortion_estimated": list(est.distortion),
        "stereo_images": 2 * len(pairs),
        "baseline_true_m": b,
        "baseline_estimated_m": float(np.linalg.norm(T_rl[:3, 3])),
        "baseline_error_mm": float((np.linalg.norm(T_rl[:3, 3]) - b) * 1e3),
        "stereo_rotation_error_deg": float(
            np.degrees(transforms.rotation_angle(T_rl[:3, :3], T_rl_true[:3, :3]))
        ),
        "stereo_rms_px": stereo_rms,
        **he,
    }
    return ScenarioResult(metrics=metrics, figures={"": _plot(calib, cam, metrics)})


def _plot(calib, cam: PinholeCamera, m: dict[str, Any]) -> Figure:
    fig = Figure(figsize=(9.0, 4.2))
    ax1 = fig.add_subplot(1, 2, 1)
    obj = BOARD.object_points()
    res = []
    est = calib.camera
    for pts, T in zip(calib.image_points, calib.T_camera_board, strict=True):
        res.append(pts - est.project(transforms.apply(T, obj)))
    res = np.concatenate(res)
    ax1.plot(res[:, 0], res[:, 1], ".", ms=2, alpha=0.5)
    ax1.set_aspect("equal")
    ax1.set_xlabel("reprojection error u (px)")
    ax1.set_ylabel("reprojection error v (px)")
    ax1.set_title(f"{len(calib.used)} views, rms {m['rms_px']:.3f} px", fontsize=9)
    ax1.grid(True, alpha=0.3)
    # distortion: true and estimated radial displacement across the field
    ax2 = fig.add_subplot(1, 2, 2)
    r = np.linspace(0.0, 0.65, 100)
    xy = np.column_stack([r, np.zeros_like(r)])
    from servocell.camera import distort

    for label, c, style in (
        ("true", cam.distortion, "k-"),
        ("estimated", est.distortion, "C1--"),
    ):
        ax2.plot(r, (distort(xy, c)[:, 0] - r) * cam.fu, style, label=label)
    ax2.set_xlabel("normalized radius along x")
    ax2.set_ylabel("radial distortion (px)")
    e = m["estimated"]
    ax2.set_title(
        f"fu {e['fu']:.2f} ({m['focal_error_pct']['fu']:+.3f} %), "
        f"centre error {m['centre_error_px']:.2f} px",
        fontsize=9,
    )
    ax2.legend(fontsize=8)
    ax2.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig
