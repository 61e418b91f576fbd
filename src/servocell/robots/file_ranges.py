"""The ranges a robot file's values get: those of the same values written in a cell.

A robot file (a DH table or a URDF) holds link lengths, masses, inertias and joint
limits; the cell file holds the same kinds of value inline, with ranges declared
once in :mod:`servocell.cell.model`. They are read from there, so a value from a
file is held to the range it would have inline:

- lengths (a DH ``d_m`` / ``a_m``, a URDF joint ``<origin xyz>``, a centre of
  mass): within a robot base position's range (``tool_robot.base_xyz_m``), m;
- masses: within the payload's range (``tool_robot.payload_kg``), and positive;
- joint limits: within ``tool_robot.joint_limits_deg``'s range, deg (a prismatic
  joint's in metres within the length range);
- origin angles (a URDF ``<origin rpy>``): within a base orientation's range
  (``tool_robot.base_rpy_deg``), deg;
- principal moments of inertia: at most the largest mass at the largest length
  (:data:`INERTIA_KG_M2`), besides being physical
  (:class:`~servocell.robots.dynamic_params.LinkInertia`).
"""

from __future__ import annotations

import dataclasses
import math

from servocell.cell import model as _m
from servocell.errors import InputError


def _inline(cls: type, name: str) -> tuple[float, float]:
    q = next(f for f in dataclasses.fields(cls) if f.name == name).metadata["quantity"]
    return float(q["ge"]), float(q["le"])


#: Range of a length, m (as a robot base position).
LENGTH_M = _inline(_m.ToolRobot, "base_xyz_m")
#: Range of a link mass, kg (as a payload; a link's must also be > 0).
MASS_KG = _inline(_m.ToolRobot, "payload_kg")
#: Range of a revolute joint limit, deg (as tool_robot.joint_limits_deg).
JOINT_LIMIT_DEG = _inline(_m.ToolRobot, "joint_limits_rad")
#: Range of an angle of an origin's roll-pitch-yaw, deg (as tool_robot.base_rpy_deg).
ANGLE_DEG = _inline(_m.ToolRobot, "base_rpy_rad")
#: Largest principal moment of inertia, kg m^2: the largest mass at the largest length.
INERTIA_KG_M2 = MASS_KG[1] * max(abs(v) for v in LENGTH_M) ** 2


def within(field: str, value: float, bounds: tuple[float, float], unit: str) -> float:
    """``value`` as a float if finite and within ``bounds``, else an :class:`InputError`.

    Parameters
    ----------
    field : str
        What the error names (file and key).
    value : float
    bounds : (float, float)
        Inclusive lower and upper bound, in ``unit``.
    unit : str
        Unit of ``value`` for the message.
    """
    lo, hi = bounds
    if not (math.isfinite(value) and lo <= value <= hi):
        raise InputError(field, f"a finite number within [{lo:g}, {hi:g}] {unit}".rstrip(), value)
    return float(value)
