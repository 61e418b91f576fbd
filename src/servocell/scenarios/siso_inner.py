"""The inner loop of the SISO camera and tool stages: the paper's ``T_in`` or a real joint.

Sections 6-7 of the paper take the inner joint loop as its design
``T_in = (3 tau s + 1)/(tau s + 1)^3`` (Eq. 42). With ``inner_loop = "joint"`` in
a stage's parameters the SISO loop runs instead over joint 1 of a real robot
(:func:`servocell.loops.joint.single_joint_loop`): the 6-DOF joint loop of
Figure 10 (Eq. 23 with the robot's *estimated* model, the Youla joint controller
of ``tau_in_s`` on every joint) around the *true* robot, whose link masses and
rotational inertias are the model's times factors uniform in
``1 +- link_mass_error`` (drawn once per stage from the stage's seed: one robot
for all the stage's runs), the other five joints held at ``inner_hold_rad`` by
their own loops.

Joint 1 of the robots here turns about the base's vertical axis, as the SISO
camera and tool joints do; gravity does not load it, and its angle does not enter
the mass matrix, so only the other joints' pose (the hold) and the model error set
what it departs from ``T_in``. With an exact model (``link_mass_error = 0``) the
loop is ``T_in`` exactly (feedback linearization), so the stage gives the
designed results to rounding.

:func:`siso_inner` takes plain values; :func:`spec_inner` reads them from a SISO
stage's spec (:class:`~servocell.cell.stage_specs.CameraAdjustmentSpec`,
:class:`~servocell.cell.stage_specs.ToolManipulationSpec`: ``inner_loop``,
``tau_in_s``, ``seed`` and the ``inner_*`` fields).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from servocell.errors import InputError

__all__ = [
    "INNER_LOOPS",
    "SisoInner",
    "siso_inner",
    "spec_inner",
]

#: The inner-loop options of the SISO stages.
INNER_LOOPS = ("designed", "joint")

#: The turning joint (joint 1, index 0).
JOINT = 0


@dataclass(frozen=True)
class SisoInner:
    """The inner loop a SISO stage runs over.

    Attributes
    ----------
    kind : {"designed", "joint"}
    tau_in_s : float
        Joint-loop time constant, s.
    robot : str
        The robot's name (``"joint"`` only).
    dynamics : Dynamics or None
        The robot's estimated model, payload included (``"joint"`` only).
    hold : (6,) ndarray or None
        The held joint angles, rad (joint 1's entry unused: it starts at 0).
    link_scales : (2, 6) ndarray or None
        The true robot's link mass and rotational-inertia factors.
    """

    kind: str
    tau_in_s: float
    robot: str | None = None
    dynamics: Any = None
    hold: np.ndarray | None = None
    link_scales: np.ndarray | None = None

    def diagram(self):
        """A new inner-loop diagram (ports ``q_R`` -> ``q``, ``q_rate``), ``None`` for ``T_in``.

        ``None`` lets each loop builder take its own ``T_in`` (the paper's results,
        bit for bit).
        """
        if self.kind == "designed":
            return None
        from servocell.loops.joint import single_joint_loop, youla_joint_controller
        from servocell.loops.robot_plant import RobotPlant

        return single_joint_loop(
            RobotPlant(self.dynamics),
            self.dynamics,
            youla_joint_controller(self.tau_in_s),
            JOINT,
            self.hold,
            link_scales=self.link_scales,
        )

    def describe(self) -> dict[str, Any]:
        """What the stage's metrics record of the inner loop (``"joint"`` only)."""
        return {
            "kind": self.kind,
            "robot": self.robot,
            "joint": JOINT + 1,
            "hold_deg": np.rad2deg(self.hold).tolist(),
            "link_mass_factors": self.link_scales[0].tolist(),
            "link_inertia_factors": self.link_scales[1].tolist(),
        }


def link_scales(error: float, seed: int, n: int = 6) -> np.ndarray:
    """The true robot's link mass and inertia factors (2, n), uniform in ``1 +- error``.

    Drawn from their own stream of ``seed`` (spawn key of this module), so the
    stages' noise draws do not move when the error is set.
    """
    if not (isinstance(error, int | float) and 0.0 <= error < 1.0):
        raise InputError("disturbances.link_mass_error", "a fraction in [0, 1)", error)
    key = zlib.crc32(b"siso_inner.link_scales")
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(key,)))
    return 1.0 + error * rng.uniform(-1.0, 1.0, (2, n))


def siso_inner(
    kind: str,
    tau_in_s: float,
    seed: int,
    *,
    model: str | None = None,
    robot_field: str = "inner_model",
    flange_link: str | None = None,
    payload_kg: float = 0.0,
    hold_rad: Any = None,
    joint_limits_rad: Any = None,
    link_mass_error: float = 0.0,
) -> SisoInner:
    """The inner loop a SISO stage runs over (module docstring).

    Parameters
    ----------
    kind : {"designed", "joint"}
        The stage's ``inner_loop``.
    tau_in_s : float
        Joint-loop time constant, s.
    seed : int
        The stage's seed (the true robot's draw).
    model : str, optional
        The robot (a :func:`servocell.robots.catalog.load_robot` spec; ``"joint"`` only).
    robot_field : str
        The cell field errors about the robot name (``camera_robot.model``).
    flange_link : str, optional
        The URDF's flange link.
    payload_kg : float
        Payload at the flange, kg.
    hold_rad : (6,) array_like
        The held joint angles, rad (joint 1's entry unused).
    joint_limits_rad : (6, 2) array_like, optional
        Joint limits replacing the model's, rad.
    link_mass_error : float
        The true robot's link masses and inertias off the model by up to this fraction.

    Raises
    ------
    InputError
        ``kind`` not one of :data:`INNER_LOOPS`; the robot does not load, has not 6
        joints or no masses (naming ``robot_field``); the hold outside the joint limits.
    """
    if kind not in INNER_LOOPS:
        raise InputError("inner_loop", f"one of {INNER_LOOPS}", kind)
    if kind == "designed":
        return SisoInner(kind, float(tau_in_s))
    from servocell.robots.catalog import load_six_joint_robot
    from servocell.robots.dynamic_params import with_payload
    from servocell.robots.dynamics import Dynamics

    section = robot_field.rsplit(".", 1)[0]
    # a cell's robot: check_cell refused a xacro model unless the runner allowed it
    robot, params = load_six_joint_robot(
        model,
        robot_field,
        allow_xacro=True,
        flange_link=flange_link,
        flange_field=section + ".flange_link",
    )
    hold = np.array(hold_rad, dtype=float)
    if hold.shape != (6,):
        raise InputError("inner_hold_rad", "6 joint angles, rad", hold_rad)
    hold[JOINT] = 0.0
    if joint_limits_rad is not None:
        robot = robot.with_qlim(np.asarray(joint_limits_rad, dtype=float))
    if not robot.within_limits(hold):
        lim = np.round(np.rad2deg(robot.qlim), 1).tolist()
        raise InputError(
            section + ".joint_limits_deg",
            f"limits holding the SISO stage's pose {np.rad2deg(hold).round(3).tolist()} deg",
            lim,
        )
    dyn = Dynamics(robot.with_tool(np.eye(4)), with_payload(params, float(payload_kg)))
    return SisoInner(
        kind,
        float(tau_in_s),
        robot.name,
        dyn,
        hold,
        link_scales(link_mass_error, seed),
    )


def spec_inner(spec: Any) -> SisoInner:
    """:func:`siso_inner` of a SISO stage's spec (its ``inner_*`` fields, ``inner_loop``)."""
    return siso_inner(
        spec.inner_loop,
        spec.tau_in_s,
        spec.seed,
        model=spec.inner_model,
        robot_field=spec.inner_robot_field,
        flange_link=spec.inner_flange_link,
        payload_kg=spec.inner_payload_kg or 0.0,
        hold_rad=spec.inner_hold_rad,
        joint_limits_rad=spec.inner_joint_limits_rad,
        link_mass_error=spec.link_mass_error or 0.0,
    )
