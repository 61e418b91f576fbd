"""The ranges a robot file's values get: those of the same values written in a cell.

A robot file (a DH table or a URDF) holds link lengths, masses, inertias and joint
limits; the cell file holds the same kinds of value inline, with ranges declared
once in :mod:`servocell.cell.model`. They are read from there, so a value from a
file is held to the range it would have inline:

- lengths (a DH ``d_m`` / ``a_m``, a URDF joint ``<origin xyz>``, a centre of
  mass): within a robot base position's range (``tool_robot.base_xyz_m``), m;
- masses: positive and at most :data:`LINK_MASS_KG` (no cell field holds a link's
  mass: a payload's 500 kg is lighter than the base or arm of a large industrial
  robot, so the bound is 100 t, above any robot's link, and only stops nonsense);
- joint limits: within ``tool_robot.joint_limits_deg``'s range, deg (a prismatic
  joint's in metres within the length range);
- origin angles (a URDF ``<origin rpy>``): within a base orientation's range
  (``tool_robot.base_rpy_deg``), deg;
- principal moments of inertia: at most the largest mass at the largest length
  (:data:`INERTIA_KG_M2`), besides being physical
  (:class:`~servocell.robots.dynamic_params.LinkInertia`).
"""

from __future__ import annotations

import math

from servocell.cell import model as _m
from servocell.cell.quantity import Range, declared_range
from servocell.errors import InputError

#: Range of a length, m (as a robot base position).
LENGTH_M = declared_range(_m.ToolRobot, "base_xyz_m", "tool_robot")
#: Range of a link mass, kg (no inline field: see the module docstring; > 0 too).
MASS_KG = Range(0.0, 1e5, unit="kg", source="a link: 100 t at most")
#: Range of a revolute joint limit, deg (as tool_robot.joint_limits_deg).
JOINT_LIMIT_DEG = declared_range(_m.ToolRobot, "joint_limits_rad", "tool_robot")
#: Range of an angle of an origin's roll-pitch-yaw, deg (as tool_robot.base_rpy_deg).
ANGLE_DEG = declared_range(_m.ToolRobot, "base_rpy_rad", "tool_robot")
#: Largest principal moment of inertia, kg m^2: the largest mass at the largest length.
INERTIA_KG_M2 = MASS_KG.hi * max(abs(LENGTH_M.lo), abs(LENGTH_M.hi)) ** 2
#: A rating or a loss (effort, velocity, damping, friction): finite and not negative.
NON_NEGATIVE = Range(0.0, math.inf)


def within(field: str, value: float, bounds: Range) -> float:
    """``value`` as a float if finite and within ``bounds``, else an :class:`InputError`.

    Parameters
    ----------
    field : str
        What the error names (file and key).
    value : float
        In ``bounds.unit``.
    bounds : Range
    """
    if not (math.isfinite(value) and value in bounds):
        raise InputError(field, f"a finite number {bounds.describe()}", value)
    return float(value)
