"""What eye-in-hand and eye-to-hand share: the checked poses, the twist rotation, the rates.

:class:`~servocell.control.eye_in_hand.EyeInHand` and
:class:`~servocell.control.eye_to_hand.EyeToHand` differ only in which pose moves with
the robot and so in their camera Jacobian; both turn a commanded camera twist into
joint rates the same way.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from servocell.camera.mounting import check_rigid
from servocell.control.joint_rates import JointLimits, resolve_joint_rates
from servocell.robots.interface import check_robot

__all__ = ["RobotCamera", "rotate_twist_jacobian"]


def rotate_twist_jacobian(R: np.ndarray, J: np.ndarray) -> np.ndarray:
    """``blockdiag(R^T, R^T) @ J``: a twist Jacobian (..., 6, n) from world into a frame.

    ``R`` (..., 3, 3) is the frame's rotation in the world; for one matrix exactly
    ``R.T @ J[:3]`` over ``R.T @ J[3:]``.
    """
    Rt = np.swapaxes(R, -1, -2)
    out = np.empty_like(J)
    out[..., :3, :] = Rt @ J[..., :3, :]
    out[..., 3:, :] = Rt @ J[..., 3:, :]
    return out


class RobotCamera:
    """Base of a robot-and-camera geometry (a frozen dataclass with ``robot`` and two poses).

    Subclasses name their two pose fields in :attr:`POSES` and define
    ``camera_jacobian(q) -> (6, n)``.
    """

    #: The two (4, 4) pose fields, checked rigid and stored read-only.
    POSES: ClassVar[tuple[str, str]]

    def __post_init__(self) -> None:
        check_robot("robot", self.robot)
        for name in self.POSES:
            T = check_rigid(name, getattr(self, name)).copy()
            T.flags.writeable = False
            object.__setattr__(self, name, T)

    def joint_rates(
        self,
        q: np.ndarray,
        twist: np.ndarray,
        dt: float,
        limits: JointLimits | None = None,
        damping: float = 0.0,
    ) -> tuple[np.ndarray, float]:
        """Joint rates (n,) rad/s and clamp factor realising the camera ``twist`` (6,)."""
        return resolve_joint_rates(self.camera_jacobian(q), twist, q, dt, limits, damping)
