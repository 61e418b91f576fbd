"""Homogeneous transforms between frames (world, robot base, flange, camera).

Pure ndarray functions. A transform ``T_a_b`` (4, 4) maps coordinates of a point in
frame ``b`` to frame ``a``: ``p_a = T_a_b @ p_b``. Angles in radians, lengths in metres.
"""

from __future__ import annotations

import numpy as np

from servocell._validate import as_array
from servocell.errors import InputError


def rotx(angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) about x by ``angle`` rad."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def roty(angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) about y by ``angle`` rad."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rotz(angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) about z by ``angle`` rad."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def homogeneous(rotation: np.ndarray | None = None, translation=None) -> np.ndarray:
    """Build a (4, 4) transform from a (3, 3) rotation and a (3,) translation (m)."""
    T = np.eye(4)
    if rotation is not None:
        T[:3, :3] = as_array("rotation", rotation, (3, 3))
    if translation is not None:
        T[:3, 3] = as_array("translation", translation, (3,))
    return T


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform (4, 4), using R^T rather than a general inverse."""
    T = as_array("T", T, (4, 4))
    R, p = T[:3, :3], T[:3, 3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ p
    return out


def apply(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a (4, 4) transform to points (N, 3) or a single point (3,)."""
    T = as_array("T", T, (4, 4))
    pts = np.asarray(points, dtype=float)
    if pts.shape == (3,):
        return T[:3, :3] @ pts + T[:3, 3]
    pts = as_array("points", pts, (None, 3))
    return pts @ T[:3, :3].T + T[:3, 3]


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Angle (rad) of the rotation that takes ``R_a`` to ``R_b`` (both (3, 3))."""
    R = np.asarray(R_a, dtype=float).T @ np.asarray(R_b, dtype=float)
    # atan2 of sin and cos keeps full precision near 0 and pi (arccos alone does not)
    s = 0.5 * np.linalg.norm([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    c = (np.trace(R) - 1.0) / 2.0
    return float(np.arctan2(s, c))


def rotation_angles(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """:func:`rotation_angle` over stacks: ``R_a``, ``R_b`` (..., 3, 3), broadcast; (...,) rad.

    The same formula, vectorized (one call for a whole trajectory instead of one per
    sample).
    """
    R_a, R_b = np.asarray(R_a, dtype=float), np.asarray(R_b, dtype=float)
    if R_a.shape[-2:] != (3, 3) or R_b.shape[-2:] != (3, 3):
        raise InputError("R_a, R_b", "rotation stacks (..., 3, 3)", (R_a.shape, R_b.shape))
    R = np.swapaxes(R_a, -1, -2) @ R_b
    v = np.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]],
        axis=-1,
    )
    s = 0.5 * np.linalg.norm(v, axis=-1)
    c = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arctan2(s, c)
