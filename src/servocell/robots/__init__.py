"""Robot models: Denavit-Hartenberg kinematics, inverse kinematics, calibration, data.

Built-in robots: :func:`irb4600` and :func:`ur5`; a user's robot from a DH table
(:func:`load_dh_table`) or a URDF/xacro file (:func:`load_urdf`); by name or file:
:func:`load_robot`. Every stage takes any of them through one interface,
:class:`Robot` (:mod:`servocell.robots.interface`). :func:`ikine_all` gives every
inverse-kinematics solution and says how it found them.
"""

from servocell.robots.catalog import load_robot
from servocell.robots.dh import DHLink, DHRobot, dh_transform
from servocell.robots.dh_file import load_dh_table, parse_dh_table
from servocell.robots.ik_solutions import IKSolutions, ikine_all, ikine_multistart
from servocell.robots.ikine import analytic_geometry, ikine_analytic, ikine_numeric

# (ikine_ur itself is not re-exported: it would shadow its module servocell.robots.ikine_ur)
from servocell.robots.ikine_ur import ur_geometry
from servocell.robots.interface import Robot
from servocell.robots.jacobian import geometric_jacobian
from servocell.robots.models.irb4600 import irb4600
from servocell.robots.models.ur5 import ur5
from servocell.robots.urdf import URDFRobot, load_urdf

__all__ = [
    "DHLink",
    "DHRobot",
    "IKSolutions",
    "Robot",
    "URDFRobot",
    "analytic_geometry",
    "dh_transform",
    "geometric_jacobian",
    "ikine_all",
    "ikine_analytic",
    "ikine_multistart",
    "ikine_numeric",
    "irb4600",
    "load_dh_table",
    "load_robot",
    "load_urdf",
    "parse_dh_table",
    "ur5",
    "ur_geometry",
]
