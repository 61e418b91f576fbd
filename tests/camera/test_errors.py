"""Every bad input raises InputError naming the argument (never an assert)."""

import math

import numpy as np
import pytest

from servocell.camera import (
    MountedCamera,
    PinholeCamera,
    StereoCamera,
    distort,
    in_image,
    normalize,
    project,
    project_stereo,
    triangulate,
)
from servocell.errors import InputError

GOOD = np.array([[0.1, 0.2, 1.0], [0.0, 0.0, 2.0]])
NAN = float("nan")
INF = float("inf")


@pytest.mark.parametrize("z", [0.0, -1.0, -1e-300])
def test_point_at_or_behind_camera(z):
    pts = np.array([[0.0, 0.0, 1.0], [0.1, 0.1, z]])
    with pytest.raises(InputError, match=r"^points: expected points in front .* index 1"):
        project(pts, 800, 800)
    with pytest.raises(InputError, match=r"^points"):
        PinholeCamera(800, 800).project(pts)
    with pytest.raises(InputError, match=r"^points"):
        project_stereo(pts, 0.1, 800, 800)
    with pytest.raises(InputError, match=r"^points"):
        StereoCamera(PinholeCamera(800, 800), 0.1).project(pts)


@pytest.mark.parametrize(
    "bad", [np.zeros((3,)), np.zeros((2, 2)), np.zeros((2, 4)), np.zeros((1, 2, 3)), "abc"]
)
def test_points_of_wrong_shape(bad):
    with pytest.raises(InputError, match=r"^points: expected"):
        project(bad, 800, 800)
    with pytest.raises(InputError, match=r"^points"):
        project_stereo(bad, 0.1, 800, 800)
    with pytest.raises(InputError, match=r"^points"):
        PinholeCamera(800, 800).in_view(bad)


@pytest.mark.parametrize("value", [NAN, INF, -INF])
def test_non_finite_points(value):
    pts = GOOD.copy()
    pts[1, 0] = value
    with pytest.raises(InputError, match=r"^points: expected finite values"):
        project(pts, 800, 800)


@pytest.mark.parametrize("field", ["fu", "fv"])
@pytest.mark.parametrize("value", [0.0, -800.0, NAN, INF, "x"])
def test_focal_lengths_must_be_positive(field, value):
    kwargs = {"fu": 800.0, "fv": 800.0, field: value}
    with pytest.raises(InputError, match=rf"^{field}: expected a positive number"):
        project(GOOD, **kwargs)
    with pytest.raises(InputError, match=rf"^{field}"):
        PinholeCamera(**kwargs)


@pytest.mark.parametrize("field", ["u0", "v0", "skew"])
def test_offsets_must_be_finite(field):
    with pytest.raises(InputError, match=rf"^{field}: expected a finite number"):
        PinholeCamera(800, 800, **{field: NAN})


@pytest.mark.parametrize("baseline", [0.0, -0.1, NAN, INF])
def test_baseline_must_be_positive(baseline):
    with pytest.raises(InputError, match=r"^baseline: expected a positive number"):
        StereoCamera(PinholeCamera(800, 800), baseline)
    with pytest.raises(InputError, match=r"^baseline"):
        project_stereo(GOOD, baseline, 800, 800)
    with pytest.raises(InputError, match=r"^baseline"):
        triangulate(np.zeros((1, 2)), np.ones((1, 2)), baseline, 800, 800)


def test_stereo_needs_a_pinhole_camera():
    with pytest.raises(InputError, match=r"^camera"):
        StereoCamera("not a camera", 0.1)


@pytest.mark.parametrize("bad", [(0.1, 0.0), (0.1, 0, 0, 0, 0, 0), [[0.1] * 5], (NAN, 0, 0, 0)])
def test_malformed_distortion(bad):
    with pytest.raises(InputError, match=r"^distortion"):
        PinholeCamera(800, 800, distortion=bad)
    with pytest.raises(InputError, match=r"^distortion"):
        project(GOOD, 800, 800, distortion=bad)
    with pytest.raises(InputError, match=r"^coefficients"):
        distort(np.zeros((1, 2)), bad)


@pytest.mark.parametrize(("name", "bad"), [("left", np.zeros((2, 3))), ("right", [[NAN, 0.0]])])
def test_triangulate_image_points(name, bad):
    kwargs = {"left": np.zeros((1, 2)), "right": np.ones((1, 2)), name: bad}
    with pytest.raises(InputError, match=rf"^{name}"):
        triangulate(baseline=0.1, fu=800, fv=800, **kwargs)


def test_image_points_shape():
    with pytest.raises(InputError, match=r"^image_points"):
        normalize(np.zeros((2, 3)), 800, 800)
    with pytest.raises(InputError, match=r"^image_points"):
        in_image(np.zeros(2), (640, 480))


@pytest.mark.parametrize("bad", [(640,), (640, 0), (-1, 480), (NAN, 480)])
def test_image_size(bad):
    with pytest.raises(InputError, match=r"^image_size"):
        PinholeCamera(800, 800, image_size=bad)


def test_angle_of_view_on_camera():
    with pytest.raises(InputError, match=r"^angle_of_view"):
        PinholeCamera(800, 800, angle_of_view=math.radians(180))


def test_unit_and_pixel_pitch():
    with pytest.raises(InputError, match=r"^unit"):
        PinholeCamera(800, 800, unit="mm")
    with pytest.raises(InputError, match=r"^pixel_pitch"):
        PinholeCamera(800, 800, pixel_pitch=0.0)
    with pytest.raises(InputError, match=r"^pixel_pitch"):
        PinholeCamera(2.8e-3, 2.8e-3).to_pixels()
    with pytest.raises(InputError, match=r"^pixel_pitch"):
        PinholeCamera(2.8e-3, 2.8e-3).to_pixels(-1e-6)


def test_from_matrix_needs_a_camera_matrix():
    with pytest.raises(InputError, match=r"^K"):
        PinholeCamera.from_matrix(np.ones((3, 3)))
    with pytest.raises(InputError, match=r"^K"):
        PinholeCamera.from_matrix(np.eye(4))


def test_mounting_must_be_rigid():
    with pytest.raises(InputError, match=r"^T_flange_camera"):
        MountedCamera(PinholeCamera(800, 800), 2 * np.eye(4))
