"""Pinhole projection as pure ndarray functions (paper Eq. 14, with skew and distortion).

Camera frame (the usual computer-vision one): origin at the optical centre, z along
the optical axis towards the scene, x to the right of the image, y down. Image
coordinates have their origin at the upper-left corner of the image, u to the right,
v down. Intrinsics ``fu, fv, u0, v0, skew`` and image coordinates share one unit:
metres on the metric image plane (the paper's fu = 2.8 mm) or pixels
(``fu_px = fu_m / pixel_pitch``).

The model, for a camera-frame point ``(X, Y, Z)`` with ``Z > 0``::

    (x, y) = distort(X / Z, Y / Z)          # normalized, dimensionless
    u = fu x + skew y + u0
    v = fv y + v0

With no distortion this is Eq. 14 of the paper extended by the skew term of Eq. 1.
It is OpenCV's ``projectPoints`` model for ``skew = 0`` (OpenCV ignores the skew
entry ``K[0, 1]`` of the camera matrix).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from servocell._validate import as_array, finite_float, positive
from servocell.camera.distortion import as_coefficients, distort, undistort
from servocell.errors import InputError

Coefficients = Sequence[float] | np.ndarray | None


def points_in_front(name: str, points: np.ndarray) -> np.ndarray:
    """Return ``points`` as an (N, 3) float array, checking every ``Z > 0``.

    Parameters
    ----------
    name : str
        Argument name for error messages.
    points : (N, 3) array_like
        Camera-frame points, m.
    """
    pts = as_array(name, points, (None, 3))
    behind = np.flatnonzero(pts[:, 2] <= 0.0)
    if behind.size:
        i = behind[0]
        raise InputError(
            name,
            "points in front of the camera (Z > 0)",
            f"Z = {float(pts[i, 2])!r} at index {i} ({behind.size} point(s) at or behind it)",
        )
    return pts


def intrinsic_matrix(
    fu: float, fv: float, u0: float = 0.0, v0: float = 0.0, skew: float = 0.0
) -> np.ndarray:
    """Camera matrix ``K`` (3, 3) = [[fu, skew, u0], [0, fv, v0], [0, 0, 1]].

    Parameters
    ----------
    fu, fv : float
        Focal lengths along u and v, image units (m or px), > 0.
    u0, v0 : float
        Principal point, image units.
    skew : float
        Skew coefficient ``s_c`` of Eq. 1, image units.
    """
    fu, fv, u0, v0, skew = check_intrinsics(fu, fv, u0, v0, skew)
    return np.array([[fu, skew, u0], [0.0, fv, v0], [0.0, 0.0, 1.0]])


def project(
    points: np.ndarray,
    fu: float,
    fv: float,
    u0: float = 0.0,
    v0: float = 0.0,
    skew: float = 0.0,
    distortion: Coefficients = None,
) -> np.ndarray:
    """Project camera-frame points to the image.

    Parameters
    ----------
    points : (N, 3) array_like
        Camera-frame points, m, all with ``Z > 0``.
    fu, fv : float
        Focal lengths, image units (m on the metric image plane, or px), > 0.
    u0, v0 : float
        Principal point, image units.
    skew : float
        Skew coefficient, image units.
    distortion : sequence of 4 or 5 floats, optional
        OpenCV-ordered ``(k1, k2, p1, p2[, k3])``, applied to the normalized
        coordinates before the intrinsics.

    Returns
    -------
    (N, 2) ndarray
        Image coordinates ``(u, v)``, image units.

    Raises
    ------
    InputError
        ``points`` of the wrong shape, non-finite, or with ``Z <= 0``; ``fu``/``fv``
        not positive; malformed ``distortion``.
    """
    pts = points_in_front("points", points)
    intr = check_intrinsics(fu, fv, u0, v0, skew)
    xy = pts[:, :2] / pts[:, 2:3]
    coeffs = as_coefficients("distortion", distortion)
    if np.any(coeffs):
        xy = distort(xy, coeffs)
    return apply_intrinsics(xy, *intr)


def apply_intrinsics(
    xy: np.ndarray, fu: float, fv: float, u0: float = 0.0, v0: float = 0.0, skew: float = 0.0
) -> np.ndarray:
    """Map normalized coordinates (N, 2) to image coordinates (N, 2) with ``K``."""
    xy = as_array("xy", xy, (None, 2))
    fu, fv, u0, v0, skew = check_intrinsics(fu, fv, u0, v0, skew)
    return np.column_stack([fu * xy[:, 0] + skew * xy[:, 1] + u0, fv * xy[:, 1] + v0])


def normalize(
    image_points: np.ndarray,
    fu: float,
    fv: float,
    u0: float = 0.0,
    v0: float = 0.0,
    skew: float = 0.0,
    distortion: Coefficients = None,
) -> np.ndarray:
    """Ideal normalized coordinates ``(X / Z, Y / Z)`` of image points.

    Inverts ``K`` and then the distortion (Newton iteration, see
    :func:`servocell.camera.distortion.undistort`). This is what
    ``cv2.undistortPoints(image_points, K, distortion)`` returns, iterated to
    convergence.

    Parameters
    ----------
    image_points : (N, 2) array_like
        Observed (distorted) image coordinates, image units.
    fu, fv, u0, v0, skew : float
        Intrinsics, image units (see :func:`project`).
    distortion : sequence of 4 or 5 floats, optional
        ``(k1, k2, p1, p2[, k3])``.

    Returns
    -------
    (N, 2) ndarray
        Normalized coordinates, dimensionless.
    """
    uv = as_array("image_points", image_points, (None, 2))
    fu, fv, u0, v0, skew = check_intrinsics(fu, fv, u0, v0, skew)
    yd = (uv[:, 1] - v0) / fv
    xd = (uv[:, 0] - u0 - skew * yd) / fu
    xy = np.column_stack([xd, yd])
    coeffs = as_coefficients("distortion", distortion)
    if not np.any(coeffs):
        return xy
    try:
        return undistort(xy, coeffs)
    except InputError as err:
        raise InputError("image_points", err.expected, err.got) from None


def undistort_points(
    image_points: np.ndarray,
    fu: float,
    fv: float,
    u0: float = 0.0,
    v0: float = 0.0,
    skew: float = 0.0,
    distortion: Coefficients = None,
) -> np.ndarray:
    """Remove lens distortion from image points, keeping the same intrinsics.

    The result is where the ideal (distortion-free) pinhole camera would image the
    same ray: ``cv2.undistortPoints(image_points, K, distortion, P=K)``.

    Parameters
    ----------
    image_points : (N, 2) array_like
        Observed image coordinates, image units.
    fu, fv, u0, v0, skew : float
        Intrinsics, image units.
    distortion : sequence of 4 or 5 floats, optional
        ``(k1, k2, p1, p2[, k3])``.

    Returns
    -------
    (N, 2) ndarray
        Ideal image coordinates, image units.
    """
    xy = normalize(image_points, fu, fv, u0, v0, skew, distortion)
    return apply_intrinsics(xy, fu, fv, u0, v0, skew)


def in_view(points: np.ndarray, angle_of_view: float) -> np.ndarray:
    """Which points lie inside the cone of the angle of view.

    A point is in view when ``Z > 0`` and its angle from the optical axis is at most
    half the (full) angle of view. Points at or behind the camera are not an error
    here: they are simply out of view.

    Parameters
    ----------
    points : (N, 3) array_like
        Camera-frame points, m.
    angle_of_view : float
        Full angle of view, rad, in (0, pi) (the paper's lens: 120 deg).

    Returns
    -------
    (N,) ndarray of bool
    """
    pts = as_array("points", points, (None, 3))
    half = check_angle_of_view(angle_of_view) / 2.0
    angle = np.arctan2(np.hypot(pts[:, 0], pts[:, 1]), pts[:, 2])
    return (pts[:, 2] > 0.0) & (angle <= half)


def in_image(image_points: np.ndarray, image_size: Sequence[float]) -> np.ndarray:
    """Which image points fall inside the image rectangle.

    The image occupies ``0 <= u <= width``, ``0 <= v <= height`` (origin at its
    upper-left corner, bounds included). In pixels with OpenCV's convention (pixel
    centres at integers) the sensor edge is half a pixel further out; the difference
    is below a pixel and is ignored here.

    Parameters
    ----------
    image_points : (N, 2) array_like
        Image coordinates, image units.
    image_size : (2,) sequence of float
        ``(width, height)``, image units, > 0.

    Returns
    -------
    (N,) ndarray of bool
    """
    uv = as_array("image_points", image_points, (None, 2))
    width, height = check_image_size(image_size)
    u, v = uv[:, 0], uv[:, 1]
    return (u >= 0.0) & (u <= width) & (v >= 0.0) & (v <= height)


def check_angle_of_view(angle_of_view: float) -> float:
    """Return the angle of view as a float, checking ``0 < angle < pi`` (rad)."""
    angle = positive("angle_of_view", angle_of_view)
    if angle >= np.pi:
        raise InputError("angle_of_view", "a full angle in (0, pi) rad", angle_of_view)
    return angle


def check_image_size(image_size: Sequence[float]) -> tuple[float, float]:
    """Return ``(width, height)`` as floats, checking both are positive."""
    size = as_array("image_size", image_size, (2,))
    if np.any(size <= 0.0):
        raise InputError("image_size", "a positive (width, height)", image_size)
    return float(size[0]), float(size[1])


def check_intrinsics(
    fu: float, fv: float, u0: float, v0: float, skew: float
) -> tuple[float, float, float, float, float]:
    """Return the intrinsics as floats, checking ``fu, fv > 0`` and all finite."""
    return (
        positive("fu", fu),
        positive("fv", fv),
        finite_float("u0", u0),
        finite_float("v0", v0),
        finite_float("skew", skew),
    )
