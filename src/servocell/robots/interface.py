"""The one robot interface every stage uses: :class:`Robot`.

A built-in robot and a DH table (:class:`~servocell.robots.dh.DHRobot`) and a URDF or
xacro robot (:class:`~servocell.robots.urdf.URDFRobot`) all satisfy it, so a stage
written against :class:`Robot` runs with any of them. What is DH by nature (the DH
table, Hayati's ``beta``, the closed-form inverse kinematics of an elbow arm or a
UR-type arm) stays on :class:`~servocell.robots.dh.DHRobot`; use
:func:`~servocell.robots.dh_math.has_dh_table` to ask for it.

Frames: ``fkine_all(q)`` gives ``n + 1`` world frames such that joint ``i`` (1-based)
turns about the z axis of frame ``i - 1`` through its origin, and frame ``n`` is the
flange (the tool excluded). For a DH robot these are DH frames 0..n; for a URDF
robot frame ``i - 1`` is joint ``i``'s own frame turned so that its z axis is the
joint axis. :func:`servocell.robots.jacobian.geometric_jacobian` takes either.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from servocell.errors import InputError

__all__ = ["ROBOT_METHODS", "Robot", "check_robot"]


@runtime_checkable
class Robot(Protocol):
    """What every stage needs of a serial robot (revolute joints, rad; lengths in m).

    Attributes
    ----------
    n : int
        Number of joints.
    name : str
        Display name (the DH table's or the URDF's robot name).
    source : str
        Where it came from: ``"built-in"``, or the DH table / URDF file.
    base, tool : (4, 4) ndarray
        Pose of the robot's root in the world, and of the tool in the flange frame.
    qlim : (n, 2) ndarray
        Joint limits, rad: columns lower, upper.
    """

    name: str
    base: np.ndarray
    tool: np.ndarray

    @property
    def n(self) -> int: ...

    @property
    def source(self) -> str: ...

    @property
    def qlim(self) -> np.ndarray: ...

    def within_limits(self, q, tol: float = 0.0) -> np.ndarray:
        """Whether each configuration ``q`` (..., n) rad is inside the limits."""
        ...

    def fkine(self, q) -> np.ndarray:
        """Tool pose in the world, (..., 4, 4)."""
        ...

    def fkine_all(self, q) -> np.ndarray:
        """The ``n + 1`` frames of the module docstring, (..., n + 1, 4, 4)."""
        ...

    def jacobian(self, q) -> np.ndarray:
        """Geometric Jacobian of the tool point, world coordinates, (..., 6, n)."""
        ...

    def ikine(self, T, q_ref=None, **options) -> np.ndarray:
        """Joint solutions (k, n) rad that put the tool at ``T``, nearest ``q_ref`` first."""
        ...

    def ik_solutions(self, T, q_ref=None, **options):
        """:class:`~servocell.robots.ik_solutions.IKSolutions`: the solutions and the method."""
        ...

    def with_base(self, base) -> Robot:
        """A copy with another base pose (4, 4)."""
        ...

    def with_tool(self, tool) -> Robot:
        """A copy with another tool pose (4, 4) in the flange frame."""
        ...

    def with_qlim(self, qlim) -> Robot:
        """A copy with other joint limits (n, 2) rad."""
        ...

    def structure_key(self) -> tuple[bytes, ...]:
        """Bytes of everything the kinematics depend on (for caching built diagrams)."""
        ...


#: The interface's members, for documentation and for the lead's notes.
ROBOT_METHODS = (
    "n",
    "name",
    "source",
    "base",
    "tool",
    "qlim",
    "within_limits",
    "fkine",
    "fkine_all",
    "jacobian",
    "ikine",
    "ik_solutions",
    "with_base",
    "with_tool",
    "with_qlim",
    "structure_key",
)


def check_robot(field: str, robot: object) -> Robot:
    """``robot`` itself if it satisfies :class:`Robot`, else :class:`InputError` on ``field``."""
    if not isinstance(robot, Robot):
        raise InputError(
            field, "a robot (DHRobot or URDFRobot: servocell.robots.Robot)", type(robot).__name__
        )
    return robot
