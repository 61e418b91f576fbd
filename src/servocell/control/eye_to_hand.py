"""Eye-to-hand: a static camera watches markers on the tool, the robot moves (stage 3).

Frames as in :mod:`servocell.control.eye_in_hand`: the camera ``c`` is static at
``T_w_c``; the target ``o`` (the tool's markers) rides on the tool,
``T_w_o(q) = T_w_t(q) @ T_t_o``; the camera measures ``T_c_o(q) = T_w_c^-1 T_w_o(q)``.

The laws are written for a moving camera and a static target: they command the camera
twist ``xi`` (camera frame) that would move ``T_c_o`` as ``d/dt T_c_o = -[xi] T_c_o``.
With the camera fixed, the same relative motion needs the *target* to move with the
spatial twist ``-xi``, expressed in the camera frame and about the camera's optical
centre (not about the tool point, and not in tool coordinates)::

    d/dt T_c_o = [V] T_c_o,   V = -xi

The body point of the tool's link that coincides with the optical centre ``p_c`` has,
by the geometric Jacobian taken at ``p_c``, the world velocity ``J_w(q, p_c) qd``
(linear rows; the angular rows are the link's angular velocity). Hence::

    -xi = blockdiag(R_w_c^T, R_w_c^T) J_w(q, p_c) qd,
    J_eq = -blockdiag(R_w_c^T, R_w_c^T) J_w(q, p_c),   qd = J_eq^+ xi.

The classic mistake is to send ``-xi`` to the tool as its own twist (about the tool
point, or in tool coordinates): for any rotation that adds a spurious translation
``w x (p_tool - p_c)``; the tests show the difference.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from servocell.control.robot_camera import RobotCamera, rotate_twist_jacobian
from servocell.robots.interface import Robot
from servocell.robots.jacobian import geometric_jacobian
from servocell.transforms import invert

__all__ = ["EyeToHand"]


@dataclass(frozen=True, eq=False)
class EyeToHand(RobotCamera):
    """A static camera, the target on the robot's tool.

    Parameters
    ----------
    robot : Robot
        A DH or URDF robot (:class:`servocell.robots.interface.Robot`).
        The robot carrying the target (the tool robot).
    T_world_camera : (4, 4) array_like
        Static camera pose, m.
    T_tool_target : (4, 4) array_like
        Target (marker frame) pose in the tool frame, m.
    """

    robot: Robot
    T_world_camera: np.ndarray
    T_tool_target: np.ndarray

    POSES = ("T_world_camera", "T_tool_target")

    def target_pose(self, q: np.ndarray) -> np.ndarray:
        """``T_world_target`` (4, 4), m, at joint angles ``q`` (n,) rad."""
        return self.robot.fkine(q) @ self.T_tool_target

    def relative_pose(self, q: np.ndarray) -> np.ndarray:
        """``T_camera_target`` (4, 4), m: what the camera measures."""
        return invert(self.T_world_camera) @ self.target_pose(q)

    def camera_jacobian(self, q: np.ndarray) -> np.ndarray:
        """``J_eq`` (6, n): the equivalent camera twist (camera frame) per joint rate.

        ``q`` (n,) rad, or a stack (..., n) for (..., 6, n).
        """
        frames = self.robot.fkine_all(q)
        T_wc = self.T_world_camera
        return -rotate_twist_jacobian(T_wc[:3, :3], geometric_jacobian(frames, T_wc[:3, 3]))
