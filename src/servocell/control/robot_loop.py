"""Kinematic closed loop of a visual-servoing law on a robot (eye-in-hand or eye-to-hand).

The robot is velocity controlled and ideal: the joint rates computed at ``t = k dt``
are held over the period, ``q_{k+1} = q_k + qd_k dt`` (what a sampled joint-velocity
interface does). The sensor is ideal too: :class:`IdealSensorLaw` turns the true
camera-target pose into the law's inputs (image points and depths for IBVS, the pose
for PBVS, the reference point, depth and rotation for 2.5D). The dynamic cell with its
inner joint loops, sampling and image noise is another issue's subject; the laws are
pure maps and plug in there unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from servocell._validate import as_array, positive, whole
from servocell.control.eye_in_hand import EyeInHand
from servocell.control.eye_to_hand import EyeToHand
from servocell.control.hybrid import HybridController
from servocell.control.ibvs import IBVSController
from servocell.control.joint_rates import JointLimits
from servocell.control.pbvs import PBVSController
from servocell.errors import InputError
from servocell.transforms import apply

__all__ = ["IdealSensorLaw", "simulate_robot"]

Law = IBVSController | PBVSController | HybridController


@dataclass(frozen=True, eq=False)
class IdealSensorLaw:
    """A law fed with exact measurements computed from ``T_camera_target``.

    Parameters
    ----------
    controller : IBVSController, PBVSController or HybridController
    points_target : (N, 3) array_like, optional
        The target's points in its frame, m; required for IBVS.
    """

    controller: Law
    points_target: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.controller, IBVSController | PBVSController | HybridController):
            raise InputError(
                "controller",
                "an IBVSController, PBVSController or HybridController",
                self.controller,
            )
        if isinstance(self.controller, IBVSController):
            n = self.controller.desired_features.shape[0]
            if self.points_target is None:
                raise InputError("points_target", f"({n}, 3) target points for IBVS", None)
            pts = as_array("points_target", self.points_target, (n, 3)).copy()
            pts.flags.writeable = False
            object.__setattr__(self, "points_target", pts)

    @property
    def smooth_start_mu(self) -> float | None:
        """The controller's smooth-start rate, 1/s (None: off)."""
        return self.controller.smooth_start_mu

    def visible(self, T_camera_target: np.ndarray) -> bool:
        """Whether the law's points are in front of the camera (``Z > 0``)."""
        c = self.controller
        if isinstance(c, IBVSController):
            return bool(np.all(apply(T_camera_target, self.points_target)[:, 2] > 0.0))
        if isinstance(c, HybridController):
            return bool(apply(T_camera_target, c.reference_point)[2] > 0.0)
        return True

    def _inputs(self, T_ct: np.ndarray) -> tuple:
        c = self.controller
        if isinstance(c, IBVSController):
            pc = apply(T_ct, self.points_target)
            return c.camera.project(pc), pc[:, 2]
        if isinstance(c, HybridController):
            return c.measure(T_ct)
        return (T_ct,)

    def e1(self, T_camera_target: np.ndarray) -> np.ndarray:
        """The controller's ``e1`` (6,) at the true pose."""
        return self.controller.e1(*self._inputs(T_camera_target))

    def twist(
        self, T_camera_target: np.ndarray, t: float = 0.0, e1_initial: np.ndarray | None = None
    ) -> np.ndarray:
        """The controller's camera twist (6,), m/s and rad/s, at the true pose."""
        return self.controller.twist(*self._inputs(T_camera_target), t=t, e1_initial=e1_initial)


def simulate_robot(
    cell: EyeInHand | EyeToHand,
    law: IdealSensorLaw,
    q0: np.ndarray,
    dt: float,
    steps: int,
    limits: JointLimits | None = None,
    damping: float = 0.0,
) -> dict[str, np.ndarray]:
    """Kinematic closed loop: law -> camera twist -> joint rates -> joints.

    Parameters
    ----------
    cell : EyeInHand or EyeToHand
        The camera configuration and its robot.
    law : IdealSensorLaw
    q0 : (n,) array_like
        Initial joint angles, rad.
    dt : float
        Control period, s, > 0.
    steps : int
        Number of periods, >= 1.
    limits : JointLimits, optional
        Joint limits, rated speeds and avoidance
        (:func:`servocell.control.joint_rates.resolve_joint_rates`).
    damping : float
        Damped least squares factor (0: pseudo-inverse).

    Returns
    -------
    dict of ndarray
        ``t`` (K,) s; ``q`` (K, n) rad; ``qd`` (K, n) rad/s (applied from ``t[k]``);
        ``T_camera_target`` (K, 4, 4) m; ``twist`` (K, 6) commanded, m/s and rad/s;
        ``scale`` (K,) the clamp's factor; ``completed`` 0-d bool (False if the law's
        points went behind the camera, which stops the run).
    """
    if not isinstance(cell, EyeInHand | EyeToHand):
        raise InputError("cell", "an EyeInHand or EyeToHand", cell)
    if not isinstance(law, IdealSensorLaw):
        raise InputError("law", "an IdealSensorLaw", law)
    q = as_array("q0", q0, (cell.robot.n,)).copy()
    dt = positive("dt", dt)
    whole("steps", steps, 1, "an integer >= 1")
    qs, qds, rel, twists, scales = [], [], [], [], []
    e1_initial = None
    completed = True
    for k in range(int(steps) + 1):
        T_ct = cell.relative_pose(q)
        if not law.visible(T_ct):
            completed = False
            break
        if k == 0 and law.smooth_start_mu is not None:
            e1_initial = law.e1(T_ct)
        xi = law.twist(T_ct, k * dt, e1_initial)
        qd, scale = cell.joint_rates(q, xi, dt, limits, damping)
        qs.append(q.copy())
        qds.append(qd)
        rel.append(T_ct)
        twists.append(xi)
        scales.append(scale)
        q = q + qd * dt
    n, m = len(qs), cell.robot.n
    return {
        "t": dt * np.arange(n),
        "q": np.array(qs).reshape(n, m),
        "qd": np.array(qds).reshape(n, m),
        "T_camera_target": np.array(rel).reshape(n, 4, 4),
        "twist": np.array(twists).reshape(n, 6),
        "scale": np.array(scales),
        "completed": np.array(completed),
    }
