"""Camera calibration with OpenCV (paper Section 2.1): Zhang, stereo, hand-eye.

- :func:`detect_corners`: ``cv2.findChessboardCorners`` and ``cv2.cornerSubPix``,
  with the corner order made unambiguous from the image itself (OpenCV may start
  from either end of the pattern; the board's first square is black and the board
  is seen from its front, which fixes the order, see :func:`detect_corners`);
- :func:`calibrate_camera`: Zhang's planar method, ``cv2.calibrateCamera``, the
  5-coefficient OpenCV distortion model;
- :func:`stereo_baseline`: ``cv2.stereoCalibrate`` with the intrinsics fixed;
- :func:`hand_eye`: ``cv2.calibrateHandEye`` (Tsai-Lenz by default), camera on a
  robot flange ("eye in hand").

Transforms follow :mod:`servocell.transforms`: ``T_a_b`` maps frame-``b``
coordinates to frame ``a``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from servocell import transforms
from servocell._validate import as_array
from servocell.camera.models import PinholeCamera
from servocell.errors import InputError
from servocell.imaging.checkerboard import Checkerboard
from servocell.imaging.noise import quantize

__all__ = [
    "CameraCalibration",
    "calibrate_camera",
    "detect_corners",
    "hand_eye",
    "look_at",
    "stereo_baseline",
]

_SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 60, 1e-4)


def look_at(eye: np.ndarray, target: np.ndarray, roll: float = 0.0) -> np.ndarray:
    """Pose ``T_ref_camera`` (4, 4) of a camera at ``eye`` looking at ``target``.

    The camera's z axis points at the target; its x axis is horizontal in the
    reference frame (perpendicular to the reference z) before the ``roll`` (rad)
    about the optical axis.

    Parameters
    ----------
    eye, target : (3,) array_like
        Positions in the reference frame, m.
    roll : float
        Rotation about the optical axis, rad.
    """
    eye = as_array("eye", eye, (3,))
    target = as_array("target", target, (3,))
    z = target - eye
    if np.linalg.norm(z) == 0.0:
        raise InputError("target", "a point different from eye", target)
    z /= np.linalg.norm(z)
    ref = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.99 else np.array([1.0, 0.0, 0.0])
    x = np.cross(ref, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.column_stack([x, y, z]) @ transforms.rotz(roll)
    return transforms.homogeneous(R, eye)


def _to_uint8(image: np.ndarray) -> np.ndarray:
    img = np.asarray(image)
    if img.dtype == np.uint8:
        return img
    if img.dtype == np.uint16:
        return (img // 257).astype(np.uint8)
    return quantize(img, 8)


def detect_corners(image: np.ndarray, board: Checkerboard) -> np.ndarray | None:
    """Inner corners of a checkerboard, in the board's object-point order.

    ``cv2.findChessboardCorners`` (adaptive threshold, normalized image) then
    ``cv2.cornerSubPix`` (11x11 window). OpenCV's order may start at either end of
    the pattern or run mirrored; of the four orderings of the grid, the one kept
    has a black first square (square (1, 1) of :class:`Checkerboard`, between the
    first two rows and columns of corners) and the handedness of a board seen from
    its front (board x and y appear as image u and v up to a proper rotation).

    Parameters
    ----------
    image : (H, W) array_like
        Grey levels (float 8-bit scale, uint8 or uint16).
    board : Checkerboard

    Returns
    -------
    (P, 2) ndarray or None
        Corners ``(u, v)``, px, in the order of ``board.object_points()``; None when
        the pattern is not found or its order cannot be settled.
    """
    img = _to_uint8(image)
    if img.ndim != 2:
        raise InputError("image", "a 2-D (H, W) image", f"shape {img.shape}")
    nx, ny = board.pattern_size
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH + cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(img, (nx, ny), flags=flags)
    if not found:
        return None
    corners = cv2.cornerSubPix(img, corners, (5, 5), (-1, -1), _SUBPIX).reshape(ny, nx, 2)
    candidates = (corners, corners[::-1, ::-1], corners[::-1, :], corners[:, ::-1])
    for grid in candidates:
        du, dv = grid[0, 1] - grid[0, 0], grid[1, 0] - grid[0, 0]
        if du[0] * dv[1] - du[1] * dv[0] <= 0.0:  # mirrored: not the board's front
            continue
        first = grid[:2, :2].reshape(4, 2).mean(axis=0)
        second = grid[:2, 1:3].reshape(4, 2).mean(axis=0)
        a = float(img[round(float(first[1])), round(float(first[0]))])
        b = float(img[round(float(second[1])), round(float(second[0]))])
        if a < b:
            return grid.reshape(-1, 2).astype(np.float64)
    return None


@dataclass
class CameraCalibration:
    """Result of :func:`calibrate_camera`.

    Attributes
    ----------
    camera : PinholeCamera
        Estimated intrinsics and distortion, px (skew fixed at 0, as OpenCV's model).
    rms_px : float
        Root-mean-square reprojection error over all corners, px.
    T_camera_board : list of (4, 4) ndarray
        Board pose in each used view, m.
    used : list of int
        Indices of the input images where the board was found.
    image_points : list of (P, 2) ndarray
        The detected corners of each used view, px.
    per_view_rms_px : (n,) ndarray
        Reprojection rms of each used view, px.
    """

    camera: PinholeCamera
    rms_px: float
    T_camera_board: list[np.ndarray]
    used: list[int]
    image_points: list[np.ndarray] = field(repr=False)
    per_view_rms_px: np.ndarray = field(repr=False)


def _pose(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    R, _ = cv2.Rodrigues(np.asarray(rvec, float))
    return transforms.homogeneous(R, np.asarray(tvec, float).ravel())


def calibrate_camera(
    images: Sequence[np.ndarray],
    board: Checkerboard,
    *,
    min_views: int = 5,
    fix_k3: bool = True,
) -> CameraCalibration:
    """Zhang's planar calibration from views of a checkerboard (``cv2.calibrateCamera``).

    Parameters
    ----------
    images : sequence of (H, W) array_like
        Views of the board, same size.
    board : Checkerboard
    min_views : int
        Fewest views with a detected board accepted.
    fix_k3 : bool
        Hold the 6th-order radial coefficient at 0 (``cv2.CALIB_FIX_K3``). A board
        that cannot reach the image corners leaves k3 poorly observed; free, it
        trades off against k1, k2 and the focal length and moves the principal
        point by pixels. Free it only for wide-angle lenses with full-field views.

    Returns
    -------
    CameraCalibration

    Raises
    ------
    InputError
        (field ``images``) fewer than ``min_views`` usable views.
    """
    obj = board.object_points().astype(np.float32)
    used, pts = [], []
    size = None
    for k, image in enumerate(images):
        size = (np.asarray(image).shape[1], np.asarray(image).shape[0])
        c = detect_corners(image, board)
        if c is not None:
            used.append(k)
            pts.append(c.astype(np.float32))
    if len(used) < min_views:
        raise InputError("images", f"at least {min_views} views with the board found", len(used))
    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(
        [obj] * len(pts), pts, size, None, None, flags=cv2.CALIB_FIX_K3 if fix_k3 else 0
    )
    dist = np.asarray(dist, float).ravel()[:5]
    cam = PinholeCamera(
        K[0, 0],
        K[1, 1],
        K[0, 2],
        K[1, 2],
        distortion=tuple(dist),
        image_size=(float(size[0]), float(size[1])),
        unit="px",
    )
    poses = [_pose(r, t) for r, t in zip(rvecs, tvecs, strict=True)]
    per_view = []
    for p, r, t in zip(pts, rvecs, tvecs, strict=True):
        proj, _ = cv2.projectPoints(obj, r, t, K, dist)
        per_view.append(float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - p) ** 2, axis=1)))))
    return CameraCalibration(
        cam, float(rms), poses, used, [p.astype(np.float64) for p in pts], np.array(per_view)
    )


def stereo_baseline(
    left: CameraCalibration, right: CameraCalibration, board: Checkerboard
) -> tuple[np.ndarray, float]:
    """Relative pose of a stereo pair from views seen by both (``cv2.stereoCalibrate``).

    The two calibrations must come from simultaneous image pairs (same index in the
    input lists); views where either camera missed the board are skipped.

    Parameters
    ----------
    left, right : CameraCalibration
        Each camera's own calibration (intrinsics kept fixed).
    board : Checkerboard

    Returns
    -------
    T_right_left : (4, 4) ndarray
        Maps left-camera coordinates to the right camera, m; the baseline is
        ``norm(T_right_left[:3, 3])``.
    rms_px : float
        Stereo reprojection rms, px.
    """
    common = sorted(set(left.used) & set(right.used))
    if len(common) < 3:
        raise InputError("left", "at least 3 views found by both cameras", len(common))
    li = [left.image_points[left.used.index(k)].astype(np.float32) for k in common]
    ri = [right.image_points[right.used.index(k)].astype(np.float32) for k in common]
    obj = [board.object_points().astype(np.float32)] * len(common)
    cl, cr = left.camera, right.camera
    size = (round(cl.image_size[0]), round(cl.image_size[1]))
    out = cv2.stereoCalibrate(
        obj,
        li,
        ri,
        cl.matrix,
        np.asarray(cl.distortion),
        cr.matrix,
        np.asarray(cr.distortion),
        size,
        flags=cv2.CALIB_FIX_INTRINSIC,
    )
    rms, R, T = out[0], out[5], out[6]
    return transforms.homogeneous(R, np.asarray(T).ravel()), float(rms)


def hand_eye(
    T_base_flange: Sequence[np.ndarray],
    T_camera_target: Sequence[np.ndarray],
    method: int = cv2.CALIB_HAND_EYE_TSAI,
) -> np.ndarray:
    """Camera mounting on a robot flange from robot poses and target views.

    ``cv2.calibrateHandEye`` solves ``A X = X B`` for the camera-to-flange transform
    from pairs of motions, with the target fixed in the robot's base frame.

    Parameters
    ----------
    T_base_flange : sequence of (4, 4) array_like
        Flange poses in the base frame (``robot.fkine(q)``), m.
    T_camera_target : sequence of (4, 4) array_like
        Target (board) poses in the camera frame at the same instants (e.g. from
        ``cv2.solvePnP``), m.
    method : int
        OpenCV's ``CALIB_HAND_EYE_*`` method.

    Returns
    -------
    (4, 4) ndarray
        ``T_flange_camera``, m.
    """
    A = [as_array("T_base_flange", T, (4, 4)) for T in T_base_flange]
    B = [as_array("T_camera_target", T, (4, 4)) for T in T_camera_target]
    if len(A) != len(B) or len(A) < 3:
        raise InputError("T_camera_target", f"{len(A)} poses (>= 3), one per flange pose", len(B))
    R, t = cv2.calibrateHandEye(
        [T[:3, :3] for T in A],
        [T[:3, 3] for T in A],
        [T[:3, :3] for T in B],
        [T[:3, 3] for T in B],
        method=method,
    )
    return transforms.homogeneous(R, np.asarray(t).ravel())
