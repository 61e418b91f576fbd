"""The tool robot alone on the ISO 9283 cube: what AP and RP the bare arm achieves.

The model of one robot (:class:`RobotAlone`), per leg of the cycle plan:

1. the controller computes the joint command ``q_c`` by inverse kinematics of its
   *model* (``model_robot``: the calibrated model left by our calibration scenario,
   :func:`after_calibration`, or the nominal one with configured errors,
   :func:`configured_error`);
2. the motor stops where its encoder reads ``q_c``: somewhere inside one count,
   ``q_c + U(-res/2, res/2)`` (``encoder_resolution_rad``, joint side);
3. the link trails the motor by the lost motion ``backlash_rad`` against the
   direction of the leg's final joint motion (a constant per approach direction:
   it moves AP and makes vAP, not RP);
4. joint repeatability noise ``N(0, joint_sigma_rad^2)`` per cycle (friction, stick,
   thermal): what makes RP; :func:`calibrate_joint_noise` sets it so that the bare
   robot's RP matches the maker's figure;
5. the tool pose is the *true* robot's forward kinematics of those joints.

Time response (stabilization time, overshoot, cycle time): every joint follows the
quintic move of the leg at the tested fraction of the rated axis speeds through the
designed inner joint loop ``T_in = (3 tau s + 1) / (tau s + 1)^3`` (as
:func:`servocell.loops.designed_inner_loop`), and the tool point is the true forward
kinematics of the joint response. The loop model is deterministic, so the
standard's 3 cycles give the same PSt and PSo. In this model AP and RP do not
depend on the speed (no speed-dependent error is modelled); PSt, PSo and the cycle
time do.

The maker's figure: ABB gives a pose repeatability RP of 0.06 mm for the IRB
4600-60/2.05 (ABB data sheet ROB0109EN, IRB 4600; as quoted by two public robot
catalogues, the data sheet itself was not reachable here): :data:`ABB_IRB4600_RP_M`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import brentq
from scipy.signal import cont2discrete, lfilter

from servocell._validate import as_array, positive, whole
from servocell.errors import InputError
from servocell.geometry import move_duration, quintic
from servocell.iso9283.characteristics import (
    PoseCharacteristics,
    expected_rp_gaussian,
    multidirectional_variation,
    pose_characteristics,
)
from servocell.iso9283.cycle import CyclePlan
from servocell.iso9283.response import pose_overshoot, stabilization_time
from servocell.robots import calibration as cal
from servocell.robots.interface import Robot
from servocell.robots.models.irb4600 import ESTIMATED_GEAR_RATIO, RATED_SPEED_DEG_S

__all__ = [
    "ABB_IRB4600_RP_M",
    "CubeStudy",
    "RobotAlone",
    "after_calibration",
    "calibrate_joint_noise",
    "configured_error",
    "default_encoder_resolution",
    "expected_rp_at",
    "joint_loop_filter",
    "joint_response",
    "run_robot_alone",
]

#: ABB's published ISO 9283 pose repeatability of the IRB 4600-60/2.05, m (0.06 mm).
ABB_IRB4600_RP_M = 0.06e-3

#: Defaults of the robot-calibration scenario (kept equal to its PARAMS; a test checks).
CALIBRATION_DEFAULTS = {
    "poses": 60,
    "noise_m": 1e-4,
    "length_error_m": 1e-3,
    "angle_error_deg": 0.1,
    "margin_deg": 3.0,
}

_DEG = np.pi / 180.0


def default_encoder_resolution(counts_per_motor_rev: int = 4096) -> np.ndarray:
    """Joint-side encoder resolution (6,) rad: one motor count through the gear.

    ASSUMED: ``counts_per_motor_rev`` (default a 12-bit resolver reading, 4096) and
    the ESTIMATED gear ratios of :mod:`servocell.robots.models.irb4600`; ABB does
    not publish either.
    """
    if isinstance(counts_per_motor_rev, bool) or int(counts_per_motor_rev) < 1:
        raise InputError("counts_per_motor_rev", "a positive int", counts_per_motor_rev)
    return 2.0 * np.pi / (int(counts_per_motor_rev) * np.asarray(ESTIMATED_GEAR_RATIO))


@dataclass(frozen=True, eq=False)
class RobotAlone:
    """One tool robot as ISO 9283 tests it, without a camera.

    Attributes
    ----------
    true_robot : Robot
        How the arm really moves (kinematic error included), with its tool.
    model_robot : Robot
        The controller's model (inverse kinematics for the commands).
    joint_sigma_rad : (6,) ndarray
        Per-cycle joint repeatability noise (std), rad.
    encoder_resolution_rad : (6,) ndarray
        Joint-side encoder count, rad.
    backlash_rad : (6,) ndarray
        Lost motion: the link trails the motor by this against the motion, rad.
    tau_in_s : float
        Inner joint-loop time constant, s.
    rated_speed_rad_s : (6,) ndarray
        Rated axis speeds, rad/s.
    label : str
        Where the kinematic error comes from.
    """

    true_robot: Robot
    model_robot: Robot
    joint_sigma_rad: np.ndarray = field(default_factory=lambda: np.zeros(6))
    encoder_resolution_rad: np.ndarray = field(default_factory=default_encoder_resolution)
    backlash_rad: np.ndarray = field(default_factory=lambda: np.zeros(6))
    tau_in_s: float = 0.01
    rated_speed_rad_s: np.ndarray = field(
        default_factory=lambda: np.asarray(RATED_SPEED_DEG_S) * _DEG
    )
    label: str = ""

    def __post_init__(self) -> None:
        for name in ("joint_sigma_rad", "encoder_resolution_rad", "backlash_rad"):
            v = as_array(name, getattr(self, name), (6,))
            if np.any(v < 0):
                raise InputError(name, "non-negative values (6,) rad", v)
            object.__setattr__(self, name, v)
        positive("tau_in_s", self.tau_in_s)

    def command(self, T, q_ref=None) -> np.ndarray:
        """Joint command (6,) rad for tool pose ``T`` (4, 4): the model's inverse kinematics.

        A calibrated model has no analytic solution: its numerical solver is seeded
        with the nominal-geometry analytic solution nearest ``q_ref``.
        """
        seed = self.true_robot.ikine(T, q_ref=q_ref)[0]
        return self.model_robot.ikine(T, q_ref=seed)[0]


def after_calibration(
    robot: Robot, seed, *, measure_tool_point: bool = False, **overrides
) -> tuple[Robot, Robot]:
    """``(true, model)``: a perturbed robot and the model our calibration identifies.

    The procedure of the ``robot-calibration`` scenario (same defaults,
    :data:`CALIBRATION_DEFAULTS`; ``overrides`` change them): a true robot off nominal
    by a seeded draw, measured at random configurations with Gaussian noise, the
    Hayati fit as the controller's model. Both keep ``robot``'s base and tool.

    ``measure_tool_point``: the scenario measures the flange origin (default); a
    flange measurement cannot see the wrist angles that only turn the flange about
    its origin (``alpha6``; ``alpha5``, ``offset5`` are folded into ``d5``, ``a5``), and
    those move a tool point off the flange: with the cell's 0.2 m tool the tool
    point keeps errors of about 0.4-0.6 mm after a flange calibration. True
    measures the tool point (``robot.tool``'s origin) instead.
    """
    unknown = set(overrides) - set(CALIBRATION_DEFAULTS)
    if unknown:
        raise InputError(
            "calibration", f"keys among {sorted(CALIBRATION_DEFAULTS)}", sorted(unknown)
        )
    p = {**CALIBRATION_DEFAULTS, **overrides}
    rng = cal._rng(seed)
    true = cal.perturbed(
        robot, rng, float(p["length_error_m"]), float(p["angle_error_deg"]) * _DEG
    )
    q = cal.random_configurations(robot, int(p["poses"]), rng, float(p["margin_deg"]) * _DEG)
    point = robot.tool[:3, 3] if measure_tool_point else np.zeros(3)
    measured = cal.measure(true, q, float(p["noise_m"]), rng, tool_point=point)
    return true, cal.calibrate(robot, q, measured, tool_point=point).robot


def configured_error(
    robot: Robot, seed, length_std: float = 1e-3, angle_std_deg: float = 0.1
) -> tuple[Robot, Robot]:
    """``(true, model)``: a robot off nominal by a seeded draw, the nominal model uncalibrated."""
    true = cal.perturbed(
        robot, cal._rng(seed), length_std, positive("angle_std_deg", angle_std_deg) * _DEG
    )
    return true, robot


def _position_covariance(cell: RobotAlone, q: np.ndarray, joint_sigma: np.ndarray) -> np.ndarray:
    """Linearized covariance (3, 3) m^2 of the tool position at ``q`` (noise + encoder)."""
    var = joint_sigma**2 + cell.encoder_resolution_rad**2 / 12.0
    Jp = cell.true_robot.jacobian(q)[:3]
    return (Jp * var) @ Jp.T


def expected_rp_at(cell: RobotAlone, q, n: int = 30, joint_sigma=None) -> float:
    """Expected ``RP_l`` (m) at joints ``q`` (6,): linearized covariance, Gaussian moments.

    The encoder's uniform error enters with its variance ``res^2 / 12``.
    """
    q = as_array("q", q, (6,))
    s = cell.joint_sigma_rad if joint_sigma is None else as_array("joint_sigma", joint_sigma, (6,))
    return expected_rp_gaussian(_position_covariance(cell, q, s), n)


def calibrate_joint_noise(
    cell: RobotAlone, q_poses, target_rp_m: float = ABB_IRB4600_RP_M, n: int = 30
) -> RobotAlone:
    """``cell`` with ``joint_sigma_rad`` (the same on every joint) set so that the mean
    expected RP over the poses ``q_poses`` (k, 6) equals ``target_rp_m``.

    Raises
    ------
    InputError
        When the encoder alone already exceeds the target.
    """
    target = positive("target_rp_m", target_rp_m)
    qs = as_array("q_poses", q_poses, (None, 6))

    covs = [
        (_position_covariance(cell, q, np.ones(6)), _position_covariance(cell, q, np.zeros(6)))
        for q in qs
    ]

    @functools.cache  # brentq starts from the bracket's ends, already evaluated
    def excess(sigma: float) -> float:
        # cov(sigma) = sigma^2 (J J^T) + encoder part
        rps = [
            expected_rp_gaussian(sigma**2 * (c1 - c0) + c0, n, samples=50_000) for c1, c0 in covs
        ]
        return float(np.mean(rps)) - target

    base = excess(0.0)
    if base >= 0.0:
        raise InputError(
            "target_rp_m", f"more than the encoder alone gives ({base + target:.3g} m)", target
        )
    hi = 1e-6
    while excess(hi) < 0.0:
        hi *= 4.0
    sigma = brentq(excess, hi / 4.0 if hi > 1e-6 else 0.0, hi, xtol=1e-12, rtol=1e-6)
    return replace(cell, joint_sigma_rad=np.full(6, sigma))


@dataclass
class CubeStudy:
    """Outcome of an ISO 9283 study on the cube (one robot, one plan).

    Attributes
    ----------
    label : str
    commanded : (5, 4, 4) ndarray
        Commanded poses P1..P5.
    positions : (5, n, 3) ndarray, m
        Attained tool positions, per pose and cycle.
    orientations : (5, n, 3, 3) ndarray
        Attained tool orientations.
    characteristics : list of PoseCharacteristics
        P1..P5.
    vap_m : (5,) ndarray or None
        Multidirectional pose accuracy variation per pose, m.
    speed_fractions : tuple of float
    stabilization_time_s, overshoot_m, move_s, cycle_time_s : dict
        Per speed fraction: (5,) arrays; cycle time = move + stabilization time.
    stabilization_limit_m : float
    joint_sigma_rad : (6,) ndarray
    seed : int
    """

    label: str
    commanded: np.ndarray
    positions: np.ndarray
    orientations: np.ndarray
    characteristics: list[PoseCharacteristics]
    vap_m: np.ndarray | None
    speed_fractions: tuple[float, ...]
    stabilization_time_s: dict[float, np.ndarray]
    overshoot_m: dict[float, np.ndarray]
    move_s: dict[float, np.ndarray]
    cycle_time_s: dict[float, np.ndarray]
    stabilization_limit_m: float
    joint_sigma_rad: np.ndarray
    seed: int

    def summary(self) -> dict:
        """JSON-ready per-pose figures (m, rad, s) and the means over poses."""
        poses = []
        for k, pc in enumerate(self.characteristics):
            row = {"pose": f"P{k + 1}", **pc.as_dict()}
            if self.vap_m is not None:
                row["vAP_p"] = float(self.vap_m[k])
            for f in self.speed_fractions:
                pct = round(100 * f)
                row[f"PSt_s_{pct}pct"] = float(self.stabilization_time_s[f][k])
                row[f"PSo_m_{pct}pct"] = float(self.overshoot_m[f][k])
                row[f"cycle_time_s_{pct}pct"] = float(self.cycle_time_s[f][k])
            poses.append(row)
        return {
            "label": self.label,
            "seed": self.seed,
            "cycles": int(self.positions.shape[1]),
            "joint_sigma_rad": float(self.joint_sigma_rad.max()),
            "mean_AP_p_m": float(np.mean([p.AP_p for p in self.characteristics])),
            "mean_RP_l_m": float(np.mean([p.RP_l for p in self.characteristics])),
            "max_RP_l_m": float(np.max([p.RP_l for p in self.characteristics])),
            "poses": poses,
        }


def _attained(cell, q_c, q_start, n, rng):
    """Attained joints (n, 6) of ``n`` cycles of a leg from ``q_start`` to ``q_c``."""
    res = cell.encoder_resolution_rad
    motor = q_c + rng.uniform(-0.5, 0.5, (n, 6)) * res
    lag = cell.backlash_rad * np.sign(q_c - q_start)
    return motor - lag + rng.standard_normal((n, 6)) * cell.joint_sigma_rad


def joint_loop_filter(tau: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Discrete ``(b, a)`` of the inner joint loop ``T_in = (3 tau s + 1) / (tau s + 1)^3``.

    First-order hold (exact for an input linear between samples), step ``dt`` s; for
    :func:`scipy.signal.lfilter` along the time axis. Read-only arrays, computed once
    per ``(tau, dt)`` (a study filters 5 legs per cell with the same loop, and the
    hold's matrix exponential is most of a leg's cost).
    """
    return _joint_loop_filter(float(tau), positive("dt", dt))


@functools.lru_cache(maxsize=32)
def _joint_loop_filter(tau: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    num = [3.0 * tau, 1.0]
    den = np.polymul(np.polymul([tau, 1.0], [tau, 1.0]), [tau, 1.0])
    b, a, _ = cont2discrete((num, den), dt, method="foh")
    b, a = np.atleast_1d(np.squeeze(b)).copy(), np.asarray(a).copy()
    b.setflags(write=False)
    a.setflags(write=False)
    return b, a


def joint_response(cell: RobotAlone, q0, q1, fraction: float, settle_s: float = 0.5, dt=1e-3):
    """Joint response of one leg: ``t (K,)`` s, ``q (K, 6)`` rad, move time s.

    The quintic move from ``q0`` to ``q1`` at ``fraction`` of the rated axis speeds,
    then ``settle_s``, through the inner joint loop from rest.
    """
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    move = move_duration(q0, q1, cell.rated_speed_rad_s * fraction)
    t = np.arange(0.0, move + settle_s + 0.5 * dt, dt)
    q_ref = quintic(q0, q1, move, t)[0]
    b, a = joint_loop_filter(cell.tau_in_s, dt)
    # deviation from q0: the loop is at rest at t = 0
    return t, q0 + lfilter(b, a, q_ref - q0, axis=0), move


def run_robot_alone(
    cell: RobotAlone,
    plan: CyclePlan,
    seed: int,
    *,
    stabilization_limit_m: float = 0.1e-3,
) -> CubeStudy:
    """Run the ISO 9283 plan on the robot alone (module docstring for the model).

    Parameters
    ----------
    cell : RobotAlone
    plan : CyclePlan
    seed : int
        Seeds every random draw (encoder position within a count, joint noise).
    stabilization_limit_m : float
        Band of the stabilization time, m (ABB states PSt within 0.1 mm).

    Returns
    -------
    CubeStudy
    """
    whole("seed", seed, 0, "a non-negative int")
    limit = positive("stabilization_limit_m", stabilization_limit_m)
    rng_uni, rng_multi = (
        np.random.default_rng(s) for s in np.random.SeedSequence(int(seed)).spawn(2)
    )
    cube = plan.cube
    T_cmd = cube.poses
    q_cmd = np.zeros((5, 6))
    ref = None
    for k in plan.order:  # the cycle's order: each solution near the previous one
        q_cmd[k] = cell.command(T_cmd[k], q_ref=ref)
        ref = q_cmd[k]
    n = plan.cycles
    # the order is fixed, so each pose is reached from the same pose every cycle
    prev_of = {k: plan.order[i - 1] for i, k in enumerate(plan.order)}
    positions = np.zeros((5, n, 3))
    orientations = np.zeros((5, n, 3, 3))
    chars = []
    for k in range(5):
        qa = _attained(cell, q_cmd[k], q_cmd[prev_of[k]], n, rng_uni)
        T = cell.true_robot.fkine(qa)
        positions[k], orientations[k] = T[:, :3, 3], T[:, :3, :3]
        chars.append(
            pose_characteristics(positions[k], T_cmd[k, :3, 3], orientations[k], T_cmd[k, :3, :3])
        )
    vap = None
    if plan.multidirectional:
        vap = np.zeros(5)
        for k in range(5):
            sets = []
            for j in range(3):
                T_pre = T_cmd[k].copy()
                T_pre[:3, 3] += plan.approach_distance * cube.axes[:, j]
                q_pre = cell.command(T_pre, q_ref=q_cmd[k])
                qa = _attained(cell, q_cmd[k], q_pre, n, rng_multi)
                sets.append(cell.true_robot.fkine(qa)[:, :3, 3])
            vap[k] = multidirectional_variation(sets)
    pst, pso, move, cyc = {}, {}, {}, {}
    for f in plan.speed_fractions:
        pst[f], pso[f], move[f] = np.zeros(5), np.zeros(5), np.zeros(5)
        for k in range(5):
            t, q, mv = joint_response(cell, q_cmd[prev_of[k]], q_cmd[k], f)
            x = cell.true_robot.fkine(q)[:, :3, 3]
            pst[f][k] = stabilization_time(t, x, mv, limit)
            pso[f][k] = pose_overshoot(x)
            move[f][k] = mv
        cyc[f] = move[f] + pst[f]
    return CubeStudy(
        label=cell.label,
        commanded=T_cmd,
        positions=positions,
        orientations=orientations,
        characteristics=chars,
        vap_m=vap,
        speed_fractions=plan.speed_fractions,
        stabilization_time_s=pst,
        overshoot_m=pso,
        move_s=move,
        cycle_time_s=cyc,
        stabilization_limit_m=limit,
        joint_sigma_rad=cell.joint_sigma_rad,
        seed=int(seed),
    )
