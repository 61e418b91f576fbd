"""The theta-u rotation feature of PBVS and 2.5D servoing, and its interaction matrix.

``theta u`` is the rotation vector (axis ``u`` times angle ``theta``, rad) of the
rotation ``R = c*R_c`` from the current camera frame to the desired one (Chaumette &
Hutchinson, "Visual servo control, Part I", IEEE RAM 2006, Section 4). For a camera
moving with angular velocity ``w`` (rad/s, current camera frame) and a static target::

    d(theta u)/dt = L_thetau @ w,
    L_thetau = I + (theta / 2) [u]x + (1 - sinc(theta) / sinc^2(theta / 2)) [u]x^2

with ``sinc(x) = sin(x) / x``: with ``R_dot = R [w]x`` (the camera turns in its own
frame), this is the inverse right Jacobian of SO(3) at ``theta u``. It is ViSP's
``vpFeatureThetaU`` matrix for ``cdRc``; the ``-(theta/2)`` printed in some surveys
belongs to the opposite rotation or angular-velocity convention (the finite
differences in the tests decide). ``L_thetau @ (theta u) = theta u``, so a law
``w = -lambda L_thetau^-1 theta u = -lambda theta u`` turns the camera about a fixed
axis (a geodesic in SO(3)).
"""

from __future__ import annotations

import numpy as np

from servocell._validate import as_array
from servocell.errors import InputError

__all__ = ["rotation_from_theta_u", "skew", "theta_u", "theta_u_interaction"]


def skew(w: np.ndarray) -> np.ndarray:
    """The cross-product matrix ``[w]x`` (3, 3) of a vector ``w`` (3,)."""
    w = np.asarray(w, dtype=float)
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def check_rotation(name: str, R: np.ndarray) -> np.ndarray:
    R = as_array(name, R, (3, 3))
    if not (np.allclose(R.T @ R, np.eye(3), atol=1e-8) and abs(np.linalg.det(R) - 1.0) < 1e-8):
        raise InputError(name, "a rotation matrix (orthonormal, det +1)", R)
    return R


def theta_u(R: np.ndarray) -> np.ndarray:
    """Rotation vector ``theta u`` (3,), rad, ``0 <= theta <= pi``, of a rotation (3, 3).

    Accurate over the whole range: near ``theta = 0`` from the antisymmetric part with
    the series of ``theta / sin(theta)``; near ``pi`` (where the antisymmetric part
    vanishes) the axis comes from the symmetric part ``(R + R^T)/2 - cos(theta) I =
    (1 - cos(theta)) u u^T``, its sign from the antisymmetric part.
    """
    return theta_u_unchecked(check_rotation("R", R))


def theta_u_unchecked(R: np.ndarray) -> np.ndarray:
    """:func:`theta_u` of a rotation the caller built itself (no checks: per frame)."""
    a = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])  # sin(th) u
    s = float(np.linalg.norm(a))
    c = 0.5 * (np.trace(R) - 1.0)
    th = float(np.arctan2(s, c))
    if th < 1e-4:
        # th / sin(th) = 1 + th^2/6 + 7 th^4/360: next term < 1e-18 at th = 1e-4.
        return a * (1.0 + th**2 / 6.0 + 7.0 * th**4 / 360.0)
    if th < np.pi - 1e-3:
        return a * (th / s)
    B = 0.5 * (R + R.T) - c * np.eye(3)  # (1 - cos th) u u^T
    k = int(np.argmax(np.diag(B)))
    u = B[:, k] / np.sqrt(B[k, k])
    u /= np.linalg.norm(u)
    if float(u @ a) < 0.0:
        u = -u
    return th * u


def rotation_from_theta_u(tu: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of the rotation vector ``tu`` (3,), rad (Rodrigues)."""
    tu = as_array("theta_u", tu, (3,))
    th = float(np.linalg.norm(tu))
    W = skew(tu)
    if th < 1e-4:
        a, b = 1.0 - th**2 / 6.0 + th**4 / 120.0, 0.5 - th**2 / 24.0 + th**4 / 720.0
    else:
        a, b = np.sin(th) / th, (1.0 - np.cos(th)) / th**2
    return np.eye(3) + a * W + b * (W @ W)


def theta_u_interaction(tu: np.ndarray) -> np.ndarray:
    """``L_thetau`` (3, 3), dimensionless: ``d(theta u)/dt = L_thetau w``.

    Parameters
    ----------
    tu : (3,) array_like
        ``theta u`` of ``c*R_c`` (desired-from-current camera rotation), rad, as
        returned by :func:`theta_u`.

    Returns
    -------
    (3, 3) ndarray
        For the camera's angular velocity ``w`` (rad/s) in the current camera frame.
    """
    return theta_u_interaction_unchecked(as_array("theta_u", tu, (3,)))


def theta_u_interaction_unchecked(tu: np.ndarray) -> np.ndarray:
    """:func:`theta_u_interaction` of a (3,) float array (no checks: per frame)."""
    th = float(np.linalg.norm(tu))
    W = skew(tu)  # theta [u]x
    if th < 1e-4:
        # 1 - sinc(th)/sinc(th/2)^2 = th^2/12 + th^4/720 + O(th^6), divided by th^2
        # for [u]x^2 = W^2 / th^2.
        c2 = 1.0 / 12.0 + th**2 / 720.0
    else:
        sinc = np.sin(th) / th
        sinc_half = np.sin(th / 2.0) / (th / 2.0)
        c2 = (1.0 - sinc / sinc_half**2) / th**2
    return np.eye(3) + 0.5 * W + c2 * (W @ W)
