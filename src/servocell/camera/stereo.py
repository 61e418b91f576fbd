"""Parallel stereo pair as pure ndarray functions (paper Eqs. 1-2).

Points are given in the stereo frame: origin at the centre of the baseline, axes as
in :mod:`servocell.camera.pinhole` (z optical axis, x right, y down), both cameras
with identical intrinsics and orientation. Eqs. 1-2, taken literally::

    u_l = (fu X + s Y) / Z + u0 - b fu / (2 Z)
    u_r = (fu X + s Y) / Z + u0 + b fu / (2 Z)
    v_l = v_r = fv Y / Z + v0

Since ``u_l = (fu (X - b/2) + s Y) / Z + u0``, the camera the paper calls *left* has
its optical centre at ``x = +b/2`` and the *right* one at ``x = -b/2``: with x to the
right of the image, the paper's "left" camera is physically on the right. The
disparity ``u_r - u_l = b fu / Z`` is positive for every point in front.

Distortion: each camera distorts its own normalized coordinates
``((X -+ b/2) / Z, Y / Z)``, so with distortion ``v_l != v_r`` in general.
:func:`triangulate` therefore undistorts each image first, then inverts Eqs. 1-2
exactly.
"""

from __future__ import annotations

import numpy as np

from servocell._validate import as_array, positive
from servocell.camera.distortion import as_coefficients
from servocell.camera.pinhole import (
    Coefficients,
    check_intrinsics,
    points_in_front,
    project,
    undistort_points,
)
from servocell.errors import InputError


def project_stereo(
    points: np.ndarray,
    baseline: float,
    fu: float,
    fv: float,
    u0: float = 0.0,
    v0: float = 0.0,
    skew: float = 0.0,
    distortion: Coefficients = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Project stereo-frame points into the left and right images (Eqs. 1-2).

    Parameters
    ----------
    points : (N, 3) array_like
        Points in the baseline-centred frame, m, all with ``Z > 0``.
    baseline : float
        Distance ``b`` between the optical centres, m, > 0. The left camera sits at
        ``(+b/2, 0, 0)``, the right one at ``(-b/2, 0, 0)``.
    fu, fv, u0, v0, skew : float
        Intrinsics shared by both cameras, image units (m or px).
    distortion : sequence of 4 or 5 floats, optional
        OpenCV-ordered ``(k1, k2, p1, p2[, k3])``, shared by both cameras.

    Returns
    -------
    left, right : (N, 2) ndarray
        Image coordinates ``(u, v)`` in each image, image units.
    """
    pts = points_in_front("points", points)
    b = positive("baseline", baseline)
    fu, fv, u0, v0, skew = check_intrinsics(fu, fv, u0, v0, skew)
    coeffs = as_coefficients("distortion", distortion)
    if np.any(coeffs):
        shift = np.array([b / 2.0, 0.0, 0.0])
        left = project(pts - shift, fu, fv, u0, v0, skew, coeffs)
        right = project(pts + shift, fu, fv, u0, v0, skew, coeffs)
        return left, right
    X, Y, Z = pts.T
    u = (fu * X + skew * Y) / Z + u0
    v = fv * Y / Z + v0
    half_disparity = b * fu / (2.0 * Z)
    return np.column_stack([u - half_disparity, v]), np.column_stack([u + half_disparity, v])


def triangulate(
    left: np.ndarray,
    right: np.ndarray,
    baseline: float,
    fu: float,
    fv: float,
    u0: float = 0.0,
    v0: float = 0.0,
    skew: float = 0.0,
    distortion: Coefficients = None,
) -> np.ndarray:
    """Recover stereo-frame points from matched image points (inverse of Eqs. 1-2).

    ``Z = b fu / (u_r - u_l)``, ``Y = (v - v0) Z / fv`` and
    ``X = ((u - u0) Z - s Y) / fu`` where ``u, v`` are the means of the left and
    right coordinates (the least-squares choice when noise makes ``v_l != v_r``).

    Parameters
    ----------
    left, right : (N, 2) array_like
        Matched image coordinates in the left and right images, image units.
    baseline : float
        Baseline, m, > 0.
    fu, fv, u0, v0, skew : float
        Intrinsics, image units.
    distortion : sequence of 4 or 5 floats, optional
        If given, both images are undistorted before the inversion.

    Returns
    -------
    (N, 3) ndarray
        Points in the baseline-centred frame, m.

    Raises
    ------
    InputError
        ``right`` (with ``left``) when a disparity ``u_r - u_l`` is not positive,
        i.e. the match cannot come from a point in front of the pair; shapes,
        non-finite values, non-positive ``baseline``/``fu``/``fv``.
    """
    lft = as_array("left", left, (None, 2))
    rgt = as_array("right", right, (None, 2))
    if lft.shape != rgt.shape:
        raise InputError("right", f"the same shape as left {lft.shape}", f"shape {rgt.shape}")
    b = positive("baseline", baseline)
    fu, fv, u0, v0, skew = check_intrinsics(fu, fv, u0, v0, skew)
    coeffs = as_coefficients("distortion", distortion)
    if np.any(coeffs):
        lft = _undistort_named("left", lft, fu, fv, u0, v0, skew, coeffs)
        rgt = _undistort_named("right", rgt, fu, fv, u0, v0, skew, coeffs)
    return triangulate_unchecked(lft, rgt, b, fu, fv, u0, v0, skew)


def triangulate_unchecked(
    lft: np.ndarray,
    rgt: np.ndarray,
    b: float,
    fu: float,
    fv: float,
    u0: float,
    v0: float,
    skew: float,
) -> np.ndarray:
    """:func:`triangulate` of undistorted (..., N, 2) float arrays and checked intrinsics
    (..., N, 3): only the disparity is checked (what a law calls per frame on its own
    arrays; a stack gets the same operations per element)."""
    disparity = rgt[..., 0] - lft[..., 0]
    bad = np.flatnonzero(disparity <= 0.0)
    if bad.size:
        i = bad[0]
        raise InputError(
            "right",
            "u_right - u_left > 0 (a point in front of the stereo pair)",
            f"disparity {float(disparity.flat[i])!r} at index {i}",
        )
    Z = b * fu / disparity
    Y = ((lft[..., 1] + rgt[..., 1]) / 2.0 - v0) * Z / fv
    X = (((lft[..., 0] + rgt[..., 0]) / 2.0 - u0) * Z - skew * Y) / fu
    return np.stack([X, Y, Z], axis=-1)


def _undistort_named(name, uv, fu, fv, u0, v0, skew, coeffs) -> np.ndarray:
    try:
        return undistort_points(uv, fu, fv, u0, v0, skew, coeffs)
    except InputError as err:
        raise InputError(name, err.expected, err.got) from None
