"""Universal Robots UR5 (CB3) as data, with the same interface as the IRB 4600 model.

Published (Universal Robots, "DH parameters for calculations of kinematics and
dynamics", CB3 UR5; and the UR5 technical specification):

- the standard DH table (``theta_i = q_i``, no offsets): ``d = (0.089159, 0, 0,
  0.10915, 0.09465, 0.0823)`` m, ``a = (0, -0.425, -0.39225, 0, 0, 0)`` m,
  ``alpha = (90, 0, 0, 90, -90, 0)`` deg. At ``q = 0`` the arm is stretched out
  along -x: the flange is at (-0.81725, -0.19145, -0.005491) m;
- link masses and centres of mass, each in the DH frame of its link;
- working range +-360 deg on every joint, joint speed 180 deg/s, payload 5 kg.

Not published by UR, labelled ESTIMATED below: inertia tensors, gear ratios,
rotor inertias and damping. The joint torques are the effort limits of the public
``ur_description`` URDF (150 N m for the three large joints, 28 N m for the wrist),
not a UR datasheet figure.

Inverse kinematics is closed form (up to 8 arm configurations, see
:mod:`servocell.robots.ikine_ur`).
"""

from __future__ import annotations

import numpy as np

from servocell.robots.dh import DHLink, DHRobot
from servocell.robots.dynamics import (
    DynamicParams,
    LinkInertia,
)
from servocell.robots.models.build import (
    cylinder_inertia,
    dh_links,
    dh_robot,
    drive_params,
    model_dynamics,
)

#: (d m, a m, alpha deg, offset deg, lower limit deg, upper limit deg), UR's table.
DH_TABLE: tuple[tuple[float, float, float, float, float, float], ...] = (
    (0.089159, 0.0, 90.0, 0.0, -360.0, 360.0),
    (0.0, -0.425, 0.0, 0.0, -360.0, 360.0),
    (0.0, -0.39225, 0.0, 0.0, -360.0, 360.0),
    (0.10915, 0.0, 90.0, 0.0, -360.0, 360.0),
    (0.09465, 0.0, -90.0, 0.0, -360.0, 360.0),
    (0.0823, 0.0, 0.0, 0.0, -360.0, 360.0),
)

#: Joint speed, deg/s (UR5 technical specification: 180 deg/s on all joints).
RATED_SPEED_DEG_S: tuple[float, ...] = (180.0,) * 6

#: Link masses, kg (UR, CB3 UR5).
LINK_MASS_KG: tuple[float, ...] = (3.7, 8.393, 2.33, 1.219, 1.219, 0.1879)

#: Centres of mass in the DH frame of each link, m (UR, CB3 UR5).
LINK_COM_M: tuple[tuple[float, float, float], ...] = (
    (0.0, -0.02561, 0.00193),
    (0.2125, 0.0, 0.11336),
    (0.15, 0.0, 0.0265),
    (0.0, -0.0018, 0.01634),
    (0.0, 0.0018, 0.01634),
    (0.0, 0.0, -0.001159),
)

#: Rated payload, kg (UR5 technical specification).
PAYLOAD_KG: float = 5.0

#: Joint torque limits, N m: the effort limits of the public ``ur_description`` URDF.
TORQUE_LIMIT_NM: tuple[float, ...] = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)

# --------------------------------------------------------------------------------------
# ESTIMATED. UR publishes no inertia tensors for the CB3 UR5 (its page calls them
# negligible for the smaller arms) and no drive data. Links are modelled as solid
# cylinders of the arm's visible sizes (link radii as in the public ur_description
# xacro: shoulder 0.06 m, upper arm 0.054 m, forearm 0.04 m, wrist 0.045 m) about the
# published centres of mass; axes in each link's DH frame. The drives are harmonic
# gears of ratio ~100 with rotors whose reflected inertia is of the order the UR
# controller itself models (~2 kg m^2 on the large joints, ~0.2 on the wrist).
# --------------------------------------------------------------------------------------

#: ESTIMATED. Gear ratios r = motor speed / joint speed.
ESTIMATED_GEAR_RATIO: tuple[float, ...] = (101.0,) * 6
#: ESTIMATED. Rotor inertias, motor side, kg m^2 (r^2 J_m ~ 1.9 and 0.2 kg m^2).
ESTIMATED_ROTOR_INERTIA: tuple[float, ...] = (1.9e-4, 1.9e-4, 1.9e-4, 2.0e-5, 2.0e-5, 2.0e-5)
#: ESTIMATED. Viscous damping, motor side, N m s/rad (r^2 B_m ~ 10 and 2 N m s/rad).
ESTIMATED_MOTOR_DAMPING: tuple[float, ...] = (1.0e-3, 1.0e-3, 1.0e-3, 2.0e-4, 2.0e-4, 2.0e-4)

#: ESTIMATED. (radius m, length m, axis of the DH link frame) of each link's cylinder.
ESTIMATED_LINK_CYLINDERS: tuple[tuple[float, float, int], ...] = (
    (0.06, 0.15, 1),  # shoulder column, vertical (= y1)
    (0.054, 0.425, 0),  # upper arm along x2
    (0.04, 0.392, 0),  # forearm along x3
    (0.045, 0.12, 2),  # wrist 1, housing of the joint-5 drive (z4)
    (0.045, 0.12, 2),  # wrist 2, housing of the joint-6 drive (z5)
    (0.0375, 0.035, 2),  # flange disc (z6)
)


def links() -> tuple[DHLink, ...]:
    """The DH rows of the UR5, in radians and metres."""
    return dh_links(DH_TABLE)


def ur5(base: np.ndarray | None = None) -> DHRobot:
    """The UR5 kinematic model (UR's published DH table).

    Parameters
    ----------
    base : (4, 4) array_like, optional
        Pose of the robot's base frame in the world (m); identity by default.

    Returns
    -------
    DHRobot
        ``fkine(q) -> (4, 4)``, ``jacobian(q) -> (6, 6)``, ``ikine(T) -> (k, 6)``:
        every closed-form solution (up to 8 arm configurations, each with its 2 pi
        copies inside the +-360 deg range), rad.
    """
    return dh_robot(DH_TABLE, "Universal Robots UR5", base)


def ur5_dynamic_params(
    payload_kg: float = 0.0,
    payload_com: tuple[float, float, float] = (0.0, 0.0, 0.0),
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81),
) -> DynamicParams:
    """Dynamic parameters of the UR5: published masses and centres of mass, the rest ESTIMATED.

    Parameters
    ----------
    payload_kg : float
        Point-mass payload, kg (``PAYLOAD_KG`` = 5 for the rated load; 0 = none).
    payload_com : (3,) tuple
        Payload position in the flange (DH 6) frame, m.
    gravity : (3,) tuple
        Gravity in the world frame, m/s^2.

    Returns
    -------
    DynamicParams
        Masses and centres of mass from UR; inertia tensors, gear ratios, rotor
        inertias and damping ESTIMATED (module comment); torque limits from the
        ``ur_description`` URDF; speeds from the UR5 specification.
    """
    link_params = tuple(
        LinkInertia(m, com, cylinder_inertia(m, r, length, axis))
        for m, com, (r, length, axis) in zip(
            LINK_MASS_KG, LINK_COM_M, ESTIMATED_LINK_CYLINDERS, strict=True
        )
    )
    return drive_params(
        link_params,
        gear_ratio=ESTIMATED_GEAR_RATIO,
        rotor_inertia=ESTIMATED_ROTOR_INERTIA,
        motor_damping=ESTIMATED_MOTOR_DAMPING,
        rated_torque_nm=TORQUE_LIMIT_NM,
        rated_speed_deg_s=RATED_SPEED_DEG_S,
        gravity=gravity,
        payload_kg=payload_kg,
        payload_com=payload_com,
    )


#: ``ur5_dynamics(payload_kg=0.0, base=None, params=None) -> Dynamics``
#: (:func:`~servocell.robots.models.build.model_dynamics`).
ur5_dynamics = model_dynamics(ur5, ur5_dynamic_params, "the UR5 (partly ESTIMATED)")
