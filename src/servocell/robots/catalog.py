"""Robots by name or file: the built-in models and the user's DH tables and URDFs."""

from __future__ import annotations

from pathlib import Path

from servocell.errors import Described, InputError
from servocell.robots.dh import DHRobot
from servocell.robots.dynamics import DynamicParams
from servocell.robots.urdf import URDFRobot

#: Names of the built-in robot models.
BUILTIN = ("irb4600", "ur5")


#: Pinocchio joints a 6-joint stage's dynamics take: revolute about a local x, y or z
#: axis, or about any other fixed axis (``RevoluteUnaligned``).
_STAGE_JOINTS = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")


def load_robot(
    spec: str | Path,
    *,
    allow_xacro: bool = False,
    flange_link: str | None = None,
    flange_field: str = "flange_link",
) -> tuple[DHRobot | URDFRobot, DynamicParams | None]:
    """A robot and its dynamic parameters from a built-in name or a file.

    Parameters
    ----------
    spec : str or path
        ``"irb4600"`` (ESTIMATED dynamics), ``"ur5"`` (published masses and centres
        of mass, the rest ESTIMATED), a DH table ``*.toml``
        (:mod:`servocell.robots.dh_file`) or a ``*.urdf`` / ``*.xacro``
        (:mod:`servocell.robots.urdf`).
    allow_xacro : bool
        Expand a ``*.xacro`` file (it runs code from the file, confined:
        :func:`servocell.robots.urdf.load_urdf`); without it one is refused.
    flange_link : str, optional
        A URDF robot's flange link (default: :func:`servocell.robots.urdf.default_flange`).
        Refused for a built-in robot or a DH table, whose flange is the last DH frame.
    flange_field : str
        The field a bad ``flange_link`` is reported under.

    Returns
    -------
    robot : DHRobot or URDFRobot
    params : DynamicParams or None
        ``None`` when the file gives no masses (kinematics only).

    Raises
    ------
    InputError
        Unknown name or file type, or a malformed file (naming the file and key).
    """
    text = str(spec)
    if flange_link is not None and Path(text).suffix not in (".urdf", ".xacro"):
        raise InputError(
            flange_field,
            "no flange link for a built-in robot or a DH table (its flange is the last DH "
            "frame; flange_link names a link of a URDF or xacro file)",
            flange_link,
        )
    if text == "irb4600":
        from servocell.robots.models.irb4600 import irb4600, irb4600_dynamic_params

        return irb4600(), irb4600_dynamic_params()
    if text == "ur5":
        from servocell.robots.models.ur5 import ur5, ur5_dynamic_params

        return ur5(), ur5_dynamic_params()
    path = Path(text)
    if path.suffix == ".toml":
        from servocell.robots.dh_file import load_dh_table

        return load_dh_table(path)
    if path.suffix in (".urdf", ".xacro"):
        from servocell.robots.urdf import load_urdf

        robot = load_urdf(path, allow_xacro=allow_xacro, tip=flange_link, tip_field=flange_field)
        masses = robot.model.inertias.tolist()[1:]
        return robot, (robot.dynamic_params() if all(Y.mass > 0 for Y in masses) else None)
    raise InputError(
        "robot",
        f"one of {', '.join(BUILTIN)}, a DH table *.toml or a *.urdf / *.xacro file",
        text,
    )


def load_six_joint_robot(
    spec: str | Path,
    field: str,
    error: type[InputError] = InputError,
    *,
    allow_xacro: bool = False,
    flange_link: str | None = None,
    flange_field: str = "flange_link",
) -> tuple[DHRobot | URDFRobot, DynamicParams]:
    """:func:`load_robot` for a stage that needs a 6-joint robot with masses.

    Parameters
    ----------
    spec : str or path
        As for :func:`load_robot`.
    field : str
        The configuration field every error names (e.g. ``"camera_robot.model"``).
    error : type
        The :class:`InputError` subclass raised (a file's ``ConfigError``).
    allow_xacro, flange_link, flange_field
        As for :func:`load_robot`.

    Raises
    ------
    InputError
        (``error``) The robot does not load, has not 6 joints, has a joint other than
        revolute (a URDF's prismatic, for instance: the file and the joint are named),
        or has no masses; a bad ``flange_link`` (naming ``flange_field``).
    """
    try:
        robot, params = load_robot(
            spec, allow_xacro=allow_xacro, flange_link=flange_link, flange_field=flange_field
        )
    except InputError as err:
        raise error(
            flange_field if err.field == flange_field else field, err.expected, err.got
        ) from None
    if robot.n != 6:
        raise error(field, "a 6-joint robot", f"{spec}: {robot.n} joints")
    if isinstance(robot, URDFRobot):
        _check_stage_joints(robot, spec, field, error)
    if params is None:
        raise error(field, "a robot with link masses (dynamics)", f"{spec}: none")
    return robot, params


def _check_stage_joints(
    robot: URDFRobot, spec: str | Path, field: str, error: type[InputError]
) -> None:
    """Every joint revolute (what the stages' joint dynamics simulate)."""
    for j in range(1, robot.model.njoints):
        kind = robot.model.joints[j].shortname()
        if kind not in _STAGE_JOINTS:
            what = "prismatic" if kind.startswith("JointModelP") else kind
            raise error(
                field,
                "a robot whose joints are all revolute (the 6-joint stages' joint dynamics)",
                Described(f"{spec}: joint {robot.model.names[j]} is {what}"),
            )
