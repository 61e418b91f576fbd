"""From a commanded camera twist to joint rates: pseudo-inverse, limits, avoidance.

A visual-servoing law commands a camera twist ``xi`` (6,); the robot realises it with
joint rates ``qd = J^+ xi`` where ``J`` (6, n) maps joint rates to that twist
(:class:`servocell.control.eye_in_hand.EyeInHand`,
:class:`servocell.control.eye_to_hand.EyeToHand`). On top of that:

- **avoidance term** (Chaumette & Marchand, "A redundancy-based iterative approach
  for avoiding joint limits", ICRA 2000, in its simplest gradient form):
  ``qd += -k (I - J^+ J) grad H``, ``H = 1/2 sum (max(0, |q_i - c_i| - a_i) / r_i)^2``,
  a cost that is zero in the central part of each joint's range (half-width ``a_i``
  = ``activation`` times the half-range ``r_i``, centre ``c_i``) and grows towards
  the limits. Projected onto the null space of ``J``, it never disturbs the twist;
  with six joints and a six-dof task that null space is empty away from singular
  configurations, so the term acts only on redundant robots or rank-deficient ``J``.
- **clamp**: ``qd`` is scaled by one factor ``0 <= scale <= 1`` (so the camera keeps
  the commanded direction, only slower) such that every joint stays within its
  limits minus ``margin`` after one period ``dt`` and under its rated speed. A joint
  already at its margin and commanded outwards stops the whole robot (``scale = 0``);
  the caller sees it in ``scale``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from servocell._validate import as_array, positive
from servocell.errors import InputError

__all__ = ["JointLimits", "resolve_joint_rates"]


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Joint ranges, rated speeds and the avoidance settings.

    Parameters
    ----------
    qlim : (n, 2) array_like
        Lower and upper limits, rad (e.g. ``DHRobot.qlim``).
    rated_speed : (n,) array_like, optional
        Largest joint speeds, rad/s, > 0; no speed limit if None.
    margin : float
        Distance kept from each limit, rad, >= 0.
    avoidance_gain : float
        ``k`` of the avoidance term, 1/s, >= 0 (0 turns it off).
    activation : float
        Fraction of each half-range, in [0, 1), inside which the avoidance cost is zero.
    """

    qlim: np.ndarray
    rated_speed: np.ndarray | None = None
    margin: float = 0.0
    avoidance_gain: float = 0.0
    activation: float = 0.8

    def __post_init__(self) -> None:
        qlim = as_array("qlim", self.qlim, (None, 2)).copy()
        if np.any(qlim[:, 1] - qlim[:, 0] <= 0.0):
            raise InputError("qlim", "lower < upper for every joint (rad)", qlim)
        margin = float(self.margin)
        if not (np.isfinite(margin) and 0.0 <= 2.0 * margin < np.min(qlim[:, 1] - qlim[:, 0])):
            raise InputError("margin", "0 <= margin < half the smallest range (rad)", margin)
        k = float(self.avoidance_gain)
        if not (np.isfinite(k) and k >= 0.0):
            raise InputError("avoidance_gain", "a gain >= 0 (1/s)", k)
        a = float(self.activation)
        if not (0.0 <= a < 1.0):
            raise InputError("activation", "a fraction in [0, 1)", a)
        speed = None
        if self.rated_speed is not None:
            speed = as_array("rated_speed", self.rated_speed, (qlim.shape[0],)).copy()
            if np.any(speed <= 0.0):
                raise InputError("rated_speed", "speeds > 0 (rad/s)", speed)
            speed.flags.writeable = False
        qlim.flags.writeable = False
        object.__setattr__(self, "qlim", qlim)
        object.__setattr__(self, "rated_speed", speed)
        object.__setattr__(self, "margin", margin)
        object.__setattr__(self, "avoidance_gain", k)
        object.__setattr__(self, "activation", a)

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.qlim.shape[0]

    def cost_gradient(self, q: np.ndarray) -> np.ndarray:
        """``grad H`` (n,), 1/rad, of the avoidance cost at ``q`` (n,) rad."""
        c = self.qlim.mean(axis=1)
        r = 0.5 * (self.qlim[:, 1] - self.qlim[:, 0])
        d = q - c
        over = np.maximum(0.0, np.abs(d) - self.activation * r)
        return np.sign(d) * over / r**2


def resolve_joint_rates(
    J: np.ndarray,
    twist: np.ndarray,
    q: np.ndarray,
    dt: float,
    limits: JointLimits | None = None,
    damping: float = 0.0,
) -> tuple[np.ndarray, float]:
    """Joint rates (n,), rad/s, realising ``twist`` (6,) through ``J`` (6, n).

    Parameters
    ----------
    J : (6, n) array_like
        Twist Jacobian (twist per joint rate).
    twist : (6,) array_like
        Commanded twist, m/s and rad/s, in ``J``'s frame.
    q : (n,) array_like
        Current joint angles, rad.
    dt : float
        Control period, s (for the position clamp).
    limits : JointLimits, optional
        Limits, rated speeds and avoidance; plain ``J^+ twist`` if None.
    damping : float
        Damped least squares ``J^T (J J^T + damping^2 I)^-1``, same unit as ``J``;
        0 for the pseudo-inverse.

    Returns
    -------
    qd : (n,) ndarray
        Joint rates, rad/s.
    scale : float
        The clamp's factor in [0, 1] (1: the twist is realised in full).
    """
    J = as_array("J", J, (6, None))
    n = J.shape[1]
    xi = as_array("twist", twist, (6,))
    q = as_array("q", q, (n,))
    dt = positive("dt", dt)
    lam = float(damping)
    if not (np.isfinite(lam) and lam >= 0.0):
        raise InputError("damping", "a damping >= 0", damping)
    if limits is not None and (not isinstance(limits, JointLimits) or limits.n != n):
        raise InputError("limits", f"JointLimits for {n} joints", limits)
    return resolve_joint_rates_unchecked(J, xi, q, dt, limits, lam)


def resolve_joint_rates_unchecked(
    J: np.ndarray,
    xi: np.ndarray,
    q: np.ndarray,
    dt: float,
    limits: JointLimits | None,
    lam: float,
    Jp: np.ndarray | None = None,
) -> tuple[np.ndarray, float]:
    """:func:`resolve_joint_rates` of checked arguments (``limits`` for ``J``'s joints,
    ``lam`` the float damping; ``Jp`` the inverse if the caller has it): no checks,
    what a block calls per frame."""
    n = J.shape[1]
    if Jp is None and lam > 0.0:
        Jp = J.T @ np.linalg.inv(J @ J.T + lam**2 * np.eye(6))
    elif Jp is None:
        Jp = np.linalg.pinv(J)
    qd = Jp @ xi
    if limits is None:
        return qd, 1.0
    if limits.avoidance_gain > 0.0:
        qd = qd - limits.avoidance_gain * (np.eye(n) - Jp @ J) @ limits.cost_gradient(q)
    scale = 1.0
    lo = limits.qlim[:, 0] + limits.margin
    hi = limits.qlim[:, 1] - limits.margin
    for i in range(n):
        step = qd[i] * dt
        room = (hi[i] - q[i]) if step > 0.0 else (lo[i] - q[i])
        if step != 0.0:
            scale = min(scale, max(0.0, room / step))
        if limits.rated_speed is not None and abs(qd[i]) > 0.0:
            scale = min(scale, limits.rated_speed[i] / abs(qd[i]))
    return scale * qd, scale
