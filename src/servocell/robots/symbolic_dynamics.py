r"""Rigid-body dynamics as CasADi SX expressions, for compiled simulations.

The same model as :class:`servocell.robots.dynamics.Dynamics` (Eqs. 19-22),

.. math::

    M(q)\,\ddot q + h(q, \dot q) = u, \qquad M = D + J, \quad h = C \dot q + g + B \dot q,

written symbolically so that it can live inside one compiled CasADi function (a
whole fixed-step run, :mod:`servocell.sim.whole_run`).

Why written here
----------------
The installed ``pin`` wheel has no ``pinocchio.casadi`` bindings, and
adam-robotics builds its CasADi dynamics from a URDF, while our robots are built
from DH tables in code (a URDF would have to be written from the model and kept in
step with it). The two recursive algorithms needed are short, so they are written
from the Pinocchio model itself: its joint placements, joint axes, parents and
spatial inertias, plus the armature ``J = diag(r^2 J_m)`` and the damping
``B = diag(r^2 B_m)`` of :class:`Dynamics`. Pinocchio stays the reference: the
tests hold ``M``, ``h`` and ``qdd`` to 1e-9 relative against ``crba``,
``nonLinearEffects`` and ``aba`` on random states.

Algorithms (Featherstone, *Rigid Body Dynamics Algorithms*, 2008)
-----------------------------------------------------------------
- ``h`` and the inverse dynamics: the recursive Newton-Euler algorithm (RNEA) in
  each joint's frame, gravity entered as a base acceleration ``-g``.
- ``M``: the composite-rigid-body algorithm (CRBA), composite inertias carried as
  (mass, first moment, inertia about the frame origin).
- ``qdd = M^-1 (u - h)``: a symbolic ``L D L^T`` factorization of ``M`` (symmetric
  positive definite) and two triangular solves; no pivoting is needed.

Constants
---------
DH tables leave round-off in the model (``cos(pi/2) = 6e-17`` in a rotation, 1e-17 m
in a translation or centre of mass). Such entries (within 1e-12 of 0 or +-1, relative
to the inertia's largest entry for an inertia) are made exact, so the expressions drop
the terms they multiply: the Figure 11 step function shrinks by about a third, and
the results move by a few 1e-16 relative to Pinocchio's (which keeps them).

Per-run link parameters
-----------------------
Each method takes optional ``mass_scale`` and ``inertia_scale`` (n,) factors, numbers
or SX symbols: link ``i``'s mass becomes ``mass_scale[i] * m_i`` (its centre of mass
unchanged) and its rotational inertia about the centre of mass
``inertia_scale[i] * I_c,i``. The scenario ``fig11-mismatch`` scales both by one
factor; passing the same symbol for both does that. As symbols they are inputs of the
compiled function, so one build serves a Monte Carlo over link masses.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from servocell.errors import InputError
from servocell.robots.dynamics import Dynamics

__all__ = ["SymbolicDynamics", "ldl_solve"]

_AXES = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}

Scale = ca.SX | Sequence[float] | np.ndarray | None


_SNAP = 1e-12


def _snap_zero(a: np.ndarray, scale: float) -> np.ndarray:
    """Round-off residues (|a| < 1e-12 scale) to exact zeros, which SX then drops."""
    return np.where(np.abs(a) < _SNAP * scale, 0.0, a)


def _snap_rotation(R: np.ndarray) -> np.ndarray:
    """Entries within 1e-12 of 0 or +-1 made exact (cos(pi/2) = 6e-17 of DH tables)."""
    R = _snap_zero(R, 1.0)
    return np.where(np.abs(np.abs(R) - 1.0) < _SNAP, np.sign(R), R)


def _skew(v: ca.SX) -> ca.SX:
    return ca.vertcat(
        ca.horzcat(0, -v[2], v[1]),
        ca.horzcat(v[2], 0, -v[0]),
        ca.horzcat(-v[1], v[0], 0),
    )


def _axis_rotation(axis: int | np.ndarray, c: ca.SX, s: ca.SX) -> ca.SX:
    if not isinstance(axis, int):  # a general unit axis: Rodrigues, I + s K + (1 - c) K^2
        K = np.array(
            [[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]]
        )
        return ca.SX(np.eye(3)) + s * ca.SX(K) + (1.0 - c) * ca.SX(K @ K)
    if axis == 0:
        return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c))
    if axis == 1:
        return ca.vertcat(ca.horzcat(c, 0, s), ca.horzcat(0, 1, 0), ca.horzcat(-s, 0, c))
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def _unit(axis: int | np.ndarray) -> ca.SX:
    """The joint axis as an SX 3-vector (a unit vector of the joint frame)."""
    if not isinstance(axis, int):
        return ca.SX(axis)
    e = ca.SX.zeros(3)
    e[axis] = 1.0
    return e


def _along(v: ca.SX, axis: int | np.ndarray) -> ca.SX:
    """The component of ``v`` along the joint axis (an entry when axis-aligned)."""
    return v[axis] if isinstance(axis, int) else ca.dot(ca.SX(axis), v)


def ldl_solve(M: ca.SX, b: ca.SX) -> ca.SX:
    """Solve ``M x = b`` for a symmetric positive-definite symbolic ``M`` by ``L D L^T``.

    Parameters
    ----------
    M : (n, n) casadi.SX
        Symmetric positive definite (only the lower triangle is read).
    b : (n,) or (n, k) casadi.SX

    Returns
    -------
    (n,) or (n, k) casadi.SX
        The solution, an explicit expression (no pivoting: ``M`` is SPD).
    """
    n = M.shape[0]
    if M.shape != (n, n) or b.shape[0] != n:
        raise InputError("M", f"a square matrix matching b ({b.shape[0]} rows)", M.shape)
    L = [[None] * n for _ in range(n)]
    d = [None] * n
    for j in range(n):
        dj = M[j, j]
        for k in range(j):
            dj = dj - L[j][k] * L[j][k] * d[k]
        d[j] = dj
        for i in range(j + 1, n):
            lij = M[i, j]
            for k in range(j):
                lij = lij - L[i][k] * L[j][k] * d[k]
            L[i][j] = lij / dj
    y = [b[i, :] for i in range(n)]
    for i in range(n):  # L y = b
        for k in range(i):
            y[i] = y[i] - L[i][k] * y[k]
    x = [y[i] / d[i] for i in range(n)]
    for i in reversed(range(n)):  # L^T x = D^-1 y
        for k in range(i + 1, n):
            x[i] = x[i] - L[k][i] * x[k]
    return ca.vertcat(*x)


class SymbolicDynamics:
    """``M(q)``, ``h(q, qd)``, inverse and forward dynamics of a :class:`Dynamics` as SX.

    Parameters
    ----------
    dynamics : Dynamics
        The robot (its Pinocchio model: revolute joints about a local x, y or z axis,
        or about any fixed unit axis (``JointModelRevoluteUnaligned``, a URDF's
        general ``<axis>``), in a serial or branched tree; armature and damping as
        in :class:`Dynamics`).

    Attributes
    ----------
    n : int
        Number of joints.
    armature : (n,) ndarray
        ``r^2 J_m``, kg m^2, added to the diagonal of ``M``.
    damping : (n,) ndarray
        ``r^2 B_m``, N m s/rad, in ``h``.
    gravity : (3,) ndarray
        Gravity in the world frame, m/s^2.

    Notes
    -----
    Every method takes ``q``, ``qd`` (rad, rad/s) and the like as ``(n,)`` SX (or
    numbers) and returns SX; wrap them in a :class:`casadi.Function` or use
    :meth:`functions`. Numeric inputs give numeric SX constants.
    """

    def __init__(self, dynamics: Dynamics) -> None:
        if not isinstance(dynamics, Dynamics):
            raise InputError("dynamics", "a servocell Dynamics", type(dynamics).__name__)
        model = dynamics.model
        self.n = int(model.nv)
        if model.nq != model.nv or model.njoints != self.n + 1:
            raise InputError("dynamics", "a model of 1-DOF joints", f"nq={model.nq}")
        self._axis, self._parent, self._R, self._p = [], [], [], []
        self._mass, self._com, self._Ic = [], [], []
        for i in range(1, model.njoints):
            kind = model.joints[i].shortname()
            if kind in _AXES:
                self._axis.append(_AXES[kind])
            elif kind == "JointModelRevoluteUnaligned":
                a = np.asarray(model.joints[i].extract().axis, dtype=float)
                self._axis.append(_snap_zero(a / np.linalg.norm(a), 1.0))
            else:
                raise InputError(
                    "dynamics", "revolute joints (about x, y, z or any fixed axis)", kind
                )
            self._parent.append(int(model.parents[i]) - 1)  # -1: the world
            placement = model.jointPlacements[i]
            self._R.append(_snap_rotation(np.array(placement.rotation)))
            self._p.append(_snap_zero(np.array(placement.translation), 1.0))
            inertia = model.inertias[i]
            self._mass.append(float(inertia.mass))
            self._com.append(_snap_zero(np.array(inertia.lever), 1.0))
            Ic = np.array(inertia.inertia)
            self._Ic.append(_snap_zero(Ic, float(np.abs(Ic).max())))
        self.armature = np.array(model.armature, dtype=float)
        self.damping = np.array(dynamics.B, dtype=float)
        self.gravity = np.array(model.gravity.linear, dtype=float)

    # -- helpers -------------------------------------------------------------------------
    def _vector(self, name: str, value, default: float | None = None) -> ca.SX:
        if value is None:
            if default is None:
                raise InputError(name, f"a ({self.n},) vector", None)
            return ca.SX(np.full(self.n, default))
        v = ca.SX(value) if not isinstance(value, ca.SX) else value
        if v.shape == (1, self.n):
            v = v.T
        if v.shape != (self.n, 1):
            raise InputError(name, f"a ({self.n},) vector", f"shape {v.shape}")
        return v

    def _links(self, mass_scale: Scale, inertia_scale: Scale):
        """Per link: mass, first moment m c and rotational inertia about the joint origin."""
        ms = self._vector("mass_scale", mass_scale, 1.0)
        js = self._vector("inertia_scale", inertia_scale, 1.0)
        out = []
        for i in range(self.n):
            c = self._com[i]
            m = ms[i] * self._mass[i]
            # parallel axis: I_O = I_c + m (|c|^2 E - c c^T)
            I_O = js[i] * ca.SX(self._Ic[i]) + m * ca.SX(c @ c * np.eye(3) - np.outer(c, c))
            out.append((m, m * ca.SX(c), I_O))
        return out

    def _kinematics(self, q: ca.SX):
        """Rotation (child in parent) of every joint frame at ``q``."""
        Rs = []
        for i in range(self.n):
            Rj = _axis_rotation(self._axis[i], ca.cos(q[i]), ca.sin(q[i]))
            Rs.append(ca.mtimes(ca.SX(self._R[i]), Rj))
        return Rs

    def _rnea(self, q, qd, qdd, links, with_gravity: bool = True) -> ca.SX:
        """Link torques ``D qdd + C qd + g`` (no armature, no damping), (n,) SX."""
        n = self.n
        Rs = self._kinematics(q)
        w, v, a_lin, a_ang, f_lin, f_ang = [], [], [], [], [], []
        g0 = ca.SX(-self.gravity if with_gravity else np.zeros(3))
        zero = ca.SX.zeros(3)
        for i in range(n):
            par = self._parent[i]
            R, p = Rs[i], ca.SX(self._p[i])
            if par < 0:
                w_p, v_p, al_p, aa_p = zero, zero, g0, zero
            else:
                w_p, v_p, al_p, aa_p = w[par], v[par], a_lin[par], a_ang[par]
            Rt = R.T
            axis = _unit(self._axis[i])
            wi = ca.mtimes(Rt, w_p) + axis * qd[i]
            vi = ca.mtimes(Rt, v_p + ca.cross(w_p, p))
            # spatial acceleration: X a_parent + S qdd + v_i x (S qd)
            ali = ca.mtimes(Rt, al_p + ca.cross(aa_p, p)) + ca.cross(vi, axis * qd[i])
            aai = ca.mtimes(Rt, aa_p) + axis * qdd[i] + ca.cross(wi, axis * qd[i])
            m, h, I_O = links[i]
            # f = I a + v x* (I v), with I v = (m vl - h x w, I_O w + h x vl)
            fl = m * ali - ca.cross(h, aai)
            fa = ca.mtimes(I_O, aai) + ca.cross(h, ali)
            ivl = m * vi - ca.cross(h, wi)
            iva = ca.mtimes(I_O, wi) + ca.cross(h, vi)
            fl = fl + ca.cross(wi, ivl)
            fa = fa + ca.cross(wi, iva) + ca.cross(vi, ivl)
            w.append(wi)
            v.append(vi)
            a_lin.append(ali)
            a_ang.append(aai)
            f_lin.append(fl)
            f_ang.append(fa)
        tau = [None] * n
        for i in reversed(range(n)):
            tau[i] = _along(f_ang[i], self._axis[i])
            par = self._parent[i]
            if par >= 0:
                R, p = Rs[i], ca.SX(self._p[i])
                fl = ca.mtimes(R, f_lin[i])
                f_lin[par] = f_lin[par] + fl
                f_ang[par] = f_ang[par] + ca.mtimes(R, f_ang[i]) + ca.cross(p, fl)
        return ca.vertcat(*tau)

    # -- public --------------------------------------------------------------------------
    def M(self, q, *, mass_scale: Scale = None, inertia_scale: Scale = None) -> ca.SX:
        """Joint-space inertia ``D(q) + diag(armature)``, (n, n) SX, kg m^2 (CRBA)."""
        q = self._vector("q", q)
        links = self._links(mass_scale, inertia_scale)
        Rs = self._kinematics(q)
        n = self.n
        comp = [list(lk) for lk in links]  # composite (m, h, I_O) in each joint frame
        M = ca.SX.zeros(n, n)
        for i in reversed(range(n)):
            m, h, I_O = comp[i]
            axis = self._axis[i]
            # F = I_c S_i with S_i = (0, e_axis): (e x h, I_O e)
            e = _unit(axis)
            fa = I_O[:, axis] if isinstance(axis, int) else ca.mtimes(I_O, e)
            fl = ca.cross(e, h)
            M[i, i] = _along(fa, axis) + self.armature[i]
            j = i
            while self._parent[j] >= 0:
                R, p = Rs[j], ca.SX(self._p[j])
                fl = ca.mtimes(R, fl)
                fa = ca.mtimes(R, fa) + ca.cross(p, fl)
                j = self._parent[j]
                M[i, j] = _along(fa, self._axis[j])
                M[j, i] = M[i, j]
            par = self._parent[i]
            if par >= 0:
                R, p = Rs[i], ca.SX(self._p[i])
                hr = ca.mtimes(R, h)
                Ir = ca.mtimes(ca.mtimes(R, I_O), R.T)
                P, H = _skew(p), _skew(hr)
                # shift the origin by p: I - m [p]x[p]x - [p]x[h]x - [h]x[p]x
                I_par = Ir - m * ca.mtimes(P, P) - ca.mtimes(P, H) - ca.mtimes(H, P)
                pm, ph, pI = comp[par]
                comp[par] = [pm + m, ph + hr + m * p, pI + I_par]
        return M

    def h(self, q, qd, *, mass_scale: Scale = None, inertia_scale: Scale = None) -> ca.SX:
        """``C(q, qd) qd + g(q) + B qd``, (n,) SX, N m."""
        q, qd = self._vector("q", q), self._vector("qd", qd)
        links = self._links(mass_scale, inertia_scale)
        return self._rnea(q, qd, ca.SX.zeros(self.n), links) + self.damping * qd

    def gravity_torque(self, q, *, mass_scale: Scale = None, inertia_scale: Scale = None) -> ca.SX:
        """``g(q)``, (n,) SX, N m."""
        q = self._vector("q", q)
        z = ca.SX.zeros(self.n)
        return self._rnea(q, z, z, self._links(mass_scale, inertia_scale))

    def inverse(
        self, q, qd, qdd, *, mass_scale: Scale = None, inertia_scale: Scale = None
    ) -> ca.SX:
        """``u = M qdd + h``, (n,) SX, N m (Eq. 23 with ``v = qdd``; RNEA)."""
        q, qd, qdd = self._vector("q", q), self._vector("qd", qd), self._vector("qdd", qdd)
        links = self._links(mass_scale, inertia_scale)
        return self._rnea(q, qd, qdd, links) + self.armature * qdd + self.damping * qd

    def forward(self, q, qd, u, *, mass_scale: Scale = None, inertia_scale: Scale = None) -> ca.SX:
        """``qdd = M^-1 (u - h)``, (n,) SX, rad/s^2 (CRBA, RNEA and ``L D L^T``)."""
        q, qd, u = self._vector("q", q), self._vector("qd", qd), self._vector("u", u)
        kw = {"mass_scale": mass_scale, "inertia_scale": inertia_scale}
        return ldl_solve(self.M(q, **kw), u - self.h(q, qd, **kw))

    def functions(self) -> dict[str, ca.Function]:
        """``M``, ``h``, ``inverse`` and ``forward`` as functions with scale inputs.

        Returns
        -------
        dict of str to casadi.Function
            ``M(q, mass_scale, inertia_scale) -> M``, ``h(q, qd, ...) -> h``,
            ``inverse(q, qd, qdd, ...) -> u``, ``forward(q, qd, u, ...) -> qdd``.
        """
        n = self.n
        q, qd, x = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("x", n)
        ms, js = ca.SX.sym("mass_scale", n), ca.SX.sym("inertia_scale", n)
        kw = {"mass_scale": ms, "inertia_scale": js}
        sc, sn = [ms, js], ["mass_scale", "inertia_scale"]
        return {
            "M": ca.Function("M", [q, *sc], [self.M(q, **kw)], ["q", *sn], ["M"]),
            "h": ca.Function("h", [q, qd, *sc], [self.h(q, qd, **kw)], ["q", "qd", *sn], ["h"]),
            "inverse": ca.Function(
                "inverse",
                [q, qd, x, *sc],
                [self.inverse(q, qd, x, **kw)],
                ["q", "qd", "qdd", *sn],
                ["u"],
            ),
            "forward": ca.Function(
                "forward",
                [q, qd, x, *sc],
                [self.forward(q, qd, x, **kw)],
                ["q", "qd", "u", *sn],
                ["qdd"],
            ),
        }
