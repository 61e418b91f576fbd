"""Robot models: Denavit-Hartenberg kinematics, inverse kinematics, calibration, data."""

from servocell.robots.dh import DHLink, DHRobot, dh_transform
from servocell.robots.ikine import analytic_geometry, ikine_analytic, ikine_numeric
from servocell.robots.jacobian import geometric_jacobian
from servocell.robots.models.irb4600 import irb4600

__all__ = [
    "DHLink",
    "DHRobot",
    "analytic_geometry",
    "dh_transform",
    "geometric_jacobian",
    "ikine_analytic",
    "ikine_numeric",
    "irb4600",
]
