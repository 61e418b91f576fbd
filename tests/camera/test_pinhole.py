"""Pinhole projection against Eq. 14 written out per point and against OpenCV."""

import math

import cv2
import numpy as np
import pytest

from servocell.camera import PinholeCamera, intrinsic_matrix, paper_camera, project

ZERO = np.zeros(3)


def eq14_with_skew(X, Y, Z, fu, fv, u0, v0, s):
    """Eq. 14 extended with the skew of Eq. 1, one point, plain floats."""
    return (fu * X + s * Y) / Z + u0, fv * Y / Z + v0


def test_project_matches_eq14_per_point(points):
    intr = (812.5, 790.25, 331.0, 247.5, 3.5)
    uv = project(points, *intr)
    assert uv.shape == (len(points), 2)
    for (X, Y, Z), (u, v) in zip(points.tolist(), uv, strict=True):
        ref = eq14_with_skew(X, Y, Z, *intr)
        assert u == pytest.approx(ref[0], rel=1e-14, abs=1e-12)
        assert v == pytest.approx(ref[1], rel=1e-14, abs=1e-12)


def test_class_matches_function(points):
    cam = PinholeCamera(800.0, 780.0, 320.0, 240.0, skew=1.5)
    np.testing.assert_array_equal(cam.project(points), project(points, 800, 780, 320, 240, 1.5))


def test_metric_paper_camera_values():
    cam = paper_camera()
    assert cam.fu == 2.8e-3 and cam.unit == "m"
    assert cam.angle_of_view == pytest.approx(math.radians(120))
    uv = cam.project(np.array([[0.1, -0.05, 1.0]]))
    np.testing.assert_allclose(uv, [[2.8e-4, -1.4e-4]], rtol=1e-15)


@pytest.mark.parametrize("n_coeffs", [0, 5, 4])
def test_project_matches_cv2_projectPoints(points, dist, n_coeffs):
    dist = dist[:n_coeffs] or None
    cam = PinholeCamera(820.0, 800.0, 330.0, 250.0, distortion=dist)
    cv_dist = None if dist is None else np.array(dist)
    ref = cv2.projectPoints(points, ZERO, ZERO, cam.matrix, cv_dist)[0][:, 0]
    err = np.abs(cam.project(points) - ref).max()
    assert err < 1e-9  # px; measured ~1e-13


def test_cv2_ignores_skew_so_we_compare_it_to_the_formula():
    # Documented limitation of the OpenCV reference: K[0, 1] is not used.
    K = intrinsic_matrix(800, 800, 320, 240, skew=50)
    p = np.array([[0.1, 0.2, 1.0]])
    cv_uv = cv2.projectPoints(p, ZERO, ZERO, K, None)[0][0, 0]
    np.testing.assert_allclose(cv_uv, [400.0, 400.0])
    np.testing.assert_allclose(project(p, 800, 800, 320, 240, skew=50), [[410.0, 400.0]])


def test_matrix_and_from_matrix_round_trip(dist):
    cam = PinholeCamera(800.0, 780.0, 320.0, 240.0, skew=2.0, distortion=dist)
    K = cam.matrix
    np.testing.assert_array_equal(K, [[800, 2, 320], [0, 780, 240], [0, 0, 1]])
    assert PinholeCamera.from_matrix(K, distortion=dist) == cam


def test_distortion_stored_as_five_floats():
    assert PinholeCamera(1, 1, distortion=[0.1, 0, 0, 0]).distortion == (0.1, 0, 0, 0, 0)


def test_pixels_and_metres_round_trip(points, dist):
    pitch = 2.2e-6
    metric = PinholeCamera(
        2.8e-3, 2.8e-3, 1.4e-3, 1.05e-3, distortion=dist, image_size=(2.8e-3, 2.1e-3)
    )
    px = metric.to_pixels(pitch)
    assert px.unit == "px" and px.pixel_pitch == pitch
    assert px.fu == pytest.approx(2.8e-3 / pitch)
    assert px.image_size == pytest.approx((2.8e-3 / pitch, 2.1e-3 / pitch))
    np.testing.assert_allclose(px.project(points) * pitch, metric.project(points), rtol=1e-12)
    back = px.to_metres()
    assert back.unit == "m"
    assert back.fu == pytest.approx(metric.fu, rel=1e-15)
    assert px.to_pixels() is px and metric.to_metres() is metric
