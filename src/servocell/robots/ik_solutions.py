"""All inverse-kinematics solutions of any robot, saying how they were found.

:func:`ikine_all` picks the solver by the robot's shape:

- ``"analytic-spherical-wrist"``: an elbow arm with a spherical wrist (the IRB 4600),
  :func:`servocell.robots.ikine.ikine_analytic`; the set is complete;
- ``"analytic-ur"``: a UR-type arm (the UR5), :func:`servocell.robots.ikine_ur.ikine_ur`;
  the set is complete;
- ``"numeric-multistart"``: anything else (a calibrated DH table, a URDF robot),
  :func:`ikine_multistart`: damped least squares from several starts, duplicates
  merged. The set holds every solution *found*; it may miss some, and says so
  (``complete = False``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from servocell._validate import positive
from servocell.errors import InputError, UnreachablePoseError
from servocell.robots.dh_math import has_dh_table
from servocell.robots.ikine import (
    analytic_geometry,
    check_pose,
    ikine_analytic,
    ikine_numeric,
    nearest_first,
)
from servocell.robots.ikine_ur import ikine_ur, ur_geometry

#: Solutions closer than this (rad, max over joints) are the same solution.
_SAME = 1e-6


@dataclass(frozen=True, eq=False)
class IKSolutions:
    """Inverse-kinematics solutions and how they were obtained.

    Attributes
    ----------
    q : (k, n) ndarray, rad
        The solutions inside the joint limits, nearest ``q_ref`` first when given.
    method : str
        ``"analytic-spherical-wrist"``, ``"analytic-ur"`` or ``"numeric-multistart"``.
    complete : bool
        ``True`` for the closed forms (every solution); ``False`` for the numeric
        search, which returns what its starts converged to.
    starts : int
        Starts tried by the numeric search (0 for the closed forms).
    """

    q: np.ndarray
    method: str
    complete: bool
    starts: int = 0

    def __len__(self) -> int:
        return len(self.q)


def _starts(robot, n_starts: int, q_ref, seed: int) -> np.ndarray:
    lim = robot.qlim
    # Infinite or huge ranges (continuous joints) are sampled over one turn.
    lo = np.maximum(lim[:, 0], -np.pi)
    hi = np.minimum(lim[:, 1], np.pi)
    lo, hi = np.where(lo < hi, lo, lim[:, 0]), np.where(lo < hi, hi, lim[:, 1])
    rng = np.random.default_rng(seed)
    pts = [lim.mean(axis=1).clip(lim[:, 0], lim[:, 1])]
    if q_ref is not None:
        pts.insert(0, np.asarray(q_ref, dtype=float))
    pts += list(rng.uniform(lo, hi, size=(max(n_starts - len(pts), 0), robot.n)))
    return np.array(pts[:n_starts])


def ikine_multistart(
    robot,
    T,
    *,
    q_ref=None,
    starts: int = 24,
    seed: int = 0,
    tol: float = 1e-10,
    max_iter: int = 100,
) -> np.ndarray:
    """Inverse kinematics by damped least squares from several starts (any robot).

    Parameters
    ----------
    robot : DHRobot or URDFRobot
        Anything with ``n``, ``qlim``, ``fkine``, ``jacobian``.
    T : (4, 4) array_like
        Desired tool pose in the world frame, m.
    q_ref : (n,) array_like, rad, optional
        Tried first; the result is sorted by distance to it.
    starts : int
        Number of starts: ``q_ref``, the middle of the limits, then uniform random
        configurations (``seed``) inside the limits (one turn for wider ranges).
    seed : int
        Seed of the random starts (the result is deterministic).
    tol : float
        Pose error (m and rad mixed) accepted as converged.
    max_iter : int
        Iterations per start. Damped least squares converges quadratically near a
        solution, so a start that has not converged by then is dropped (on the UR5,
        100 iterations keep 19 of the 20 converging starts of 300, at a third of the
        cost).

    Returns
    -------
    (k, n) ndarray, rad
        The distinct solutions found (``k >= 1``). Not guaranteed to be all of them.

    Raises
    ------
    UnreachablePoseError
        No start converged.
    """
    T = check_pose(T)
    if not isinstance(starts, int | np.integer) or isinstance(starts, bool) or starts < 1:
        raise InputError("starts", "a positive integer", starts)
    if q_ref is not None:
        q_ref = robot._check_q(q_ref)
        if q_ref.shape != (robot.n,):
            raise InputError("q_ref", f"shape ({robot.n},)", f"shape {q_ref.shape}")
    sols: list[np.ndarray] = []
    q0s = _starts(robot, int(starts), q_ref, seed)
    if has_dh_table(robot):
        # every start at once, in lockstep: the same iteration as ikine_numeric per start
        found, ok = _dls_lockstep(robot, T, q0s, positive("tol", tol), int(max_iter))
        results = [q if good else None for q, good in zip(found, ok, strict=True)]
    else:
        results = []
        for q0 in q0s:
            try:
                results.append(ikine_numeric(robot, T, q0=q0, tol=tol, max_iter=max_iter))
            except UnreachablePoseError:
                results.append(None)
    for q in results:
        if q is not None and not any(np.max(np.abs(q - s)) < _SAME for s in sols):
            sols.append(q)
    if not sols:
        raise UnreachablePoseError(
            f"{robot.name}: damped least squares converged from none of {starts} starts; "
            f"the pose may be out of reach or blocked by the joint limits"
        )
    return nearest_first(np.array(sols), q_ref)


def _norms(rows: np.ndarray) -> np.ndarray:
    """``np.linalg.norm`` of each row, as numpy computes it for one vector (a dot product)."""
    return np.array([np.linalg.norm(r) for r in rows])


def _pose_errors(T_a: np.ndarray, T_b: np.ndarray) -> np.ndarray:
    """:func:`servocell.robots.ikine.pose_error` from each pose ``T_a`` (S, 4, 4) to ``T_b``."""
    dp = T_b[:3, 3] - T_a[:, :3, 3]
    Rd = T_b[:3, :3] @ np.swapaxes(T_a[:, :3, :3], -1, -2)
    c = np.clip((np.trace(Rd, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    v = (
        np.stack(
            [Rd[:, 2, 1] - Rd[:, 1, 2], Rd[:, 0, 2] - Rd[:, 2, 0], Rd[:, 1, 0] - Rd[:, 0, 1]],
            axis=1,
        )
        / 2.0
    )
    s = _norms(v)
    ang = np.arctan2(s, c)
    w = np.empty_like(v)
    big = s >= 1e-12
    w[big] = v[big] * (ang[big] / s[big])[:, None]
    w[~big] = v[~big]  # small angle: the axis-angle vector is the skew part
    for k in np.nonzero(~big & (c <= 0))[0]:  # rotation by pi: axis from the symmetric part
        M = (Rd[k] + np.eye(3)) / 2.0
        i = int(np.argmax(np.diag(M)))
        w[k] = np.pi * M[:, i] / np.sqrt(M[i, i])
    return np.concatenate([dp, w], axis=1)


def _dls_lockstep(
    robot, T: np.ndarray, q0s: np.ndarray, tol: float, max_iter: int, damping: float = 1e-4
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`servocell.robots.ikine.ikine_numeric` from every start of ``q0s`` (S, n) at once.

    Each start follows the same iteration (error, Jacobian at the same frames, damped
    step, clamp) with the same floating-point operations, and stops at the same test;
    the batch only shares the numpy calls. Returns the solutions (S, n) and which
    starts converged (S,) bool.
    """
    from servocell.robots.jacobian import geometric_jacobian

    lim = robot.qlim
    q = np.clip(np.array(q0s, dtype=float), lim[:, 0], lim[:, 1])
    ok = np.zeros(len(q), bool)
    active = np.arange(len(q))
    reg = damping**2 * np.eye(6)
    for _ in range(max_iter):
        qa = q[active]
        frames = robot.fkine_all(qa)
        Tq = frames[:, -1] @ robot.tool
        e = _pose_errors(Tq, T)
        conv = _norms(e) < tol
        ok[active[conv]] = True
        go = ~conv
        active, qa, e = active[go], qa[go], e[go]
        if not active.size:
            break
        J = geometric_jacobian(frames[go], Tq[go][:, :3, 3])
        Jt = np.swapaxes(J, -1, -2)
        x = np.linalg.solve(J @ Jt + reg, e[..., None])[..., 0]
        # matrix times vector one start at a time: numpy's (6, 6) @ (6,) (BLAS gemv)
        # rounds differently from a stacked (6, 6) @ (6, 1), and far from a solution
        # the iteration amplifies any difference
        dq = np.array([jt @ xk for jt, xk in zip(Jt, x, strict=True)])
        q[active] = np.clip(qa + dq, lim[:, 0], lim[:, 1])
    return q, ok


def ikine_all(robot, T, *, q_ref=None, starts: int = 24, seed: int = 0) -> IKSolutions:
    """Every inverse-kinematics solution of ``robot`` at ``T``, with the method used.

    Parameters
    ----------
    robot : DHRobot or URDFRobot
    T : (4, 4) array_like
        Desired tool pose in the world frame, m.
    q_ref : (n,) array_like, rad, optional
        Sorting reference (nearest first); holds the free joint at a singular wrist
        (closed forms) and is the first start (numeric).
    starts, seed : int
        Numeric search only (see :func:`ikine_multistart`).

    Returns
    -------
    IKSolutions
        ``q (k, n)``, ``method``, ``complete`` (``False`` for the numeric search).
    """
    if has_dh_table(robot):
        if analytic_geometry(robot) is None:
            return IKSolutions(
                ikine_analytic(robot, T, q_ref=q_ref), "analytic-spherical-wrist", True
            )
        if ur_geometry(robot) is None:
            return IKSolutions(ikine_ur(robot, T, q_ref=q_ref), "analytic-ur", True)
    q = ikine_multistart(robot, T, q_ref=q_ref, starts=starts, seed=seed)
    return IKSolutions(q, "numeric-multistart", False, starts)
