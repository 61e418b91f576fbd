"""The kinematic visual-servoing loop: an ideal velocity-controlled camera, one law.

:func:`~servocell.control.ibvs.simulate_ibvs`, :func:`~servocell.control.pbvs.simulate_pbvs`
and :func:`~servocell.control.hybrid.simulate_hybrid` differ only in what their law
measures; each sample they hold the law's twist over the period and integrate the pose
exactly, ``T_{k+1} = T_k @ se3_exp(xi_k dt)`` (:func:`servo`).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable

import numpy as np

from servocell._validate import as_array, positive, whole
from servocell.camera.mounting import check_rigid
from servocell.control.theta_u import skew

__all__ = ["check_sim_args", "se3_exp", "servo"]


def se3_exp(twist: np.ndarray) -> np.ndarray:
    """Exponential ``exp([xi])`` (4, 4) of a twist ``xi = (v, w)`` (6,), m and rad.

    Closed form (Rodrigues for the rotation, the left Jacobian ``V`` for the
    translation), with Taylor series below 1e-4 rad where the closed form cancels.
    Applied on the right, ``T @ se3_exp(xi * dt)`` is the pose after moving with the
    constant body twist ``xi`` (m/s, rad/s) for ``dt`` s.
    """
    xi = as_array("twist", twist, (6,))
    v, w = xi[:3], xi[3:]
    th = float(np.linalg.norm(w))
    W = skew(w)
    W2 = W @ W
    if th < 1e-4:
        # Series to the order whose next term is below 1e-17 at th = 1e-4.
        a = 1.0 - th**2 / 6.0 + th**4 / 120.0
        b = 0.5 - th**2 / 24.0 + th**4 / 720.0
        c = 1.0 / 6.0 - th**2 / 120.0 + th**4 / 5040.0
    else:
        a = np.sin(th) / th
        b = (1.0 - np.cos(th)) / th**2
        c = (th - np.sin(th)) / th**3
    T = np.eye(4)
    T[:3, :3] = np.eye(3) + a * W + b * W2
    T[:3, 3] = (np.eye(3) + b * W + c * W2) @ v
    return T


def check_sim_args(T_world_camera0, dt, steps) -> tuple[np.ndarray, float, int]:
    """The start pose (a rigid (4, 4), copied), the period (s, > 0) and the steps (>= 1)."""
    T = check_rigid("T_world_camera0", T_world_camera0)
    dt = positive("dt", dt)
    whole("steps", steps, 1, "an integer >= 1")
    return T.copy(), dt, int(steps)


def servo(
    T_world_camera0: np.ndarray,
    dt: float,
    steps: int,
    law: Callable[[int, np.ndarray], dict[str, np.ndarray] | None],
) -> tuple[dict[str, list], bool]:
    """Run ``law`` on an ideal velocity-controlled camera for ``steps`` periods of ``dt`` s.

    At each sample ``k`` (``t = k dt``, k = 0 .. steps) ``law(k, T_world_camera)``
    returns that sample's records, ``"twist"`` (6,) m/s, rad/s among them (the body
    twist held until the next sample), or None to stop the run (a point behind the
    camera). The pose is re-orthonormalized after each step against round-off drift.

    Returns
    -------
    records : dict of lists
        Each record's values per sample, and ``"T_world_camera"`` (4, 4) the pose the
        sample was taken at.
    completed : bool
        False when the law stopped the run.
    """
    T = np.array(T_world_camera0, dtype=float)
    records: dict[str, list] = defaultdict(list, {"T_world_camera": []})
    for k in range(steps + 1):
        sample = law(k, T)
        if sample is None:
            return records, False
        records["T_world_camera"].append(T)
        for key, value in sample.items():
            records[key].append(value)
        T = T @ se3_exp(sample["twist"] * dt)
        u, _, vt = np.linalg.svd(T[:3, :3])
        T[:3, :3] = u @ vt
    return records, True
