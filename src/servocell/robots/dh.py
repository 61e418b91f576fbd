"""Standard Denavit-Hartenberg kinematics (paper Eqs. 3-7).

Two tiers: :func:`dh_transform` is a pure function (in
:mod:`servocell.robots.dh_math`, re-exported here); :class:`DHRobot` holds a DH
table (one :class:`DHLink` per joint) and offers forward kinematics, the geometric
Jacobian, joint-limit checks and inverse kinematics on top.
Joint variable convention: ``theta_i = q_i + offset_i``.

Hayati's extra parameter: a link may carry ``beta`` (rad), a final rotation about
the new y axis, ``A_i = Rz(theta) Tz(d) Tx(a) Rx(alpha) Ry(beta)``. It is 0 in every
nominal model (plain DH, Eq. 3); kinematic calibration sets it for a link between
two nearly parallel axes, where plain DH is ill-conditioned. :meth:`DHRobot.dh_array`
keeps its four columns; read ``beta`` from :attr:`DHRobot.beta`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from servocell._validate import as_array
from servocell.errors import InputError
from servocell.robots.dh_math import dh_transform
from servocell.robots.ik_solutions import IKSolutions, ikine_all, ikine_multistart
from servocell.robots.ikine import analytic_geometry, ikine_analytic
from servocell.robots.ikine_ur import ikine_ur, ur_geometry
from servocell.robots.jacobian import geometric_jacobian
from servocell.transforms import invert

__all__ = ["DHLink", "DHRobot", "dh_transform"]


@dataclass(frozen=True)
class DHLink:
    """One row of a standard DH table.

    Attributes
    ----------
    d : float
        Offset along the previous z axis, m.
    a : float
        Link length along the new x axis, m.
    alpha : float
        Twist about the new x axis, rad.
    offset : float
        Joint offset, rad: ``theta = q + offset``.
    qlim : (float, float)
        Lower and upper joint limits of ``q``, rad.
    beta : float
        Hayati's extra rotation about the new y axis, rad (0: plain DH).
    """

    d: float
    a: float
    alpha: float
    offset: float = 0.0
    qlim: tuple[float, float] = (-np.pi, np.pi)
    beta: float = 0.0


@dataclass(frozen=True, eq=False)
class DHRobot:
    """A serial robot described by a standard DH table.

    Attributes
    ----------
    links : tuple of DHLink
        One row per joint, base to flange.
    name : str
        Human-readable name.
    base : (4, 4) ndarray
        Pose of the DH base frame in the world frame.
    tool : (4, 4) ndarray
        Pose of the tool frame in the flange (last DH) frame.
    source : str
        Where the table came from: ``"built-in"`` or the DH table file.
    """

    links: tuple[DHLink, ...]
    name: str = "robot"
    base: np.ndarray = field(default_factory=lambda: np.eye(4))
    tool: np.ndarray = field(default_factory=lambda: np.eye(4))
    source: str = "built-in"

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.links)

    @property
    def qlim(self) -> np.ndarray:
        """Joint limits (n, 2), rad: columns lower, upper."""
        return np.array([link.qlim for link in self.links], dtype=float)

    def _check_q(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape[-1:] != (self.n,):
            raise InputError(
                "q", f"joint angles of shape (..., {self.n}) in rad", f"shape {q.shape}"
            )
        if not np.all(np.isfinite(q)):
            raise InputError("q", "finite joint angles", q)
        return q

    @property
    def beta(self) -> np.ndarray:
        """Hayati's extra y rotations (n,), rad; all 0 for a plain DH table."""
        return np.array([lk.beta for lk in self.links], dtype=float)

    def link_transforms(self, q) -> np.ndarray:
        """Per-link transforms A_i (..., n, 4, 4) for joint angles ``q`` (..., n) rad."""
        q = self._check_q(q)
        p = self.dh_array()
        return dh_transform(q + p[:, 3], p[:, 0], p[:, 1], p[:, 2], self.beta)

    def fkine_all(self, q) -> np.ndarray:
        """Frames 0..n in the world: (..., n + 1, 4, 4); the last one excludes ``tool``."""
        A = self.link_transforms(q)
        out = np.empty((*A.shape[:-3], self.n + 1, 4, 4))
        out[..., 0, :, :] = self.base
        for i in range(self.n):
            out[..., i + 1, :, :] = out[..., i, :, :] @ A[..., i, :, :]
        return out

    def fkine(self, q) -> np.ndarray:
        """Tool pose in the world frame (Eq. 4 with base and tool): (4, 4) or (..., 4, 4)."""
        return self.fkine_all(q)[..., -1, :, :] @ self.tool

    def dh_array(self) -> np.ndarray:
        """The DH table as an (n, 4) array with columns d, a, alpha, offset."""
        return np.array([[lk.d, lk.a, lk.alpha, lk.offset] for lk in self.links], dtype=float)

    def with_dh(self, table: np.ndarray | Sequence[Sequence[float]]) -> DHRobot:
        """A copy with the DH table replaced by ``table`` (n, 4): d, a, alpha, offset.

        Joint limits and Hayati ``beta`` values are kept from this robot.
        """
        table = as_array("table", table, (self.n, 4))
        links = tuple(
            DHLink(float(d), float(a), float(al), float(off), lk.qlim, lk.beta)
            for (d, a, al, off), lk in zip(table, self.links, strict=True)
        )
        return DHRobot(links, self.name, self.base, self.tool, self.source)

    def with_links(self, links: Sequence[DHLink]) -> DHRobot:
        """A copy with the links replaced (same name, base and tool)."""
        links = tuple(links)
        if len(links) != self.n or not all(isinstance(lk, DHLink) for lk in links):
            raise InputError("links", f"{self.n} DHLink objects", links)
        return DHRobot(links, self.name, self.base, self.tool, self.source)

    # --- the servocell.robots.Robot interface's copies and key -------------------------

    def with_base(self, base) -> DHRobot:
        """A copy with the base pose replaced by ``base`` (4, 4), m."""
        return dataclasses.replace(self, base=np.array(as_array("base", base, (4, 4))))

    def with_tool(self, tool) -> DHRobot:
        """A copy with the tool pose (in the flange frame) replaced by ``tool`` (4, 4), m."""
        return dataclasses.replace(self, tool=np.array(as_array("tool", tool, (4, 4))))

    def with_qlim(self, qlim) -> DHRobot:
        """A copy with the joint limits replaced by ``qlim`` (n, 2), rad (lower, upper)."""
        lim = as_array("qlim", qlim, (self.n, 2))
        return self.with_links(
            dataclasses.replace(lk, qlim=(float(lo), float(hi)))
            for lk, (lo, hi) in zip(self.links, lim, strict=True)
        )

    def structure_key(self) -> tuple[bytes, ...]:
        """Bytes of the DH table, Hayati's ``beta``, base and tool (a diagram's cache key)."""
        return tuple(
            np.asarray(a, dtype=float).tobytes()
            for a in (self.dh_array(), self.beta, self.base, self.tool)
        )

    # --- Eq. 6, limits, Jacobian, inverse kinematics -------------------------------

    def fkine_inverse(self, q) -> np.ndarray:
        """Eq. 6: the world frame seen from the tool, ``T_0^6 = (T_6^0)^-1``, (4, 4).

        Uses :func:`servocell.transforms.invert` (``R^T``, ``-R^T p``), which is exact
        for rigid transforms, rather than a general matrix inverse.
        """
        q = self._check_q(q)
        if q.ndim != 1:
            raise InputError("q", f"one configuration of shape ({self.n},)", f"shape {q.shape}")
        return invert(self.fkine(q))

    def within_limits(self, q, tol: float = 0.0) -> np.ndarray:
        """Whether each configuration ``q`` (..., n) rad is inside the joint limits.

        Parameters
        ----------
        q : (..., n) array_like, rad
        tol : float, rad
            Slack allowed beyond each limit.

        Returns
        -------
        bool or (...,) ndarray of bool
        """
        q = self._check_q(q)
        lim = self.qlim
        return np.all((q >= lim[:, 0] - tol) & (q <= lim[:, 1] + tol), axis=-1)

    def check_limits(self, q, name: str = "q") -> np.ndarray:
        """Return ``q`` (n,) as an array, raising :class:`InputError` outside the limits."""
        q = self._check_q(q)
        lim = self.qlim
        bad = np.nonzero((q < lim[:, 0]) | (q > lim[:, 1]))[-1]
        if bad.size:
            j = int(bad[0])
            raise InputError(
                name,
                f"joint {j + 1} within [{lim[j, 0]:.6g}, {lim[j, 1]:.6g}] rad",
                q,
            )
        return q

    def jacobian(self, q) -> np.ndarray:
        """Geometric Jacobian of the tool point in the world frame, (..., 6, n).

        Rows: linear velocity of the tool origin (m/s per rad/s), then angular
        velocity (rad/s per rad/s); both in world coordinates.
        """
        frames = self.fkine_all(q)
        return geometric_jacobian(frames, (frames[..., -1, :, :] @ self.tool)[..., :3, 3])

    def ikine(self, T, q_ref=None, **options) -> np.ndarray:
        """All joint solutions (k, n) rad inside the limits that put the tool at ``T``.

        Dispatches to :func:`servocell.robots.ikine.ikine_analytic` when the table
        is an elbow arm with a spherical wrist (see
        :func:`servocell.robots.ikine.analytic_geometry`), to the UR closed form
        :func:`servocell.robots.ikine_ur.ikine_ur` for a UR-type arm, otherwise to
        :func:`servocell.robots.ik_solutions.ikine_multistart` (damped least squares
        from several starts: every solution *found*, not necessarily all).
        :func:`servocell.robots.ik_solutions.ikine_all` says which one was used.

        Parameters
        ----------
        T : (4, 4) array_like
            Desired tool pose in the world frame (m).
        q_ref : (n,) array_like, rad, optional
            Reference configuration: solutions are sorted by distance to it; it
            fixes the free joint at a singular wrist and seeds the numerical solver.
        **options
            Passed to the solver.

        Raises
        ------
        UnreachablePoseError
            No solution inside the joint limits.
        """
        if analytic_geometry(self) is None:
            return ikine_analytic(self, T, q_ref=q_ref, **options)
        if ur_geometry(self) is None:
            return ikine_ur(self, T, q_ref=q_ref, **options)
        return ikine_multistart(self, T, q_ref=q_ref, **options)

    def ik_solutions(self, T, q_ref=None, **options) -> IKSolutions:
        """Every solution at ``T`` and how it was found (:func:`~servocell.robots.ikine_all`).

        Closed form (``"analytic-spherical-wrist"``, ``"analytic-ur"``) where the DH
        table has that geometry, else ``"numeric-multistart"`` (options ``starts``,
        ``seed``).
        """
        return ikine_all(self, T, q_ref=q_ref, **options)
