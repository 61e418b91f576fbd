"""Geometric Jacobian of a serial chain of revolute joints (pure ndarray function)."""

from __future__ import annotations

import numpy as np


def geometric_jacobian(frames: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Geometric Jacobian of ``point`` for revolute joints, world coordinates.

    Joint ``i`` (1-based) turns about the z axis of frame ``i - 1``, so its column is
    ``[z_{i-1} x (p - o_{i-1}); z_{i-1}]``.

    Parameters
    ----------
    frames : (..., n + 1, 4, 4) ndarray
        Frames 0..n in the world (as from :meth:`DHRobot.fkine_all`), m.
    point : (..., 3) ndarray, m
        The point whose velocity is wanted (the tool origin), world coordinates.

    Returns
    -------
    (..., 6, n) ndarray
        Rows 0-2: linear velocity of ``point`` (m/s per rad/s); rows 3-5: angular
        velocity of the last link (rad/s per rad/s).
    """
    frames = np.asarray(frames, dtype=float)
    point = np.asarray(point, dtype=float)
    z = frames[..., :-1, :3, 2]  # (..., n, 3): joint axes
    o = frames[..., :-1, :3, 3]  # (..., n, 3): points on the axes
    lin = np.cross(z, point[..., None, :] - o)
    return np.concatenate([np.swapaxes(lin, -1, -2), np.swapaxes(z, -1, -2)], axis=-2)
