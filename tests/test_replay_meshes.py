"""A URDF robot's shapes in the 3-D replay (servocell.replay_meshes).

The reference for where each shape sits is Pinocchio's own geometry model of the same
URDF (``buildGeomFromUrdf`` and ``updateGeometryPlacements``), read independently of
the module's URDF parsing.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import trimesh

from servocell import replay
from servocell.io import to_jsonable
from servocell.replay_meshes import MAX_TRIANGLES, robot_shapes
from servocell.robots.urdf import load_urdf

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "examples" / "robots" / "example-robot-data"
UR5 = ROOT / "examples" / "robots" / "ur5" / "ur5_robot.urdf"


def _base() -> np.ndarray:
    T = np.eye(4)
    c, s = math.cos(0.7), math.sin(0.7)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = [1.2, -0.3, 0.4]
    return T


def test_ur5_shapes_sit_where_pinocchio_places_its_collision_geometry():
    robot = load_urdf(UR5, base=_base())
    drawn = robot_shapes(robot)
    # the visual COLLADA meshes are not shipped: every link falls back to its collision mesh
    assert len(drawn.shapes) == 7
    assert all("drawn with its collision mesh" in n for n in drawn.notes)
    model = pin.buildModelFromUrdf(str(UR5))
    geom = pin.buildGeomFromUrdf(
        model, str(UR5), pin.GeometryType.COLLISION, package_dirs=[str(PACKAGE.parent)]
    )
    data, gdata = model.createData(), pin.GeometryData(geom)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-3, 3, robot.n)
        pin.forwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, geom, gdata)
        frames = replay.chain_frames(robot, q)
        for shape in drawn.shapes:
            k = next(i for i, g in enumerate(geom.geometryObjects) if g.name == f"{shape.link}_0")
            expected = _base() @ gdata.oMg[k].homogeneous
            got = frames[shape.frame] @ shape.placement
            np.testing.assert_allclose(got, expected, atol=1e-12)
    # the vertices are the mesh file's, as Pinocchio's loader names it
    first = drawn.shapes[0]
    mesh = trimesh.load(geom.geometryObjects[0].meshPath, force="mesh", process=False)
    np.testing.assert_allclose(first.vertices, mesh.vertices, atol=1e-12)


def _urdf(tmp_path: Path, visuals: str, name: str = "r.urdf") -> Path:
    text = f"""<robot name="r">
  <material name="red"><color rgba="1 0 0 1"/></material>
  <link name="base">{visuals}</link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.5"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
  <link name="l1"><inertial><mass value="1"/>
    <inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
</robot>"""
    path = tmp_path / name
    path.write_text(text)
    return path


def test_solids_have_the_urdf_sizes_and_colours(tmp_path):
    path = _urdf(
        tmp_path,
        '<visual><origin xyz="0.1 0 0"/><geometry><box size="0.2 0.4 0.6"/></geometry>'
        '<material name="red"/></visual>'
        '<visual><geometry><cylinder radius="0.05" length="0.3"/></geometry>'
        '<material name="x"><color rgba="0 0 1 1"/></material></visual>'
        '<visual><geometry><sphere radius="0.07"/></geometry></visual>',
    )
    drawn = robot_shapes(load_urdf(path))
    box, cyl, sph = drawn.shapes
    np.testing.assert_allclose(np.ptp(box.vertices, axis=0), [0.2, 0.4, 0.6], atol=1e-12)
    np.testing.assert_allclose(box.placement[:3, 3], [0.1, 0, 0], atol=1e-12)
    assert box.colour == (1.0, 0.0, 0.0) and cyl.colour == (0.0, 0.0, 1.0)
    np.testing.assert_allclose(np.ptp(cyl.vertices, axis=0)[2], 0.3, atol=1e-12)
    radii = np.linalg.norm(sph.vertices, axis=1)
    np.testing.assert_allclose(radii, 0.07, rtol=1e-9)
    assert {box.source, cyl.source, sph.source} == {"box", "cylinder", "sphere"}


def test_a_large_mesh_is_simplified_to_the_budget_and_keeps_its_shape(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=7, radius=0.25)  # 327,680 triangles
    sphere.export(tmp_path / "ball.stl")
    path = _urdf(tmp_path, '<visual><geometry><mesh filename="ball.stl"/></geometry></visual>')
    drawn = robot_shapes(load_urdf(path))
    (ball,) = drawn.shapes
    assert len(ball.faces) <= MAX_TRIANGLES
    assert any("simplified from 327,680" in n for n in drawn.notes)
    radii = np.linalg.norm(ball.vertices, axis=1)
    assert np.all(np.abs(radii - 0.25) < 0.25 * 0.01)


def test_a_mesh_outside_the_urdf_folder_is_not_read(tmp_path):
    secret = tmp_path / "secret"
    secret.mkdir()
    trimesh.creation.box().export(secret / "box.stl")
    inner = tmp_path / "robot"
    inner.mkdir()
    path = _urdf(
        inner,
        '<visual><geometry><mesh filename="../secret/box.stl"/></geometry></visual>'
        f'<visual><geometry><mesh filename="file://{secret}/box.stl"/></geometry></visual>'
        '<visual><geometry><mesh filename="/etc/passwd.stl"/></geometry></visual>'
        '<visual><geometry><mesh filename="http://example.com/a.stl"/></geometry></visual>',
    )
    drawn = robot_shapes(load_urdf(path))
    assert drawn.shapes == ()
    assert len(drawn.notes) == 4
    assert sum("outside the URDF's folder" in n for n in drawn.notes) == 3
    assert "not a package:// or file path" in drawn.notes[3]


def test_unreadable_or_missing_meshes_leave_the_robot_as_solids(tmp_path):
    (tmp_path / "bad.stl").write_bytes(b"solid x\nfacet normal nan\n")
    path = _urdf(
        tmp_path,
        '<visual><geometry><mesh filename="bad.stl"/></geometry></visual>'
        '<visual><geometry><mesh filename="package://nowhere/a.stl"/></geometry></visual>',
    )
    drawn = robot_shapes(load_urdf(path))
    assert drawn.shapes == () and len(drawn.notes) == 2
    assert "package 'nowhere' not found" in drawn.notes[1]


def _record_with_shapes() -> dict:
    robot = load_urdf(UR5)
    rec = replay._robot_record(robot, np.zeros(6), "tool robot")
    return json.loads(json.dumps(replay._rounded(to_jsonable(rec, "r"))))


def test_check_replay_refuses_shapes_that_cannot_be_drawn():
    rec = _record_with_shapes()
    assert len(rec["shapes"]) == 7
    bad = [
        ("faces", lambda s: s["faces"].__setitem__(0, 10**6), "not indices"),
        ("vertices", lambda s: s["vertices"].__setitem__(0, "x"), "not an array"),
        ("colour", lambda s: s.__setitem__("colour", [2, 0, 0]), "RGB outside"),
        ("frame", lambda s: s.__setitem__("frame", 1.5), "not a whole number"),
    ]
    for _, spoil, message in bad:
        shape = json.loads(json.dumps(rec["shapes"][0]))
        spoil(shape)
        with pytest.raises(replay.ReplayError, match=message):
            replay._check_shapes([shape], "robots.tool")
