"""Closed-form inverse kinematics of a UR-type arm (three parallel axes, offset wrist).

The pattern (Universal Robots UR3/UR5/UR10 and their e-Series): 6 joints,
``alpha = (90, 0, 0, 90, -90, 0)`` deg, ``a1 = a4 = a5 = a6 = 0``, ``d2 = d3 = 0``,
``a2, a3 != 0``, ``d4, d5, d6`` free, any joint offsets (``theta_i = q_i + offset_i``).
The wrist is not spherical, so the IRB 4600's wrist-centre split does not apply;
derived here in standard DH (the usual UR solution, as in Hawkins' note):

- ``o5 = o6 - d6 z6`` (``alpha6 = 0``). Joints 2-4 turn about axes parallel to
  ``z1 = (sin t1, -cos t1, 0)`` and move nothing along it, and ``o4 - o3 = d4 z1``,
  ``o5 - o4 _|_ z1``: so ``o5 . z1 = d4``, i.e. ``r sin(t1 - psi) = d4`` with
  ``(x, y) = r (cos psi, sin psi)`` of ``o5``: ``t1 = psi + asin(d4 / r)`` or
  ``psi + pi - asin(d4 / r)`` (shoulder left / right);
- ``z1`` is ``y4`` and, in frame 6, ``(s5 c6, -s5 s6, c5)``: from ``o6 . z1 = d4 + d6 c5``,
  ``t5 = +-acos((o6 . z1 - d4) / d6)`` (wrist up / down); then ``t6`` from the
  first two components of ``R06^T z1``;
- ``T14 = A1^-1 T06 A6^-1 A5^-1 = A2 A3 A4`` leaves a planar two-link arm
  ``(a2, a3)`` in frame 1: law of cosines for ``t3`` (elbow up / down), then ``t2``,
  and ``t2 + t3 + t4`` from the x axis of ``T14``.

That is up to 8 solutions; with ``all_turns`` each joint whose range exceeds a turn
(the UR5's +-360 deg) adds its 2 pi-shifted copies inside the limits.

Singular wrist (``sin t5 = 0``, axes 2-4 and 6 parallel): only a sum of angles is
defined; t6 is held at ``q_ref[5]`` (0 without ``q_ref``), as the IRB 4600 solver
holds q4. Shoulder singularity (``o5`` on the cylinder ``r = |d4|``): the two t1
coincide and are returned once.
"""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING

import numpy as np

from servocell.errors import UnreachablePoseError
from servocell.robots.dh_math import dh_transform, has_dh_table
from servocell.robots.ikine import (
    closed_form_inputs,
    joint_copies_in_limits,
    nearest_first,
    wrap_angle,
)
from servocell.transforms import invert

if TYPE_CHECKING:  # the robot calls its solvers: they must not import it
    from servocell.robots.dh import DHRobot

_TOL = 1e-9
_SINGULAR_S5 = 1e-10
_ALPHA = np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0])


def ur_geometry(robot: DHRobot) -> str | None:
    """Why ``robot`` does not fit the UR closed form, or ``None`` when it does."""
    if not has_dh_table(robot):
        return "needs a DH robot"
    if robot.n != 6:
        return f"needs 6 joints, has {robot.n}"
    p = robot.dh_array()
    d, a, al = p[:, 0], p[:, 1], p[:, 2]
    checks = [
        (
            np.all(np.abs(np.angle(np.exp(1j * (al - _ALPHA)))) < _TOL),
            "alpha = 90 0 0 90 -90 0 deg",
        ),
        (np.all(np.abs(a[[0, 3, 4, 5]]) < _TOL), "a1 = a4 = a5 = a6 = 0"),
        (np.all(np.abs(d[[1, 2]]) < _TOL), "d2 = d3 = 0"),
        (abs(a[1]) > _TOL and abs(a[2]) > _TOL, "a2 != 0 and a3 != 0"),
        (abs(d[5]) > _TOL, "d6 != 0"),
        (np.all(robot.beta == 0.0), "no Hayati beta"),
    ]
    for ok, what in checks:
        if not ok:
            return f"needs {what}"
    return None


def _raw_solutions(d, a, al, Tf, q_ref, off) -> tuple[list[np.ndarray], str]:
    """Up to 8 (theta_1..6) for the flange pose ``Tf`` in the DH base frame."""
    R, o6 = Tf[:3, :3], Tf[:3, 3]
    o5 = o6 - d[5] * R[:, 2]
    r = np.hypot(o5[0], o5[1])
    if r < abs(d[3]) - 1e-12:
        return [], (
            f"the wrist point {np.round(o5, 4).tolist()} m is {r:.4f} m from the base "
            f"axis, inside the cylinder of radius |d4| = {abs(d[3]):.4f} m it cannot enter"
        )
    psi = np.arctan2(o5[1], o5[0])
    s = float(np.clip(d[3] / r, -1.0, 1.0))
    t1s = {psi + np.arcsin(s), psi + np.pi - np.arcsin(s)}
    raw: list[np.ndarray] = []
    why = ""
    for t1 in sorted(t1s):
        z1 = np.array([np.sin(t1), -np.cos(t1), 0.0])
        c5 = (o6 @ z1 - d[3]) / d[5]
        if abs(c5) > 1.0 + 1e-12:
            why = f"|cos q5| = {abs(c5):.6f} > 1 for every shoulder solution"
            continue
        c5 = float(np.clip(c5, -1.0, 1.0))
        v = R.T @ z1  # (s5 c6, -s5 s6, c5)
        for t5 in sorted({np.arccos(c5), -np.arccos(c5)}):
            s5 = np.sin(t5)
            if abs(s5) < _SINGULAR_S5:
                t6 = (q_ref[5] if q_ref is not None else 0.0) + off[5]
            else:
                t6 = np.arctan2(-v[1] / s5, v[0] / s5)
            A1 = dh_transform(t1, d[0], a[0], al[0])
            A5 = dh_transform(t5, d[4], a[4], al[4])
            A6 = dh_transform(t6, d[5], a[5], al[5])
            T14 = invert(A1) @ Tf @ invert(A6) @ invert(A5)
            # A4 = Rz(t4) Tz(d4) Rx(alpha4) moves o4 only along z3 = z1, so the planar
            # (x, y) of T14's origin is frame 3's origin: the two-link arm's tip.
            px, py = T14[0, 3], T14[1, 3]
            c3 = (px * px + py * py - a[1] ** 2 - a[2] ** 2) / (2.0 * a[1] * a[2])
            if abs(c3) > 1.0 + 1e-12:
                why = (
                    f"the forearm cannot reach: |cos q3| = {abs(c3):.6f} > 1 "
                    f"(reach {abs(a[1]) + abs(a[2]):.4f} m)"
                )
                continue
            c3 = float(np.clip(c3, -1.0, 1.0))
            for t3 in sorted({np.arccos(c3), -np.arccos(c3)}):
                t2 = np.arctan2(py, px) - np.arctan2(a[2] * np.sin(t3), a[1] + a[2] * np.cos(t3))
                t234 = np.arctan2(T14[1, 0], T14[0, 0])
                t4 = t234 - t2 - t3
                raw.append(np.array([t1, t2, t3, t4, t5, t6]) - off)
    return raw, why


def ikine_ur(robot: DHRobot, T, *, q_ref=None, all_turns: bool = True) -> np.ndarray:
    """Every closed-form inverse-kinematics solution of a UR-type arm inside its limits.

    Parameters
    ----------
    robot : DHRobot
        A UR-pattern DH robot (:func:`ur_geometry` is ``None``), e.g.
        :func:`~servocell.robots.models.ur5.ur5`.
    T : (4, 4) array_like
        Desired tool pose in the world frame, m (``base`` and ``tool`` are removed first).
    q_ref : (6,) array_like, rad, optional
        Sorts the solutions by distance to it (nearest first) and gives q6 at a
        singular wrist.
    all_turns : bool
        Also return each solution's copies shifted by 2 pi inside the joint limits
        (up to 8 x 2^6 for the UR5's +-360 deg). ``False``: one copy per arm
        configuration, the one nearest ``q_ref`` (or to 0).

    Returns
    -------
    (k, 6) ndarray, rad
        ``k >= 1`` distinct solutions inside ``robot.qlim``.

    Raises
    ------
    UnreachablePoseError
        Out of reach, or every solution breaks a joint limit.
    InputError
        ``T`` not a rigid transform, ``q_ref`` malformed, ``robot`` not UR-shaped.
    """
    T, q_ref, p = closed_form_inputs(
        robot, T, q_ref, ur_geometry(robot), "a UR-type arm (three parallel axes, offset wrist)"
    )
    d, a, al, off = p[:, 0], p[:, 1], p[:, 2], p[:, 3]
    qlim = robot.qlim
    Tf = invert(robot.base) @ T @ invert(robot.tool)
    raw, why = _raw_solutions(d, a, al, Tf, q_ref, off)
    if not raw:
        raise UnreachablePoseError(f"{robot.name}: pose out of reach: {why}")
    centre = q_ref if q_ref is not None else np.zeros(6)
    held = q_ref[5] if q_ref is not None else 0.0
    # Distinct arm configurations first (angles compared modulo 2 pi): their 2 pi copies
    # are then distinct by construction, so the expansion needs no pairwise search.
    configs: list[np.ndarray] = []
    for q in raw:
        q = wrap_angle(q)
        if abs(np.sin(q[4] + off[4])) < _SINGULAR_S5:
            q[5] = held  # singular wrist: q6 is the held value itself, not a 2 pi copy
        if not any(np.max(np.abs(wrap_angle(q - c))) < 1e-9 for c in configs):
            configs.append(q)
    blocks: list[np.ndarray] = []
    for q in configs:
        choices = [joint_copies_in_limits(q[j], *qlim[j]) for j in range(6)]
        if abs(np.sin(q[4] + off[4])) < _SINGULAR_S5:
            choices[5] = [held] if qlim[5, 0] <= held <= qlim[5, 1] else []
        if not all_turns:
            choices = [
                [min(c, key=lambda x, j=j: abs(x - centre[j]))] if c else []
                for j, c in enumerate(choices)
            ]
        combos = list(itertools.product(*choices))
        if combos:
            blocks.append(np.array(combos, dtype=float))
    sols = blocks
    if not sols:
        raise UnreachablePoseError(
            f"{robot.name}: pose within reach but all {len(raw)} solutions break a joint "
            f"limit, e.g. q = {np.round(np.rad2deg(wrap_angle(raw[0])), 2).tolist()} deg"
        )
    return nearest_first(np.concatenate(sols), q_ref)
