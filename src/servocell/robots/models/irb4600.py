"""ABB IRB 4600-60/2.05 as data.

Geometry: ROS-Industrial ``abb_irb4600_support`` (``irb4600_60_205_macro.xacro``),
expressed in standard DH with ``theta_i = q_i + offset_i``. At ``q = 0`` the flange
is at (1.27, 0, 1.57) m. Joint limits from ABB's product specification.
"""

from __future__ import annotations

import numpy as np

from servocell._validate import as_array
from servocell.robots.dh import DHLink, DHRobot

_DEG = np.pi / 180.0

#: (d m, a m, alpha deg, offset deg, lower limit deg, upper limit deg)
#:
#: Joint-limit signs checked against the ROS-I xacro (and kept as they are): in this
#: DH table the joint axes at q = 0 are z0 = +z, z1 = z2 = +y, z3 = +x, z4 = +y,
#: z5 = +x in the base frame, the same axes as the xacro's joints 1-6, and the
#: frames' origins and zero pose coincide with the xacro's (flange at (1.27, 0, 1.57)
#: m, the xacro's tool0 orientation thanks to the 180 deg offset of joint 6). So a
#: positive q2 leans the upper arm forward (towards +x) and a positive q3 tilts the
#: forearm down, as in the xacro and ABB's convention, and the xacro's limits
#: (joint 2: -1.570..2.617 rad, joint 3: -3.141..1.308 rad, joint 5: -2.181..2.094)
#: carry over unchanged: +150/-90, +75/-180 and +120/-125 deg.
DH_TABLE: tuple[tuple[float, float, float, float, float, float], ...] = (
    (0.495, 0.175, -90.0, 0.0, -180.0, 180.0),
    (0.000, 0.900, 0.0, -90.0, -90.0, 150.0),
    (0.000, 0.175, -90.0, 0.0, -180.0, 75.0),
    (0.960, 0.000, 90.0, 0.0, -400.0, 400.0),
    (0.000, 0.000, -90.0, 0.0, -125.0, 120.0),
    (0.135, 0.000, 0.0, 180.0, -400.0, 400.0),
)

#: Rated axis speeds, deg/s (ABB product specification, IRB 4600-60/2.05).
RATED_SPEED_DEG_S: tuple[float, ...] = (175.0, 175.0, 175.0, 250.0, 250.0, 360.0)


def links() -> tuple[DHLink, ...]:
    """The DH rows of the IRB 4600, in radians and metres."""
    return tuple(
        DHLink(d, a, alpha * _DEG, offset * _DEG, (lo * _DEG, hi * _DEG))
        for d, a, alpha, offset, lo, hi in DH_TABLE
    )


def irb4600(base: np.ndarray | None = None) -> DHRobot:
    """The IRB 4600-60/2.05 kinematic model.

    Parameters
    ----------
    base : (4, 4) array_like, optional
        Pose of the robot's base frame in the world (m); identity by default.

    Returns
    -------
    DHRobot
        ``fkine(q) -> (4, 4)`` (or ``(..., 4, 4)`` for ``q`` of shape ``(..., 6)``),
        ``ikine(T) -> (k, 6)``: every analytic solution inside the joint limits, rad
        (see :mod:`servocell.robots.ikine`), ``jacobian(q) -> (6, 6)``.
    """
    base = np.eye(4) if base is None else as_array("base", base, (4, 4))
    return DHRobot(links(), name="ABB IRB 4600-60/2.05", base=base)
