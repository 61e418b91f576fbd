"""A camera on a robot flange: world points through the mounting to the image."""

import numpy as np
import pytest

from servocell import transforms as tf
from servocell.camera import (
    MountedCamera,
    PinholeCamera,
    StereoCamera,
    camera_pose,
    camera_to_world,
    world_to_camera,
)
from servocell.errors import InputError

T_WORLD_FLANGE = tf.homogeneous(tf.rotz(0.4) @ tf.roty(-0.3) @ tf.rotx(2.0), [1.27, 0.1, 1.57])
T_FLANGE_CAMERA = tf.homogeneous(tf.rotz(np.pi / 2), [0.0, 0.05, 0.12])


def test_world_camera_round_trip(points):
    world = camera_to_world(points, T_WORLD_FLANGE, T_FLANGE_CAMERA)
    np.testing.assert_allclose(
        world_to_camera(world, T_WORLD_FLANGE, T_FLANGE_CAMERA), points, atol=1e-14
    )


def test_world_to_camera_against_explicit_inverse(points):
    T_wc = T_WORLD_FLANGE @ T_FLANGE_CAMERA
    np.testing.assert_allclose(camera_pose(T_WORLD_FLANGE, T_FLANGE_CAMERA), T_wc)
    world = np.column_stack([points, np.ones(len(points))])
    ref = (np.linalg.inv(T_wc) @ world.T).T[:, :3]
    np.testing.assert_allclose(world_to_camera(points, T_WORLD_FLANGE, T_FLANGE_CAMERA), ref)


def test_mounted_camera_sees_a_point_on_its_axis():
    cam = PinholeCamera(800, 800, 320, 240)
    mounted = MountedCamera(cam, T_FLANGE_CAMERA)
    T_wc = mounted.pose(T_WORLD_FLANGE)
    target = T_wc[:3, 3] + 1.5 * T_wc[:3, 2]  # 1.5 m along the optical axis
    offset = target + 0.2 * T_wc[:3, 0]  # and 0.2 m along camera x (right)
    uv = mounted.project(np.array([target, offset]), T_WORLD_FLANGE)
    np.testing.assert_allclose(uv, [[320, 240], [320 + 800 * 0.2 / 1.5, 240]], atol=1e-9)
    assert mounted.in_view(np.array([target]), T_WORLD_FLANGE).all()


def test_mounted_stereo_returns_both_images(points):
    pair = StereoCamera(PinholeCamera(800, 800, 320, 240), 0.1)
    mounted = MountedCamera(pair, T_FLANGE_CAMERA)
    world = camera_to_world(points, T_WORLD_FLANGE, T_FLANGE_CAMERA)
    left, right = mounted.project(world, T_WORLD_FLANGE)
    back = camera_to_world(pair.triangulate(left, right), T_WORLD_FLANGE, T_FLANGE_CAMERA)
    np.testing.assert_allclose(back, world, atol=1e-12)


def test_point_behind_mounted_camera_names_points():
    mounted = MountedCamera(PinholeCamera(800, 800), T_FLANGE_CAMERA)
    T_wc = mounted.pose(T_WORLD_FLANGE)
    behind = T_wc[:3, 3] - T_wc[:3, 2]
    with pytest.raises(InputError, match="points"):
        mounted.project(np.array([behind]), T_WORLD_FLANGE)


def test_mounting_is_read_only():
    mounted = MountedCamera(PinholeCamera(800, 800), T_FLANGE_CAMERA)
    with pytest.raises(ValueError, match="read-only"):
        mounted.T_flange_camera[0, 3] = 1.0


@pytest.mark.parametrize(
    ("name", "T"),
    [
        ("T_world_flange", np.diag([2.0, 1.0, 1.0, 1.0])),
        ("T_world_flange", np.diag([1.0, 1.0, -1.0, 1.0])),
        ("T_world_flange", np.eye(3)),
        ("T_flange_camera", np.vstack([np.eye(4)[:3], [0.0, 0.0, 1.0, 1.0]])),
    ],
)
def test_non_rigid_transforms_are_refused(name, T):
    kwargs = {"T_world_flange": np.eye(4), "T_flange_camera": np.eye(4), name: T}
    with pytest.raises(InputError, match=name):
        world_to_camera(np.zeros((1, 3)), **kwargs)
