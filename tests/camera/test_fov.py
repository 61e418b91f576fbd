"""Field-of-view masks on points at known angles."""

import math

import numpy as np
import pytest

from servocell.camera import PinholeCamera, in_image, in_view, paper_camera


def at_angle(theta, azimuth=0.3, distance=2.0):
    """A point at angle ``theta`` from the optical axis."""
    return [
        distance * math.sin(theta) * math.cos(azimuth),
        distance * math.sin(theta) * math.sin(azimuth),
        distance * math.cos(theta),
    ]


def test_angle_test_at_known_angles():
    aov = math.radians(120)
    degs = [0, 30, 59.9, 60.1, 89, 90, 120, 180]
    pts = np.array([at_angle(math.radians(d)) for d in degs])
    np.testing.assert_array_equal(
        in_view(pts, aov), [True, True, True, False, False, False, False, False]
    )


def test_paper_camera_sees_60_deg_off_axis():
    cam = paper_camera()
    pts = np.array([at_angle(math.radians(d), azimuth=a) for d in (59.99, 60.01) for a in (0, 2)])
    np.testing.assert_array_equal(cam.in_view(pts), [True, True, False, False])


def test_origin_and_behind_are_out_of_view_not_errors():
    pts = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.1, 0.0, 0.0]])
    assert not in_view(pts, 1.0).any()
    assert not PinholeCamera(800, 800).in_view(pts).any()


def test_in_image_bounds():
    uv = np.array([[0, 0], [640, 480], [320, 240], [-0.01, 10], [10, 480.01]])
    np.testing.assert_array_equal(in_image(uv, (640, 480)), [True, True, True, False, False])


def test_camera_combines_angle_and_image():
    cam = PinholeCamera(
        500.0, 500.0, 320.0, 240.0, angle_of_view=math.radians(60), image_size=(640, 480)
    )
    # Horizontal half-width of the image: atan(320 / 500) = 32.6 deg (> 30 deg cone);
    # vertical: atan(240 / 500) = 25.6 deg (< 30 deg).
    pts = np.array(
        [
            [math.tan(math.radians(29)), 0.0, 1.0],  # inside both
            [math.tan(math.radians(31)), 0.0, 1.0],  # in the image, outside the cone
            [0.0, math.tan(math.radians(27)), 1.0],  # in the cone, below the image
        ]
    )
    np.testing.assert_array_equal(cam.in_view(pts), [True, False, False])
    assert PinholeCamera(500.0, 500.0, 320.0, 240.0, image_size=(640, 480)).in_view(pts)[1]


@pytest.mark.parametrize("bad", [0.0, -1.0, math.pi, 4.0, float("nan")])
def test_bad_angle_of_view(bad):
    from servocell.errors import InputError

    with pytest.raises(InputError, match="angle_of_view"):
        in_view(np.array([[0.0, 0.0, 1.0]]), bad)
