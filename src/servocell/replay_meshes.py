"""A URDF robot's own shapes for the 3-D replay: its ``<visual>`` meshes and solids.

The replay (:mod:`servocell.replay`) draws a robot from the world frames of its chain.
For a URDF robot those frames are Pinocchio's joint frames, and each ``<link>`` hangs
on one of them (through the fixed joints between) with the placement Pinocchio keeps
as the link's body frame. Each of the link's ``<visual>`` elements is then one shape
at ``frame placement x visual origin`` in its joint's frame; the viewer only composes
that with the frame of the instant.

What is read
------------
- ``<mesh filename scale>``: STL, OBJ, PLY, OFF and GLB files, and COLLADA (DAE), through
  trimesh (pycollada for DAE). ``package://pkg/...`` resolves in the package folders
  the user gives, else in a folder named ``pkg`` beside the URDF's folder or beside
  one of its ancestors (as ROS finds an installed package); a plain path resolves
  against the URDF's folder. A mesh must lie in the URDF's folder or in a package
  folder found so: a robot file is data, and it does not get to have any other file
  on the machine read into the report.
- ``<box size>``, ``<cylinder radius length>``, ``<sphere radius>`` as triangle solids.
- ``<material>`` colours, inline or by name from the file's top-level materials.

A link whose visual mesh does not resolve (a description shipped without its
visual meshes is common) is drawn with its ``<collision>`` mesh when that one
resolves. Where nothing resolves the robot is drawn as solids along its chain, as a
DH robot is; every shape left out is said in the notes, with the reason.

Size
----
A robot's shapes are simplified (quadric decimation, fast-simplification through
trimesh) to at most :data:`MAX_TRIANGLES` triangles in all, each mesh in proportion
to its size, so that a report stays a few MB; vertices are rounded to 10 um.
"""

from __future__ import annotations

import io
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from servocell import transforms as tr
from servocell.io import read_regular
from servocell.robots.urdf_check import MAX_URDF_BYTES

__all__ = [
    "MAX_MESH_BYTES",
    "MAX_TRIANGLES",
    "MeshShape",
    "RobotShapes",
    "robot_shapes",
]

#: Triangles per robot at most, after simplification.
MAX_TRIANGLES = 40_000
#: A mesh file larger than this is not read (the robot is drawn without it).
MAX_MESH_BYTES = 64 << 20
#: Triangles of one mesh as read, at most (a larger one is left out, not simplified).
MAX_TRIANGLES_READ = 2_000_000
_FORMATS = {".stl", ".obj", ".ply", ".off", ".glb", ".dae"}
_CYLINDER_SEGMENTS = 24


@dataclass(frozen=True)
class MeshShape:
    """One drawn shape of a robot link.

    Attributes
    ----------
    frame : int
        Index in the replay's chain frames: 0 the robot's base frame, ``j`` the frame
        of moving joint ``j`` (1-based, base to tip).
    placement : (4, 4) ndarray
        The shape's frame in that chain frame, m.
    vertices : (V, 3) ndarray
        Vertices in the shape's frame, m (the URDF's ``scale`` applied).
    faces : (F, 3) ndarray of int
        Triangles, indices into ``vertices``.
    colour : (3,) tuple of float
        RGB in [0, 1].
    link : str
        The URDF link it belongs to.
    source : str
        The mesh file it came from, or ``box`` / ``cylinder`` / ``sphere``.
    """

    frame: int
    placement: np.ndarray
    vertices: np.ndarray
    faces: np.ndarray
    colour: tuple[float, float, float]
    link: str
    source: str


@dataclass(frozen=True)
class RobotShapes:
    """A robot's shapes and what was left out.

    Attributes
    ----------
    shapes : tuple of MeshShape
        Empty when the robot is to be drawn as solids along its chain.
    notes : tuple of str
        One line per shape left out or simplified, with the reason.
    """

    shapes: tuple[MeshShape, ...]
    notes: tuple[str, ...]


_GREY = (0.7, 0.7, 0.7)


def _floats(text: str | None, n: int, default: tuple[float, ...]) -> tuple[float, ...]:
    if text is None:
        return default
    try:
        values = tuple(float(x) for x in text.split())
    except ValueError:
        return default
    if len(values) != n or not all(math.isfinite(v) for v in values):
        return default
    return values


def _origin(element: ET.Element | None) -> np.ndarray:
    if element is None:
        return np.eye(4)
    xyz = _floats(element.get("xyz"), 3, (0.0, 0.0, 0.0))
    rpy = _floats(element.get("rpy"), 3, (0.0, 0.0, 0.0))
    # URDF's fixed-axis roll, pitch, yaw: R = Rz(yaw) Ry(pitch) Rx(roll)
    R = tr.rotz(rpy[2]) @ tr.roty(rpy[1]) @ tr.rotx(rpy[0])
    return tr.homogeneous(R, np.array(xyz))


def _colour(material: ET.Element | None, named: dict[str, tuple[float, float, float]]):
    if material is None:
        return _GREY
    colour = material.find("color")
    if colour is not None:
        rgba = _floats(colour.get("rgba"), 4, (*_GREY, 1.0))
        return tuple(float(np.clip(c, 0.0, 1.0)) for c in rgba[:3])
    return named.get(material.get("name", ""), _GREY)


class _Resolver:
    """Where a URDF's mesh file names point, confined to the URDF's and packages' folders."""

    def __init__(self, urdf: Path, packages: dict[str, Path]) -> None:
        self.folder = urdf.resolve().parent
        self.packages = {k: Path(v).resolve() for k, v in packages.items()}
        self.roots = [self.folder, *self.packages.values()]

    def _package(self, name: str) -> Path | None:
        if name in self.packages:
            return self.packages[name]
        for folder in (self.folder, *self.folder.parents):
            if folder.name == name:
                return folder
            if (folder / name).is_dir():
                return folder / name
        return None

    def __call__(self, filename: str) -> tuple[Path | None, str]:
        """The mesh file, or None and why not."""
        if filename.startswith("package://"):
            name, _, rest = filename[len("package://") :].partition("/")
            root = self._package(name)
            if root is None:
                return None, f"package {name!r} not found beside the URDF"
            path, roots = root / rest, [*self.roots, root.resolve()]
        elif filename.startswith("file://"):
            path, roots = Path(filename[len("file://") :]), self.roots
        elif "://" in filename:
            return None, "not a package:// or file path"
        else:
            path, roots = self.folder / filename, self.roots
        real = path.resolve()
        if not any(real.is_relative_to(r) for r in roots):
            return None, "outside the URDF's folder and its packages"
        if real.suffix.lower() not in _FORMATS:
            return None, f"format {real.suffix or '(none)'} not read"
        if not real.is_file():
            return None, "no such file"
        return real, ""


def _load_mesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) and faces (F, 3) of one mesh file (all its parts, in its frame)."""
    import trimesh

    data = read_regular(path, MAX_MESH_BYTES)
    kind = path.suffix.lower().lstrip(".")
    loaded = trimesh.load(io.BytesIO(data), file_type=kind, force="mesh", process=False)
    v = np.asarray(loaded.vertices, float)
    f = np.asarray(loaded.faces, np.int64)
    if f.ndim != 2 or f.shape[1:] != (3,) or len(f) == 0:
        raise ValueError("no triangles")
    if len(f) > MAX_TRIANGLES_READ:
        raise ValueError(f"{len(f):,} triangles (at most {MAX_TRIANGLES_READ:,} are read)")
    if not np.all(np.isfinite(v)) or f.min() < 0 or f.max() >= len(v):
        raise ValueError("vertices not finite or faces out of range")
    return v, f


def _solid(geometry: ET.Element) -> tuple[np.ndarray, np.ndarray, str] | None:
    import trimesh

    box, cyl, sph = geometry.find("box"), geometry.find("cylinder"), geometry.find("sphere")
    if box is not None:
        size = _floats(box.get("size"), 3, (0.0, 0.0, 0.0))
        m = trimesh.creation.box(extents=size) if min(size) > 0 else None
        kind = "box"
    elif cyl is not None:
        r = _floats(cyl.get("radius"), 1, (0.0,))[0]
        h = _floats(cyl.get("length"), 1, (0.0,))[0]
        ok = r > 0 and h > 0
        m = (
            trimesh.creation.cylinder(radius=r, height=h, sections=_CYLINDER_SEGMENTS)
            if ok
            else None
        )
        kind = "cylinder"
    elif sph is not None:
        r = _floats(sph.get("radius"), 1, (0.0,))[0]
        m = trimesh.creation.icosphere(subdivisions=2, radius=r) if r > 0 else None
        kind = "sphere"
    else:
        return None
    if m is None:
        return None
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64), kind


def _shape_of(element: ET.Element, resolve: _Resolver):
    """(vertices, faces, source) of one <visual>/<collision>, or (None, reason)."""
    geometry = element.find("geometry")
    if geometry is None:
        return None, "no geometry"
    mesh = geometry.find("mesh")
    if mesh is None:
        solid = _solid(geometry)
        return (solid, "") if solid is not None else (None, "no drawable geometry")
    filename = mesh.get("filename", "")
    path, why = resolve(filename)
    if path is None:
        return None, f"{filename}: {why}"
    try:
        v, f = _load_mesh(path)
    except Exception as exc:  # trimesh and pycollada raise many kinds on a bad file
        return None, f"{filename}: not readable ({type(exc).__name__}: {str(exc)[:80]})"
    scale = _floats(mesh.get("scale"), 3, (1.0, 1.0, 1.0))
    return (v * np.asarray(scale), f, path.name), ""


def _link_frames(model) -> dict[str, tuple[int, np.ndarray]]:
    """Per URDF link: its chain frame index and its placement there (base folded out)."""
    import pinocchio as pin

    out = {}
    for frame in model.frames:
        if frame.type == pin.FrameType.BODY:
            out[frame.name] = (int(frame.parentJoint), frame.placement.homogeneous)
    return out


def _simplified(shapes: list[MeshShape], notes: list[str]) -> list[MeshShape]:
    total = sum(len(s.faces) for s in shapes)
    if total <= MAX_TRIANGLES:
        return shapes
    out = []
    for s in shapes:
        budget = max(12, int(len(s.faces) * MAX_TRIANGLES / total))
        if len(s.faces) <= budget:
            out.append(s)
            continue
        import trimesh

        m = trimesh.Trimesh(s.vertices, s.faces, process=False)
        small = m.simplify_quadric_decimation(face_count=budget)
        out.append(
            MeshShape(
                s.frame,
                s.placement,
                np.asarray(small.vertices, float),
                np.asarray(small.faces, np.int64),
                s.colour,
                s.link,
                s.source,
            )
        )
    kept = sum(len(s.faces) for s in out)
    notes.append(f"meshes simplified from {total:,} to {kept:,} triangles (report size)")
    return out


def robot_shapes(robot: Any, *, packages: dict[str, Path] | None = None) -> RobotShapes:
    """The shapes the replay draws for ``robot``: a URDF robot's links, or none.

    Parameters
    ----------
    robot : URDFRobot or DHRobot
        A DH robot, or a URDF robot from a ``*.xacro`` file (not read twice), gives
        no shapes: it is drawn as solids along its chain.
    packages : dict of str to path, optional
        Folders of the ROS packages named in ``package://`` mesh URIs.

    Returns
    -------
    RobotShapes
    """
    model, source = getattr(robot, "model", None), getattr(robot, "source", "")
    if model is None or not str(source).lower().endswith(".urdf"):
        return RobotShapes((), ())
    path = Path(source)
    try:
        root = ET.fromstring(read_regular(path, MAX_URDF_BYTES))
    except (OSError, ET.ParseError) as exc:
        return RobotShapes((), (f"{path.name}: not read again for its shapes ({exc})",))
    resolve = _Resolver(path, dict(packages or {}))
    named = {m.get("name", ""): _colour(m, {}) for m in root.findall("material") if m.get("name")}
    frames = _link_frames(model)
    base_inv = tr.invert(np.asarray(robot.base, float))
    shapes: list[MeshShape] = []
    notes: list[str] = []
    for link in root.findall("link"):
        name = link.get("name", "")
        if name not in frames:
            continue
        joint, placement = frames[name]
        if joint == 0:  # hung on the universe: Pinocchio folded the base in
            placement = base_inv @ placement
        visuals = link.findall("visual")
        for k, visual in enumerate(visuals):
            got, why = _shape_of(visual, resolve)
            if got is None:
                fallback = link.findall("collision")
                alt = _shape_of(fallback[k], resolve)[0] if k < len(fallback) else None
                if alt is None:
                    notes.append(f"link {name}: visual {k + 1} left out ({why})")
                    continue
                notes.append(f"link {name}: visual {k + 1} drawn with its collision mesh ({why})")
                got, element = alt, fallback[k]
            else:
                element = visual
            v, f, src = got
            shapes.append(
                MeshShape(
                    joint,
                    placement @ _origin(element.find("origin")),
                    v,
                    f,
                    _colour(visual.find("material"), named),
                    name,
                    src,
                )
            )
    if not shapes:
        return RobotShapes((), tuple(notes))
    return RobotShapes(tuple(_simplified(shapes, notes)), tuple(notes))
