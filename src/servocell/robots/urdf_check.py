"""A URDF text checked as data before Pinocchio reads it.

Pinocchio's parser runs nothing, but it replaces what it cannot use (a NaN inertia
becomes zero) and accepts any magnitude. :func:`check_urdf_text` therefore reads the
values the toolkit uses itself, with :mod:`xml.etree.ElementTree`, and refuses,
naming the file, the link or joint and the attribute:

- a text over :data:`MAX_URDF_BYTES`, a ``<!DOCTYPE`` or ``<!ENTITY`` declaration
  (entity expansion: a URDF needs none) and elements nested over :data:`MAX_DEPTH`
  deep (a URDF is a few levels deep);
- non-numbers and non-finite numbers in ``<origin xyz rpy>``, ``<mass value>``,
  ``<inertia ixx..izz>``, ``<axis xyz>``, ``<limit lower upper effort velocity>``
  and ``<dynamics damping friction>``;
- values outside the ranges the same values have in a cell file
  (:mod:`servocell.robots.file_ranges`): lengths, masses, joint limits (with
  lower < upper), inertias (physical and at most :data:`~servocell.robots.
  file_ranges.INERTIA_KG_M2`), angles of an origin within a base orientation's range.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

from servocell.errors import Described, InputError
from servocell.robots.dynamic_params import check_inertia
from servocell.robots.file_ranges import (
    ANGLE_DEG,
    INERTIA_KG_M2,
    JOINT_LIMIT_DEG,
    LENGTH_M,
    MASS_KG,
    NON_NEGATIVE,
    within,
)

#: Largest robot file read, bytes (32 MiB; a URDF without meshes is kilobytes).
MAX_URDF_BYTES = 32 << 20
#: Deepest element nesting accepted (a URDF's is under 10).
MAX_DEPTH = 64
#: Most joints that move (not ``fixed``): Pinocchio's data for a chain grows faster
#: than its length (measured: 64 joints ~20 MB, 300 joints 2.7 GB, 1,000 joints over
#: 20 GB, 10,000 a stack overflow in its parser), and a robot arm has 6 or 7.
MAX_MOVING_JOINTS = 64
#: Most links, and most joints of any type (fixed frames included).
MAX_LINKS = 512


def _root(text: str, source: str) -> ET.Element:
    if len(text) > MAX_URDF_BYTES:
        raise InputError(
            source, f"a URDF of at most {MAX_URDF_BYTES >> 20} MiB", f"{len(text):,} characters"
        )
    if "<!DOCTYPE" in text or "<!ENTITY" in text:
        raise InputError(
            source,
            "a URDF without <!DOCTYPE> or <!ENTITY> declarations (entities are refused)",
            Described("a declaration"),
        )
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        line, col = exc.position
        raise InputError(
            source,
            "a well-formed URDF (XML)",
            Described(f"an XML error at line {line}, column {col}"),
        ) from None
    stack = [(root, 1)]
    while stack:  # iterative: the depth check itself must not recurse
        node, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise InputError(
                source, f"elements nested at most {MAX_DEPTH} deep", Described(f"over {MAX_DEPTH}")
            )
        stack.extend((child, depth + 1) for child in node)
    if root.tag != "robot":
        raise InputError(
            source, "a URDF (a <robot> root element)", Described(f"<{root.tag[:40]}>")
        )
    return root


def _number(field: str, node: ET.Element, attr: str, default: float | None) -> float:
    raw = node.get(attr)
    if raw is None:
        if default is None:
            raise InputError(field, "a value (the attribute is required)", "nothing")
        return default
    try:
        value = float(raw)
    except ValueError:
        raise InputError(field, "a number", raw[:40]) from None
    if not math.isfinite(value):
        raise InputError(field, "a finite number", raw[:40])
    return value


def _vector(field: str, node: ET.Element | None, attr: str) -> np.ndarray:
    raw = None if node is None else node.get(attr)
    if raw is None:
        return np.zeros(3)
    parts = raw.split()
    try:
        values = np.array([float(p) for p in parts])
    except ValueError:
        raise InputError(field, "three numbers", raw[:60]) from None
    if values.shape != (3,):
        raise InputError(field, "three numbers", raw[:60])
    if not np.all(np.isfinite(values)):
        raise InputError(field, "three finite numbers", raw[:60])
    return values


def _origin(where: str, node: ET.Element) -> None:
    origin = node.find("origin")
    for k, v in enumerate(_vector(f"{where}: <origin xyz>", origin, "xyz")):
        within(f"{where}: <origin xyz>[{k}]", v, LENGTH_M)
    for k, v in enumerate(_vector(f"{where}: <origin rpy>", origin, "rpy")):
        within(f"{where}: <origin rpy>[{k}]", math.degrees(v), ANGLE_DEG)


def _inertial(where: str, link: ET.Element) -> None:
    inertial = link.find("inertial")
    if inertial is None:
        return
    _origin(f"{where} <inertial>", inertial)
    mass = inertial.find("mass")
    if mass is not None:
        within(
            f"{where}: <mass value>",
            _number(f"{where}: <mass value>", mass, "value", None),
            MASS_KG,
        )
    tensor = inertial.find("inertia")
    if tensor is None:
        return
    i = {
        k: _number(f"{where}: <inertia {k}>", tensor, k, 0.0)
        for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    }
    matrix = np.array(
        [
            [i["ixx"], i["ixy"], i["ixz"]],
            [i["ixy"], i["iyy"], i["iyz"]],
            [i["ixz"], i["iyz"], i["izz"]],
        ]
    )
    moments = check_inertia(f"{where}: <inertia>", matrix)
    if moments.max() > INERTIA_KG_M2:
        raise InputError(
            f"{where}: <inertia>",
            f"principal moments of at most {INERTIA_KG_M2:g} kg m^2",
            float(moments.max()),
        )


def _joint(where: str, joint: ET.Element) -> None:
    _origin(where, joint)
    axis = _vector(f"{where}: <axis xyz>", joint.find("axis"), "xyz")
    if joint.find("axis") is not None and not np.linalg.norm(axis) > 0.0:
        raise InputError(f"{where}: <axis xyz>", "a non-zero axis", axis.tolist())
    limit = joint.find("limit")
    if limit is not None:
        prismatic = joint.get("type") == "prismatic"
        lower, upper = (
            _number(f"{where}: <limit {k}>", limit, k, 0.0) for k in ("lower", "upper")
        )
        for k, v in (("lower", lower), ("upper", upper)):
            if prismatic:
                within(f"{where}: <limit {k}>", v, LENGTH_M)
            else:
                within(f"{where}: <limit {k}>", math.degrees(v), JOINT_LIMIT_DEG)
        if "lower" in limit.attrib and "upper" in limit.attrib and not lower < upper:
            raise InputError(f"{where}: <limit>", "lower < upper", [lower, upper])
        for k in ("effort", "velocity"):
            within(
                f"{where}: <limit {k}>",
                _number(f"{where}: <limit {k}>", limit, k, 0.0),
                NON_NEGATIVE,
            )
    dynamics = joint.find("dynamics")
    if dynamics is not None:
        for k in ("damping", "friction"):
            within(
                f"{where}: <dynamics {k}>",
                _number(f"{where}: <dynamics {k}>", dynamics, k, 0.0),
                NON_NEGATIVE,
            )


def check_urdf_text(text: str, source: str) -> None:
    """Refuse a URDF whose values the toolkit would use out of range (see the module).

    Parameters
    ----------
    text : str
        The URDF (a plain file's text, or a xacro file's expansion).
    source : str
        The file, which every error names first.

    Raises
    ------
    InputError
        Naming the file, the link or joint and the attribute.
    """
    root = _root(text, source)
    # the robot's own links and joints: <gazebo>, <transmission> and other extensions
    # hold elements of the same names in other formats (SDF axes, joint references)
    links, joints = root.findall("link"), root.findall("joint")
    moving = [j for j in joints if j.get("type") != "fixed"]
    for what, items, most in (
        ("links", links, MAX_LINKS),
        ("joints", joints, MAX_LINKS),
        ("joints that move", moving, MAX_MOVING_JOINTS),
    ):
        if len(items) > most:
            raise InputError(source, f"a robot of at most {most} {what}", len(items))
    for link in links:
        _inertial(f"{source}: link {link.get('name', '?')[:60]}", link)
    for joint in joints:
        _joint(f"{source}: joint {joint.get('name', '?')[:60]}", joint)
