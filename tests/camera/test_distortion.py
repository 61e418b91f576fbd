"""Distortion, its Jacobian and its inverse, checked against OpenCV."""

import cv2
import numpy as np
import pytest

from servocell.camera import (
    PinholeCamera,
    distort,
    distortion_jacobian,
    normalize,
    undistort,
    undistort_points,
)
from servocell.errors import InputError

CONVERGED = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-14)


def opencv_formula(x, y, k1, k2, p1, p2, k3):
    """OpenCV's documented model, one point, plain floats."""
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    return (
        x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
        y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y,
    )


def test_distort_matches_formula(rng, dist):
    xy = rng.uniform(-0.5, 0.5, (50, 2))
    out = distort(xy, dist)
    for (x, y), d in zip(xy.tolist(), out, strict=True):
        np.testing.assert_allclose(d, opencv_formula(x, y, *dist), rtol=1e-14)


def test_no_distortion_is_identity(rng):
    xy = rng.uniform(-1, 1, (10, 2))
    np.testing.assert_array_equal(distort(xy, None), xy)
    np.testing.assert_array_equal(undistort(xy, None), xy)


def test_jacobian_matches_central_differences(rng, dist):
    xy = rng.uniform(-0.5, 0.5, (30, 2))
    jac = distortion_jacobian(xy, dist)
    h = 1e-6
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        fd = (distort(xy + e, dist) - distort(xy - e, dist)) / (2 * h)
        np.testing.assert_allclose(jac[:, :, j], fd, atol=1e-9)


def test_undistort_inverts_distort(rng, dist):
    xy = rng.uniform(-0.45, 0.45, (500, 2))
    np.testing.assert_allclose(undistort(distort(xy, dist), dist), xy, atol=1e-14)


def test_normalize_matches_cv2_undistortPoints(points, dist):
    cam = PinholeCamera(820.0, 800.0, 330.0, 250.0, distortion=dist)
    uv = cam.project(points)
    src = uv.reshape(-1, 1, 2)
    ref = cv2.undistortPoints(src, cam.matrix, np.array(dist), criteria=CONVERGED)[:, 0]
    ours = cam.normalize(uv)
    assert np.abs(ours - ref).max() < 1e-12  # measured ~7e-16
    np.testing.assert_allclose(ours, points[:, :2] / points[:, 2:], atol=1e-14)
    # OpenCV's default (5 fixed-point steps) is only approximate; ours is not.
    ref5 = cv2.undistortPoints(src, cam.matrix, np.array(dist))[:, 0]
    assert np.abs(ours - ref5).max() < 1e-4


def test_undistort_points_matches_cv2_with_P(points, dist):
    cam = PinholeCamera(820.0, 800.0, 330.0, 250.0, distortion=dist)
    uv = cam.project(points)
    K = cam.matrix
    ref = cv2.undistortPoints(uv.reshape(-1, 1, 2), K, np.array(dist), P=K, criteria=CONVERGED)
    ours = undistort_points(uv, 820.0, 800.0, 330.0, 250.0, 0.0, dist)
    assert np.abs(ours - ref[:, 0]).max() < 1e-9  # px
    ideal = PinholeCamera(820.0, 800.0, 330.0, 250.0).project(points)
    np.testing.assert_allclose(cam.undistort(uv), ideal, atol=1e-10)


def test_normalize_with_skew_inverts_project(points, dist):
    cam = PinholeCamera(820.0, 800.0, 330.0, 250.0, skew=4.0, distortion=dist)
    xy = normalize(cam.project(points), 820.0, 800.0, 330.0, 250.0, 4.0, dist)
    np.testing.assert_allclose(xy, points[:, :2] / points[:, 2:], atol=1e-14)


def test_point_beyond_the_fold_is_refused():
    # Barrel k1 = -0.5: r_d = r (1 - 0.5 r^2) peaks at r_d = 0.544 (r = 0.816);
    # a larger distorted radius has no preimage.
    with pytest.raises(InputError, match="xy_distorted"):
        undistort(np.array([[0.1, 0.0], [0.6, 0.0]]), (-0.5, 0, 0, 0))
    with pytest.raises(InputError, match="image_points"):
        normalize(np.array([[0.6, 0.0]]), 1.0, 1.0, distortion=(-0.5, 0, 0, 0))


def test_just_inside_the_fold_is_inverted():
    xy = undistort(np.array([[0.54, 0.0]]), (-0.5, 0, 0, 0))
    assert xy[0, 0] < np.sqrt(2 / 3)  # the imaged branch, not the folded-back one
    np.testing.assert_allclose(distort(xy, (-0.5, 0, 0, 0)), [[0.54, 0.0]], atol=1e-14)
