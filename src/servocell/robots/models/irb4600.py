"""ABB IRB 4600-60/2.05 as data.

Geometry: ROS-Industrial ``abb_irb4600_support`` (``irb4600_60_205_macro.xacro``),
expressed in standard DH with ``theta_i = q_i + offset_i``. At ``q = 0`` the flange
is at (1.27, 0, 1.57) m. Joint limits from ABB's product specification.
"""

from __future__ import annotations

import numpy as np

from servocell.robots.dh import DHLink, DHRobot
from servocell.robots.dynamics import DynamicParams, LinkInertia
from servocell.robots.models.build import (
    box_inertia,
    cylinder_inertia,
    dh_links,
    dh_robot,
    drive_params,
    model_dynamics,
)

#: (d m, a m, alpha deg, offset deg, lower limit deg, upper limit deg)
#:
#: Joint-limit signs checked against the ROS-I xacro (and kept as they are): in this
#: DH table the joint axes at q = 0 are z0 = +z, z1 = z2 = +y, z3 = +x, z4 = +y,
#: z5 = +x in the base frame, the same axes as the xacro's joints 1-6, and the
#: frames' origins and zero pose coincide with the xacro's (flange at (1.27, 0, 1.57)
#: m, the xacro's tool0 orientation thanks to the 180 deg offset of joint 6). So a
#: positive q2 leans the upper arm forward (towards +x) and a positive q3 tilts the
#: forearm down, as in the xacro and ABB's convention, and the xacro's limits
#: (joint 2: -1.570..2.617 rad, joint 3: -3.141..1.308 rad, joint 5: -2.181..2.094)
#: carry over unchanged: +150/-90, +75/-180 and +120/-125 deg.
DH_TABLE: tuple[tuple[float, float, float, float, float, float], ...] = (
    (0.495, 0.175, -90.0, 0.0, -180.0, 180.0),
    (0.000, 0.900, 0.0, -90.0, -90.0, 150.0),
    (0.000, 0.175, -90.0, 0.0, -180.0, 75.0),
    (0.960, 0.000, 90.0, 0.0, -400.0, 400.0),
    (0.000, 0.000, -90.0, 0.0, -125.0, 120.0),
    (0.135, 0.000, 0.0, 180.0, -400.0, 400.0),
)

#: Rated axis speeds, deg/s (ABB product specification, IRB 4600-60/2.05).
RATED_SPEED_DEG_S: tuple[float, ...] = (175.0, 175.0, 175.0, 250.0, 250.0, 360.0)


def links() -> tuple[DHLink, ...]:
    """The DH rows of the IRB 4600, in radians and metres."""
    return dh_links(DH_TABLE)


def irb4600(base: np.ndarray | None = None) -> DHRobot:
    """The IRB 4600-60/2.05 kinematic model.

    Parameters
    ----------
    base : (4, 4) array_like, optional
        Pose of the robot's base frame in the world (m); identity by default.

    Returns
    -------
    DHRobot
        ``fkine(q) -> (4, 4)`` (or ``(..., 4, 4)`` for ``q`` of shape ``(..., 6)``),
        ``ikine(T) -> (k, 6)``: every analytic solution inside the joint limits, rad
        (see :mod:`servocell.robots.ikine`), ``jacobian(q) -> (6, 6)``.
    """
    return dh_robot(DH_TABLE, "ABB IRB 4600-60/2.05", base)


# --------------------------------------------------------------------------------------
# Dynamic parameters: ESTIMATED.
#
# No public source gives the IRB 4600's link inertias, gear ratios or rotor inertias
# (the public URDFs carry placeholder <inertial> tags). Everything below is an
# engineering estimate, labelled ESTIMATED, and replaceable: pass your own
# DynamicParams to servocell.robots.dynamics.Dynamics, or params= to irb4600_dynamics.
#
# Mass budget: ABB's product specification gives about 412-435 kg for the IRB 4600
# family; we use 412 kg for the 60/2.05 variant. That weight includes the base
# (foundation casting, axis-1 gearbox housing, cabling) which does not move; we assign
# it ESTIMATED_FIXED_BASE_MASS_KG and leave it out of the dynamics. The rest is split
# over the moving links by their size and the motors they carry (the IRB 4600 keeps
# the axis 4-6 motors at the rear of the upper-arm housing, link 3).
# Links are simple solids (cylinders, boxes) along the DH geometry; com and inertia
# are in the DH frame of each link. The real robot's axis-2 balancing cylinder is not
# modelled, so the model's axis-2 gravity torque is the unbalanced one.
# --------------------------------------------------------------------------------------

#: ESTIMATED. Catalogue weight of the whole manipulator used for the mass budget, kg.
ESTIMATED_CATALOGUE_MASS_KG: float = 412.0
#: ESTIMATED. Part of the catalogue weight that does not move (base/foundation), kg.
ESTIMATED_FIXED_BASE_MASS_KG: float = 80.0
#: ESTIMATED. Moving link masses, kg (sum 332 kg = 412 - 80).
ESTIMATED_LINK_MASS_KG: tuple[float, ...] = (120.0, 60.0, 85.0, 50.0, 13.0, 4.0)
#: ESTIMATED. Gear ratios r = motor speed / joint speed.
ESTIMATED_GEAR_RATIO: tuple[float, ...] = (160.0, 160.0, 150.0, 110.0, 110.0, 80.0)
#: ESTIMATED. Rotor (+ input gear stage) inertias, motor side, kg m^2.
ESTIMATED_ROTOR_INERTIA: tuple[float, ...] = (1.2e-3, 1.2e-3, 6.0e-4, 2.5e-4, 2.5e-4, 1.2e-4)
#: ESTIMATED. Viscous damping, motor side, N m s/rad (reflected: r^2 B_m, joint side).
ESTIMATED_MOTOR_DAMPING: tuple[float, ...] = (1.0e-3, 1.0e-3, 8.0e-4, 3.0e-4, 3.0e-4, 2.0e-4)
#: ESTIMATED. Rated (continuous) joint torques, N m: axes 2-3 cover the unbalanced
#: gravity torque with the 60 kg payload at full reach with margin; wrist from the
#: catalogue class of 60 kg wrists.
ESTIMATED_RATED_TORQUE_NM: tuple[float, ...] = (3000.0, 4500.0, 2000.0, 450.0, 450.0, 250.0)
#: Rated payload of the 60/2.05 variant, kg (ABB product specification).
PAYLOAD_KG: float = 60.0


def irb4600_dynamic_params(
    payload_kg: float = 0.0,
    payload_com: tuple[float, float, float] = (0.0, 0.0, 0.0),
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81),
) -> DynamicParams:
    """ESTIMATED dynamic parameters of the IRB 4600-60/2.05.

    Parameters
    ----------
    payload_kg : float
        Point-mass payload, kg (``PAYLOAD_KG`` = 60 for the rated load; 0 = none).
    payload_com : (3,) tuple
        Payload position in the flange (DH 6) frame, m; default at the flange.
    gravity : (3,) tuple
        Gravity in the world frame, m/s^2.

    Returns
    -------
    DynamicParams
        ESTIMATED values (see the module section comment): masses from a 412 kg
        catalogue weight minus an 80 kg fixed base, links as solids, typical
        gear ratios, rotor inertias, damping and rated torques of this class.

    Notes
    -----
    Link geometry in each DH frame at q = 0 (world: x forward, z up):
    link 1 the rotating column below axis 2 (frame 1 y axis points down);
    link 2 the 0.9 m lower arm along -x2; link 3 the elbow housing with the wrist
    motors behind axis 4 (-z3); link 4 the 0.96 m upper-arm tube along -y4
    ending at the wrist centre; link 5 the wrist; link 6 the flange disc.
    """
    m = ESTIMATED_LINK_MASS_KG
    links = (
        # Column: cylinder r 0.25 m, 0.45 m tall, vertical (= y1), centre 0.125 m behind
        # axis 2 and 0.195 m below it.
        LinkInertia(m[0], (-0.125, 0.195, 0.0), cylinder_inertia(m[0], 0.25, 0.45, 1)),
        # Lower arm: box 0.9 x 0.22 x 0.25 m from axis 2 to axis 3; com a little toward
        # axis 2 (gearbox side).
        LinkInertia(m[1], (-0.48, 0.0, 0.0), box_inertia(m[1], 0.9, 0.22, 0.25)),
        # Elbow housing + axis 4-6 motors: box 0.35 (x3) x 0.3 x 0.45 (z3) m, centre
        # toward axis 3 and behind the axis-4 start.
        LinkInertia(m[2], (-0.1, 0.0, -0.12), box_inertia(m[2], 0.35, 0.3, 0.45)),
        # Upper-arm tube: cylinder r 0.11 m, 0.8 m long along y4, ending at the wrist.
        LinkInertia(m[3], (0.0, -0.48, 0.0), cylinder_inertia(m[3], 0.11, 0.8, 1)),
        # Wrist housing: cylinder r 0.09 m, 0.22 m long along axis 5 (= -y5).
        LinkInertia(m[4], (0.0, 0.0, 0.03), cylinder_inertia(m[4], 0.09, 0.22, 1)),
        # Flange: disc r 0.08 m, 0.04 m thick along z6, just behind the flange face.
        LinkInertia(m[5], (0.0, 0.0, -0.02), cylinder_inertia(m[5], 0.08, 0.04, 2)),
    )
    return drive_params(
        links,
        gear_ratio=ESTIMATED_GEAR_RATIO,
        rotor_inertia=ESTIMATED_ROTOR_INERTIA,
        motor_damping=ESTIMATED_MOTOR_DAMPING,
        rated_torque_nm=ESTIMATED_RATED_TORQUE_NM,
        rated_speed_deg_s=RATED_SPEED_DEG_S,
        gravity=gravity,
        payload_kg=payload_kg,
        payload_com=payload_com,
    )


#: ``irb4600_dynamics(payload_kg=0.0, base=None, params=None) -> Dynamics``
#: (:func:`~servocell.robots.models.build.model_dynamics`).
irb4600_dynamics = model_dynamics(
    irb4600, irb4600_dynamic_params, "the IRB 4600-60/2.05 (ESTIMATED)"
)
