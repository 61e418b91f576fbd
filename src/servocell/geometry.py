"""Generic geometry and motion the stages share: rigid fits and the quintic blend.

Pure ndarray functions at the bottom of the package (they import only
:mod:`servocell.transforms`), so a loop, a controller and the replay can use them
without reaching up into the 6-DOF cell.
"""

from __future__ import annotations

import numpy as np

from servocell import transforms as tr

__all__ = ["kabsch", "kabsch_stack", "move_duration", "quintic", "quintic_blend"]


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


def kabsch_stack(model: np.ndarray, measured: np.ndarray) -> np.ndarray:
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


def quintic_blend(s):
    """The rest-to-rest quintic blend ``s^3 (10 - 15 s + 6 s^2)`` of a phase ``s`` in [0, 1].

    Zero slope and curvature at both ends. Plain arithmetic, so ``s`` may be a float,
    an ndarray or a CasADi expression (the compiled blocks use the same formula).
    """
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def quintic(q0, q1, duration: float, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rest-to-rest quintic ``q(t)``, ``qd``, ``qdd`` (..., n) for times ``t`` (...,).

    Held at ``q1`` after ``duration``.
    """
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    tau = np.clip(np.asarray(t, float) / duration, 0.0, 1.0)[..., None]
    s = quintic_blend(tau)
    sd = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / duration
    sdd = (60 * tau - 180 * tau**2 + 120 * tau**3) / duration**2
    dq = q1 - q0
    return q0 + s * dq, sd * dq, sdd * dq
