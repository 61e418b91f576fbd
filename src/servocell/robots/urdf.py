"""A user's robot from a URDF (or xacro) file, through Pinocchio.

:func:`load_urdf` reads a URDF, or (only when asked: ``allow_xacro``, it runs code
from the file) a xacro file expanded by ``xacrodoc`` in a confined child process
(:mod:`servocell.robots.xacro_sandbox`; no ROS installation needed), checks its
values as data (:mod:`servocell.robots.urdf_check`) and builds a Pinocchio model of
its serial chain. The result, :class:`URDFRobot`, offers what
:class:`~servocell.robots.dh.DHRobot` offers to the rest of the toolkit: ``fkine``,
``jacobian`` (same conventions), ``qlim``, ``within_limits``, ``ikine`` (numeric,
several starts: every solution found, not necessarily all) and, with
:meth:`URDFRobot.dynamic_params`, the :class:`~servocell.robots.dynamics.Dynamics`
of its ``<inertial>`` tags.

Only the kinematics are read: meshes are never opened, so ``package://`` URIs need
not resolve. Supported joints: revolute and prismatic (one coordinate each) in one
chain from the root to the tip; a ``continuous`` joint (two coordinates in
Pinocchio) is refused naming it (give it ``<limit>`` and type ``revolute``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from servocell._validate import as_array
from servocell.errors import Described, InputError
from servocell.robots.dynamic_params import Actuator, DynamicParams, LinkInertia
from servocell.robots.urdf_check import MAX_URDF_BYTES, check_urdf_text
from servocell.transforms import invert

#: Pinocchio joint short names accepted (revolute about an axis, prismatic along one).
_ONE_DOF = ("JointModelR", "JointModelP")


#: What a *.xacro file without the opt-in is refused for (the CLI adds its flag).
XACRO_REFUSED = (
    "a plain URDF file: a *.xacro file is a program that runs code from the file; "
    "expand it yourself (`xacro FILE.xacro > FILE.urdf`) or allow it explicitly "
    "(--allow-xacro on the command line, allow_xacro=True in Python)"
)


def _read_xml(
    path: Path,
    xacro_args: Mapping[str, str] | None,
    packages: Mapping[str, Path | str] | None,
    allow_xacro: bool,
) -> str:
    if not path.is_file():
        raise InputError("path", "an existing URDF or xacro file", str(path))
    if path.suffix == ".xacro":
        if not allow_xacro:
            raise InputError(str(path), XACRO_REFUSED, Described("a *.xacro file"))
        from servocell.robots.xacro_sandbox import expand_xacro

        return expand_xacro(path, str(path), xacro_args, packages)
    size = path.stat().st_size
    if size > MAX_URDF_BYTES:
        raise InputError(
            str(path), f"a URDF of at most {MAX_URDF_BYTES >> 20} MiB", f"{size:,} bytes"
        )
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError("path", "a readable UTF-8 URDF file", f"{path}: {exc}") from None


def _build(xml: str, source: str) -> pin.Model:
    try:
        return pin.buildModelFromXML(xml)
    except Exception as exc:  # Pinocchio raises ValueError/RuntimeError with the parser text
        raise InputError(source, "a valid URDF robot", str(exc).strip()[:300]) from None


def _se3(T: np.ndarray) -> pin.SE3:
    return pin.SE3(np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]))


def load_urdf(
    path: Path | str,
    *,
    tip: str | None = None,
    base: np.ndarray | None = None,
    tool: np.ndarray | None = None,
    xacro_args: Mapping[str, str] | None = None,
    packages: Mapping[str, Path | str] | None = None,
    name: str | None = None,
    allow_xacro: bool = False,
    tip_field: str = "tip",
) -> URDFRobot:
    """Load a serial robot from a URDF or xacro file.

    Parameters
    ----------
    path : path-like
        ``*.urdf`` or ``*.xacro`` (expanded with ``xacrodoc``, ``xacro_args`` as its
        ``arg`` values).
    tip : str, optional
        The link (or frame) whose pose is the flange; every joint must move it.
        Default (:func:`default_flange`): the chain's one leaf link after its last
        joint; with several, ``tool0`` (the ROS-Industrial convention) if it is one
        of them; otherwise refused, listing them.
    base, tool : (4, 4) array_like, optional
        Pose of the URDF root in the world, and of the tool in the tip frame, m.
    xacro_args : mapping of str to str, optional
        Values of the xacro file's ``<xacro:arg>``.
    packages : mapping of str to path, optional
        Where ROS packages named in ``$(find pkg)`` live (no ROS installation needed;
        packages above the file's folder are found by themselves).
    name : str, optional
        Display name (default: the URDF's robot name).
    allow_xacro : bool
        Expand a ``*.xacro`` file. A xacro file is a program: this runs code from
        the file, in a confined child process
        (:func:`servocell.robots.xacro_sandbox.expand_xacro`). Without it a
        ``*.xacro`` file is refused.
    tip_field : str
        The field an unknown or missing ``tip`` is reported under (a cell's
        ``tool_robot.flange_link``, for instance).

    Returns
    -------
    URDFRobot

    Raises
    ------
    InputError
        Missing or malformed file (the field names the file), a value out of the range
        it has in a cell file (:mod:`servocell.robots.urdf_check`), a ``*.xacro`` file
        without ``allow_xacro``, an unknown ``tip``, a branching chain or an
        unsupported joint (named).
    """
    path = Path(path)
    text = _read_xml(path, xacro_args, packages, allow_xacro)
    check_urdf_text(text, str(path))  # Pinocchio would replace or accept what is refused here
    model = _build(text, str(path))
    return URDFRobot.from_model(
        model, tip=tip, base=base, tool=tool, name=name, source=str(path), tip_field=tip_field
    )


#: Local axis of Pinocchio's axis-aligned revolute joints.
_ALIGNED_AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0)}
_ALIGNED_AXES["JointModelRZ"] = (0.0, 0.0, 1.0)


def joint_axis(joint: pin.JointModel) -> np.ndarray:
    """Unit axis (3,) of a revolute or prismatic Pinocchio joint, in its own frame."""
    kind = joint.shortname()
    if kind in _ALIGNED_AXES:
        return np.array(_ALIGNED_AXES[kind])
    if kind.startswith("JointModelP") and not kind.startswith("JointModelPlanar"):
        last = kind[-1]
        if last in "XYZ" and kind in ("JointModelPX", "JointModelPY", "JointModelPZ"):
            return np.eye(3)["XYZ".index(last)]
    axis = np.asarray(joint.extract().axis, dtype=float)
    return axis / np.linalg.norm(axis)


def rotation_z_to(axis: np.ndarray) -> np.ndarray:
    """A rotation (3, 3) taking the z axis onto the unit vector ``axis``."""
    z = np.array([0.0, 0.0, 1.0])
    c = float(z @ axis)
    if c > 1.0 - 1e-15:
        return np.eye(3)
    if c < -1.0 + 1e-15:
        return np.diag([1.0, -1.0, -1.0])  # pi about x
    v = np.cross(z, axis)
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


def flange_candidates(model: pin.Model) -> list[str]:
    """Links a flange may be: the leaves of the tree hung on the last moving joint."""
    last = model.njoints - 1
    parents = {f.parentFrame for f in model.frames}
    return [
        f.name
        for k, f in enumerate(model.frames)
        if f.type == pin.FrameType.BODY and f.parentJoint == last and k not in parents
    ]


def default_flange(model: pin.Model, where: str, field: str = "flange_link") -> str:
    """The flange link when none is named.

    The chain's one leaf; with several, ``tool0`` (the ROS-Industrial convention)
    when it is one of them; otherwise refused, listing the leaves.
    """
    leaves = flange_candidates(model)
    if len(leaves) == 1:
        return leaves[0]
    if "tool0" in leaves:
        return "tool0"
    if not leaves:
        return _last_body(model)
    raise InputError(
        field,
        f"the flange link named: {where} has several leaf links after its last joint "
        f"({', '.join(leaves)}) and none is tool0",
        Described("no flange_link"),
    )


def _check_flange(model: pin.Model, tip: str, where: str, field: str) -> None:
    if not model.existFrame(tip):
        names = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
        raise InputError(field, f"a link of {where} ({', '.join(names)})", tip)
    if model.frames[model.getFrameId(tip)].parentJoint != model.njoints - 1:
        raise InputError(
            field,
            f"a link every joint of {where} moves (after joint {model.names[-1]}: "
            f"{', '.join(flange_candidates(model)) or model.names[-1]})",
            tip,
        )


def _check_joints(model: pin.Model, where: str) -> None:
    if model.njoints < 2:
        raise InputError(where, "a robot with at least one movable joint", "no joints")
    for j in range(1, model.njoints):
        jm, jname = model.joints[j], model.names[j]
        if jm.nq != 1 or jm.nv != 1 or not jm.shortname().startswith(_ONE_DOF):
            # a URDF continuous joint is Pinocchio's (cos, sin) pair: two coordinates
            hint = " (a continuous joint: make it revolute with a <limit>)" if jm.nq == 2 else ""
            raise InputError(
                f"{where}: joint {jname}",
                "a revolute (with limits) or prismatic joint",
                Described(
                    f"{where}: joint {jname} is {jm.shortname()} with {jm.nq} coordinates{hint}"
                ),
            )
        if model.parents[j] != j - 1:
            raise InputError(
                f"{where}: joint {jname}",
                "a single chain (each joint the child of the previous one)",
                f"parent {model.names[model.parents[j]]}",
            )


@dataclass(frozen=True, eq=False)
class URDFRobot:
    """A serial robot held as a Pinocchio model (from :func:`load_urdf`).

    Satisfies :class:`servocell.robots.interface.Robot`.

    Attributes
    ----------
    model : pinocchio.Model
        The chain, with ``base`` folded into the first joint's placement and an
        operational frame ``"servocell_tool"`` at ``tip`` times ``tool``.
    tip : str
        The flange frame's name in the URDF.
    name : str
    base, tool : (4, 4) ndarray
        As given to :func:`load_urdf`.
    source : str
        Where the model came from.
    raw : pinocchio.Model or None
        The model as read (no base, no tool frame; joint limits applied), from which
        :meth:`with_base`, :meth:`with_tool` and :meth:`with_qlim` rebuild.
    placement_errors : (n, 6) ndarray or None
        Kinematic errors against the file (:meth:`with_placement_errors`): joint
        ``i``'s placement is the file's times ``Tr(x, y, z) Rot(r)``, columns
        ``x, y, z`` (m) and the rotation vector ``rx, ry, rz`` (rad); ``None``: none.
    """

    model: pin.Model
    tip: str
    name: str
    base: np.ndarray
    tool: np.ndarray
    source: str = ""
    raw: pin.Model | None = field(default=None, repr=False)
    placement_errors: np.ndarray | None = field(default=None, repr=False)
    _data: pin.Data = field(init=False, repr=False)
    _fid: int = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_data", self.model.createData())
        object.__setattr__(self, "_fid", self.model.getFrameId("servocell_tool"))

    @classmethod
    def from_model(
        cls,
        model: pin.Model,
        *,
        tip: str | None = None,
        base: np.ndarray | None = None,
        tool: np.ndarray | None = None,
        name: str | None = None,
        source: str = "",
        qlim: np.ndarray | None = None,
        tip_field: str = "tip",
        placement_errors: np.ndarray | None = None,
    ) -> URDFRobot:
        """Wrap a Pinocchio model of a serial chain (the model is copied).

        ``tip`` (the flange link) defaults to :func:`default_flange`; ``qlim`` (n, 2)
        rad replaces the model's joint limits; ``tip_field`` is the field a bad or
        missing ``tip`` is reported under (e.g. ``"tool_robot.flange_link"``);
        ``placement_errors`` (n, 6) as the attribute of that name.
        """
        model = pin.Model(model)
        where = source or "model"
        _check_joints(model, where)
        if qlim is not None:
            lim = as_array("qlim", qlim, (model.nq, 2))
            model.lowerPositionLimit, model.upperPositionLimit = lim[:, 0].copy(), lim[:, 1].copy()
        raw = pin.Model(model)
        if placement_errors is not None:
            placement_errors = np.array(
                as_array("placement_errors", placement_errors, (model.nq, 6))
            )
            for j, (v, w) in enumerate(placement_errors.reshape(-1, 2, 3), start=1):
                model.jointPlacements[j] = model.jointPlacements[j] * pin.SE3(pin.exp3(w), v)
            placement_errors.flags.writeable = False
        if tip is None:
            tip = default_flange(model, where, tip_field)
        _check_flange(model, tip, where, tip_field)
        base = np.eye(4) if base is None else np.array(as_array("base", base, (4, 4)))
        tool = np.eye(4) if tool is None else np.array(as_array("tool", tool, (4, 4)))
        # The base goes into the placements of everything hung on the universe, so that
        # oMf is already the world pose and gravity stays in the world frame.
        B = _se3(base)
        for j in range(1, model.njoints):
            if model.parents[j] == 0:
                model.jointPlacements[j] = B * model.jointPlacements[j]
        for f in model.frames:
            if f.parentJoint == 0 and f.name != "universe":
                f.placement = B * f.placement
        tf = model.frames[model.getFrameId(tip)]
        model.addFrame(
            pin.Frame(
                "servocell_tool",
                tf.parentJoint,
                model.getFrameId(tip),
                tf.placement * _se3(tool),
                pin.FrameType.OP_FRAME,
            )
        )
        base.flags.writeable = False
        tool.flags.writeable = False
        name = name or model.name or "urdf robot"
        return cls(model, tip, name, base, tool, source, raw, placement_errors)

    # --- the DHRobot-like surface ------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of joints."""
        return self.model.nq

    @property
    def joint_names(self) -> tuple[str, ...]:
        """URDF joint names, base to tip."""
        return tuple(self.model.names[1:])

    @property
    def qlim(self) -> np.ndarray:
        """Joint limits (n, 2), rad or m: columns lower, upper (URDF ``<limit>``)."""
        return np.column_stack([self.model.lowerPositionLimit, self.model.upperPositionLimit])

    def _check_q(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape[-1:] != (self.n,):
            raise InputError("q", f"joint values of shape (..., {self.n})", f"shape {q.shape}")
        if not np.all(np.isfinite(q)):
            raise InputError("q", "finite joint values", q)
        return q

    def within_limits(self, q, tol: float = 0.0) -> np.ndarray:
        """Whether each configuration ``q`` (..., n) is inside the joint limits."""
        q = self._check_q(q)
        lim = self.qlim
        return np.all((q >= lim[:, 0] - tol) & (q <= lim[:, 1] + tol), axis=-1)

    def _pose(self, q: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(self.model, self._data, q)
        return self._data.oMf[self._fid].homogeneous

    def fkine(self, q) -> np.ndarray:
        """Tool pose in the world frame: (4, 4), or (..., 4, 4) for ``q`` (..., n)."""
        q = self._check_q(q)
        flat = np.ascontiguousarray(q.reshape(-1, self.n))
        out = np.array([self._pose(qk) for qk in flat])
        return out.reshape(*q.shape[:-1], 4, 4)

    def jacobian(self, q) -> np.ndarray:
        """Geometric Jacobian of the tool point, world coordinates, (6, n) or (..., 6, n).

        Rows: linear velocity of the tool origin, then angular velocity (as
        :meth:`DHRobot.jacobian`), Pinocchio's ``LOCAL_WORLD_ALIGNED`` frame Jacobian.
        """
        q = self._check_q(q)
        flat = np.ascontiguousarray(q.reshape(-1, self.n))
        out = np.array(
            [
                pin.computeFrameJacobian(
                    self.model, self._data, qk, self._fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
                )
                for qk in flat
            ]
        )
        return out.reshape(*q.shape[:-1], 6, self.n)

    def fkine_inverse(self, q) -> np.ndarray:
        """The world frame seen from the tool, (4, 4)."""
        return invert(self.fkine(q))

    def chain(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The kinematic chain as constants: what the symbolic kinematics are built from.

        Returns
        -------
        placements : (n, 4, 4) ndarray
            Joint ``i``'s frame in joint ``i - 1``'s at zero (the world for the
            first: the base is folded in), m.
        axes : (n, 3) ndarray
            Unit joint axes, each in its joint's frame.
        flange : (4, 4) ndarray
            The flange (``tip``) frame in the last joint's frame (no tool), m.
        """
        placements = np.array(
            [self.model.jointPlacements[j].homogeneous for j in range(1, self.model.njoints)]
        )
        axes = np.array([joint_axis(self.model.joints[j]) for j in range(1, self.model.njoints)])
        flange = self.model.frames[self.model.getFrameId(self.tip)].placement.homogeneous
        return placements, axes, flange

    def fkine_all(self, q) -> np.ndarray:
        """The ``n + 1`` frames of :mod:`servocell.robots.interface`, (..., n + 1, 4, 4).

        Frame ``i - 1`` is joint ``i``'s frame turned so that its z axis is the joint
        axis (joint ``i`` turns about it, as in a DH table); frame ``n`` is the flange
        (``tip``, the tool excluded). Revolute joints: a prismatic joint's column of
        :func:`~servocell.robots.jacobian.geometric_jacobian` would be wrong.
        """
        q = self._check_q(q)
        flat = np.ascontiguousarray(q.reshape(-1, self.n))
        align = np.zeros((self.n, 4, 4))
        align[:, 3, 3] = 1.0
        for i in range(self.n):
            align[i, :3, :3] = rotation_z_to(joint_axis(self.model.joints[i + 1]))
        tip = self.model.getFrameId(self.tip)
        out = np.empty((len(flat), self.n + 1, 4, 4))
        for k, qk in enumerate(flat):
            pin.framesForwardKinematics(self.model, self._data, qk)
            for i in range(self.n):
                out[k, i] = self._data.oMi[i + 1].homogeneous @ align[i]
            out[k, -1] = self._data.oMf[tip].homogeneous
        return out.reshape(*q.shape[:-1], self.n + 1, 4, 4)

    def ikine(self, T, q_ref=None, **options) -> np.ndarray:
        """Joint solutions (k, n) found by damped least squares from several starts.

        Numeric: :func:`servocell.robots.ik_solutions.ikine_multistart` (options
        ``starts``, ``seed``). It returns every solution it converged to, which need
        not be all of them; :func:`~servocell.robots.ik_solutions.ikine_all` flags that.
        """
        from servocell.robots.ik_solutions import ikine_multistart

        return ikine_multistart(self, T, q_ref=q_ref, **options)

    def ik_solutions(self, T, q_ref=None, **options):
        """Every solution found at ``T``, method ``"numeric-multistart"``, ``complete=False``.

        A URDF's joint placements are general frames, not a DH table, so the closed
        forms do not apply (:func:`~servocell.robots.ik_solutions.ikine_all`).
        """
        from servocell.robots.ik_solutions import ikine_all

        return ikine_all(self, T, q_ref=q_ref, **options)

    # --- copies (the Robot interface) ----------------------------------------------------
    def _rebuilt(self, **changes) -> URDFRobot:
        kw = {"tip": self.tip, "base": self.base, "tool": self.tool, "name": self.name}
        kw["placement_errors"] = self.placement_errors
        kw.update(changes)
        raw = self.raw if self.raw is not None else self.model
        return URDFRobot.from_model(raw, source=self.source, **kw)

    def with_base(self, base) -> URDFRobot:
        """A copy with the base pose (the URDF root in the world) replaced, (4, 4) m."""
        return self._rebuilt(base=as_array("base", base, (4, 4)))

    def with_tool(self, tool) -> URDFRobot:
        """A copy with the tool pose in the flange frame replaced, (4, 4) m."""
        return self._rebuilt(tool=as_array("tool", tool, (4, 4)))

    def with_qlim(self, qlim) -> URDFRobot:
        """A copy with the joint limits replaced by ``qlim`` (n, 2), rad (lower, upper)."""
        return self._rebuilt(qlim=as_array("qlim", qlim, (self.n, 2)))

    def with_placement_errors(self, errors) -> URDFRobot:
        """A copy whose joint placements are off the file's by ``errors`` (n, 6).

        Columns ``x, y, z`` (m), ``rx, ry, rz`` (rad): joint ``i``'s placement becomes
        the file's times ``Tr(x, y, z) Rot(r)`` (the attribute ``placement_errors``).
        What kinematic calibration identifies for a URDF robot
        (:mod:`servocell.robots.calibration`).
        """
        return self._rebuilt(placement_errors=as_array("errors", errors, (self.n, 6)))

    def structure_key(self) -> tuple[bytes, ...]:
        """Bytes of the joint placements, axes, flange and tool (a diagram's cache key)."""
        placements, axes, flange = self.chain()
        kinds = "|".join(self.model.joints[j].shortname() for j in range(1, self.model.njoints))
        return (
            kinds.encode(),
            *(np.asarray(a, dtype=float).tobytes() for a in (placements, axes, flange, self.tool)),
        )

    # --- dynamics ------------------------------------------------------------------------
    def dynamic_params(self, actuators=None, gravity=(0.0, 0.0, -9.81)):
        """The URDF's ``<inertial>`` data as :class:`~servocell.robots.dynamics.DynamicParams`.

        Link ``i`` is everything rigidly attached after joint ``i`` (Pinocchio merges
        fixed links), expressed in joint ``i``'s frame: the frame
        :func:`~servocell.robots.dynamics.build_pinocchio_model` expects for a
        URDF robot.

        Parameters
        ----------
        actuators : sequence of Actuator, optional
            One per joint. Default: direct drives (gear ratio 1, no rotor inertia or
            damping) rated at the URDF's ``effort`` and ``velocity`` limits (inf when
            absent).
        gravity : (3,) array_like
            World-frame gravity, m/s^2.

        Raises
        ------
        InputError
            A moving link has no mass (``<inertial>`` missing).
        """
        links = []
        for j in range(1, self.model.njoints):
            Y = self.model.inertias[j]
            if not Y.mass > 0.0:
                raise InputError(
                    f"{self.source or self.name}: link after joint {self.model.names[j]}",
                    "an <inertial> with a positive mass",
                    Y.mass,
                )
            links.append(LinkInertia(Y.mass, np.array(Y.lever), np.array(Y.inertia)))
        if actuators is None:

            def rated(x: float) -> float:
                return float(x) if 0.0 < x < 1e9 else np.inf

            actuators = [
                Actuator(1.0, 0.0, 0.0, rated(tau), rated(w))
                for tau, w in zip(self.model.effortLimit, self.model.velocityLimit, strict=True)
            ]
        return DynamicParams(tuple(links), tuple(actuators), np.asarray(gravity, dtype=float))


def _last_body(model: pin.Model) -> str:
    last = model.njoints - 1
    bodies = [f for f in model.frames if f.parentJoint == last and f.type == pin.FrameType.BODY]
    if not bodies:
        return model.names[last]  # a joint frame always exists
    return bodies[-1].name
