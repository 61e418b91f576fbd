"""A DH table, with optional link inertias and drives, from a TOML file or a dict.

The format (angles in degrees, lengths in metres, as in the configuration files)::

    name = "my arm"            # optional
    [[joint]]                  # one table per joint, base to flange
    d_m = 0.089159
    a_m = 0.0
    alpha_deg = 90.0
    offset_deg = 0.0           # optional: theta = q + offset
    limits_deg = [-360, 360]   # optional, default [-180, 180]
    # dynamics, optional, but then for every joint:
    mass_kg = 3.7
    com_m = [0.0, -0.02561, 0.00193]          # in the joint's DH link frame
    inertia_kg_m2 = [0.01, 0.01, 0.007]       # about the com: [Ixx, Iyy, Izz],
                                              # [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] or 3 x 3
    gear_ratio = 101.0                        # optional drive data
    rotor_inertia_kg_m2 = 1.9e-4
    motor_damping_nm_s_rad = 1e-3
    rated_torque_nm = 150.0
    rated_speed_deg_s = 180.0

Every bad value raises :class:`~servocell.errors.InputError` naming the file and the
key, e.g. ``arm.toml: joint[2].alpha_deg: expected a finite number, got 'ninety'``.
Values get the ranges the same kinds of value have in a cell file
(:mod:`servocell.robots.file_ranges`): ``d_m``, ``a_m`` and ``com_m`` those of a
length, ``alpha_deg`` and ``offset_deg`` of an angle, ``limits_deg`` of
``joint_limits_deg``, ``mass_kg`` of a mass (and > 0), the inertia's principal
moments at most :data:`~servocell.robots.file_ranges.INERTIA_KG_M2`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from servocell.errors import InputError
from servocell.io import read_toml
from servocell.robots.dh import DHLink, DHRobot
from servocell.robots.dynamics import Actuator, DynamicParams, LinkInertia
from servocell.robots.file_ranges import (
    ANGLE_DEG,
    INERTIA_KG_M2,
    JOINT_LIMIT_DEG,
    LENGTH_M,
    MASS_KG,
    within,
)

_KIN = ("d_m", "a_m", "alpha_deg", "offset_deg", "limits_deg")
_DYN = ("mass_kg", "com_m", "inertia_kg_m2")
_DRIVE = (
    "gear_ratio",
    "rotor_inertia_kg_m2",
    "motor_damping_nm_s_rad",
    "rated_torque_nm",
    "rated_speed_deg_s",
)


#: The range of each key with an inline equivalent.
_RANGE = {
    "d_m": LENGTH_M,
    "a_m": LENGTH_M,
    "com_m": LENGTH_M,
    "alpha_deg": ANGLE_DEG,
    "offset_deg": ANGLE_DEG,
    "limits_deg": JOINT_LIMIT_DEG,
    "mass_kg": MASS_KG,
}


def _num(where: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(f"{where}.{key}", "a finite number", value)
    if key in _RANGE:
        within(f"{where}.{key}", value, _RANGE[key])
    return float(value)


def _rated(where: str, key: str, j: Mapping[str, Any], scale: float) -> float:
    """A rating (absent: inf, unrated), times ``scale``."""
    return _num(where, key, j[key]) * scale if key in j else math.inf


#: The dynamics classes' argument names -> this file format's keys.
_FILE_KEY = {
    "mass": "mass_kg",
    "com": "com_m",
    "inertia": "inertia_kg_m2",
    "gear_ratio": "gear_ratio",
    "rotor_inertia": "rotor_inertia_kg_m2",
    "motor_damping": "motor_damping_nm_s_rad",
    "rated_torque": "rated_torque_nm",
    "rated_speed": "rated_speed_deg_s",
}


def _vec(where: str, key: str, value: Any, sizes: tuple[int, ...]) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{where}.{key}", f"a list of {sizes} numbers", value) from None
    if arr.shape not in [(k,) for k in sizes] + ([(3, 3)] if 9 in sizes else []):
        raise InputError(f"{where}.{key}", f"a list of {' or '.join(map(str, sizes))}", value)
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{where}.{key}", "finite numbers", value)
    if key in _RANGE:
        for k, v in enumerate(arr.ravel()):
            within(f"{where}.{key}[{k}]", float(v), _RANGE[key])
    return arr


def _inertia(where: str, value: Any) -> np.ndarray:
    arr = _vec(where, "inertia_kg_m2", value, (3, 6, 9))
    if arr.shape == (3,):
        tensor = np.diag(arr)
    elif arr.shape == (6,):
        ixx, iyy, izz, ixy, ixz, iyz = arr
        tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    else:
        tensor = arr.reshape(3, 3)
    # physical (PSD, triangle inequality) is LinkInertia's check; the magnitude is here
    largest = float(np.abs(tensor).max())
    if largest > INERTIA_KG_M2:
        raise InputError(
            f"{where}.inertia_kg_m2", f"moments of at most {INERTIA_KG_M2:g} kg m^2", largest
        )
    return tensor


def parse_dh_table(
    data: Mapping[str, Any], source: str = "dh"
) -> tuple[DHRobot, DynamicParams | None]:
    """A DH robot (and its dynamic parameters, when every joint has them) from a dict.

    Parameters
    ----------
    data : mapping
        As read from the TOML format of this module's docstring.
    source : str
        Prefix of the error messages' field (the file name).

    Returns
    -------
    robot : DHRobot
    params : DynamicParams or None
        ``None`` when no joint gives ``mass_kg``.
    """
    if not isinstance(data, Mapping):
        raise InputError(source, "a table with [[joint]] entries", type(data).__name__)
    unknown = set(data) - {"name", "joint"}
    if unknown:
        raise InputError(f"{source}: {sorted(unknown)[0]}", "one of name, joint", "an unknown key")
    joints = data.get("joint")
    if (
        not isinstance(joints, list)
        or not joints
        or not all(isinstance(j, Mapping) for j in joints)
    ):
        raise InputError(f"{source}: joint", "one or more [[joint]] tables", joints)
    name = data.get("name", Path(source).stem)
    if not isinstance(name, str):
        raise InputError(f"{source}: name", "a string", name)
    links, inertias, drives = [], [], []
    for i, j in enumerate(joints, start=1):
        where = f"{source}: joint[{i}]"
        extra = set(j) - set(_KIN) - set(_DYN) - set(_DRIVE)
        if extra:
            key = sorted(extra)[0]
            raise InputError(f"{where}.{key}", f"one of {', '.join(_KIN + _DYN + _DRIVE)}", key)
        for key in ("d_m", "a_m", "alpha_deg"):
            if key not in j:
                raise InputError(f"{where}.{key}", "a value (the key is required)", "nothing")
        lim = _vec(where, "limits_deg", j.get("limits_deg", [-180.0, 180.0]), (2,))
        if not lim[0] < lim[1]:
            raise InputError(
                f"{where}.limits_deg", "[lower, upper] with lower < upper", lim.tolist()
            )
        links.append(
            DHLink(
                _num(where, "d_m", j["d_m"]),
                _num(where, "a_m", j["a_m"]),
                math.radians(_num(where, "alpha_deg", j["alpha_deg"])),
                math.radians(_num(where, "offset_deg", j.get("offset_deg", 0.0))),
                (math.radians(lim[0]), math.radians(lim[1])),
            )
        )
        if "mass_kg" in j:
            try:
                inertias.append(
                    LinkInertia(
                        _num(where, "mass_kg", j["mass_kg"]),
                        _vec(where, "com_m", j.get("com_m", [0.0, 0.0, 0.0]), (3,)),
                        _inertia(where, j.get("inertia_kg_m2", [0.0, 0.0, 0.0])),
                    )
                )
                drives.append(
                    Actuator(
                        _num(where, "gear_ratio", j.get("gear_ratio", 1.0)),
                        _num(where, "rotor_inertia_kg_m2", j.get("rotor_inertia_kg_m2", 0.0)),
                        _num(
                            where, "motor_damping_nm_s_rad", j.get("motor_damping_nm_s_rad", 0.0)
                        ),
                        _rated(where, "rated_torque_nm", j, 1.0),
                        _rated(where, "rated_speed_deg_s", j, math.pi / 180.0),
                    )
                )
            except InputError as err:
                if err.field.startswith(where):
                    raise
                key = _FILE_KEY.get(err.field, err.field)
                raise InputError(f"{where}.{key}", err.expected, err.got) from None
    robot = DHRobot(tuple(links), name=name, source=source)
    if not inertias:
        return robot, None
    if len(inertias) != len(links):
        missing = next(i for i, j in enumerate(joints, start=1) if "mass_kg" not in j)
        raise InputError(
            f"{source}: joint[{missing}].mass_kg",
            "dynamics for every joint or for none",
            "nothing",
        )
    return robot, DynamicParams(tuple(inertias), tuple(drives))


def load_dh_table(path: Path | str) -> tuple[DHRobot, DynamicParams | None]:
    """Read a DH table (TOML, see the module docstring) into a robot and its dynamics.

    Returns
    -------
    robot : DHRobot
    params : DynamicParams or None
        ``None`` when the file gives no masses.
    """
    path = Path(path)
    robot, params = parse_dh_table(read_toml(path, str(path)), str(path.name))
    return dataclasses.replace(robot, source=str(path)), params
