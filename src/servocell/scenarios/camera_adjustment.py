"""Section 6.4: the SISO camera-adjustment cases of Figures 16-19.

Each case runs, on the nonlinear camera model of Eq. 43:

- the model-linearization design (Figure 15) at the paper's damping ratios, and a
  sweep of zeta over 0.30, 0.35, ..., 2.00 in the same batched run, which gives
  ``zeta_opt`` (the shortest settling time among runs with overshoot <= 1 %);
- the feedback-linearization design (Figure 14);
- a noisy variant: a camera at ``frame_rate_hz`` with white feature noise,
  averaging M frames (sampled-data mode), over a grid of zeta and M.

Every run takes a :class:`~servocell.cell.stage_specs.CameraAdjustmentSpec` (a
cell's, or the registered cases' flat parameters through ``from_mapping``).
``latency_frames`` (the cell's ``camera.latency_frames``; 0 in the paper's cases)
delays every loop's measurement by that many frames of ``frame_rate_hz`` (the
camera's rate): the noise-free loops then see the image through a noise-free
camera sampling at that rate, the noisy variant through its averaging camera.

``fig16`` also writes the robustness figure ``fig16-margins`` of the linear design.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import control as ct
import numpy as np

from servocell import sim
from servocell.cell.scene import in_file_unit
from servocell.cell.stage_specs import CameraAdjustmentSpec
from servocell.control import youla
from servocell.loops.camera_siso import (
    CameraArm,
    ModelLinearizationDesign,
    averaged_model_linearization_diagram,
    feedback_linearization_diagram,
    model_linearization_controller,
    model_linearization_diagram,
)
from servocell.metrics import run_step_figures
from servocell.scenarios._plot import COLORS, figure, line_format
from servocell.scenarios.registry import ScenarioResult, register
from servocell.scenarios.siso_inner import SisoInner, spec_inner
from servocell.sim.trajectory import Trajectory

_DEG = np.pi / 180.0

COMMON: dict[str, Any] = {
    "fu_m": 2.8e-3,
    "angle_of_view_deg": 120.0,
    "tau_in_s": 0.01,
    "tau_out_s": 0.1,
    "wn_rad_s": 10.0,
    "target_m": 0.0,
    "horizon_s": 3.0,
    "dt_s": 5e-4,
    "output_dt_s": 1e-3,
    "zetas": [2.0, 1.5, 1.0, 0.7, 0.5, 0.3],
    "zeta_sweep": [round(0.30 + 0.05 * i, 2) for i in range(35)],
    "zeta_opt_max_overshoot_pct": 1.0,
    # noisy variant: per-frame feature noise (about 0.2 px at a 5.3 um pixel pitch)
    "frame_noise_m": 1e-6,
    "noise_frame_rate_hz": 100.0,
    "noise_frames": [1, 4, 16],
    "noise_zetas": [0.5, 1.0, 2.0],
    "noise_horizon_s": 4.0,
    "noise_window_s": 2.0,
    "seed": 20261213,
    # frames of processing between a frame and its measurement (the paper's: none)
    "latency_frames": 0,
}

CASES = {
    "fig16": {"phi_deg": 20.0, "d_deg": 0.0, "figure": 16},
    "fig17": {"phi_deg": 60.0, "d_deg": 0.0, "figure": 17},
    "fig18": {"phi_deg": 0.0, "d_deg": 5.0, "figure": 18},
    "fig19": {"phi_deg": 20.0, "d_deg": -60.0, "figure": 19},
}


def camera_arm(
    phi_rad: float,
    d_rad: float,
    fu_m: float,
    tau_in_s: float,
    angle_of_view_rad: float,
    n: int,
) -> CameraArm:
    """The SISO camera of Eq. 43 for ``n`` runs of one reference angle and disturbance.

    Parameters
    ----------
    phi_rad, d_rad : float
        The reference point's angle and the camera joint's disturbance, rad.
    fu_m : float
        Focal length, m.
    tau_in_s : float
        Inner-loop time constant, s.
    angle_of_view_rad : float
        Full angle of view, rad.
    n : int
        Runs of the batch.
    """
    return CameraArm(
        np.full(n, phi_rad),
        np.full(n, d_rad),
        fu=fu_m,
        tau_in_s=tau_in_s,
        angle_of_view=angle_of_view_rad,
    )


def mapping_arm(p: Mapping[str, Any], n: int) -> CameraArm:
    """:func:`camera_arm` of a registered scenario's flat parameters (degrees)."""
    return camera_arm(
        p["phi_deg"] * _DEG,
        p["d_deg"] * _DEG,
        p["fu_m"],
        p["tau_in_s"],
        p["angle_of_view_deg"] * _DEG,
        n,
    )


def _arm(s: CameraAdjustmentSpec, n: int) -> CameraArm:
    return camera_arm(s.phi_rad, s.d_rad, s.fu_m, s.tau_in_s, s.angle_of_view_rad, n)


def camera_run_metrics(traj: Trajectory, b: int, target: float) -> dict[str, Any]:
    figures, final_error, stable = run_step_figures(
        traj.t, traj.outputs["u"][b], target, traj.stable[b]
    )
    return {
        **figures,
        "final_error_m": final_error,
        "stable": stable,
        "left_view": bool(np.any(traj.outputs["in_view"][b][traj.valid()[b]] < 0.5)) or not stable,
        "diverged_at_s": None if stable else float(traj.diverged_at[b]),
    }


def best_zeta(sweep: list[dict[str, Any]], max_overshoot: float) -> float | None:
    ok = [r for r in sweep if r["stable"] and r["settled"] and r["overshoot_pct"] <= max_overshoot]
    return min(ok, key=lambda r: r["settling_time_s"])["zeta"] if ok else None


def run_case(s: CameraAdjustmentSpec, scenario_id: str) -> ScenarioResult:
    """Run one of the four cases, or a cell's stage, on its spec.

    The registered cases' spec is :meth:`CameraAdjustmentSpec.from_mapping` of the
    parameters of ``CASES`` merged into ``COMMON`` (the paper's degrees).

    ``s.inner_loop = "joint"`` runs every loop over the camera robot's joint 1
    (:mod:`servocell.scenarios.siso_inner`) instead of the designed ``T_in``.
    """
    inner = spec_inner(s)
    zetas = list(s.zetas) + list(s.zeta_sweep)
    ml = ModelLinearizationDesign(_arm(s, len(zetas)), s.wn_rad_s, np.array(zetas), s.target_m)
    latency, rate = s.latency_frames, s.frame_rate_hz
    if latency:  # a noise-free camera at the frame rate, its image `latency` frames late
        loop = averaged_model_linearization_diagram(
            ml, rate, 1, 0.0, inner=inner.diagram(), latency=latency
        )
    else:  # the paper's continuous measurement
        loop = model_linearization_diagram(ml, inner.diagram())
    timing = {"output_dt": s.output_dt_s, "seed": s.seed if latency else None}
    t_ml = sim.simulate(loop, s.horizon_s, s.dt_s, **timing)
    fl = feedback_linearization_diagram(
        _arm(s, 1),
        s.tau_out_s,
        s.target_m,
        inner=inner.diagram(),
        frame_rate=rate,
        latency=latency,
    )
    t_fl = sim.simulate(fl, s.horizon_s, s.dt_s, **timing)

    phi_deg, d_deg = _degrees(s)
    label = {"phi_deg": phi_deg, "d_deg": d_deg}
    runs = [
        {
            "method": "model_linearization",
            "zeta": z,
            **label,
            **camera_run_metrics(t_ml, b, s.target_m),
        }
        for b, z in enumerate(s.zetas)
    ]
    runs.append(
        {
            "method": "feedback_linearization",
            "zeta": None,
            **label,
            **camera_run_metrics(t_fl, 0, s.target_m),
        }
    )
    n0 = len(s.zetas)
    sweep = [
        {"zeta": z, **camera_run_metrics(t_ml, n0 + i, s.target_m)}
        for i, z in enumerate(s.zeta_sweep)
    ]
    noise = _noise_variant(s, inner)
    metrics: dict[str, Any] = {
        "runs": runs,
        "zeta_opt": best_zeta(sweep, s.zeta_opt_max_overshoot_pct),
        "zeta_sweep": [
            {k: r[k] for k in ("zeta", "overshoot_pct", "settling_time_s", "stable")}
            for r in sweep
        ],
        "noise_runs": noise["runs"],
        "mode": t_ml.mode,
        "noise_mode": "sampled",
        "dt_s": s.dt_s,
    }
    if inner.kind != "designed":  # the registered cases keep their metrics' keys
        metrics["inner_loop"] = {**inner.describe(), "engine": t_ml.engine}
    if latency:
        metrics["latency_frames"] = latency
        metrics["latency_s"] = latency / rate
    figures = {"": _plot_case(t_ml, t_fl, s), "noise": noise["figure"]}
    if scenario_id in ("fig16", "fig17"):
        figures["zeta"] = _plot_zeta(sweep, metrics["zeta_opt"], s)
    if scenario_id == "fig16":
        margins, fig = _margins(s)
        metrics["margins"] = margins
        figures["margins"] = fig
    return ScenarioResult(metrics, figures)


def _noise_variant(s: CameraAdjustmentSpec, inner: SisoInner) -> dict[str, Any]:
    """Noisy runs beside noise-free twins (same sampling and latency) in one batch.

    The std of the noisy run minus its twin over the last window is the noise-induced
    fluctuation alone, free of whatever transient the step leaves.
    """
    grid = [(z, m) for m in s.noise_study_frames for z in s.noise_zetas]
    n = len(grid)
    zetas = np.array([g[0] for g in grid] * 2)
    frames = np.array([g[1] for g in grid] * 2, dtype=float)
    frame_noise_m = np.r_[np.full(n, s.frame_noise_m), np.zeros(n)]
    loop = ModelLinearizationDesign(_arm(s, 2 * n), s.wn_rad_s, zetas, s.target_m)
    cam = averaged_model_linearization_diagram(
        loop,
        s.frame_rate_hz,
        frames,
        frame_noise_m,
        inner=inner.diagram(),
        latency=s.latency_frames,
    )
    # one stream per run (the noise-free twins draw too, scaled by frame_noise_m = 0)
    seeds = np.random.SeedSequence(s.seed).generate_state(2 * n).astype(np.int64)
    traj = sim.simulate(cam, s.noise_horizon_s, s.dt_s, output_dt=s.output_dt_s, seed=seeds)
    window = traj.t >= s.noise_horizon_s - s.noise_window_s
    u = traj.outputs["u"]
    runs = []
    for b, (z, m) in enumerate(grid):
        clean = camera_run_metrics(traj, n + b, s.target_m)
        stable = bool(traj.stable[b]) and clean["stable"]
        left = (
            bool(np.any(traj.outputs["in_view"][b][traj.valid()[b]] < 0.5)) or clean["left_view"]
        )
        ok = stable and not left
        runs.append(
            {
                "zeta": z,
                "frames": m,
                "frame_noise_m": s.frame_noise_m,
                "frame_rate_hz": s.frame_rate_hz,
                "measurement_std_m": s.frame_noise_m / np.sqrt(m),
                "averaging_latency_s": m / (2.0 * s.frame_rate_hz),
                "steady_std_m": float(np.std(u[b, window] - u[n + b, window])) if ok else None,
                "noise_free_settled": clean["settled"],
                "noise_free_overshoot_pct": clean["overshoot_pct"],
                "noise_free_settling_time_s": clean["settling_time_s"],
                "stable": stable,
                "left_view": left,
                "seed": s.seed,
            }
        )
    fig, ax = figure(1, height=3.0)
    for i, m in enumerate(s.noise_study_frames):
        rows = [r for r in runs if r["frames"] == m and r["steady_std_m"] is not None]
        std_um = s.frame_noise_m / np.sqrt(m) * 1e6
        fmt, color = line_format(i)
        ax[0].plot(
            [r["zeta"] for r in rows],
            [r["steady_std_m"] * 1e6 for r in rows],
            fmt,
            color=color,
            label=f"M = {m} (measurement std {std_um:.2f} um)",
        )
    ax[0].set_xlabel("zeta")
    ax[0].set_ylabel("steady-state std of u_R (um)")
    ax[0].set_title(
        f"noisy camera: {s.frame_rate_hz:g} Hz frames, average of M (sampled-data)",
        fontsize=9,
    )
    ax[0].legend(fontsize=7)
    ax[0].grid(alpha=0.3)
    fig.tight_layout()
    return {"runs": runs, "figure": fig}


def _degrees(s: CameraAdjustmentSpec) -> tuple[float, float]:
    """phi and d in degrees, as the metrics and the titles give them (the file's values)."""
    return in_file_unit(s.phi_rad, "deg"), in_file_unit(s.d_rad, "deg")


def _label(s: CameraAdjustmentSpec) -> str:
    fig = s.figure
    return f"Figure {fig}" if isinstance(fig, int) else str(fig)


def _plot_case(t_ml: Trajectory, t_fl: Trajectory, s: CameraAdjustmentSpec):
    fig, ax = figure(1, height=3.6)
    a = ax[0]
    for b, z in enumerate(s.zetas):
        valid = t_ml.valid()[b]
        a.plot(
            t_ml.t[valid],
            t_ml.outputs["u"][b, valid] * 1e3,
            color=COLORS[b],
            label=f"zeta = {z:g}",
        )
    valid = t_fl.valid()[0]
    fl_label = "feedback linearization"
    if not t_fl.stable[0]:
        fl_label += f" (unstable, diverged at {t_fl.diverged_at[0]:.3f} s)"
    a.plot(t_fl.t[valid], t_fl.outputs["u"][0, valid] * 1e3, "k--", label=fl_label)
    a.axhline(s.target_m * 1e3, color="k", lw=0.6)
    a.set_xlabel("time (s)")
    a.set_ylabel("u_R (mm on the image plane)")
    u0 = t_ml.outputs["u"][0, 0]
    span = max(abs(u0), 1e-6) * 1e3
    a.set_ylim(-1.6 * span, 1.6 * span)
    phi_deg, d_deg = _degrees(s)
    a.set_title(f"{_label(s)}: phi = {phi_deg:g} deg, d = {d_deg:g} deg", fontsize=9)
    a.legend(fontsize=7, ncol=2)
    a.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _plot_zeta(sweep, zeta_opt, s: CameraAdjustmentSpec):
    fig, ax = figure(2, height=2.4)
    z = [r["zeta"] for r in sweep]
    ax[0].plot(
        z,
        [r["settling_time_s"] if r["settling_time_s"] is not None else np.nan for r in sweep],
        "o-",
        ms=3,
    )
    ax[0].set_ylabel("settling time (s)")
    ax[1].plot(
        z,
        [r["overshoot_pct"] if r["overshoot_pct"] is not None else np.nan for r in sweep],
        "o-",
        ms=3,
    )
    ax[1].axhline(s.zeta_opt_max_overshoot_pct, color="k", lw=0.6, ls="--")
    ax[1].set_ylabel("overshoot (%)")
    ax[1].set_xlabel("zeta")
    for a in ax:
        if zeta_opt is not None:
            a.axvline(zeta_opt, color="r", lw=0.8, label=f"zeta_opt = {zeta_opt:g}")
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=7)
    ax[0].set_title(f"{_label(s)}: zeta sweep (model linearization)", fontsize=9)
    fig.tight_layout()
    return fig


def _margins(s: CameraAdjustmentSpec) -> tuple[dict[str, Any], Any]:
    """Margins of the linear design at zeta = 1, and robust stability over the camera gain."""
    phi = s.phi_rad
    C1 = youla.camera_linearization_gain(s.fu_m, phi)
    G = model_linearization_controller(C1, s.tau_in_s, s.wn_rad_s, 1.0)
    P = youla.camera_linearized_plant(C1, s.tau_in_s)
    L = G * P
    gm, pm, _sm, _w_phase, w_gain, _w_sm = ct.stability_margins(L)
    w = np.logspace(-1, 4, 2000)
    S = 1 / (1 + L)
    T = L / (1 + L)
    S_peak = float(np.max(np.abs(S(1j * w))))
    T_peak = float(np.max(np.abs(T(1j * w))))
    # the true local gain fu / cos^2(theta) over the field of view, relative to C1
    half = s.angle_of_view_rad / 2
    k_min, k_max = np.cos(phi) ** 2, np.cos(phi) ** 2 / np.cos(half) ** 2
    ks = np.linspace(k_min, k_max, 200)
    max_pole = [float(np.max(ct.feedback(k * L, 1).poles().real)) for k in ks]
    margins = {
        "zeta": 1.0,
        "gain_margin": None if not np.isfinite(gm) else float(gm),
        "phase_margin_deg": float(pm),
        "gain_crossover_rad_s": None if not np.isfinite(w_gain) else float(w_gain),
        "peak_sensitivity": S_peak,
        "peak_complementary_sensitivity": T_peak,
        "camera_gain_ratio_range": [float(k_min), float(k_max)],
        "robustly_stable_over_view": bool(max(max_pole) < 0),
        "largest_closed_loop_pole_real": float(max(max_pole)),
    }
    fig, ax = figure(3, height=2.6)
    mag, phase, om = ct.frequency_response(L, w).magnitude, ct.frequency_response(L, w).phase, w
    ax[0].loglog(om, np.squeeze(mag))
    ax[0].axhline(1.0, color="k", lw=0.6)
    ax[0].set_ylabel("|L(jw)|")
    ax[0].set_title(
        f"linear design, phi = {_degrees(s)[0]:g} deg, zeta = 1: PM = {pm:.1f} deg, "
        f"|S|max = {S_peak:.2f}, |T|max = {T_peak:.2f}",
        fontsize=9,
    )
    ax[1].semilogx(om, np.degrees(np.unwrap(np.squeeze(phase))))
    ax[1].set_ylabel("phase L (deg)")
    ax[1].set_xlabel("w (rad/s)")
    resp = np.squeeze(L(1j * w))
    ax[2].plot(resp.real, resp.imag, label="L(jw)")
    ax[2].plot(resp.real, -resp.imag, ":", color=COLORS[0])
    ax[2].plot([-1], [0], "rx", label="-1")
    ax[2].set_xlim(-3, 1)
    ax[2].set_ylim(-3, 3)
    ax[2].set_xlabel("Re")
    ax[2].set_ylabel("Im")
    verdict = "stable throughout" if margins["robustly_stable_over_view"] else "NOT stable"
    ax[2].set_title(
        f"Nyquist; gain fu/cos^2 over the view = [{k_min:.2f}, {k_max:.2f}] x C1: {verdict}",
        fontsize=9,
    )
    ax[2].legend(fontsize=7)
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    return margins, fig


def _make(case_id: str, case: dict[str, Any]) -> None:
    params = {**COMMON, **case}

    def run(p: Mapping[str, Any]) -> ScenarioResult:
        return run_case(CameraAdjustmentSpec.from_mapping(p), case_id)

    register(
        case_id,
        f"Camera adjustment, case: phi = {case['phi_deg']:g} deg, d = {case['d_deg']:g} deg",
        params,
        paper=f"Section 6.4, Figure {case['figure']}",
    )(run)


for _id, _case in CASES.items():
    _make(_id, _case)
