"""Stereo projection (Eqs. 1-2) and triangulation."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from servocell.camera import PinholeCamera, StereoCamera, project_stereo, triangulate
from servocell.errors import InputError

INTR = (812.5, 790.25, 331.0, 247.5, 3.5)  # fu, fv, u0, v0, skew (px)


def eq1_eq2(X, Y, Z, b, fu, fv, u0, v0, s):
    """Eqs. 1-2 of the paper for one point, row by row, plain floats."""
    u_l = (fu * X + s * Y + u0 * Z) / Z - b * fu / (2 * Z)
    v_l = (fv * Y + v0 * Z) / Z
    u_r = (fu * X + s * Y + u0 * Z) / Z + b * fu / (2 * Z)
    v_r = (fv * Y + v0 * Z) / Z
    return (u_l, v_l), (u_r, v_r)


def test_project_matches_eq1_eq2_per_point(points):
    b = 0.12
    left, right = project_stereo(points, b, *INTR)
    for (X, Y, Z), lp, rp in zip(points.tolist(), left, right, strict=True):
        ref_l, ref_r = eq1_eq2(X, Y, Z, b, *INTR)
        np.testing.assert_allclose(lp, ref_l, rtol=1e-13)
        np.testing.assert_allclose(rp, ref_r, rtol=1e-13)


def test_left_camera_sits_at_plus_half_baseline(points):
    b = 0.2
    cam = PinholeCamera(*INTR)
    left, right = StereoCamera(cam, b).project(points)
    # A plain pinhole whose centre is at x = +b/2 sees X - b/2.
    np.testing.assert_allclose(left, cam.project(points - np.array([b / 2, 0, 0])), rtol=1e-13)
    np.testing.assert_allclose(right, cam.project(points + np.array([b / 2, 0, 0])), rtol=1e-13)
    disparity = right[:, 0] - left[:, 0]
    assert np.all(disparity > 0)
    np.testing.assert_allclose(disparity, b * INTR[0] / points[:, 2], rtol=1e-12)
    np.testing.assert_array_equal(left[:, 1], right[:, 1])
    np.testing.assert_array_equal(StereoCamera(cam, b).left_centre, [b / 2, 0, 0])


def test_distorted_pair_is_two_distorted_pinholes(points, dist):
    b = 0.1
    cam = PinholeCamera(*INTR, distortion=dist)
    left, right = StereoCamera(cam, b).project(points)
    np.testing.assert_allclose(left, cam.project(points - np.array([b / 2, 0, 0])), rtol=1e-14)
    np.testing.assert_allclose(right, cam.project(points + np.array([b / 2, 0, 0])), rtol=1e-14)


@pytest.mark.parametrize("distorted", [False, True])
def test_triangulate_round_trip(points, dist, distorted):
    dist = dist if distorted else None
    pair = StereoCamera(PinholeCamera(*INTR, distortion=dist), 0.15)
    back = pair.triangulate(*pair.project(points))
    err = np.linalg.norm(back - points, axis=1) / np.linalg.norm(points, axis=1)
    assert err.max() < 1e-9


def test_triangulate_metric_paper_units():
    pts = np.array([[0.05, -0.02, 0.8], [-0.3, 0.1, 2.0]])
    left, right = project_stereo(pts, 0.06, 2.8e-3, 2.8e-3)
    np.testing.assert_allclose(triangulate(left, right, 0.06, 2.8e-3, 2.8e-3), pts, rtol=1e-12)


coord = st.floats(-2.0, 2.0, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(
    X=coord,
    Y=coord,
    Z=st.floats(0.05, 20.0),
    b=st.floats(0.01, 1.0),
    fu=st.floats(1e-3, 5000.0),
    ratio=st.floats(0.5, 2.0),
    c0=st.floats(-1.0, 1.0),
    skew=st.floats(-0.01, 0.01),
)
def test_triangulate_round_trip_property(X, Y, Z, b, fu, ratio, c0, skew):
    # Offsets and skew scale with fu, as in any real camera. (With u0 >> fu the
    # disparity b fu / Z cancels against u0 and rounding alone exceeds 1e-9: the
    # relative error of Z is about eps |u| / (b fu / Z).)
    p = np.array([[X, Y, Z]])
    intr = (fu, fu * ratio, c0 * fu, -c0 * fu / 2, skew * fu)
    back = triangulate(*project_stereo(p, b, *intr), b, *intr)
    assert np.linalg.norm(back - p) <= 1e-9 * np.linalg.norm(p)


def test_zero_or_negative_disparity_is_refused():
    left = np.array([[10.0, 5.0], [10.0, 5.0]])
    with pytest.raises(InputError, match=r"right: .*disparity 0\.0 at index 1"):
        triangulate(left, np.array([[12.0, 5.0], [10.0, 5.0]]), 0.1, 800, 800)
    with pytest.raises(InputError, match="right"):
        triangulate(left, left - 1.0, 0.1, 800, 800)


def test_mismatched_shapes_are_refused():
    with pytest.raises(InputError, match="right"):
        triangulate(np.zeros((2, 2)), np.ones((3, 2)), 0.1, 800, 800)


def test_stereo_in_view_needs_both_cameras():
    pair = StereoCamera(PinholeCamera(800, 800, 320, 240, image_size=(640, 480)), 0.2)
    # u_l = 800 (X - 0.1) / Z + 320 and u_r = 800 (X + 0.1) / Z + 320 at Z = 1:
    # X = 0.35 gives u_l = 520 (inside), u_r = 680 (outside).
    mask = pair.in_view(np.array([[0.0, 0.0, 1.0], [0.35, 0.0, 1.0], [-0.35, 0.0, 1.0]]))
    np.testing.assert_array_equal(mask, [True, False, False])
