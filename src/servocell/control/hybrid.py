"""2.5D (hybrid) visual servoing: ``(x, y, log(Z/Z*), theta u)`` (Malis, Chaumette, Boudet).

The features mix the image and the pose (Malis, Chaumette & Boudet, "2 1/2 D visual
servoing", IEEE T-RA 15(2), 1999; Chaumette & Hutchinson, IEEE RAM 2007, Part II):
the normalized image point ``(x, y)`` of one reference point of the target, the log of
its depth ratio ``Z / Z*`` and ``theta u`` of ``c*R_c`` (in a real cell the ratio and
the rotation come from a homography or a pose measurement). With the camera's twist
``(v, w)`` in the current camera frame (the :mod:`servocell.control.ibvs` convention)::

    d/dt (x, y, log Z) = L_v v + L_vw w,     d/dt theta u = L_thetau w

    L_v  = (1/Z) [[-1, 0, x], [0, -1, y], [0, 0, -1]]
    L_vw = [[x y, -(1 + x^2), y], [1 + y^2, -x y, -x], [-y, x, 0]]

``L = [[L_v, L_vw], [0, L_thetau]]`` is upper block triangular and invertible for
``Z > 0``, ``theta < 2 pi``: the law ``v_c = -lambda L^-1 e`` decouples rotation
(``w = -lambda theta u``) from the image point, which moves on a straight line in the
image, and has no singularity in the workspace.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from servocell._validate import as_array, positive
from servocell.camera.models import PinholeCamera
from servocell.camera.mounting import check_rigid
from servocell.control.gain import AdaptiveGain, check_gain, check_mu, control_law
from servocell.control.ibvs import check_camera
from servocell.control.kinematic_loop import check_sim_args, servo
from servocell.control.theta_u import (
    check_rotation,
    theta_u,
    theta_u_interaction,
    theta_u_unchecked,
)
from servocell.errors import InputError
from servocell.transforms import apply, invert

__all__ = ["HybridController", "hybrid_error", "hybrid_interaction_matrix", "simulate_hybrid"]


def hybrid_interaction_matrix(xy: np.ndarray, depth: float, tu: np.ndarray) -> np.ndarray:
    """Interaction matrix (6, 6) of ``(x, y, log Z, theta u)``.

    Parameters
    ----------
    xy : (2,) array_like
        Normalized image point ``(X/Z, Y/Z)`` of the reference point, dimensionless.
    depth : float
        Its depth ``Z`` > 0, m.
    tu : (3,) array_like
        ``theta u`` of ``c*R_c``, rad.

    Returns
    -------
    (6, 6) ndarray
        ``e_dot = L @ (v, w)``, camera twist in the current camera frame (m/s, rad/s).
    """
    x, y = as_array("xy", xy, (2,))
    return _hybrid_interaction_matrix(x, y, positive("depth", depth), tu)


def _hybrid_interaction_matrix(x: float, y: float, Z: float, tu: np.ndarray) -> np.ndarray:
    """:func:`hybrid_interaction_matrix` of checked values (no checks: per frame)."""
    L = np.zeros((6, 6))
    L[:3, :3] = np.array([[-1.0, 0.0, x], [0.0, -1.0, y], [0.0, 0.0, -1.0]]) / Z
    L[:3, 3:] = [[x * y, -(1.0 + x * x), y], [1.0 + y * y, -x * y, -x], [-y, x, 0.0]]
    L[3:, 3:] = theta_u_interaction(tu)
    return L


def hybrid_error(
    xy: np.ndarray, depth: float, R_desired_current: np.ndarray, xy_star: np.ndarray, depth_star
) -> np.ndarray:
    """``e = (x - x*, y - y*, log(Z / Z*), theta u)`` (6,), dimensionless and rad."""
    xy = as_array("xy", xy, (2,))
    xy_star = as_array("xy_star", xy_star, (2,))
    Z, Zs = positive("depth", depth), positive("depth_star", depth_star)
    tu = theta_u(check_rotation("R_desired_current", R_desired_current))
    return np.concatenate([xy - xy_star, [np.log(Z / Zs)], tu])


@dataclass(frozen=True, eq=False)
class HybridController:
    """2.5D law (pure map ``(point, Z, rotation, t) -> camera twist``).

    Parameters
    ----------
    camera : PinholeCamera
        Distortion-free camera: image points in its unit are normalized with it.
    T_desired_camera_target : (4, 4) array_like
        Target pose in the desired camera frame, m.
    gain : float or AdaptiveGain
        ``lambda``, 1/s.
    reference_point : (3,) array_like
        The servoed point in the target frame, m (default: the target origin).
    smooth_start_mu : float, optional
        ``mu`` > 0, 1/s, of the smooth start; None for the plain law.
    """

    camera: PinholeCamera
    T_desired_camera_target: np.ndarray
    gain: float | AdaptiveGain
    reference_point: np.ndarray = (0.0, 0.0, 0.0)
    smooth_start_mu: float | None = None

    def __post_init__(self) -> None:
        check_camera(self.camera)
        Td = check_rigid("T_desired_camera_target", self.T_desired_camera_target).copy()
        p = as_array("reference_point", self.reference_point, (3,)).copy()
        pc = apply(Td, p)
        if pc[2] <= 0.0:
            raise InputError(
                "reference_point", "a point in front of the desired camera (Z* > 0)", pc
            )
        for arr in (Td, p):
            arr.flags.writeable = False
        object.__setattr__(self, "T_desired_camera_target", Td)
        object.__setattr__(self, "reference_point", p)
        object.__setattr__(self, "gain", check_gain(self.gain))
        object.__setattr__(self, "smooth_start_mu", check_mu(self.smooth_start_mu))

    @property
    def desired_point(self) -> np.ndarray:
        """``(x*, y*)`` (2,), normalized, of the reference point at the goal."""
        pc = apply(self.T_desired_camera_target, self.reference_point)
        return pc[:2] / pc[2]

    @property
    def desired_depth(self) -> float:
        """``Z*``, m, of the reference point at the goal."""
        return float(apply(self.T_desired_camera_target, self.reference_point)[2])

    def measure(self, T_camera_target: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        """The law's inputs from a target pose: image point (2,) in the camera's unit,
        depth ``Z`` (m) and ``c*R_c`` (3, 3)."""
        return self._measure(check_rigid("T_camera_target", T_camera_target))

    def _measure(self, T: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        """:meth:`measure` of a rigid (4, 4) float pose the caller built (no rigidity
        check: per frame)."""
        pc = apply(T, self.reference_point)
        if pc[2] <= 0.0:
            raise InputError("T_camera_target", "the reference point in front (Z > 0)", pc)
        R = self.T_desired_camera_target[:3, :3] @ T[:3, :3].T
        return self.camera.project(pc[None])[0], float(pc[2]), R

    def _xy(self, s: np.ndarray) -> np.ndarray:
        return self.camera.normalize(as_array("s", s, (2,))[None])[0]

    def error(self, s: np.ndarray, Z: float, R_desired_current: np.ndarray) -> np.ndarray:
        """``e`` (6,) from the image point ``s`` (2,), depth ``Z`` m and ``c*R_c``."""
        return hybrid_error(
            self._xy(s), Z, R_desired_current, self.desired_point, self.desired_depth
        )

    def e1(self, s: np.ndarray, Z: float, R_desired_current: np.ndarray) -> np.ndarray:
        """``L^-1 e`` (6,), m and rad."""
        e = self.error(s, Z, R_desired_current)
        L = hybrid_interaction_matrix(self._xy(s), Z, e[3:])
        return np.linalg.solve(L, e)

    def _e1(self, s: np.ndarray, Z: float, R_desired_current: np.ndarray) -> np.ndarray:
        """:meth:`e1` of what :meth:`_measure` returns, without the per-call checks and
        with ``s`` normalized once (the same operations; what a law calls per frame)."""
        xy = self.camera.normalize(s[None])[0]
        tu = theta_u_unchecked(R_desired_current)
        e = np.concatenate([xy - self.desired_point, [np.log(Z / self.desired_depth)], tu])
        x, y = xy
        return np.linalg.solve(_hybrid_interaction_matrix(x, y, Z, e[3:]), e)

    def twist(
        self,
        s: np.ndarray,
        Z: float,
        R_desired_current: np.ndarray,
        t: float = 0.0,
        e1_initial: np.ndarray | None = None,
    ) -> np.ndarray:
        """Camera twist (6,), m/s and rad/s, current camera frame.

        Parameters
        ----------
        s : (2,) array_like
            Image of the reference point, camera's image unit (undistorted).
        Z : float
            Its depth, m (``Z/Z*`` times the known ``Z*`` when a homography gives the ratio).
        R_desired_current : (3, 3) array_like
            ``c*R_c``, the current camera orientation in the desired camera frame.
        t, e1_initial
            As :meth:`servocell.control.ibvs.IBVSController.twist`.
        """
        return control_law(
            self.e1(s, Z, R_desired_current), self.gain, self.smooth_start_mu, t, e1_initial
        )


def simulate_hybrid(
    controller: HybridController,
    T_world_target: np.ndarray,
    T_world_camera0: np.ndarray,
    dt: float,
    steps: int,
) -> dict[str, np.ndarray]:
    """Kinematic closed-loop 2.5D servoing (as :func:`servocell.control.pbvs.simulate_pbvs`).

    Returns
    -------
    dict of ndarray
        ``t`` (K,) s; ``T_world_camera`` (K, 4, 4); ``T_camera_target`` (K, 4, 4);
        ``features`` (K, 2) image of the reference point, camera unit; ``error`` (K, 6);
        ``twist`` (K, 6) m/s, rad/s; ``completed`` 0-d bool (False when the reference
        point reached ``Z <= 0``).
    """
    if not isinstance(controller, HybridController):
        raise InputError("controller", "a HybridController", controller)
    T_wt = check_rigid("T_world_target", T_world_target)
    T, dt, steps = check_sim_args(T_world_camera0, dt, steps)
    e1_initial = None

    def law(k: int, T: np.ndarray) -> dict[str, np.ndarray] | None:
        nonlocal e1_initial
        T_ct = invert(T) @ T_wt
        if apply(T_ct, controller.reference_point)[2] <= 0.0:
            return None
        s, Z, R = controller.measure(T_ct)
        if k == 0 and controller.smooth_start_mu is not None:
            e1_initial = controller.e1(s, Z, R)
        xi = controller.twist(s, Z, R, k * dt, e1_initial)
        error = controller.error(s, Z, R)
        return {"T_camera_target": T_ct, "features": s, "error": error, "twist": xi}

    rec, completed = servo(T, dt, steps, law)
    n = len(rec["T_world_camera"])
    return {
        "t": dt * np.arange(n),
        "T_world_camera": np.array(rec["T_world_camera"]).reshape(n, 4, 4),
        "T_camera_target": np.array(rec["T_camera_target"]).reshape(n, 4, 4),
        "features": np.array(rec["features"]).reshape(n, 2),
        "error": np.array(rec["error"]).reshape(n, 6),
        "twist": np.array(rec["twist"]).reshape(n, 6),
        "completed": np.array(completed),
    }
