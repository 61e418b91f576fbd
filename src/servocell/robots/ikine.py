"""Inverse kinematics: analytic for an elbow arm with a spherical wrist, DLS otherwise.

Analytic solver (:func:`ikine_analytic`), derived here for the standard-DH pattern of
the ABB IRB 4600 (``theta_i = q_i + offset_i``):

- wrist centre: joints 4, 5, 6 axes meet at the origin of frames 4 and 5, so
  ``p_c = p - d6 z5`` with ``z5 = R (0, sin alpha6, cos alpha6)`` (``a4 = a5 = a6 = 0``,
  ``d5 = 0``);
- shoulder: ``d2 = d3 = 0``, so ``p_c`` lies in the plane of ``z0`` and ``x1``:
  ``theta1 = atan2(y, x)`` or that plus pi (reaching backwards over the base);
- elbow: in frame 1 the wrist centre is ``(r, s) = (x1 . (p_c - o1), sin(alpha1) (z - d1))``
  and ``(r, s) = a2 (c2, s2) + L (cos(theta23 + phi), sin(theta23 + phi))`` with
  ``L = hypot(a3, d4)``, ``phi = atan2(-sin(alpha3) d4, a3)``: a planar two-link arm,
  solved by the law of cosines (elbow up and down);
- wrist: with ``w = R03^T z5``, ``cos theta5 = -w_z / (sin alpha4 sin alpha5)``,
  ``sin(alpha5) sin(theta5) (cos theta4, sin theta4) = (w_x, w_y)`` (two signs of
  ``sin theta5``: wrist flip), then ``theta6`` from ``R05^T R`` (``x6`` in frame 5 is
  ``(cos theta6, sin theta6, 0)``). Computing theta6 last, from the full rotation,
  keeps the pose exact near the wrist singularity where theta4 is poorly defined.

That gives up to 8 solutions, then every joint whose range exceeds a turn (IRB 4600
axes 4 and 6: +-400 deg) adds its 2 pi-shifted copies that stay inside the limits.

Singular wrist (``sin theta5 = 0``, axes 4 and 6 aligned): only ``q4 + q6`` is
defined. Documented choice: q4 is held at ``q_ref[3]`` (0 without ``q_ref``; pass
the current configuration to keep the wrist still) and the whole rotation goes
into q6; q6's 2 pi copies inside the limits are returned, q4's are not (they would
be just as valid, with q6 changed to match: a continuum has no "all solutions").
"""

from __future__ import annotations

import itertools
import math
from typing import TYPE_CHECKING

import numpy as np

from servocell._validate import as_array, positive
from servocell.errors import InputError, UnreachablePoseError
from servocell.robots.dh_math import dh_transform
from servocell.transforms import invert

if TYPE_CHECKING:  # the robot calls its solvers: they must not import it
    from servocell.robots.dh import DHRobot

#: Tolerance (rad, m) on the geometric pattern the analytic solver needs.
_GEOMETRY_TOL = 1e-9
#: |sin theta5| below which the wrist is treated as singular.
_SINGULAR_S5 = 1e-10
#: Slack (rad) on the joint limits, for solutions that land on a limit by rounding.
_LIMIT_TOL = 1e-10


def analytic_geometry(robot: DHRobot) -> str | None:
    """Why ``robot`` does not fit the analytic solver, or ``None`` when it does.

    The pattern: 6 joints; ``|alpha1| = |alpha3| = |alpha4| = |alpha5| = pi/2``,
    ``alpha2 = 0`` (axes 2 and 3 parallel); ``d2 = d3 = d5 = 0``; ``a4 = a5 = a6 = 0``;
    ``a2 > 0``; no Hayati ``beta``. A calibrated robot usually breaks it; use
    :func:`ikine_numeric` for that.
    """
    if robot.n != 6:
        return f"needs 6 joints, has {robot.n}"
    p = robot.dh_array()
    d, a, al = p[:, 0], p[:, 1], p[:, 2]
    checks = [
        (
            np.all(np.abs(np.abs(np.sin(al[[0, 2, 3, 4]])) - 1.0) < _GEOMETRY_TOL),
            "|alpha| = 90 deg",
        ),
        (abs(np.sin(al[1])) < _GEOMETRY_TOL and np.cos(al[1]) > 0, "alpha2 = 0"),
        (np.all(np.abs(d[[1, 2, 4]]) < _GEOMETRY_TOL), "d2 = d3 = d5 = 0"),
        (np.all(np.abs(a[[3, 4, 5]]) < _GEOMETRY_TOL), "a4 = a5 = a6 = 0"),
        (a[1] > _GEOMETRY_TOL, "a2 > 0"),
        (np.all(robot.beta == 0.0), "no Hayati beta"),
    ]
    for ok, what in checks:
        if not ok:
            return f"needs {what}"
    return None


def check_pose(T) -> np.ndarray:
    T = as_array("T", T, (4, 4))
    R = T[:3, :3]
    if (
        np.max(np.abs(R.T @ R - np.eye(3))) > 1e-6
        or np.linalg.det(R) < 0
        or np.max(np.abs(T[3] - [0, 0, 0, 1])) > 1e-12
    ):
        raise InputError("T", "a rigid transform (orthonormal R, det +1, last row 0 0 0 1)", T)
    return T


def check_q_ref(robot: DHRobot, q_ref) -> np.ndarray | None:
    if q_ref is None:
        return None
    return as_array("q_ref", q_ref, (robot.n,))


def closed_form_inputs(
    robot: DHRobot, T, q_ref, why: str | None, expected: str
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """What a closed-form solver starts from: the checked pose and ``q_ref``, the DH table.

    Parameters
    ----------
    robot : DHRobot
        The arm.
    T, q_ref
        The solver's arguments.
    why : str or None
        Why ``robot`` does not fit the solver's pattern (its geometry test); None: it fits.
    expected : str
        The pattern, for the error.

    Returns
    -------
    T : (4, 4) ndarray
    q_ref : (n,) ndarray or None
    dh : (n, 4) ndarray
        ``robot.dh_array()``: columns d, a, alpha, offset.

    Raises
    ------
    InputError
        ``robot`` off the pattern (checked first), ``T`` not a rigid transform,
        ``q_ref`` malformed.
    """
    if why is not None:
        raise InputError("robot", expected, why)
    T = check_pose(T)
    return T, check_q_ref(robot, q_ref), robot.dh_array()


def nearest_first(solutions: np.ndarray, q_ref: np.ndarray | None) -> np.ndarray:
    """IK solutions (k, n) sorted by distance to ``q_ref`` (nearest first, ties kept in
    order); as given without ``q_ref``. The order every solver here returns."""
    if q_ref is None:
        return solutions
    return solutions[np.argsort(np.linalg.norm(solutions - q_ref, axis=1), kind="stable")]


def wrap_angle(x: np.ndarray) -> np.ndarray:
    """Angles wrapped to (-pi, pi]."""
    return np.pi - np.mod(np.pi - x, 2.0 * np.pi)


def joint_copies_in_limits(qj: float, lo: float, hi: float) -> list[float]:
    """All ``qj + 2 pi k`` inside ``[lo, hi]`` (with a rounding slack), clipped."""
    # float arithmetic and min/max: np.clip's values, without its per-scalar overhead
    # (the solver calls this 48 times a pose)
    qj, lo, hi = float(qj), float(lo), float(hi)
    two_pi = 2.0 * math.pi
    k_lo = math.ceil((lo - _LIMIT_TOL - qj) / two_pi)
    k_hi = math.floor((hi + _LIMIT_TOL - qj) / two_pi)
    return [min(max(qj + two_pi * k, lo), hi) for k in range(k_lo, k_hi + 1)]


def ikine_analytic(robot: DHRobot, T, *, q_ref=None) -> np.ndarray:
    """Every inverse-kinematics solution inside the joint limits (analytic).

    Parameters
    ----------
    robot : DHRobot
        An elbow arm with a spherical wrist (:func:`analytic_geometry` is ``None``).
    T : (4, 4) array_like
        Desired tool pose in the world frame, m. The robot's ``base`` and ``tool``
        are removed first with :func:`servocell.transforms.invert` (Eq. 6).
    q_ref : (6,) array_like, rad, optional
        Sorts the solutions by distance to it (nearest first) and gives q4 at a
        singular wrist. Without it the order is deterministic but arbitrary and a
        singular wrist uses q4 = 0.

    Returns
    -------
    (k, 6) ndarray, rad
        ``k >= 1`` distinct solutions, each inside ``robot.qlim``.

    Raises
    ------
    UnreachablePoseError
        The wrist centre is out of the arm's reach, or every solution breaks a
        joint limit.
    InputError
        ``T`` is not a rigid transform, ``q_ref`` malformed, or ``robot`` does not
        fit the analytic pattern.
    """
    T, q_ref, p = closed_form_inputs(
        robot, T, q_ref, analytic_geometry(robot), "an elbow arm with a spherical wrist"
    )
    d, a, al, off = p[:, 0], p[:, 1], p[:, 2], p[:, 3]
    sa = np.sin(al)
    qlim = robot.qlim

    Tf = invert(robot.base) @ T @ invert(robot.tool)  # flange pose in the DH base frame
    R, o = Tf[:3, :3], Tf[:3, 3]
    z5 = R @ np.array([0.0, sa[5], np.cos(al[5])])
    pc = o - d[5] * z5

    # shoulder: the wrist centre is in the plane of z0 and x1
    rxy = np.hypot(pc[0], pc[1])
    if rxy < 1e-12:  # on the axis of joint 1: any theta1 works, keep the reference one
        t1_0 = (q_ref[0] if q_ref is not None else 0.0) + off[0]
    else:
        t1_0 = np.arctan2(pc[1], pc[0])
    theta1s = (t1_0, t1_0 + np.pi)

    # elbow: planar two-link arm of lengths a2 and L
    d4p = -sa[2] * d[3]
    L = np.hypot(a[2], d4p)
    phi = np.arctan2(d4p, a[2])
    raw: list[np.ndarray] = []
    reach: list[float] = []
    for t1 in theta1s:
        c1, s1 = np.cos(t1), np.sin(t1)
        px = c1 * pc[0] + s1 * pc[1] - a[0]
        py = sa[0] * (pc[2] - d[0])
        rho2 = px * px + py * py
        reach.append(float(np.sqrt(rho2)))
        cb = (rho2 - a[1] ** 2 - L**2) / (2.0 * a[1] * L)
        if abs(cb) > 1.0 + 1e-12:
            continue
        cb = float(np.clip(cb, -1.0, 1.0))
        betas = {np.arccos(cb), -np.arccos(cb)}
        for b in sorted(betas):
            t3 = b - phi
            t2 = np.arctan2(py, px) - np.arctan2(L * np.sin(b), a[1] + L * np.cos(b))
            A = dh_transform(np.array([t1, t2, t3]), d[:3], a[:3], al[:3])
            R03 = (A[0] @ A[1] @ A[2])[:3, :3]
            w = R03.T @ z5
            c5 = -w[2] / (sa[3] * sa[4])
            s5abs = np.hypot(w[0], w[1])
            if s5abs < _SINGULAR_S5:
                # axes 4 and 6 aligned: hold q4, the whole rotation goes into q6
                wrists = [((q_ref[3] if q_ref is not None else 0.0) + off[3], np.arctan2(0.0, c5))]
            else:
                wrists = []
                for sgn in (1.0, -1.0):
                    s5 = sgn * s5abs
                    k = sa[4] * s5
                    wrists.append((np.arctan2(w[1] / k, w[0] / k), np.arctan2(s5, c5)))
            for t4, t5 in wrists:
                A45 = dh_transform(np.array([t4, t5]), d[3:5], a[3:5], al[3:5])
                R05 = R03 @ (A45[0] @ A45[1])[:3, :3]
                R56 = R05.T @ R
                t6 = np.arctan2(R56[1, 0], R56[0, 0])
                raw.append(np.array([t1, t2, t3, t4, t5, t6]) - off)

    if not raw:
        inner, outer = abs(a[1] - L), a[1] + L
        raise UnreachablePoseError(
            f"{robot.name}: pose out of reach: the wrist centre {np.round(pc, 4).tolist()} m "
            f"(base frame) is {min(reach):.4f} m from the shoulder axis at best; the arm "
            f"reaches between {inner:.4f} and {outer:.4f} m"
        )

    sols: list[np.ndarray] = []
    for q in raw:
        q = wrap_angle(q)
        choices = [joint_copies_in_limits(q[j], *qlim[j]) for j in range(6)]
        if abs(np.sin(q[4] + off[4])) < _SINGULAR_S5:
            # singular wrist: q4 is the held value itself, not any of its 2 pi copies
            held = q_ref[3] if q_ref is not None else 0.0
            choices[3] = [held] if qlim[3, 0] <= held <= qlim[3, 1] else []
        for combo in itertools.product(*choices):
            cand = np.array(combo)
            # the same test as one max |cand - s| per kept solution, in one call
            if not sols or not np.any(np.max(np.abs(cand - np.array(sols)), axis=1) < 1e-9):
                sols.append(cand)
    if not sols:
        raise UnreachablePoseError(
            f"{robot.name}: pose within reach but all {len(raw)} solutions break a joint "
            f"limit, e.g. q = {np.round(np.rad2deg(wrap_angle(raw[0])), 2).tolist()} deg "
            f"against limits {np.round(np.rad2deg(qlim), 1).tolist()} deg"
        )
    return nearest_first(np.array(sols), q_ref)


def pose_error(T_a: np.ndarray, T_b: np.ndarray) -> np.ndarray:
    """Error (6,) from pose ``T_a`` to ``T_b``: position (m) then rotation vector (rad).

    Both in the world frame, so it pairs with the geometric Jacobian:
    ``T_b ~ exp(e) T_a``.
    """
    dp = T_b[:3, 3] - T_a[:3, 3]
    Rd = T_b[:3, :3] @ T_a[:3, :3].T
    c = np.clip((np.trace(Rd) - 1.0) / 2.0, -1.0, 1.0)
    v = np.array([Rd[2, 1] - Rd[1, 2], Rd[0, 2] - Rd[2, 0], Rd[1, 0] - Rd[0, 1]]) / 2.0
    s = np.linalg.norm(v)
    ang = np.arctan2(s, c)
    if s < 1e-12:
        if c > 0:
            w = v  # small angle: the axis-angle vector is the skew part
        else:  # rotation by pi: axis from the symmetric part
            M = (Rd + np.eye(3)) / 2.0
            i = int(np.argmax(np.diag(M)))
            axis = M[:, i] / np.sqrt(M[i, i])
            w = np.pi * axis
    else:
        w = v * (ang / s)
    return np.concatenate([dp, w])


def ikine_numeric(
    robot: DHRobot,
    T,
    q0=None,
    *,
    tol: float = 1e-10,
    max_iter: int = 300,
    damping: float = 1e-4,
) -> np.ndarray:
    """One inverse-kinematics solution by damped least squares, for any DHRobot.

    Iterates ``dq = J^T (J J^T + lambda^2 I)^-1 e`` with ``e`` the world-frame pose
    error (:func:`pose_error`), clamping ``q`` to the joint limits after each step.

    Parameters
    ----------
    robot : DHRobot
    T : (4, 4) array_like
        Desired tool pose in the world frame, m.
    q0 : (n,) array_like, rad, optional
        Start (default: the middle of the joint limits).
    tol : float
        Stop when the error norm (m and rad mixed) is below it.
    max_iter : int
        Iteration cap.
    damping : float
        ``lambda``; larger is more robust near singularities, slower to converge.

    Returns
    -------
    (n,) ndarray, rad

    Raises
    ------
    UnreachablePoseError
        No convergence within ``max_iter`` (out of reach, or a local minimum at a
        joint limit: try another ``q0``).
    """
    T = check_pose(T)
    tol = positive("tol", tol)
    damping = positive("damping", damping)
    lim = robot.qlim
    q = lim.mean(axis=1) if q0 is None else robot._check_q(as_array("q0", q0, (robot.n,))).copy()
    q = np.clip(q, lim[:, 0], lim[:, 1])
    err = np.inf
    for _ in range(int(max_iter)):
        e = pose_error(robot.fkine(q), T)
        err = float(np.linalg.norm(e))
        if err < tol:
            return q
        J = robot.jacobian(q)
        dq = J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(6), e)
        q = np.clip(q + dq, lim[:, 0], lim[:, 1])
    raise UnreachablePoseError(
        f"{robot.name}: damped least squares did not converge in {max_iter} iterations "
        f"(final pose error {err:.3g}); the pose may be out of reach or blocked by a "
        f"joint limit from this start"
    )
