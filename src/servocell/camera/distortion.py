"""Lens distortion on normalized image coordinates (OpenCV's model).

Normalized coordinates are ``(x, y) = (X / Z, Y / Z)`` of a camera-frame point:
dimensionless, independent of the intrinsics. The coefficients follow OpenCV's order
``(k1, k2, p1, p2, k3)`` and its formula, so coefficients from ``cv2.calibrateCamera``
can be used unchanged::

    r2 = x**2 + y**2
    radial = 1 + k1 r2 + k2 r2**2 + k3 r2**3
    x_d = x radial + 2 p1 x y + p2 (r2 + 2 x**2)
    y_d = y radial + p1 (r2 + 2 y**2) + 2 p2 x y
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from servocell._validate import as_array
from servocell.errors import InputError

#: Number of coefficients kept: OpenCV's (k1, k2, p1, p2, k3).
N_COEFFS = 5


def as_coefficients(name: str, value: Sequence[float] | np.ndarray | None) -> np.ndarray:
    """Return distortion coefficients as a (5,) array ``(k1, k2, p1, p2, k3)``.

    Parameters
    ----------
    name : str
        Argument name for error messages.
    value : sequence of 4 or 5 floats, or None
        OpenCV-ordered coefficients; ``None`` means no distortion, 4 values mean
        ``k3 = 0`` (as in OpenCV).
    """
    if value is None:
        return np.zeros(N_COEFFS)
    arr = as_array(name, value)
    if arr.ndim != 1 or arr.size not in (4, 5):
        raise InputError(name, "4 or 5 coefficients (k1, k2, p1, p2[, k3])", value)
    out = np.zeros(N_COEFFS)
    out[: arr.size] = arr
    return out


def distort(xy: np.ndarray, coefficients: Sequence[float] | np.ndarray | None) -> np.ndarray:
    """Apply lens distortion to ideal normalized coordinates.

    Parameters
    ----------
    xy : (N, 2) ndarray
        Ideal normalized coordinates ``(X / Z, Y / Z)``, dimensionless.
    coefficients : sequence of 4 or 5 floats, or None
        ``(k1, k2, p1, p2[, k3])`` in OpenCV's order.

    Returns
    -------
    (N, 2) ndarray
        Distorted normalized coordinates.
    """
    xy = as_array("xy", xy, (None, 2))
    return distort_unchecked(xy, as_coefficients("coefficients", coefficients))


def distortion_jacobian(
    xy: np.ndarray, coefficients: Sequence[float] | np.ndarray | None
) -> np.ndarray:
    """Jacobian of :func:`distort` with respect to the ideal coordinates.

    Parameters
    ----------
    xy : (N, 2) ndarray
        Ideal normalized coordinates, dimensionless.
    coefficients : sequence of 4 or 5 floats, or None
        ``(k1, k2, p1, p2[, k3])``.

    Returns
    -------
    (N, 2, 2) ndarray
        ``J[i] = d(x_d, y_d) / d(x, y)`` at point ``i``.
    """
    xy = as_array("xy", xy, (None, 2))
    return _jacobian(xy, as_coefficients("coefficients", coefficients))


def undistort(
    xy_distorted: np.ndarray,
    coefficients: Sequence[float] | np.ndarray | None,
    *,
    tol: float = 1e-14,
    max_iter: int = 50,
    outside: str = "raise",
) -> np.ndarray:
    """Invert :func:`distort` by Newton's method.

    OpenCV's ``undistortPoints`` uses a fixed-point iteration (5 steps by default);
    Newton with the analytic Jacobian converges quadratically, so the result is exact
    to rounding wherever the model is invertible.

    Parameters
    ----------
    xy_distorted : (N, 2) ndarray
        Distorted normalized coordinates, dimensionless.
    coefficients : sequence of 4 or 5 floats, or None
        ``(k1, k2, p1, p2[, k3])``.
    tol : float
        Convergence threshold on the residual ``|distort(xy) - xy_distorted|``
        (relative for coordinates larger than 1).
    max_iter : int
        Newton steps allowed.
    outside : {"raise", "nan"}
        What a point outside the invertible region gives: an ``InputError``, or NaN
        coordinates (a renderer's pixels that no ray reaches); ``"nan"`` also refuses
        a solution where the radial factor is not positive (the lens's image turned
        inside out, beyond its fold).

    Returns
    -------
    (N, 2) ndarray
        Ideal normalized coordinates.

    Raises
    ------
    InputError
        (field ``xy_distorted``) when a point lies outside the region where the model
        is invertible: Newton does not converge, or converges beyond the fold where the
        distortion map turns back (Jacobian determinant <= 0), a point the lens cannot
        image.
    """
    target = as_array("xy_distorted", xy_distorted, (None, 2))
    coeffs = as_coefficients("coefficients", coefficients)
    if not np.any(coeffs):
        return target.copy()
    scale = tol * np.maximum(1.0, np.abs(target))
    with np.errstate(all="ignore"):  # diverging points are caught below, not warned
        x, y, ok = _newton(target, coeffs, scale, max_iter)
    xy = np.column_stack([x, y])
    if outside == "nan":
        k1, k2, _p1, _p2, k3 = coeffs
        r2 = np.sum(xy * xy, axis=1)
        with np.errstate(all="ignore"):
            ok &= 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3)) > 0.0
        xy[~ok] = np.nan
        return xy
    if not np.all(ok):
        bad = np.flatnonzero(~ok)
        raise InputError(
            "xy_distorted",
            "points inside the region where the distortion model is invertible",
            f"{bad.size} point(s) outside it, the first at index {bad[0]}",
        )
    return xy


def _newton(
    target: np.ndarray, coeffs: np.ndarray, scale: np.ndarray, max_iter: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`undistort`'s Newton iteration on contiguous x and y arrays: ``x, y, ok``.

    The operations of :func:`distort_unchecked` and :func:`_jacobian` and a closed-form 2 x 2
    solve, in the order of the earlier (N, 2, 2) implementation (so the same bits),
    without its temporaries: a renderer's 1.3 million pixel corners take a third of the
    time. A singular Jacobian gives inf/NaN (flagged in ``ok``) instead of a
    LinAlgError aborting the whole batch.
    """
    k1, k2, p1, p2, k3 = coeffs
    tx, ty = np.ascontiguousarray(target[:, 0]), np.ascontiguousarray(target[:, 1])
    sx, sy = np.ascontiguousarray(scale[:, 0]), np.ascontiguousarray(scale[:, 1])
    x, y = tx.copy(), ty.copy()  # the distortion is a perturbation of the identity

    def residual(x, y):
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        rx = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - tx
        ry = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - ty
        return r2, radial, rx, ry

    def jacobian(x, y, r2, radial):
        dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
        off = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
        a = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x
        d = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x
        return a, off, d

    for _ in range(max_iter):
        r2, radial, rx, ry = residual(x, y)
        if np.all(np.abs(rx) <= sx) and np.all(np.abs(ry) <= sy):
            break
        a, off, d = jacobian(x, y, r2, radial)
        det = a * d - off * off
        x, y = x - (d * rx - off * ry) / det, y - (a * ry - off * rx) / det
    r2, radial, rx, ry = residual(x, y)
    ok = (np.abs(rx) <= 1e3 * sx) & (np.abs(ry) <= 1e3 * sy)
    a, off, d = jacobian(x, y, r2, radial)
    ok &= a * d - off * off > 0.0
    return x, y, ok


def distort_unchecked(xy: np.ndarray, coeffs: np.ndarray) -> np.ndarray:
    k1, k2, p1, p2, k3 = coeffs
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return np.column_stack([xd, yd])


def _jacobian(xy: np.ndarray, coeffs: np.ndarray) -> np.ndarray:
    k1, k2, p1, p2, k3 = coeffs
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d radial / d r2
    off = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y  # the Jacobian is symmetric
    jac = np.empty((xy.shape[0], 2, 2))
    jac[:, 0, 0] = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x
    jac[:, 0, 1] = off
    jac[:, 1, 0] = off
    jac[:, 1, 1] = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x
    return jac
