"""Dynamic parameters of a serial robot, as data (SI units).

One :class:`LinkInertia` (mass, centre of mass, inertia) and one :class:`Actuator`
(gear ratio, rotor inertia, damping, friction, rated torque and speed) per joint,
with gravity, in :class:`DynamicParams`; :func:`with_payload` adds a point mass
to the last link. :mod:`servocell.robots.dynamics` builds the Pinocchio model
from them; :class:`servocell.robots.urdf.URDFRobot` reads its ``<inertial>`` data
into them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from servocell._validate import as_array, non_negative
from servocell.errors import InputError

__all__ = ["Actuator", "DynamicParams", "LinkInertia", "check_inertia", "with_payload"]


def _frozen_array(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    """A read-only float copy of ``value`` checked against ``shape`` (dataclasses stay frozen)."""
    arr = as_array(name, value, shape).copy()
    arr.flags.writeable = False
    return arr


def _pos(name: str, value) -> float:
    x = non_negative(name, value)
    if x == 0.0:
        raise InputError(name, "a positive number", value)
    return x


def check_inertia(name: str, inertia: np.ndarray) -> np.ndarray:
    """The principal moments of a physical inertia tensor, else an :class:`InputError`.

    Parameters
    ----------
    name : str
        What the error names.
    inertia : (3, 3) ndarray
        Finite tensor about the centre of mass, kg m^2.

    Returns
    -------
    (3,) ndarray
        The principal moments, ascending, kg m^2.
    """
    if not np.allclose(inertia, inertia.T, rtol=0.0, atol=1e-12 * (1 + abs(inertia).max())):
        raise InputError(name, "a symmetric (3, 3) tensor, kg m^2", inertia)
    p = np.linalg.eigvalsh(inertia)
    tol = 1e-12 * (1.0 + p.max())
    # Principal moments of a real body: non-negative, each <= sum of the others.
    if p.min() < -tol or p[2] > p[0] + p[1] + tol:
        raise InputError(name, "a physical inertia (PSD, triangle inequality), kg m^2", inertia)
    return p


@dataclass(frozen=True, eq=False)
class LinkInertia:
    """Rigid-body parameters of one link, expressed in the DH frame of that link.

    Attributes
    ----------
    mass : float
        Link mass, kg (> 0).
    com : (3,) ndarray
        Centre of mass in DH frame ``i`` (the frame attached to the link's far
        end by the DH convention), m.
    inertia : (3, 3) ndarray
        Inertia tensor about the centre of mass, axes of DH frame ``i``, kg m^2.
        Must be symmetric positive semi-definite and satisfy the triangle
        inequalities of its principal moments (a physical body).
    """

    mass: float
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", _pos("mass", self.mass))
        object.__setattr__(self, "com", _frozen_array("com", self.com, (3,)))
        inertia = _frozen_array("inertia", self.inertia, (3, 3))
        check_inertia("inertia", inertia)
        object.__setattr__(self, "inertia", inertia)


@dataclass(frozen=True)
class Actuator:
    """A joint drive: motor plus ideal gear (see the module docstring for the reflection).

    Attributes
    ----------
    gear_ratio : float
        ``r`` = motor speed / joint speed (> 0, typically 50-200 for robots).
    rotor_inertia : float
        ``J_m``, rotor (plus high-speed gear stage) inertia, motor side, kg m^2.
    motor_damping : float
        ``B_m``, viscous damping, motor side, N m s/rad.
    rated_torque : float
        Rated (continuous) torque, joint side, N m (> 0).
    rated_speed : float
        Rated speed, joint side, rad/s (> 0).
    """

    gear_ratio: float
    rotor_inertia: float = 0.0
    motor_damping: float = 0.0
    rated_torque: float = np.inf
    rated_speed: float = np.inf

    def __post_init__(self) -> None:
        object.__setattr__(self, "gear_ratio", _pos("gear_ratio", self.gear_ratio))
        for name in ("rotor_inertia", "motor_damping"):
            object.__setattr__(self, name, non_negative(name, getattr(self, name)))
        for name in ("rated_torque", "rated_speed"):
            value = getattr(self, name)
            try:
                x = float(value)
            except (TypeError, ValueError):
                x = np.nan
            if not (x > 0.0):  # inf allowed: "not rated"; NaN fails this test
                raise InputError(name, "a positive number (inf for unrated)", value)
            object.__setattr__(self, name, x)

    @property
    def reflected_inertia(self) -> float:
        """``r^2 J_m``, joint side, kg m^2."""
        return self.gear_ratio**2 * self.rotor_inertia

    @property
    def reflected_damping(self) -> float:
        """``r^2 B_m``, joint side, N m s/rad."""
        return self.gear_ratio**2 * self.motor_damping


@dataclass(frozen=True, eq=False)
class DynamicParams:
    """Dynamic parameters of a serial robot, SI units.

    Attributes
    ----------
    links : tuple of LinkInertia
        One per joint, base to flange (link ``i`` moves with joint ``i``).
    actuators : tuple of Actuator
        One per joint.
    gravity : (3,) ndarray
        Gravity acceleration in the world frame, m/s^2 (default ``(0, 0, -9.81)``).
    """

    links: tuple[LinkInertia, ...]
    actuators: tuple[Actuator, ...]
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -9.81]))

    def __post_init__(self) -> None:
        links, acts = tuple(self.links), tuple(self.actuators)
        if not all(isinstance(lk, LinkInertia) for lk in links):
            raise InputError("links", "a sequence of LinkInertia", self.links)
        if not all(isinstance(a, Actuator) for a in acts):
            raise InputError("actuators", "a sequence of Actuator", self.actuators)
        if len(links) != len(acts) or not links:
            raise InputError(
                "actuators", f"one Actuator per link ({len(links)})", f"{len(acts)} actuators"
            )
        object.__setattr__(self, "links", links)
        object.__setattr__(self, "actuators", acts)
        object.__setattr__(self, "gravity", _frozen_array("gravity", self.gravity, (3,)))

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.links)

    @property
    def gear_ratios(self) -> np.ndarray:
        """``r`` per joint, (n,)."""
        return np.array([a.gear_ratio for a in self.actuators])

    @property
    def reflected_inertia(self) -> np.ndarray:
        """Diagonal of ``J = diag(r^2 J_m)``, (n,), kg m^2."""
        return np.array([a.reflected_inertia for a in self.actuators])

    @property
    def reflected_damping(self) -> np.ndarray:
        """Diagonal of ``B = diag(r^2 B_m)``, (n,), N m s/rad."""
        return np.array([a.reflected_damping for a in self.actuators])

    @property
    def rated_torque(self) -> np.ndarray:
        """Rated joint torques, (n,), N m."""
        return np.array([a.rated_torque for a in self.actuators])

    @property
    def rated_speed(self) -> np.ndarray:
        """Rated joint speeds, (n,), rad/s."""
        return np.array([a.rated_speed for a in self.actuators])

    @property
    def total_mass(self) -> float:
        """Sum of the moving link masses, kg."""
        return float(sum(lk.mass for lk in self.links))


def with_payload(
    params: DynamicParams, mass: float, com: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0)
) -> DynamicParams:
    """Add a point-mass payload rigidly to the last link.

    Parameters
    ----------
    params : DynamicParams
        The robot without payload.
    mass : float
        Payload mass, kg (0 returns ``params`` unchanged).
    com : (3,) array_like
        Payload position in the last DH (flange) frame, m.

    Returns
    -------
    DynamicParams
        A copy whose last link is the combined body (parallel-axis theorem).
    """
    mass = non_negative("mass", mass)
    com = as_array("com", com, (3,))
    if mass == 0.0:
        return params
    last = params.links[-1]
    m = last.mass + mass
    c = (last.mass * last.com + mass * com) / m

    def shift(mi: float, d: np.ndarray) -> np.ndarray:
        # Steiner: inertia of a point mass mi at offset d about the new centre.
        return mi * (d @ d * np.eye(3) - np.outer(d, d))

    inertia = last.inertia + shift(last.mass, last.com - c) + shift(mass, com - c)
    links = (*params.links[:-1], LinkInertia(m, c, inertia))
    return DynamicParams(links, params.actuators, params.gravity)
