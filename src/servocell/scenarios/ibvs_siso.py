"""Scenario ``ibvs-siso``: classical IBVS against the Youla design on case 1's camera arm.

Case 1 of Section 6.4 (Figure 16: ``phi = 20 deg``, ``d = 0``, ``fu = 2.8 mm``,
``tau_in_s = 0.01 s``, target ``u = 0``) with the same plant (inner loop ``T_in`` and the
nonlinear camera of Eq. 43), driven by

- the classical IBVS law (Section 3) commanding the joint rate, integrated into the
  joint reference (:func:`servocell.loops.ibvs_siso.ibvs_diagram`), over a gain sweep
  from slow to unstable, with the current interaction entry (and, for comparison,
  the desired and mean ones);
- the paper's model-linearization (Youla) design at case 1's ``zeta_opt`` (the same
  zeta sweep and criterion as ``fig16``), and, at that zeta, over a sweep of ``wn``.

Comparisons, all continuous-time on both sides except the noise one, which is
sampled-data on both sides:

- speed: settling time of each design;
- equal peak control effort: the effort is the peak joint speed ``|dq_v/dt|`` (the
  Youla controller has a direct feedthrough, so its ``q_R`` jumps at t = 0 and the
  peak ``|dq_R/dt|`` is unbounded for it); the IBVS gain with Youla's peak joint
  speed is interpolated over a fine gain sweep and then simulated;
- equal settling time: the IBVS gain that settles as fast as Youla, and the efforts;
- the same measurement noise: both laws fed by the same camera (``frame_rate_hz``,
  per-frame std ``frame_noise_m``, mean of M frames held) with the *same*
  noise realization; the steady-state std of ``u`` is that of the noisy run minus its
  noise-free twin.

Stability: the current-interaction law commands ``-lambda sin(theta) cos(theta)``,
a bounded rate, so above the limit the loop settles into a limit cycle instead of
diverging. A run is therefore stable when it does not diverge *and* its error peak
over the last ``stability_window_s`` is below ``stability_decay_ratio`` times the
peak over the window before (or below ``1e-9`` of the distance).

Scope: both designs see the nominal plant. The Youla controller cancels ``T_in``
exactly (``Y = T_out / P``), which is where its advantage at equal effort comes from;
how much of it survives an inner loop that differs from its model is not tested here.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from servocell import sim
from servocell.loops.camera_siso import (
    ModelLinearizationDesign,
    averaged_model_linearization_diagram,
    model_linearization_diagram,
)
from servocell.loops.cascade_loop import designed_inner_loop
from servocell.loops.ibvs_siso import (
    IBVSDesign,
    averaged_ibvs_diagram,
    ibvs_diagram,
    stability_limit,
)
from servocell.scenarios._ibvs_siso_metrics import best_row, interp_gain, run_metrics
from servocell.scenarios._ibvs_siso_plots import plot_effort, plot_sweep
from servocell.scenarios._ibvs_siso_verdict import verdict
from servocell.scenarios.camera_adjustment import CASES, COMMON, best_zeta, mapping_arm
from servocell.scenarios.registry import ScenarioResult, register
from servocell.sim.trajectory import Trajectory

_COMMON_KEYS = (
    "fu_m",
    "angle_of_view_deg",
    "tau_in_s",
    "wn_rad_s",
    "target_m",
    "horizon_s",
    "dt_s",
    "output_dt_s",
    "zeta_sweep",
    "zeta_opt_max_overshoot_pct",
    "frame_noise_m",
    "noise_frame_rate_hz",
    "noise_horizon_s",
    "noise_window_s",
    "seed",
)

PARAMS: dict[str, Any] = {
    **{k: COMMON[k] for k in _COMMON_KEYS},
    "phi_deg": CASES["fig16"]["phi_deg"],
    "d_deg": CASES["fig16"]["d_deg"],
    "gains_per_s": [1.0, 2.0, 5.0, 10.0, 20.0, 40.0, 60.0, 80.0, 100.0, 150.0, 175.0, 190.0],
    "fine_gains_per_s": [float(f"{g:.4g}") for g in np.geomspace(1.0, 250.0, 49)],
    "interaction_variants": ["desired", "mean"],
    "youla_wn_sweep_rad_s": [2.0, 3.0, 5.0, 7.0, 10.0, 14.0, 20.0, 28.0, 40.0, 56.0],
    "noise_frames": [1, 4],
    "noise_realizations": 16,
    "stability_window_s": 1.0,
    "stability_decay_ratio": 0.99,
}


def _run(p: Mapping[str, Any], diagram, horizon: float | None = None, seed=None) -> Trajectory:
    return sim.simulate(
        diagram,
        p["horizon_s"] if horizon is None else horizon,
        p["dt_s"],
        output_dt=p["output_dt_s"],
        seed=seed,
    )


def _youla(p: Mapping[str, Any], design: ModelLinearizationDesign) -> Trajectory:
    """The Youla loop over ``T_in`` with its rate (the joint speed is the effort)."""
    return _run(
        p, model_linearization_diagram(design, designed_inner_loop(p["tau_in_s"], rate=True))
    )


def _ibvs_sweep(p: Mapping[str, Any]) -> tuple[IBVSDesign, list[float], list[str]]:
    """The IBVS batch: the gain sweep, the fine sweep, then the interaction variants."""
    gains = list(p["gains_per_s"])
    fine = list(p["fine_gains_per_s"])
    variants = list(p["interaction_variants"])
    all_gains = gains + fine + gains * len(variants)
    choice = ["current"] * (len(gains) + len(fine)) + [v for v in variants for _ in gains]
    design = IBVSDesign(
        mapping_arm(p, len(all_gains)), np.array(all_gains), p["target_m"], tuple(choice)
    )
    return design, all_gains, choice


def _ibvs_rows(p, traj, all_gains, choice) -> tuple[list, list, list]:
    def row(b: int) -> dict[str, Any]:
        return {"gain": all_gains[b], "interaction": choice[b], **run_metrics(traj, b, p)}

    n, nf = len(p["gains_per_s"]), len(p["fine_gains_per_s"])
    rows = [row(b) for b in range(len(all_gains))]
    return rows[:n], rows[n : n + nf], rows[n + nf :]


def _noise(p: Mapping[str, Any], zeta_opt: float, gains: dict[str, float]) -> dict[str, Any]:
    """Both designs under the same camera and the same noise realizations (sampled-data).

    For each M, ``R = noise_realizations`` noisy runs and one noise-free twin (same
    sampling and averaging latency). The steady-state std is the RMS of ``u_noisy -
    u_clean`` over the last ``noise_window_s`` pooled over the R realizations (the
    deviation has zero mean by construction, so no window mean is removed: that would
    bias slow loops low); ``steady_std_se_m`` is its standard error over realizations.
    Each run draws its noise from its own seed (``SeedSequence(seed)`` spawns one per
    run of the layout); the IBVS runs on the same layout take the same seeds, so both
    designs see identical noise sequences.
    """
    frames = [int(m) for m in p["noise_frames"]]
    R = int(p["noise_realizations"])
    nf = len(frames)
    # layout: [M_0 x R noisy, ..., M_nf-1 x R noisy, clean twins M_0 .. M_nf-1]
    lay_frames = np.array([m for m in frames for _ in range(R)] + frames, dtype=float)
    run_frame_noise_m = np.r_[np.full(nf * R, p["frame_noise_m"]), np.zeros(nf)]
    n = lay_frames.size
    hz, seed = p["noise_frame_rate_hz"], p["seed"]
    T = p["noise_horizon_s"]

    seeds = np.random.SeedSequence(seed).generate_state(n).astype(np.int64)

    ml = ModelLinearizationDesign(
        mapping_arm(p, n), p["wn_rad_s"], np.full(n, zeta_opt), p["target_m"]
    )
    cam_y = averaged_model_linearization_diagram(ml, hz, lay_frames, run_frame_noise_m)
    tr_y = _run(p, cam_y, T, seeds)

    names = list(gains)
    k = len(names)
    ib = IBVSDesign(mapping_arm(p, n * k), np.repeat([gains[g] for g in names], n), p["target_m"])
    cam_i = averaged_ibvs_diagram(ib, hz, np.tile(lay_frames, k), np.tile(run_frame_noise_m, k))
    tr_i = _run(p, cam_i, T, np.tile(seeds, k))

    window = tr_y.t >= T - p["noise_window_s"]

    def std(tr: Trajectory, offset: int, i: int) -> tuple[float | None, float | None]:
        noisy = offset + i * R + np.arange(R)
        clean = offset + nf * R + i
        if not (np.all(tr.stable[noisy]) and tr.stable[clean]):
            return None, None
        d = tr.outputs["u"][noisy][:, window] - tr.outputs["u"][clean, window]
        ms = np.mean(d**2, axis=1)  # per realization
        rms = float(np.sqrt(np.mean(ms)))
        se = float(np.std(ms, ddof=1) / np.sqrt(R) / (2 * rms)) if R > 1 and rms > 0 else None
        return rms, se

    runs = []
    for i, m in enumerate(frames):
        base = {
            "frames": m,
            "frame_noise_m": p["frame_noise_m"],
            "frame_rate_hz": hz,
            "measurement_std_m": p["frame_noise_m"] / np.sqrt(m),
            "averaging_latency_s": m / (2.0 * hz),
            "realizations": R,
            "seed": seed,
        }
        sd, se = std(tr_y, 0, i)
        runs.append(
            {
                "design": "youla",
                "label": "youla_zeta_opt",
                "zeta": zeta_opt,
                "gain": None,
                **base,
                "steady_std_m": sd,
                "steady_std_se_m": se,
            }
        )
        for j, g in enumerate(names):
            sd, se = std(tr_i, j * n, i)
            runs.append(
                {
                    "design": "ibvs",
                    "label": g,
                    "zeta": None,
                    "gain": gains[g],
                    **base,
                    "steady_std_m": sd,
                    "steady_std_se_m": se,
                }
            )
    # the same realization: every IBVS block's measurement error at t = 0 is Youla's
    err_y = tr_y.outputs["measured"][:, 0] - tr_y.outputs["u"][:, 0]
    err_i = (tr_i.outputs["measured"][:, 0] - tr_i.outputs["u"][:, 0]).reshape(k, n)
    same = bool(np.allclose(err_i, err_y[None, :], rtol=1e-9, atol=1e-18))
    return {"runs": runs, "same_noise_realization": same, "mode": tr_i.mode}


def run(p: Mapping[str, Any]) -> ScenarioResult:
    """Run the scenario ``ibvs-siso`` (parameters: :data:`PARAMS`)."""
    target = p["target_m"]
    max_os = p["zeta_opt_max_overshoot_pct"]

    # Youla (model linearization): the fig16 zeta sweep gives zeta_opt
    # (one pass with the IBVS gain sweep, the fine sweep and the interaction variants)
    zs = list(p["zeta_sweep"])
    tr_ml = _youla(p, ModelLinearizationDesign(mapping_arm(p, len(zs)), p["wn_rad_s"], zs, target))
    ib, all_gains, choice = _ibvs_sweep(p)
    tr_ib = _run(p, ibvs_diagram(ib))
    zeta_rows = [{"zeta": z, **run_metrics(tr_ml, b, p)} for b, z in enumerate(zs)]
    zeta_opt = best_zeta(zeta_rows, max_os)
    if zeta_opt is None:
        raise RuntimeError("no zeta in the sweep meets the overshoot criterion")
    b_opt = zs.index(zeta_opt)
    youla_row = zeta_rows[b_opt]

    # IBVS: the gain sweep, a fine sweep for interpolation, interaction variants
    runs, fine_rows, var_rows = _ibvs_rows(p, tr_ib, all_gains, choice)
    stable_gains = [r["gain"] for r in runs if r["stable"]]
    unstable_gains = [r["gain"] for r in runs if not r["stable"]]
    max_stable = max(stable_gains) if stable_gains else None
    fine_stable = [r["gain"] for r in fine_rows if r["stable"]]
    fine_unstable = [r["gain"] for r in fine_rows if not r["stable"]]
    lim, w_lim = stability_limit(p["tau_in_s"])

    every = runs + fine_rows
    best = best_row(every, max_os)
    best_any = min(
        (r for r in every if r["stable"] and r["settled"]), key=lambda r: r["settling_time_s"]
    )

    # equal effort and equal settling: interpolate over the fine sweep, then simulate
    mono = [
        r for r in fine_rows if r["stable"] and r["settled"] and best and r["gain"] <= best["gain"]
    ]
    g_eff = interp_gain(mono, "peak_joint_speed_rad_s", youla_row["peak_joint_speed_rad_s"])
    g_set = interp_gain(mono, "settling_time_s", youla_row["settling_time_s"])
    confirm_gains = [g for g in (g_eff, g_set) if g is not None]

    # Youla at zeta_opt over wn (its settling-vs-effort curve), and the IBVS runs at the
    # interpolated gains
    wns = list(p["youla_wn_sweep_rad_s"])
    tr_yw = _youla(
        p,
        ModelLinearizationDesign(
            mapping_arm(p, len(wns)), wns, np.full(len(wns), zeta_opt), target
        ),
    )
    cf = IBVSDesign(mapping_arm(p, max(len(confirm_gains), 1)), confirm_gains or [1.0], target)
    tr_cf = _run(p, ibvs_diagram(cf))
    wn_rows = [
        {"wn_rad_s": w, "zeta": zeta_opt, **run_metrics(tr_yw, b, p)} for b, w in enumerate(wns)
    ]
    by_gain = {g: {"gain": g, **run_metrics(tr_cf, b, p)} for b, g in enumerate(confirm_gains)}
    eq_eff = eq_set = None
    if g_eff is not None:
        r = by_gain[g_eff]
        eq_eff = {
            "youla_peak_joint_speed_rad_s": youla_row["peak_joint_speed_rad_s"],
            "youla_settling_time_s": youla_row["settling_time_s"],
            "youla_overshoot_pct": youla_row["overshoot_pct"],
            "ibvs_gain": g_eff,
            "ibvs_peak_joint_speed_rad_s": r["peak_joint_speed_rad_s"],
            "ibvs_settling_time_s": r["settling_time_s"],
            "ibvs_overshoot_pct": r["overshoot_pct"],
            "ibvs_over_youla_settling": (
                r["settling_time_s"] / youla_row["settling_time_s"] if r["settled"] else None
            ),
        }
    if g_set is not None:
        r = by_gain[g_set]
        eq_set = {
            "youla_settling_time_s": youla_row["settling_time_s"],
            "youla_peak_joint_speed_rad_s": youla_row["peak_joint_speed_rad_s"],
            "ibvs_gain": g_set,
            "ibvs_settling_time_s": r["settling_time_s"],
            "ibvs_peak_joint_speed_rad_s": r["peak_joint_speed_rad_s"],
            "ibvs_overshoot_pct": r["overshoot_pct"],
            "ibvs_over_youla_peak_speed": (
                r["peak_joint_speed_rad_s"] / youla_row["peak_joint_speed_rad_s"]
            ),
        }

    # the effort curves compared point by point: IBVS settling at each Youla wn's effort
    ibvs_ok = mono  # stable, settled, gain <= the best's: overshoot <= max_os
    curve = []
    for r in wn_rows:
        if not (r["stable"] and r["settled"]):
            continue
        g = interp_gain(ibvs_ok, "peak_joint_speed_rad_s", r["peak_joint_speed_rad_s"])
        ts_ib = None
        if g is not None:
            ts_ib = float(
                np.interp(
                    np.log(g),
                    np.log([q["gain"] for q in ibvs_ok]),
                    [q["settling_time_s"] for q in ibvs_ok],
                )
            )
        curve.append(
            {
                "wn_rad_s": r["wn_rad_s"],
                "peak_joint_speed_rad_s": r["peak_joint_speed_rad_s"],
                "youla_settling_time_s": r["settling_time_s"],
                "youla_overshoot_pct": r["overshoot_pct"],
                "ibvs_gain_same_peak": g,
                "ibvs_settling_time_s_same_peak": ts_ib,
            }
        )

    noise_gains = {"ibvs_equal_effort": g_eff, "ibvs_equal_settling": g_set}
    if best is not None:
        noise_gains["ibvs_best"] = best["gain"]
    noise = _noise(p, zeta_opt, {k: v for k, v in noise_gains.items() if v is not None})

    youla_best = best_row(wn_rows, max_os)
    metrics: dict[str, Any] = {
        "runs": runs,
        "max_stable_gain": max_stable,
        "min_unstable_gain": min(unstable_gains) if unstable_gains else None,
        "max_stable_gain_fine": max(fine_stable) if fine_stable else None,
        "min_unstable_gain_fine": min(fine_unstable) if fine_unstable else None,
        "theoretical_max_stable_gain": lim,
        "theoretical_oscillation_rad_s": w_lim,
        "youla_zeta_opt": zeta_opt,
        "youla_settling_time_s": youla_row["settling_time_s"],
        "youla_overshoot_pct": youla_row["overshoot_pct"],
        "youla_peak_joint_speed_rad_s": youla_row["peak_joint_speed_rad_s"],
        "ibvs_best_settling_time_s": best["settling_time_s"] if best else None,
        "ibvs_best_gain": best["gain"] if best else None,
        "ibvs_best_overshoot_pct": best["overshoot_pct"] if best else None,
        "ibvs_best_peak_joint_speed_rad_s": best["peak_joint_speed_rad_s"] if best else None,
        "ibvs_best_settling_any_overshoot_s": best_any["settling_time_s"],
        "ibvs_best_gain_any_overshoot": best_any["gain"],
        "ibvs_best_any_overshoot_pct": best_any["overshoot_pct"],
        "best_max_overshoot_pct": max_os,
        "equal_effort": eq_eff,
        "equal_settling": eq_set,
        "effort_curves": curve,
        "youla_wn_sweep": wn_rows,
        "youla_best_settling_time_s": youla_best["settling_time_s"] if youla_best else None,
        "youla_best_wn_rad_s": youla_best["wn_rad_s"] if youla_best else None,
        "ibvs_fine_sweep": [
            {
                k: r[k]
                for k in (
                    "gain",
                    "stable",
                    "overshoot_pct",
                    "settling_time_s",
                    "peak_joint_speed_rad_s",
                )
            }
            for r in fine_rows
        ],
        "interaction_variants": [
            {
                k: r[k]
                for k in (
                    "gain",
                    "interaction",
                    "stable",
                    "overshoot_pct",
                    "settling_time_s",
                    "peak_joint_speed_rad_s",
                )
            }
            for r in var_rows
        ],
        "noise_runs": noise["runs"],
        "same_noise_realization": noise["same_noise_realization"],
        "mode": tr_ib.mode,
        "noise_mode": noise["mode"],
        "effort_measure": "peak |dq_v/dt| (joint speed), rad/s",
        "dt_s": p["dt_s"],
        "seed": p["seed"],
    }
    metrics["verdict"] = verdict(metrics)
    figures = {
        "": plot_sweep(tr_ib, tr_ml, b_opt, runs, zeta_opt, p),
        "effort": plot_effort(fine_rows, wn_rows, zeta_rows, youla_row, zeta_opt, eq_eff),
    }
    return ScenarioResult(metrics, figures)


register(
    "ibvs-siso",
    "Classical IBVS vs the Youla design on the SISO camera arm (case 1)",
    PARAMS,
    paper="Sections 3 and 6.4 (Figure 16's case): the paper's claim about fast responses",
)(run)
