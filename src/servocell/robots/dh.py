"""Standard Denavit-Hartenberg kinematics (paper Eqs. 3-7).

Two tiers: :func:`dh_transform` is a pure function; :class:`DHRobot` holds a DH
table (one :class:`DHLink` per joint) and offers forward kinematics on top.
Joint variable convention: ``theta_i = q_i + offset_i``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from servocell._validate import as_array
from servocell.errors import InputError


def dh_transform(theta, d, a, alpha) -> np.ndarray:
    """Link transform A_i of Eq. 3: Rot_z(theta) Trans_z(d) Trans_x(a) Rot_x(alpha).

    Parameters
    ----------
    theta, d, a, alpha : float or (B,) array_like
        Joint angle (rad), offset (m), length (m), twist (rad). Arrays broadcast
        against each other to a batch shape ``B``.

    Returns
    -------
    (4, 4) ndarray, or (B, 4, 4) for batched input.
    """
    theta, d, a, alpha = np.broadcast_arrays(
        *(np.asarray(x, dtype=float) for x in (theta, d, a, alpha))
    )
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    T = np.zeros((*theta.shape, 4, 4))
    T[..., 0, 0] = ct
    T[..., 0, 1] = -st * ca
    T[..., 0, 2] = st * sa
    T[..., 0, 3] = a * ct
    T[..., 1, 0] = st
    T[..., 1, 1] = ct * ca
    T[..., 1, 2] = -ct * sa
    T[..., 1, 3] = a * st
    T[..., 2, 1] = sa
    T[..., 2, 2] = ca
    T[..., 2, 3] = d
    T[..., 3, 3] = 1.0
    return T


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
    """

    d: float
    a: float
    alpha: float
    offset: float = 0.0
    qlim: tuple[float, float] = (-np.pi, np.pi)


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
    """

    links: tuple[DHLink, ...]
    name: str = "robot"
    base: np.ndarray = field(default_factory=lambda: np.eye(4))
    tool: np.ndarray = field(default_factory=lambda: np.eye(4))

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
            raise InputError("q", f"joint angles of shape (..., {self.n}) in rad", f"shape {q.shape}")
        if not np.all(np.isfinite(q)):
            raise InputError("q", "finite joint angles", q)
        return q

    def link_transforms(self, q) -> np.ndarray:
        """Per-link transforms A_i (..., n, 4, 4) for joint angles ``q`` (..., n) rad."""
        q = self._check_q(q)
        p = self.dh_array()
        return dh_transform(q + p[:, 3], p[:, 0], p[:, 1], p[:, 2])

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
        """A copy with the DH table replaced by ``table`` (n, 4): d, a, alpha, offset."""
        table = as_array("table", table, (self.n, 4))
        links = tuple(
            DHLink(float(d), float(a), float(al), float(off), lk.qlim)
            for (d, a, al, off), lk in zip(table, self.links, strict=True)
        )
        return DHRobot(links, self.name, self.base, self.tool)
