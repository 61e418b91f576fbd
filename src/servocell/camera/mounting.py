"""A camera mounted on a robot flange: world points to the camera frame.

Transforms follow :mod:`servocell.transforms`: ``T_a_b`` (4, 4) maps coordinates in
frame ``b`` to frame ``a``. The camera frame is the computer-vision one (z along the
optical axis, x right, y down; see :mod:`servocell.camera.pinhole`), so a mounting
``T_flange_camera`` must include the rotation from the flange axes to those axes.
Note the paper's SISO sections (Eqs. 37-41) use a different frame, with X along the
optical axis; convert at that boundary.
"""

from __future__ import annotations

import numpy as np

from servocell import transforms
from servocell._validate import as_array
from servocell.errors import InputError

#: Tolerance on ``R^T R = I`` and ``det R = 1`` for a rigid transform.
RIGID_TOL = 1e-8


def check_rigid(name: str, T: np.ndarray) -> np.ndarray:
    """Return ``T`` as a (4, 4) array, checking it is a rigid transform.

    ``transforms.invert`` uses ``R^T``, which silently gives a wrong answer for a
    non-rigid matrix, hence the check.
    """
    T = as_array(name, T, (4, 4))
    R = T[:3, :3]
    rigid = (
        np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], rtol=0.0, atol=RIGID_TOL)
        and np.allclose(R.T @ R, np.eye(3), rtol=0.0, atol=RIGID_TOL)
        and abs(np.linalg.det(R) - 1.0) <= RIGID_TOL
    )
    if not rigid:
        raise InputError(name, "a rigid transform (orthonormal R, det +1, last row 0 0 0 1)", T)
    return T


def camera_pose(T_world_flange: np.ndarray, T_flange_camera: np.ndarray) -> np.ndarray:
    """Pose ``T_world_camera`` (4, 4) of a camera mounted on a flange.

    Parameters
    ----------
    T_world_flange : (4, 4) array_like
        Flange pose in the world (e.g. from forward kinematics), m.
    T_flange_camera : (4, 4) array_like
        Camera mounting on the flange (hand-eye calibration), m.
    """
    return check_rigid("T_world_flange", T_world_flange) @ check_rigid(
        "T_flange_camera", T_flange_camera
    )


def world_to_camera(
    points_world: np.ndarray, T_world_flange: np.ndarray, T_flange_camera: np.ndarray
) -> np.ndarray:
    """Express world points (N, 3), m, in the camera frame (N, 3), m."""
    pts = as_array("points_world", points_world, (None, 3))
    T_camera_world = transforms.invert(camera_pose(T_world_flange, T_flange_camera))
    return transforms.apply(T_camera_world, pts)


def camera_to_world(
    points_camera: np.ndarray, T_world_flange: np.ndarray, T_flange_camera: np.ndarray
) -> np.ndarray:
    """Express camera-frame points (N, 3), m, in the world frame (N, 3), m."""
    pts = as_array("points_camera", points_camera, (None, 3))
    return transforms.apply(camera_pose(T_world_flange, T_flange_camera), pts)
