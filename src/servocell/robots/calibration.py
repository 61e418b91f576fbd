"""Kinematic calibration from measured tool positions (paper Section 2.2).

The four steps of Section 2.2, as functions:

1. **Modeling**: the DH table plus Hayati's extra rotation ``beta`` (about the new y
   axis) on every link whose two joint axes are parallel (:func:`parallel_links`;
   IRB 4600: link 2, between axes 2 and 3). For such a link plain DH is
   ill-conditioned: d2 and d3 both slide along the same direction (only their sum
   is seen), and a small tilt of axis 3 about y2 is not a small change of any DH
   parameter (the common normal jumps along the axes). Hayati's model fixes ``d``
   of that link and adds ``beta``, a smooth parameter for that tilt.
2. **Measurement**: :func:`measure` simulates a position sensor (laser tracker,
   stereo camera) with Gaussian noise per axis; real data plugs in the same way.
3. **Identification**: :func:`calibrate` fits the parameter errors with
   :func:`scipy.optimize.least_squares`. Before that, :func:`identifiability` ranks
   the columns of the identification Jacobian (column-normalized, QR in a fixed
   order) and fixes at nominal every parameter that position data cannot see,
   so the fit does not chase noise along null directions.
4. **Correction**: :attr:`CalibrationResult.robot` is the corrected
   :class:`~servocell.robots.dh.DHRobot` (its ``beta`` set where identified). It no
   longer has the exact analytic pattern, so its ``ikine`` uses the numerical
   solver (seed it with the nominal analytic solution).

What positions cannot identify, for the IRB 4600 with the measured point at the
flange origin (found numerically by :func:`identifiability`, and explained):

- ``alpha6``, ``offset6``: they only turn the flange about its own origin;
- ``offset5`` and ``alpha5``: with ``a5 = d5 = 0`` and ``y5 = -z4`` the flange
  point is ``p_c + d6 z5``; turning ``theta5`` by ``e`` moves it by ``-d6 e x5``,
  exactly what ``a5`` does, and tilting ``alpha5`` by ``e`` moves it by
  ``d6 e z4``, exactly what ``d5`` does. Only the combinations
  ``a5 - d6 offset5`` and ``d5 + d6 alpha5`` are seen; the lengths are kept and
  the angles fixed, so the identified ``a5``, ``d5`` hold those combinations;
- ``d2`` against ``d3`` in plain DH (parallel axes): handled by Hayati (``d2``
  fixed, ``beta2`` added);
- base/first-joint coupling: the base pose is taken as known (the sensor is
  registered to the robot base). Were the base pose identified too, its z
  translation would duplicate ``d1`` and its yaw ``offset1``; fix those then.

Parameters are SI: m for ``d``, ``a``; rad for ``alpha``, ``offset``, ``beta``.

A URDF robot
------------
A URDF's joint placements are general frames, not DH rows, so its model is its own:
each joint placement is the file's times a small error ``Tr(x, y, z) Rot(r)``
(:meth:`~servocell.robots.urdf.URDFRobot.with_placement_errors`), six parameters
per joint (:data:`URDF_PARAMETERS`, m and rad). Many are not seen by positions (a
rotation about the joint's own axis is a joint offset, a shift along it slides
into the next placement, and so on); :func:`identifiability` finds them the same
way and fixes them at nominal. The same functions take both kinds of robot.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from servocell._validate import as_array, positive, whole
from servocell.errors import InputError
from servocell.robots.dh import DHLink, DHRobot, dh_transform
from servocell.robots.dh_math import has_dh_table

#: Columns of a DH robot's parameter table (n, 5).
PARAMETERS: tuple[str, ...] = ("d", "a", "alpha", "offset", "beta")
#: Columns of a URDF robot's parameter table (n, 6): its joint placements' errors.
URDF_PARAMETERS: tuple[str, ...] = ("x", "y", "z", "rx", "ry", "rz")
_LENGTH = {"d", "a", "x", "y", "z"}


def columns(robot) -> tuple[str, ...]:
    """The parameter table's columns: :data:`PARAMETERS` (DH) or :data:`URDF_PARAMETERS`."""
    return PARAMETERS if has_dh_table(robot) else URDF_PARAMETERS


@functools.lru_cache(maxsize=8)
def _nominal_chain(robot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A URDF robot's chain without placement errors (placements, axes, flange)."""
    return robot.with_placement_errors(np.zeros((robot.n, 6))).chain()


def _rotations(axis: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Rotations (N, 4, 4) by angles ``theta`` (N,) rad about the unit ``axis`` (3,)."""
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    s, c = np.sin(theta)[:, None, None], np.cos(theta)[:, None, None]
    T = np.zeros((len(theta), 4, 4))
    T[:, :3, :3] = np.eye(3) + s * K + (1.0 - c) * (K @ K)
    T[:, 3, 3] = 1.0
    return T


def _error_transform(row: np.ndarray) -> np.ndarray:
    """``Tr(x, y, z) Rot(r)`` (4, 4) of one row of URDF placement errors."""
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(row[3:]).as_matrix()
    T[:3, 3] = row[:3]
    return T


def _start(robot, count: int) -> np.ndarray:
    """The chain's first frame (count, 4, 4): a DH base; a URDF's base is in its placements."""
    if has_dh_table(robot):
        return np.broadcast_to(robot.base, (count, 4, 4))
    return np.broadcast_to(np.eye(4), (count, 4, 4))


def _end(robot, T: np.ndarray) -> np.ndarray:
    """The flange frames from the last joint's (a DH chain ends at its flange)."""
    return T if has_dh_table(robot) else T @ _nominal_chain(robot)[2]


def _rng(seed) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    whole("seed", seed, 0, "a non-negative int or a numpy.random.Generator")
    return np.random.default_rng(int(seed))


def parameter_table(robot) -> np.ndarray:
    """The robot's parameters: (n, 5) d (m), a (m), alpha, offset, beta (rad) of a DH
    robot; (n, 6) placement errors x, y, z (m), rx, ry, rz (rad) of a URDF robot."""
    if not has_dh_table(robot):
        E = robot.placement_errors
        return np.zeros((robot.n, 6)) if E is None else np.array(E, dtype=float)
    return np.column_stack([robot.dh_array(), robot.beta])


def with_parameters(robot, table: np.ndarray):
    """A copy of ``robot`` with the parameter table replaced (limits kept)."""
    if not has_dh_table(robot):
        return robot.with_placement_errors(as_array("table", table, (robot.n, 6)))
    table = as_array("table", table, (robot.n, 5))
    links = tuple(
        DHLink(float(d), float(a), float(al), float(off), lk.qlim, float(b))
        for (d, a, al, off, b), lk in zip(table, robot.links, strict=True)
    )
    return robot.with_links(links)


def parameter_names(n: int, cols: Sequence[str] = PARAMETERS) -> list[str]:
    """Names of the flattened (n, len(cols)) table, row-major: ``d1, a1, ..., beta6``.

    ``cols``: :func:`columns` of the robot (``x1, y1, ..., rz6`` for a URDF robot).
    """
    return [f"{p}{i + 1}" for i in range(n) for p in cols]


def joint_offset(robot, d0) -> DHRobot:
    """A copy of ``robot`` whose joint ``i`` reads ``d0[i]`` rad less than it turns.

    The true forward kinematics of the copy at ``q`` are the robot's at ``q + d0``
    (n,): a DH row's ``offset`` plus ``d0``; a URDF joint's placement turned by
    ``d0`` about its axis (placement errors ``(0, 0, 0, d0 axis)``, added to any
    there are).
    """
    d0 = as_array("d0", d0, (robot.n,))
    P = parameter_table(robot)
    if has_dh_table(robot):
        P[:, 3] += d0  # theta = q + offset
    else:
        P[:, 3:] += d0[:, None] * _nominal_chain(robot)[1]
    return with_parameters(robot, P)


def parallel_links(robot: DHRobot, tol: float = 1e-6) -> tuple[int, ...]:
    """0-based indices ``i`` of links whose axes ``i`` and ``i + 1`` are parallel.

    Link ``i`` joins joint axes ``z_{i-1}`` and ``z_i``; they are parallel when its
    twist ``alpha`` is 0 or pi. The last link carries no further joint axis and is
    never listed.
    """
    if not has_dh_table(robot):
        return ()  # no DH rows: a URDF robot's placement errors have no Hayati case
    al = robot.dh_array()[:, 2]
    return tuple(i for i in range(robot.n - 1) if abs(np.sin(al[i])) < tol)


def tool_positions(robot: DHRobot, q, tool_point=(0.0, 0.0, 0.0), table=None) -> np.ndarray:
    """World positions (N, 3) m of ``tool_point`` (3,) m, given in the flange frame.

    ``table`` (n, 5) overrides the robot's parameters (used inside the fit); the
    robot's base and limits are kept, its ``tool`` is replaced by the point.
    """
    q = as_array("q", q, (None, robot.n))
    tp = as_array("tool_point", tool_point, (3,))
    P = parameter_table(robot) if table is None else np.asarray(table, dtype=float)
    T = _start(robot, len(q))
    for i in range(robot.n):
        T = T @ _link(robot, q, P, i)
    T = _end(robot, T)
    return T[:, :3, :3] @ tp + T[:, :3, 3]


def _link(robot, q: np.ndarray, P: np.ndarray, i: int) -> np.ndarray:
    """Link ``i``'s transforms (N, 4, 4) at the configurations ``q`` (N, n), table ``P``."""
    if not has_dh_table(robot):
        placements, axes, _ = _nominal_chain(robot)
        return placements[i] @ _error_transform(P[i]) @ _rotations(axes[i], q[:, i])
    return dh_transform(q[:, i] + P[i, 3], P[i, 0], P[i, 1], P[i, 2], P[i, 4])


def random_configurations(robot: DHRobot, count: int, seed, margin: float = 0.05) -> np.ndarray:
    """``count`` configurations (count, n) rad drawn uniformly inside the joint limits.

    ``margin`` (rad) keeps clear of each limit; ``seed`` is an int or a Generator.
    """
    whole("count", count, 1, "a positive int")
    rng = _rng(seed)
    lim = robot.qlim
    return rng.uniform(lim[:, 0] + margin, lim[:, 1] - margin, (int(count), robot.n))


def perturbed(
    robot: DHRobot,
    seed,
    length_std: float = 1e-3,
    angle_std: float = np.deg2rad(0.1),
    hayati: bool = True,
) -> DHRobot:
    """A "true" robot: every DH parameter off nominal by a seeded Gaussian draw.

    Lengths (d, a) get ``length_std`` m, angles (alpha, offset) ``angle_std`` rad;
    with ``hayati`` each parallel link also gets a ``beta`` tilt of ``angle_std``.
    """
    length_std = positive("length_std", length_std)
    angle_std = positive("angle_std", angle_std)
    rng = _rng(seed)
    P = parameter_table(robot)
    if not has_dh_table(robot):  # placement errors: three lengths, three angles per joint
        scale = np.array([length_std] * 3 + [angle_std] * 3)
        return with_parameters(robot, P + rng.standard_normal(P.shape) * scale)
    scale = np.array([length_std, length_std, angle_std, angle_std, 0.0])
    dP = rng.standard_normal(P.shape) * scale
    if hayati:
        for i in parallel_links(robot):
            dP[i, 4] = rng.standard_normal() * angle_std
    return with_parameters(robot, P + dP)


def measure(robot: DHRobot, q, noise_std: float, seed, tool_point=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Simulated measured positions (N, 3) m: true positions plus N(0, noise_std^2) per axis."""
    noise_std = float(noise_std)
    if not np.isfinite(noise_std) or noise_std < 0:
        raise InputError("noise_std", "a non-negative number of metres", noise_std)
    rng = _rng(seed)
    p = tool_positions(robot, q, tool_point)
    return p + rng.standard_normal(p.shape) * noise_std


def _candidates(robot: DHRobot, hayati: bool) -> list[int]:
    """Flat indices of the parameters the model may move."""
    par = set(parallel_links(robot)) if hayati else set()
    cols = columns(robot)
    out = []
    for i in range(robot.n):
        for j, name in enumerate(cols):
            if name == "beta" and i not in par:
                continue  # beta only on parallel links: elsewhere it duplicates d, offset
            if name == "d" and i in par:
                continue  # Hayati: d of a parallel link is replaced by beta
            out.append(len(cols) * i + j)
    return out


def _jacobian(robot, q, tool_point, P, idx, h=1e-7) -> np.ndarray:
    """d positions / d parameters (3N, len(idx)) by central differences.

    The differences of :func:`tool_positions` at ``P`` with one entry moved by
    ``+-h``. A parameter of link ``i`` leaves the other links' transforms and the
    chain up to link ``i`` as they are: those are formed once, and each moved
    position multiplies the same factors in the same order (bit for bit
    :func:`tool_positions`' numbers, a sixth of its link transforms).
    """
    q = as_array("q", q, (None, robot.n))
    tp = as_array("tool_point", tool_point, (3,))
    P = np.asarray(P, dtype=float)
    links = [_link(robot, q, P, i) for i in range(robot.n)]
    prefix = [_start(robot, len(q))]  # base A_0 ... A_(i-1)
    for A in links[:-1]:
        prefix.append(prefix[-1] @ A)

    def moved(Pk: np.ndarray, i: int) -> np.ndarray:
        T = prefix[i] @ _link(robot, q, Pk, i)
        for A in links[i + 1 :]:
            T = T @ A
        T = _end(robot, T)
        return T[:, :3, :3] @ tp + T[:, :3, 3]

    cols = []
    for k in idx:
        Pp, Pm = P.copy(), P.copy()
        Pp.flat[k] += h
        Pm.flat[k] -= h
        i = k // P.shape[1]
        diff = moved(Pp, i) - moved(Pm, i)
        cols.append(diff.ravel() / (2 * h))
    return np.column_stack(cols)


def identification_jacobian(
    robot: DHRobot, q, tool_point=(0.0, 0.0, 0.0), hayati: bool = True
) -> tuple[np.ndarray, list[str]]:
    """Identification Jacobian at the robot's parameters and the names of its columns.

    Returns
    -------
    J : (3N, m) ndarray
        d(positions)/d(parameters), rows x1, y1, z1, x2, ...; m/m and m/rad.
    names : list of str
        The ``m`` candidate parameters (``d`` of a Hayati link left out, ``beta``
        only on parallel links).
    """
    q = as_array("q", q, (None, robot.n))
    idx = _candidates(robot, hayati)
    names = parameter_names(robot.n, columns(robot))
    return _jacobian(robot, q, tool_point, parameter_table(robot), idx), [names[k] for k in idx]


@dataclass(frozen=True)
class Identifiability:
    """Which parameters position data can identify.

    Attributes
    ----------
    names : tuple of str
        Candidate parameters (columns of the identification Jacobian).
    rank : int
        Numerical rank of the column-normalized Jacobian (= number identifiable).
    identifiable, unidentifiable : tuple of str
        The ``rank`` parameters kept, and the rest (fixed at nominal).
    singular_values : tuple of float
        Of the column-normalized Jacobian, all candidates, descending.
    condition_number : float
        Of the column-normalized Jacobian restricted to ``identifiable``.
    rtol : float
        Relative threshold on the QR diagonal used for the rank.
    """

    names: tuple[str, ...]
    rank: int
    identifiable: tuple[str, ...]
    unidentifiable: tuple[str, ...]
    singular_values: tuple[float, ...]
    condition_number: float
    rtol: float


#: A URDF chain's columns smaller than this, relative to the largest, are not seen: its
#: exact dependencies (a turn about the joint axis through the measured point) are
#: composed of general frames and leave ~1e-10 relative of finite-difference rounding
#: where a DH table's leave exact zeros.
URDF_UNSEEN = 1e-8


def identifiability(
    J: np.ndarray, names: Sequence[str], rtol: float = 1e-6, unseen: float = 1e-12
) -> Identifiability:
    """Split the parameters into identifiable ones and ones to fix at nominal.

    Columns are normalized first (so metres and radians compare). They are then
    taken in the given order (base to flange, ``d, a, alpha, offset, beta`` per
    link) and each is kept when the part of it not explained by the columns
    already kept (Gram-Schmidt, two passes) is above ``rtol``: a QR in a fixed
    order, so that of two dependent parameters the earlier (a length before an
    angle of the same link) is identified, deterministically. ``rtol`` = 1e-6 sits
    far above the ~1e-9 that exact dependencies show through finite differences
    and far below the ~1e-1 of the weakest genuine parameter of the IRB 4600.
    A column whose norm is at most ``unseen`` times the largest is left out first
    (the parameter does not move the point; :data:`URDF_UNSEEN` for a URDF robot).
    """
    J = as_array("J", J, (None, len(names)))
    rtol = positive("rtol", rtol)
    norms = np.linalg.norm(J, axis=0)
    basis: list[np.ndarray] = []
    keep: list[int] = []
    for k in range(J.shape[1]):
        if norms[k] <= unseen * max(norms.max(), 1e-300):
            continue  # the parameter does not move the point at all
        c = J[:, k] / norms[k]
        for _ in range(2):
            for b in basis:
                c = c - (b @ c) * b
        r = np.linalg.norm(c)
        if r > rtol:
            basis.append(c / r)
            keep.append(k)
    scaled = J / np.where(norms > 0, norms, 1.0)
    sv_all = np.linalg.svd(scaled, compute_uv=False)
    sv = np.linalg.svd(scaled[:, keep], compute_uv=False)
    return Identifiability(
        names=tuple(names),
        rank=len(keep),
        identifiable=tuple(names[k] for k in keep),
        unidentifiable=tuple(n for k, n in enumerate(names) if k not in keep),
        singular_values=tuple(float(x) for x in sv_all),
        condition_number=float(sv[0] / sv[-1]) if sv.size else float("inf"),
        rtol=rtol,
    )


@dataclass(frozen=True)
class CalibrationResult:
    """Result of :func:`calibrate`.

    Attributes
    ----------
    robot : DHRobot
        The corrected model (step 4 of Section 2.2).
    errors : (n, 5) ndarray
        Identified parameter errors (identified minus nominal), columns ``PARAMETERS``;
        0 for every fixed parameter.
    identifiability : Identifiability
        Rank, condition number, identified and fixed parameter names.
    residual_rms_m : float
        RMS of the 3-D position residual over the measured poses, m.
    predicted_rms_m : callable
        ``predicted_rms_m(q_new, noise_std)``: expected RMS 3-D position error of the
        corrected model at configurations ``q_new`` when the measurements carry
        white noise ``noise_std`` m per axis (linear propagation,
        ``sigma^2 tr(J_new (J^T J)^-1 J_new^T) / M``).
    nfev : int
        Function evaluations of the fit.
    success : bool
        ``least_squares`` reported convergence.
    normal_inverse : (m, m) ndarray
        ``(J^T J)^-1`` at the solution, for the identified parameters in the order
        of ``identifiability.identifiable``; times ``sigma^2`` it is their covariance.
    """

    robot: DHRobot
    errors: np.ndarray
    identifiability: Identifiability
    residual_rms_m: float
    predicted_rms_m: Callable[..., float]
    nfev: int
    success: bool
    normal_inverse: np.ndarray

    def parameter_std(self, noise_std: float) -> dict[str, float]:
        """Standard deviation of each identified parameter (m or rad) for white
        measurement noise ``noise_std`` m per axis."""
        sd = float(noise_std) * np.sqrt(np.diag(self.normal_inverse))
        return dict(zip(self.identifiability.identifiable, sd.tolist(), strict=True))

    def error(self, name: str) -> float:
        """Identified error of one parameter by name (``"d3"``, ``"beta2"``...)."""
        names = parameter_names(self.robot.n, columns(self.robot))
        if name not in names:
            raise InputError("name", "a parameter name like 'd3' or 'beta2'", name)
        return float(self.errors.flat[names.index(name)])


def calibrate(
    robot: DHRobot,
    q,
    measured,
    *,
    tool_point=(0.0, 0.0, 0.0),
    hayati: bool = True,
    rtol: float = 1e-6,
) -> CalibrationResult:
    """Identify DH parameter errors from measured tool positions.

    Parameters
    ----------
    robot : DHRobot
        Nominal model; its ``base`` is taken as the (known) measurement frame.
    q : (N, n) array_like, rad
        Joint readings at the measured poses.
    measured : (N, 3) array_like, m
        Measured positions of ``tool_point`` in the world frame.
    tool_point : (3,) array_like, m
        The measured point in the flange frame.
    hayati : bool
        Use Hayati's ``beta`` (and fix ``d``) on parallel links; ``False`` is plain
        DH, where the pivoting then drops one of the parallel pair's ``d``.
    rtol : float
        Rank threshold of :func:`identifiability`.

    Returns
    -------
    CalibrationResult

    Notes
    -----
    The fit is deterministic for given data: the randomness lives in the data
    (:func:`random_configurations`, :func:`measure`, seeded).
    """
    q = as_array("q", q, (None, robot.n))
    measured = as_array("measured", measured, (len(q), 3))
    tp = as_array("tool_point", tool_point, (3,))
    P0 = parameter_table(robot)
    idx = _candidates(robot, hayati)
    names = parameter_names(robot.n, columns(robot))
    # more scalar measurements than candidate parameters, else the rank found below
    # would be limited by the data rather than by what positions can see
    if 3 * len(q) <= len(idx):
        raise InputError(
            "q", f"more than {len(idx) // 3} poses for {len(idx)} candidate parameters", len(q)
        )
    J0 = _jacobian(robot, q, tp, P0, idx)
    unseen = 1e-12 if has_dh_table(robot) else URDF_UNSEEN
    ident = identifiability(J0, [names[k] for k in idx], rtol, unseen)
    free = [k for k in idx if names[k] in ident.identifiable]

    def table(x):
        P = P0.copy()
        P.flat[free] += x
        return P

    def fun(x):
        return (tool_positions(robot, q, tp, table(x)) - measured).ravel()

    def jac(x):
        return _jacobian(robot, q, tp, table(x), free)

    # parameters span m and rad; x_scale="jac" makes the steps scale-free
    sol = least_squares(fun, np.zeros(len(free)), jac=jac, method="lm", x_scale="jac")
    P = table(sol.x)
    corrected = with_parameters(robot, P)
    Jf = jac(sol.x)
    JtJ_inv = np.linalg.inv(Jf.T @ Jf)

    def predicted_rms_m(q_new, noise_std: float) -> float:
        q_new = as_array("q_new", q_new, (None, robot.n))
        Jn = _jacobian(robot, q_new, tp, P, free)
        return float(noise_std * np.sqrt(np.trace(Jn @ JtJ_inv @ Jn.T) / len(q_new)))

    res = sol.fun.reshape(-1, 3)
    return CalibrationResult(
        robot=corrected,
        errors=P - P0,
        identifiability=ident,
        residual_rms_m=float(np.sqrt(np.mean(np.sum(res**2, axis=1)))),
        predicted_rms_m=predicted_rms_m,
        nfev=int(sol.nfev),
        success=bool(sol.success),
        normal_inverse=JtJ_inv,
    )


def rms_position_error(robot_a: DHRobot, robot_b: DHRobot, q, tool_point=(0.0, 0.0, 0.0)) -> float:
    """RMS over configurations ``q`` (N, n) of the 3-D distance between two models' points, m."""
    d = tool_positions(robot_a, q, tool_point) - tool_positions(robot_b, q, tool_point)
    return float(np.sqrt(np.mean(np.sum(d**2, axis=1))))
