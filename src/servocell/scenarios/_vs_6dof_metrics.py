"""Metrics of the ``vs-6dof`` runs, on the true pose, and the comparison's verdict.

Per run (:func:`run_metrics`): position and orientation error against the goal, the 2 %
settling time of each, straightness, retreat along the optical axis, peak joint speeds
and torques against the rated ones, the gain; a run that diverged is measured up to
the instant it diverged (:func:`alive_samples`) and says when and why. Over the runs
(:func:`verdict`): per stage the settled, fastest and most precise laws against the
Youla cascade, then the pure rotations' retreats.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from servocell import transforms as tr
from servocell.camera.models import StereoCamera
from servocell.control.gain import AdaptiveGain
from servocell.metrics import step_metrics

__all__ = ["alive_samples", "run_metrics", "verdict"]


def _straightness(path: np.ndarray, floor_m: float) -> float | None:
    """Largest distance from the start-end segment over its length; None below ``floor_m``."""
    a, b = path[0], path[-1]
    L = float(np.linalg.norm(b - a))
    if L < floor_m:
        return None
    u = (b - a) / L
    d = path - a
    off = d - np.outer(d @ u, u)
    return float(np.max(np.linalg.norm(off, axis=1)) / L)


def alive_samples(traj, b: int) -> int:
    """How many recorded samples of run ``b`` precede its divergence (all of a stable run).

    A diverged run is frozen at the instant it diverged (:mod:`servocell.sim.integrate`):
    its later samples repeat that state, which no cell would hold, so the metrics and
    figures stop at that instant.
    """
    if traj.stable[b]:
        return len(traj.t)
    return int(np.searchsorted(traj.t, traj.diverged_at[b], side="right"))


def _divergence_reason(stage, q_last: np.ndarray, true_stereo: StereoCamera) -> str:
    """Why a run diverged, from its last (frozen) link angles: what the camera saw there."""
    pc = tr.apply(stage["true_pose"](q_last), stage["points"])
    if np.any(pc[:, 2] <= 0.0):
        return "the markers passed behind the camera"
    if not np.all(true_stereo.in_view(pc)):
        return "the markers left the camera's field (beyond the lens model's fold)"
    return "the state became non-finite or unbounded"


def _unstable_keys(env, stage, traj, b: int) -> dict[str, Any]:
    """The keys only an unstable run's record has: when it diverged and why."""
    if traj.stable[b]:
        return {}
    q_last = traj.outputs["q_link"][b][alive_samples(traj, b) - 1]
    return {
        "diverged_at_s": float(traj.diverged_at[b]),
        "unstable_reason": _divergence_reason(stage, q_last, env["true_stereo"]),
    }


#: The run metrics that need the whole horizon (None for a run that diverged).
_WHOLE_HORIZON = (
    "final_error_mm",
    "final_error_deg",
    "rms_tail_position_error_mm",
    "rms_tail_orientation_error_deg",
    "straightness",
)


def run_metrics(p, env, stage, traj, b, eye_in_hand: bool) -> dict[str, Any]:
    """The record of run ``b`` of a stage's trajectory ``traj``, measured on the true pose.

    The error curves (``position_error_mm``, ``orientation_error_deg``,
    ``backward_mm``) are for the figures; the scenario drops them from its metrics.
    """
    run = stage["runs"][b]
    # a diverged run's record stops at the instant it diverged (a stable run: all of it)
    n = alive_samples(traj, b)
    t = traj.t[:n]
    q = traj.outputs["q_link"][b][:n]
    # every sample at once: the batched kinematics do the same operations per sample
    T = stage["measure_pose"](q)
    G = stage["goal_pose"]
    pos = np.linalg.norm(T[:, :3, 3] - G[:3, 3], axis=1) * 1e3
    ang = np.degrees(tr.rotation_angles(T[:, :3, :3], G[:3, :3]))
    stable = bool(traj.stable[b]) and bool(np.all(np.isfinite(pos)))
    mp = step_metrics(t, pos, 0.0)
    ma = step_metrics(t, ang, 0.0)
    # a component starting below the floor is no distance to settle (the pure
    # rotations start with the sub-millimetre compliance and mounting error only)
    checks = [
        m
        for m, e0, floor in (
            (mp, pos[0], p.settle_floor_m * 1e3),  # pos in mm, ang in deg
            (ma, ang[0], np.degrees(p.settle_floor_rad)),
        )
        if e0 > floor
    ]
    settled = stable and all(m["settled"] for m in checks)
    settling = max(m["settling_time_s"] for m in checks) if settled and checks else None
    tail = t >= t[-1] - p.tail_s
    dyn_params = env["dyn_params"][stage["robot"]]
    qd, u = traj.outputs["qd"][b][:n], traj.outputs["u"][b][:n]
    peak_speed = np.max(np.abs(qd), axis=0)
    peak_torque = np.max(np.abs(u), axis=0)
    axis = G[:3, 2]
    back = -((T[:, :3, 3] - G[:3, 3]) @ axis) * 1e3
    out = {
        "stage": 2 if eye_in_hand else 3,
        "start": run["start"],
        "law": run["law"],
        "stable": stable,
        "settled": settled,
        "settling_time_s": settling,
        "overshoot_pct": None,
        "initial_position_error_mm": float(pos[0]),
        "initial_orientation_error_deg": float(ang[0]),
        "final_error_mm": float(pos[-1]),
        "final_error_deg": float(ang[-1]),
        "rms_tail_position_error_mm": float(np.sqrt(np.mean(pos[tail] ** 2))),
        "rms_tail_orientation_error_deg": float(np.sqrt(np.mean(ang[tail] ** 2))),
        "left_view": bool(np.any(traj.outputs["in_view"][b][:n] < 0.5)),
        "straightness": _straightness(T[:, :3, 3], p.settle_floor_m),
        "retreat_mm": float(max(0.0, np.max(back))) if run["start"] != "offset" else None,
        "peak_joint_speed_rad_s": peak_speed.tolist(),
        "peak_speed_over_rated": float(np.max(peak_speed / dyn_params.rated_speed)),
        "peak_torque_nm": peak_torque.tolist(),
        "peak_torque_over_rated": float(np.max(peak_torque / dyn_params.rated_torque)),
        "gain_rule_joint_speed_rad_s": float(run["v0"]),
        # what the law commanded at the first frame (noisy features): the rule's check
        "peak_commanded_joint_speed_rad_s": float(np.max(np.abs(traj.outputs["qd_cmd"][b][:n]))),
        "initial_commanded_peak_joint_speed_rad_s": float(
            np.max(np.abs(traj.outputs["qd_cmd"][b, 0]))
        ),
        "min_clamp_scale": float(np.min(traj.outputs["scale"][b][:n])),
    }
    if not stable:
        # what only a whole horizon measures is None for a run that diverged
        for key in _WHOLE_HORIZON:
            out[key] = None
        out |= _unstable_keys(env, stage, traj, b)
    gain = getattr(run["law_obj"], "gain", None)
    if isinstance(gain, AdaptiveGain):
        out["gain"] = {
            "gain_zero": gain.gain_zero,
            "gain_inf": gain.gain_inf,
            "slope_zero": gain.slope_zero,
        }
    else:
        out["gain"] = gain
    if stable and "overshoot_pct" in mp and mp["overshoot_pct"] is not None and pos[0] > 1e-6:
        out["overshoot_pct"] = mp["overshoot_pct"]
    out["position_error_mm"] = pos
    out["orientation_error_deg"] = ang
    out["backward_mm"] = back
    return out


def verdict(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The comparison computed from the runs: per stage, then the rotations."""
    out: dict[str, Any] = {}
    for stage in (2, 3):
        main = [r for r in runs if r["stage"] == stage and r["start"] == "offset"]
        classical = [r for r in main if r["law"] != "youla"]
        ok = [r for r in main if r["settled"] and not r["left_view"]]
        youla = next(r for r in main if r["law"] == "youla")
        fastest = min(ok, key=lambda r: r["settling_time_s"]) if ok else None
        t_y = youla["settling_time_s"] if youla in ok else math.inf
        # the tail of a diverged run is no precision (None): the stable runs rank
        steady = [r for r in main if r["stable"]]
        out[f"stage{stage}"] = {
            "settled": [r["law"] for r in ok],
            "not_settled_or_left_view": [r["law"] for r in main if r not in ok],
            "fastest": None if fastest is None else fastest["law"],
            "fastest_settling_time_s": None if fastest is None else fastest["settling_time_s"],
            "youla_settling_time_s": youla["settling_time_s"],
            "laws_faster_than_youla": [r["law"] for r in ok if r["settling_time_s"] < t_y],
            "most_precise": (
                min(steady, key=lambda r: r["rms_tail_position_error_mm"])["law"]
                if steady
                else None
            ),
            "rms_tail_position_error_mm_range": (
                [
                    min(r["rms_tail_position_error_mm"] for r in steady),
                    max(r["rms_tail_position_error_mm"] for r in steady),
                ]
                if steady
                else None
            ),
            "youla_peak_torque_over_rated": youla["peak_torque_over_rated"],
            "classical_peak_torque_over_rated_min": min(
                r["peak_torque_over_rated"] for r in classical
            ),
            "youla_lowest_peak_torque": all(
                youla["peak_torque_over_rated"] < r["peak_torque_over_rated"] for r in classical
            ),
            "classical_over_rated_torque": [
                r["law"] for r in classical if r["peak_torque_over_rated"] > 1.0
            ],
            "straightest": min(main, key=lambda r: r["straightness"] or math.inf)["law"],
        }
    rotations: dict[str, Any] = {}
    for r in runs:
        if r["start"] == "offset":
            continue
        rotations.setdefault(r["start"], {})[r["law"]] = {
            "retreat_mm": r["retreat_mm"],
            "settled": r["settled"],
            "final_error_deg": r["final_error_deg"],
        }
    out["rotations"] = rotations
    out["retreat_over_10mm"] = {
        k: [law for law, v in d.items() if v["retreat_mm"] > 10.0] for k, d in rotations.items()
    }
    out["rotation_settled"] = {
        k: [law for law, v in d.items() if v["settled"]] for k, d in rotations.items()
    }
    unstable = [
        {k: r.get(k) for k in ("stage", "start", "law", "diverged_at_s", "unstable_reason")}
        for r in runs
        if not r["stable"]
    ]
    if unstable:  # only then (a stable comparison's verdict has no such key)
        out["unstable"] = unstable
    return out
