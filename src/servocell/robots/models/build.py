"""What the built-in robot models share: DH rows from a table, solids, drive data.

Each model file (:mod:`~servocell.robots.models.irb4600`,
:mod:`~servocell.robots.models.ur5`) is data (its DH table, masses, solids and drive
figures); these functions turn that data into the kinematic and dynamic models.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from servocell._validate import as_array
from servocell.robots.dh import DHLink, DHRobot
from servocell.robots.dynamic_params import Actuator, DynamicParams, LinkInertia, with_payload
from servocell.robots.dynamics import Dynamics

__all__ = [
    "box_inertia",
    "cylinder_inertia",
    "dh_links",
    "dh_robot",
    "drive_params",
    "model_dynamics",
]

_DEG = np.pi / 180.0


def dh_links(table: Sequence[Sequence[float]]) -> tuple[DHLink, ...]:
    """DH rows (rad, m) from ``(d m, a m, alpha deg, offset deg, lower deg, upper deg)`` rows."""
    return tuple(
        DHLink(d, a, alpha * _DEG, offset * _DEG, (lo * _DEG, hi * _DEG))
        for d, a, alpha, offset, lo, hi in table
    )


def dh_robot(table: Sequence[Sequence[float]], name: str, base: np.ndarray | None) -> DHRobot:
    """The robot of a DH ``table`` (as :func:`dh_links`) with its base pose (4, 4) in the world."""
    base = np.eye(4) if base is None else as_array("base", base, (4, 4))
    return DHRobot(dh_links(table), name=name, base=base)


def cylinder_inertia(mass: float, radius: float, length: float, axis: int) -> np.ndarray:
    """Inertia (3, 3) of a solid cylinder about its centre, its axis along frame axis ``axis``."""
    across = mass * (3.0 * radius**2 + length**2) / 12.0
    diag = np.full(3, across)
    diag[axis] = 0.5 * mass * radius**2
    return np.diag(diag)


def box_inertia(mass: float, sx: float, sy: float, sz: float) -> np.ndarray:
    """Inertia (3, 3) of a solid box of side lengths sx, sy, sz (m) about its centre."""
    return np.diag(mass / 12.0 * np.array([sy**2 + sz**2, sx**2 + sz**2, sx**2 + sy**2]))


def drive_params(
    links: Sequence[LinkInertia],
    *,
    gear_ratio: Sequence[float],
    rotor_inertia: Sequence[float],
    motor_damping: Sequence[float],
    rated_torque_nm: Sequence[float],
    rated_speed_deg_s: Sequence[float],
    gravity: Sequence[float],
    payload_kg: float,
    payload_com: Sequence[float],
) -> DynamicParams:
    """Dynamic parameters from the links' inertias and each joint's drive figures.

    ``gear_ratio`` (motor / joint speed), ``rotor_inertia`` (kg m^2, motor side),
    ``motor_damping`` (N m s/rad, motor side), ``rated_torque_nm`` and
    ``rated_speed_deg_s`` per joint; ``gravity`` (3,) m/s^2 in the world; a point
    payload of ``payload_kg`` at ``payload_com`` (3,) m in the flange frame.
    """
    actuators = tuple(
        Actuator(r, jm, bm, tau, spd * _DEG)
        for r, jm, bm, tau, spd in zip(
            gear_ratio,
            rotor_inertia,
            motor_damping,
            rated_torque_nm,
            rated_speed_deg_s,
            strict=True,
        )
    )
    params = DynamicParams(tuple(links), actuators, np.asarray(gravity, dtype=float))
    return with_payload(params, payload_kg, payload_com)


def model_dynamics(
    kinematics: Callable[[np.ndarray | None], DHRobot],
    model_params: Callable[[float], DynamicParams],
    label: str,
) -> Callable[..., Dynamics]:
    """The ``*_dynamics`` function of a built-in robot model (``irb4600_dynamics``, ...).

    Parameters
    ----------
    kinematics : callable
        The model's kinematic builder, ``base -> DHRobot`` (e.g. ``irb4600``).
    model_params : callable
        The model's dynamic parameters, ``payload_kg -> DynamicParams`` (e.g.
        ``irb4600_dynamic_params``).
    label : str
        The robot as the function's docstring names it.

    Returns
    -------
    callable
        ``dynamics(payload_kg=0.0, base=None, params=None) -> Dynamics``: the model's
        kinematics (base pose ``base`` (4, 4) in the world, m; identity by default)
        with ``params`` if given, else the model's parameters with a point-mass
        payload of ``payload_kg`` kg at the flange.
    """

    def dynamics(
        payload_kg: float = 0.0,
        base: np.ndarray | None = None,
        params: DynamicParams | None = None,
    ) -> Dynamics:
        if params is None:
            params = model_params(payload_kg)
        return Dynamics(kinematics(base), params)

    name = kinematics.__name__ + "_dynamics"
    dynamics.__name__ = dynamics.__qualname__ = name
    dynamics.__module__ = kinematics.__module__
    dynamics.__doc__ = f""":class:`~servocell.robots.dynamics.Dynamics` of {label}.

    Parameters
    ----------
    payload_kg : float
        Point-mass payload at the flange, kg (ignored when ``params`` is given).
    base : (4, 4) ndarray, optional
        Robot base pose in the world, m; identity by default.
    params : DynamicParams, optional
        Your own parameters, replacing :func:`{model_params.__name__}`.
    """
    return dynamics
