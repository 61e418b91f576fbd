"""The stereo rig's geometry on the 6-DOF cell, shared by the laws and the camera block.

- :func:`stereo_features`: the features of stereo-frame points (per point
  ``u_l v_l u_r v_r``), and :func:`split_features` back into both images;
- :func:`camera_offset_twist`: the twist transformation from the rig frame to a camera
  at an offset (IBVS moves each image's interaction matrix to the stereo frame with it);
- :func:`true_pose_function`, :func:`relative_poses`: the camera-target pose of a cell
  (eye-in-hand or eye-to-hand) at its link angles, one configuration or a stack.

The rig (:class:`servocell.camera.StereoCamera`): the camera frame of every law is the
stereo frame (baseline centre); the left camera sits at ``+b/2`` along x, the right one
at ``-b/2``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from servocell import transforms as tr
from servocell.camera.models import StereoCamera
from servocell.control.eye_in_hand import EyeInHand
from servocell.control.eye_to_hand import EyeToHand
from servocell.control.theta_u import skew

__all__ = [
    "Cell",
    "TruePose",
    "camera_offset_twist",
    "relative_poses",
    "split_features",
    "stereo_features",
    "true_pose_function",
]

#: The cell geometries the laws and blocks run on (eye-in-hand or eye-to-hand).
Cell = EyeInHand | EyeToHand


def camera_offset_twist(offset: np.ndarray) -> np.ndarray:
    """Twist transformation (6, 6) from a rig frame to a camera at ``offset`` (3,), m.

    The camera has the rig's orientation; a rig twist ``(v, w)`` (rig frame, about
    its origin) moves the camera's centre with ``v + w x offset``:
    ``xi_cam = [[I, -[offset]x], [0, I]] @ xi_rig``.
    """
    V = np.eye(6)
    V[:3, 3:] = -skew(np.asarray(offset, float))
    return V


def stereo_features(stereo: StereoCamera, points_camera: np.ndarray) -> np.ndarray:
    """Stereo features (4N,) of stereo-frame points (N, 3): per point ``u_l v_l u_r v_r``."""
    left, right = stereo.project(points_camera)
    return np.column_stack([left, right]).ravel()


def split_features(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    f = np.asarray(s, float).reshape(-1, 4)
    return f[:, :2], f[:, 2:]


def true_pose_function(
    true_cell: Cell, joint_error: np.ndarray | None = None
) -> Callable[[np.ndarray], np.ndarray]:
    """``q_link (6,) -> T_camera_target (4, 4)`` of the true cell.

    ``true_cell`` carries the true mounting (hand-eye or marker frame);
    ``joint_error`` (6,) rad is added to the link angles (compliance, a kinematic
    error no model knows).
    """
    d = np.zeros(true_cell.robot.n) if joint_error is None else np.asarray(joint_error, float)
    return TruePose(true_cell, d)


class TruePose:
    """``q -> T_camera_target`` of :func:`true_pose_function`, with :meth:`batch` for
    the runs of a batch at once (what
    :class:`~servocell.loops.stereo_camera.StereoFeatureCamera` calls per frame)."""

    def __init__(self, cell: Cell, d: np.ndarray) -> None:
        self.cell, self.d = cell, d

    def __call__(self, q: np.ndarray) -> np.ndarray:
        return self.cell.relative_pose(np.asarray(q, float) + self.d)

    def batch(self, qs: np.ndarray) -> np.ndarray:
        """``T_camera_target`` (B, 4, 4) of the link angles (B, n).

        The same operations as :meth:`__call__` run by run (stacked forward kinematics
        and matrix products: numpy applies the same kernel to every matrix of a stack,
        which the tests check bit for bit against the per-run poses).
        """
        return relative_poses(self.cell, np.asarray(qs, float) + self.d)


def relative_poses(cell: Cell, q: np.ndarray) -> np.ndarray:
    """``cell.relative_pose`` of a stack of configurations (B, n): (B, 4, 4)."""
    if isinstance(cell, EyeInHand):
        T_wc = cell.robot.fkine(q) @ cell.T_tool_camera
        return _invert_stack(T_wc) @ cell.T_world_target
    return tr.invert(cell.T_world_camera) @ (cell.robot.fkine(q) @ cell.T_tool_target)


def _invert_stack(T: np.ndarray) -> np.ndarray:
    """:func:`servocell.transforms.invert` of a stack of rigid transforms (B, 4, 4)."""
    Rt = np.swapaxes(T[:, :3, :3], -1, -2)
    out = np.broadcast_to(np.eye(4), T.shape).copy()
    out[:, :3, :3] = Rt
    out[:, :3, 3] = ((-Rt) @ T[:, :3, 3, None])[..., 0]
    return out
