"""``fig16-hil``: camera adjustment case 1 with the image path in the loop (Figure 9).

Case 1 of Section 6.4 (phi = 20 deg, d = 0, fu = 2.8 mm, 120 deg, tau_in_s = 0.01 s,
wn = 10 rad/s), model-linearization design at zeta = 1 and at fig16's zeta_opt
(0.8), with three interchangeable camera models driving the *same* controller:

- ``math``: the mathematical camera ``u = fu tan(phi + q_vf)`` (Eq. 43), continuous
  mode, as in Figure 16;
- ``math_noisy``: the math model sampled at the frame rate with white feature noise
  of the HIL sensor's predicted centroid std per frame
  (:meth:`~servocell.imaging.hil.HILCamera.feature_std`, from
  :func:`~servocell.imaging.averaging.centroid_std`), averaged over M frames and
  held (sampled-data,
  :func:`~servocell.loops.camera_siso.averaged_model_linearization_diagram`);
- ``hil``: the hardware-in-the-loop sensor
  (:func:`~servocell.loops.camera_hil.hil_model_linearization_diagram`, the
  measurement block :class:`~servocell.loops.camera_hil.HILMeasurement`): every frame is
  rendered at the arm's pose (640 x 480 sensor, 120 deg, read out through a
  160 x 120 window around the prediction while tracking), made noisy (sigma grey
  levels, 8-bit), M frames averaged, the marker found by ``find_markers`` and its
  centroid converted to ``u``. Sampled-data at the same frame rate.

All three are the same cascade (:func:`servocell.loops.cascade`: ``T_in``, the
Youla outer controller) with a different measurement block; the two sampled ones
draw their noise from each run's own stream (``seed`` -> one seed per run).

Each run reports the step metrics of the true feature ``u`` and the steady-state
mean (bias) and std of the estimate error (published estimate minus the true
projection, which only this evaluation reads) over the last ``steady_window_s``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from servocell import sim
from servocell.imaging.hil import HILCamera, siso_camera
from servocell.loops.camera_hil import hil_model_linearization_diagram
from servocell.loops.camera_siso import (
    ModelLinearizationDesign,
    averaged_model_linearization_diagram,
    model_linearization_diagram,
)
from servocell.scenarios._plot import COLORS, figure
from servocell.scenarios.camera_adjustment import CASES, COMMON, camera_run_metrics, mapping_arm
from servocell.scenarios.registry import ScenarioResult, register
from servocell.sim.trajectory import Trajectory

_DEG = math.pi / 180.0

PARAMS: dict[str, Any] = {
    "phi_deg": CASES["fig16"]["phi_deg"],
    "d_deg": CASES["fig16"]["d_deg"],
    "fu_m": COMMON["fu_m"],
    "angle_of_view_deg": COMMON["angle_of_view_deg"],
    "tau_in_s": COMMON["tau_in_s"],
    "wn_rad_s": COMMON["wn_rad_s"],
    "target_m": COMMON["target_m"],
    # zeta = 1 and fig16's zeta_opt (shortest settling with overshoot <= 1 %)
    "zetas": [1.0, 0.8],
    "frames": [1, 4],
    "frame_rate_hz": 100.0,
    "sigma_grey": 4.0,
    "sensor_px": [640, 480],
    "readout_px": [160, 120],
    "marker_distance_m": 1.0,
    "marker_radius_m": 0.025,
    "horizon_s": 3.0,
    "dt_s": 5e-4,
    "output_dt_s": 1e-3,
    "steady_window_s": 1.5,
    "seed": 20261213,
}


def _sensor(p: Mapping[str, Any]) -> HILCamera:
    return HILCamera(
        siso_camera(p["fu_m"], p["angle_of_view_deg"] * _DEG, tuple(p["sensor_px"])),
        sigma_grey=p["sigma_grey"],
        distance_m=p["marker_distance_m"],
        marker_radius_m=p["marker_radius_m"],
        readout_px=None if p["readout_px"] is None else tuple(p["readout_px"]),
    )


def _estimate_error(
    traj: Trajectory, b: int, p: Mapping[str, Any], pitch: float
) -> dict[str, Any]:
    window = traj.t >= p["horizon_s"] - p["steady_window_s"] - 1e-12
    if "measured" not in traj.outputs:  # the math model measures the truth
        return {
            "estimate_error_mean_m": 0.0,
            "estimate_error_std_m": 0.0,
            "estimate_error_mean_px": 0.0,
            "estimate_error_std_px": 0.0,
        }
    err = traj.outputs["measured"][b, window] - traj.outputs["u"][b, window]
    mean, std = float(np.mean(err)), float(np.std(err))
    return {
        "estimate_error_mean_m": mean,
        "estimate_error_std_m": std,
        "estimate_error_mean_px": mean / pitch,
        "estimate_error_std_px": std / pitch,
    }


def run(p: Mapping[str, Any]) -> ScenarioResult:
    """Run the math, math_noisy and hil camera models side by side."""
    sensor = _sensor(p)
    pitch = sensor.pixel_pitch
    phi = p["phi_deg"] * _DEG
    zetas = [float(z) for z in p["zetas"]]
    grid = [(z, int(m)) for z in zetas for m in p["frames"]]
    n = len(grid)
    step = {"dt": p["dt_s"], "output_dt": p["output_dt_s"]}
    target = p["target_m"]

    # math: continuous (Figure 16's mode)
    ml = ModelLinearizationDesign(
        mapping_arm(p, len(zetas)), p["wn_rad_s"], np.array(zetas), target
    )
    t_math = sim.simulate(model_linearization_diagram(ml), p["horizon_s"], **step)

    # per-frame feature std of the sensor at the target pose (u = target), m
    q_target = math.atan(target / p["fu_m"]) - phi
    frame_std_m = sensor.feature_std(phi, q_target, 1)
    g_z = np.array([g[0] for g in grid])
    g_m = np.array([g[1] for g in grid], dtype=float)
    # one stream per run, the same seeds for both sampled cameras (their blocks
    # draw different streams from them)
    seeds = np.random.SeedSequence(p["seed"]).generate_state(n).astype(np.int64)

    # math_noisy: sampled, same frame rate, equivalent feature noise
    loop_n = ModelLinearizationDesign(mapping_arm(p, n), p["wn_rad_s"], g_z, target)
    noisy = averaged_model_linearization_diagram(loop_n, p["frame_rate_hz"], g_m, frame_std_m)
    t_noisy = sim.simulate(noisy, p["horizon_s"], **step, seed=seeds)

    # hil: the image path in the loop
    loop_h = ModelLinearizationDesign(mapping_arm(p, n), p["wn_rad_s"], g_z, target)
    hil = hil_model_linearization_diagram(loop_h, sensor, p["frame_rate_hz"], g_m)
    start = time.perf_counter()
    t_hil = sim.simulate(hil, p["horizon_s"], **step, seed=seeds)
    hil_wall = time.perf_counter() - start

    runs: list[dict[str, Any]] = []
    for b, z in enumerate(zetas):
        runs.append(
            {
                "camera": "math",
                "zeta": z,
                "frames": None,
                "frame_rate_hz": None,
                "sigma_grey": None,
                "mode": t_math.mode,
                **camera_run_metrics(t_math, b, target),
                **_estimate_error(t_math, b, p, pitch),
                "predicted_std_m": 0.0,
            }
        )
    for name, traj in (("math_noisy", t_noisy), ("hil", t_hil)):
        for b, (z, m) in enumerate(grid):
            row = {
                "camera": name,
                "zeta": z,
                "frames": m,
                "frame_rate_hz": p["frame_rate_hz"],
                "sigma_grey": p["sigma_grey"],
                "mode": traj.mode,
                **camera_run_metrics(traj, b, target),
                **_estimate_error(traj, b, p, pitch),
                "predicted_std_m": frame_std_m / math.sqrt(m),
                # mean age of the held estimate: the averaged frames' centre is
                # (M - 1)/2 frames before publication, then it is held M frames
                "mean_measurement_delay_s": (2 * m - 1) / (2.0 * p["frame_rate_hz"]),
                "seed": p["seed"],
            }
            if name == "hil":
                row["marker_lost"] = bool(np.any(traj.outputs["lost"][b] > 0.5))
                row["sigma_est_grey"] = float(traj.outputs["sigma_est"][b, 0])
            runs.append(row)

    cam_px = sensor.pixel
    metrics: dict[str, Any] = {
        "runs": runs,
        "phi_deg": p["phi_deg"],
        "d_deg": p["d_deg"],
        "sensor": {
            "image_size_px": list(sensor.sensor_size),
            "readout_px": None if sensor.readout_px is None else list(sensor.readout_px),
            "fu_px": cam_px.fu,
            "pixel_pitch_m": pitch,
            "marker_distance_m": sensor.distance_m,
            "marker_radius_m": sensor.marker_radius_m,
            "marker_radius_px": cam_px.fu * sensor.tan_alpha,
            "frame_rate_hz": p["frame_rate_hz"],
            "sigma_grey": p["sigma_grey"],
            "bits": sensor.bits,
            "frame_feature_std_m": frame_std_m,
            "frame_feature_std_px": frame_std_m / pitch,
        },
        "modes": {"math": t_math.mode, "math_noisy": t_noisy.mode, "hil": t_hil.mode},
        "dt_s": p["dt_s"],
        "hil_frames_rendered": int(n * (round(p["horizon_s"] * p["frame_rate_hz"]) + 1)),
        "hil_wall_time_s": hil_wall,
        "seed": p["seed"],
    }
    return ScenarioResult(
        metrics,
        {
            "": _plot(t_math, t_noisy, t_hil, zetas, grid, p),
            "error": _plot_error(t_noisy, t_hil, grid, p, pitch),
        },
    )


def _plot(t_math, t_noisy, t_hil, zetas, grid, p):
    fig, ax = figure(len(zetas), height=3.0)
    for i, z in enumerate(zetas):
        a = ax[i]
        b0 = zetas.index(z)
        a.plot(t_math.t, t_math.outputs["u"][b0] * 1e6, "k-", lw=1.6, label="math (continuous)")
        for b, (zz, m) in enumerate(grid):
            if zz != z:
                continue
            k = list(p["frames"]).index(m)
            a.plot(
                t_noisy.t,
                t_noisy.outputs["u"][b] * 1e6,
                "--",
                color=COLORS[2 * k + 1],
                label=f"math + feature noise, M = {m} (sampled)",
            )
            a.plot(
                t_hil.t,
                t_hil.outputs["u"][b] * 1e6,
                "-",
                color=COLORS[2 * k],
                lw=0.9,
                label=f"HIL image path, M = {m} (sampled)",
            )
        a.axhline(p["target_m"] * 1e6, color="k", lw=0.5)
        a.set_ylabel("u_R (um on the image plane)")
        a.set_title(
            f"fig16-hil: phi = {p['phi_deg']:g} deg, zeta = {z:g}; "
            f"{p['frame_rate_hz']:g} Hz frames, sigma = {p['sigma_grey']:g} grey levels",
            fontsize=9,
        )
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    ax[-1].set_xlabel("time (s)")
    fig.tight_layout()
    return fig


def _plot_error(t_noisy, t_hil, grid, p, pitch):
    """Estimate error at the first zeta: whole run (hold lag) and the steady window."""
    fig, ax = figure(2, height=2.6)
    z0 = grid[0][0]
    late = t_hil.t >= p["horizon_s"] - p["steady_window_s"] - 1e-12
    for b, (z, m) in enumerate(grid):
        if z != z0:
            continue
        k = list(p["frames"]).index(m)
        for traj, style, name in ((t_noisy, "--", "math + noise"), (t_hil, "-", "HIL")):
            err = (traj.outputs["measured"][b] - traj.outputs["u"][b]) / pitch
            color = COLORS[2 * k + (name != "HIL")]
            label = f"{name}, M = {m}"
            ax[0].plot(traj.t, err, style, lw=0.8, color=color, label=label)
            ax[1].plot(traj.t[late], err[late], style, lw=0.8, color=color, label=label)
    ax[0].set_title(
        f"feature estimate error at zeta = {z0:g}: the whole run (sample-and-hold and "
        "averaging lag while moving)",
        fontsize=9,
    )
    ax[1].set_title("steady-state window (noise only)", fontsize=9)
    for a in ax:
        a.set_ylabel("estimate - true u (px)")
        a.grid(alpha=0.3)
        a.legend(fontsize=7, ncol=2)
    ax[1].set_xlabel("time (s)")
    fig.tight_layout()
    return fig


register(
    "fig16-hil",
    "Camera adjustment case 1 with the hardware-in-the-loop camera (image path in the loop)",
    PARAMS,
    paper="Section 4.5, Figure 9; Section 6.4, Figure 16",
)(run)
