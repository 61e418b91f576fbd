"""ABB IRB 4600-60/2.05 as data.

Geometry: ROS-Industrial ``abb_irb4600_support`` (``irb4600_60_205_macro.xacro``),
expressed in standard DH with ``theta_i = q_i + offset_i``. At ``q = 0`` the flange
is at (1.27, 0, 1.57) m. Joint limits from ABB's product specification.
"""

from __future__ import annotations

import numpy as np

from servocell.robots.dh import DHLink, DHRobot

_DEG = np.pi / 180.0

#: (d m, a m, alpha deg, offset deg, lower limit deg, upper limit deg)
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
    """The IRB 4600-60/2.05 kinematic model, optionally placed at ``base`` (4, 4) in the world."""
    return DHRobot(links(), name="ABB IRB 4600-60/2.05", base=np.eye(4) if base is None else base)
