"""Eye-in-hand: the camera rides on the robot and servoes on static points (stage 2).

Frames (``T_a_b`` maps frame-``b`` coordinates to frame ``a``, :mod:`servocell.transforms`):
world ``w``, the robot's tool frame ``t`` (``robot.fkine(q) = T_w_t``), the camera
``c`` with ``T_w_c(q) = T_w_t(q) @ T_t_c``, the static target ``o`` at ``T_w_o``.

The law commands the camera's own twist ``xi = (v, w)`` in the camera frame (the
:mod:`servocell.control.ibvs` convention). The robot's geometric Jacobian taken at the
camera's optical centre, ``J_w = geometric_jacobian(frames, p_c)`` (world coordinates:
linear velocity of the camera centre, angular velocity), gives it in world
coordinates; rotating both halves into the camera frame::

    xi = J_c(q) qd,   J_c = blockdiag(R_w_c^T, R_w_c^T) @ J_w(q, p_c)

and the joint rates are ``qd = J_c^+ xi``
(:func:`servocell.control.joint_rates.resolve_joint_rates`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from servocell.control.robot_camera import RobotCamera, rotate_twist_jacobian
from servocell.robots.interface import Robot
from servocell.robots.jacobian import geometric_jacobian
from servocell.transforms import invert

__all__ = ["EyeInHand"]


@dataclass(frozen=True, eq=False)
class EyeInHand(RobotCamera):
    """A camera on the robot's tool, static target.

    Parameters
    ----------
    robot : Robot
        A DH or URDF robot (:class:`servocell.robots.interface.Robot`).
        E.g. :func:`servocell.robots.irb4600`.
    T_tool_camera : (4, 4) array_like
        Camera pose in the tool frame, m (hand-eye calibration).
    T_world_target : (4, 4) array_like
        Static target pose, m.
    """

    robot: Robot
    T_tool_camera: np.ndarray
    T_world_target: np.ndarray

    POSES = ("T_tool_camera", "T_world_target")

    def camera_pose(self, q: np.ndarray) -> np.ndarray:
        """``T_world_camera`` (4, 4), m, at joint angles ``q`` (n,) rad."""
        return self.robot.fkine(q) @ self.T_tool_camera

    def relative_pose(self, q: np.ndarray) -> np.ndarray:
        """``T_camera_target`` (4, 4), m: what the camera measures."""
        return invert(self.camera_pose(q)) @ self.T_world_target

    def camera_jacobian(self, q: np.ndarray) -> np.ndarray:
        """``J_c`` (6, n): camera twist in the camera frame per joint rate.

        ``q`` (n,) rad, or a stack (..., n) for (..., 6, n) (the same operations per
        configuration).
        """
        frames = self.robot.fkine_all(q)
        T_wc = frames[..., -1, :, :] @ self.robot.tool @ self.T_tool_camera
        return rotate_twist_jacobian(
            T_wc[..., :3, :3], geometric_jacobian(frames, T_wc[..., :3, 3])
        )
