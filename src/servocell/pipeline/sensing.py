"""Camera-sensor model of the cell (paper Figure 9, upper path) and small geometry helpers.

The stages do not render images inside their loops: a marker's measured centroid is
its projection plus Gaussian noise whose per-frame standard deviation is
:func:`~servocell.imaging.centroid_std` of the pose's pixel noise (the mapping the
imaging module derives and tests against rendered images). Stage 1 does render a
picture, since that is how it estimates the pixel noise.

Feature vectors are ordered per point ``(u_l, v_l, u_r, v_r)``: for N points the
vector has 4N entries; its *left image* part is entries ``[0, 1, 4, 5, ...]``.
"""

from __future__ import annotations

import math

import numpy as np

from servocell import transforms as tr
from servocell.imaging import centroid_std
from servocell.pipeline.scene import CellScene

__all__ = [
    "LEFT",
    "centroid_sigma",
    "features",
    "kabsch",
    "marker_radius_px",
    "move_duration",
    "quintic",
    "seen",
    "triangulate",
]


def LEFT(n_points: int) -> np.ndarray:
    """Indices (2N,) of the left image's coordinates in a 4N feature vector."""
    return np.concatenate([[4 * i, 4 * i + 1] for i in range(n_points)]).astype(int)


def features(scene: CellScene, T_world_camera: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Stereo image coordinates (4N,) of world points (N, 3) m, px: per point u_l v_l u_r v_r."""
    pc = tr.apply(tr.invert(T_world_camera), points)
    left, right = scene.stereo.project(pc)
    return np.column_stack([left, right]).ravel()


def seen(scene: CellScene, T_world_camera: np.ndarray, points: np.ndarray) -> bool:
    """Whether every point (N, 3) is inside both images and both angles of view."""
    pc = tr.apply(tr.invert(T_world_camera), points)
    return bool(np.all(scene.stereo.in_view(pc)))


def triangulate(scene: CellScene, T_world_camera: np.ndarray, feats: np.ndarray) -> np.ndarray:
    """World points (N, 3), m, from a stereo feature vector (4N,) px (Eqs. 1-2 inverted)."""
    f = np.asarray(feats, float).reshape(-1, 4)
    pc = scene.stereo.triangulate(f[:, :2], f[:, 2:])
    return tr.apply(T_world_camera, pc)


def marker_radius_px(scene: CellScene, T_world_camera: np.ndarray, points, radius) -> np.ndarray:
    """Approximate image radius (N,) px of discs of ``radius`` m facing the camera."""
    pc = tr.apply(tr.invert(T_world_camera), points)
    return scene.fu_px * radius / np.linalg.norm(pc, axis=1)


def centroid_sigma(scene: CellScene, sigma_grey: float, radius_px) -> np.ndarray:
    """Per-frame std (N,) px of each centroid coordinate for pixel noise ``sigma_grey``.

    :func:`servocell.imaging.centroid_std` for the rendered contrast
    (foreground - background), flat-fielded as ``find_markers`` does.
    """
    c = scene.marker_foreground - scene.marker_background
    return np.array(
        [
            centroid_std(sigma_grey, c, float(r), background=scene.marker_background)
            for r in np.atleast_1d(radius_px)
        ]
    )


def kabsch(model: np.ndarray, measured: np.ndarray) -> np.ndarray:
    """Rigid transform (4, 4) best mapping ``model`` (N, 3) onto ``measured`` (N, 3).

    Least squares (Kabsch/Umeyama without scale); needs N >= 3 non-collinear points
    for a unique answer (with 2 points the roll about their line is arbitrary).
    """
    a, b = np.asarray(model, float), np.asarray(measured, float)
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    H = (a - ca).T @ (b - cb)
    U, _s, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return tr.homogeneous(R, cb - R @ ca)


def _kabsch_stack(model: np.ndarray, measured: np.ndarray) -> np.ndarray:
    """:func:`kabsch` of one model (N, 3) onto a stack of measurements (K, N, 3): (K, 4, 4).

    The same operations per measurement (numpy's per-matrix kernels for the products,
    SVDs and determinants; the tests check the bits against :func:`kabsch`).
    """
    a, b = np.asarray(model, float), np.asarray(measured, float)
    ca, cb = a.mean(axis=0), b.mean(axis=1)
    H = (a - ca).T @ (b - cb[:, None, :])
    U, _s, Vt = np.linalg.svd(H)
    Vt_T, U_T = np.swapaxes(Vt, -1, -2), np.swapaxes(U, -1, -2)
    D = np.zeros((b.shape[0], 3, 3))
    D[:, 0, 0] = D[:, 1, 1] = 1.0
    D[:, 2, 2] = np.sign(np.linalg.det(Vt_T @ U_T))
    R = Vt_T @ D @ U_T
    T = np.zeros((b.shape[0], 4, 4))
    T[:, :3, :3] = R
    T[:, :3, 3] = cb - R @ ca
    T[:, 3, 3] = 1.0
    return T


def move_duration(q0, q1, rated_speed_rad_s, t_min: float = 0.5) -> float:
    """Duration, s, of a synchronized quintic joint move at the rated axis speeds.

    A quintic rest-to-rest profile peaks at ``15/8`` of the mean speed, so axis
    ``i`` needs ``T >= 1.875 |dq_i| / v_i``; the slowest axis sets ``T``; at least
    ``t_min`` (settling of the joint loop).
    """
    dq = np.abs(np.asarray(q1, float) - np.asarray(q0, float))
    return max(t_min, float(np.max(1.875 * dq / np.asarray(rated_speed_rad_s))))


def quintic(q0, q1, duration: float, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rest-to-rest quintic ``q(t)``, ``qd``, ``qdd`` (..., n) for times ``t`` (...,).

    Held at ``q1`` after ``duration``.
    """
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    tau = np.clip(np.asarray(t, float) / duration, 0.0, 1.0)[..., None]
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    sd = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / duration
    sdd = (60 * tau - 180 * tau**2 + 120 * tau**3) / duration**2
    dq = q1 - q0
    return q0 + s * dq, sd * dq, sdd * dq


def deg(x: float) -> float:
    """Radians to degrees."""
    return x * 180.0 / math.pi
