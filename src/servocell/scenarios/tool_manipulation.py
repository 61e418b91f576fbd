"""Section 7.3: tool manipulation, Figures 23-26.

Scenario 1 (``fig23``, which also writes ``fig23-fig24``): camera at q_v = -5 deg,
joint disturbance -10 deg; the tool is in view throughout. Scenario 2 (``fig25``,
also ``fig25-fig26``): q_v = -65 deg, disturbance +15 deg; the tool starts out of
view and is steered by the model estimate until it enters the view. The paper
does not state the target: we use 50 deg, as its Scenario 2 text does.

Every scenario runs the three controllers of :mod:`servocell.loops.tool_siso` at
the paper's damping ratios, one batched (compiled) simulation per controller;
``fig25`` adds a noisy variant (the averaging camera
:class:`~servocell.loops.camera_measurement.CameraMeasurement`, block means,
sampled-data) to test the paper's argument that feedforward compensates the time
the camera needs for its pictures.

``latency_frames`` (the cell's ``camera.latency_frames``; 0 in the paper's
scenarios) delays every loop's measurement by that many frames of
``frame_rate_hz`` (the camera's rate): the noise-free loops then see the tip
through a noise-free camera at that rate, the noisy variant through its averaging
camera; the switching controller's disturbance estimate is kept slower than the
whole measurement latency (:func:`measurement_latency_s`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from servocell import sim
from servocell.cell.scene import in_file_unit
from servocell.cell.stage_specs import ToolManipulationSpec
from servocell.loops.camera_measurement import CameraMeasurement
from servocell.loops.tool_siso import ToolCell, tool_loop, visible_intervals
from servocell.metrics import run_step_figures
from servocell.scenarios._plot import COLORS, figure
from servocell.scenarios.registry import ScenarioResult, register
from servocell.scenarios.siso_inner import SisoInner, spec_inner
from servocell.sim.trajectory import Trajectory

_DEG = np.pi / 180.0

COMMON: dict[str, Any] = {
    "fu_m": 2.8e-3,
    "angle_of_view_deg": 120.0,
    "L_m": 1.0,
    "L_t_m": 0.135,
    "tau_in_s": 0.01,
    "wn_rad_s": 10.0,
    "q_m0_deg": 0.0,
    "target_deg": 50.0,
    "zetas": [2.0, 1.5, 1.0, 0.7],
    "controllers": ["feedforward_feedback", "feedback_only", "switching"],
    "blend_time_s": 0.05,
    "observer_time_s": 0.005,
    "horizon_s": 2.0,
    "dt_s": 5e-4,
    "output_dt_s": 1e-3,
    # frames of processing between a frame and its measurement (the paper's: none)
    "latency_frames": 0,
}

SCENARIOS = {
    "fig23": {"q_v_deg": -5.0, "d_deg": -10.0, "figures": (23, 24), "noise": False},
    "fig25": {"q_v_deg": -65.0, "d_deg": 15.0, "figures": (25, 26), "noise": True},
}

NOISE: dict[str, Any] = {
    "frame_noise_m": 1e-6,
    "noise_frame_rate_hz": 50.0,
    "noise_frames": [1, 4, 16],
    "noise_zeta": 1.0,
    "noise_horizon_s": 3.0,
    "seed": 20261213,
}


def _cell(s: ToolManipulationSpec, n: int) -> ToolCell:
    return ToolCell(
        s.q_v_rad,
        np.full(n, s.d_rad),
        s.target_rad,
        fu=s.fu_m,
        L=s.L_m,
        L_t=s.L_t_m,
        tau_in_s=s.tau_in_s,
        angle_of_view=s.angle_of_view_rad,
        q_m0=s.q_m0_rad,
    )


def measurement_latency_s(frames, frame_rate_hz: float, latency_frames: int):
    """Mean age of a measurement, s: the averaging (``M / 2`` frames) plus the processing.

    The switching controller's disturbance observer must be slower than it (a
    stale measurement of a moving tool estimates the wrong disturbance): its time
    constant is at least four times this.
    """
    return np.asarray(frames, dtype=float) / (2 * frame_rate_hz) + latency_frames / frame_rate_hz


def _observer_time(s: ToolManipulationSpec, frames) -> np.ndarray:
    """The observer's time constant for runs averaging ``frames`` frames, s."""
    age = measurement_latency_s(frames, s.frame_rate_hz, s.latency_frames)
    return np.maximum(s.observer_time_s, 4 * age)


def _delayed_camera(s: ToolManipulationSpec, runs: int) -> CameraMeasurement | None:
    """A noise-free camera publishing ``latency_frames`` late (None without latency)."""
    if not s.latency_frames:
        return None
    return CameraMeasurement(
        s.frame_rate_hz,
        np.ones(runs),
        np.zeros(runs),
        latency=s.latency_frames,
        name="frames",
    )


def _metrics(traj: Trajectory, b: int, target: float, output_dt: float) -> dict[str, Any]:
    figures, final_error, stable = run_step_figures(
        traj.t, traj.outputs["q_mf"][b], target, traj.stable[b]
    )
    return {
        **figures,
        "final_error_deg": None if final_error is None else final_error / _DEG,
        "stable": stable,
        "time_out_of_view_s": float(np.sum(traj.outputs["in_view"][b] < 0.5) * output_dt),
    }


def _by_controller(
    s: ToolManipulationSpec, controllers: list[str], build, horizon: float, seeds=None
) -> list[tuple[Trajectory, int]]:
    """Each run's (trajectory, index): one simulation per loop structure.

    The controllers with a fixed feedforward share one diagram (their runs differ in
    parameters only); the switching controller has its own blocks. ``build(names,
    idx)`` gives the loop of the runs ``idx`` (their controllers ``names``);
    ``seeds`` (one per run) go with their runs.
    """
    where: list[tuple[Trajectory, int] | None] = [None] * len(controllers)
    kinds = [c == "switching" for c in controllers]
    for kind in dict.fromkeys(kinds):
        idx = [i for i, k in enumerate(kinds) if k == kind]
        seed = None if seeds is None else seeds[idx]
        loop = build([controllers[i] for i in idx], idx)
        traj = sim.simulate(loop, horizon, s.dt_s, output_dt=s.output_dt_s, seed=seed)
        for b, i in enumerate(idx):
            where[i] = (traj, b)
    return where  # type: ignore[return-value]


def run_tool(s: ToolManipulationSpec, scenario_id: str) -> ScenarioResult:
    """Run one tool-manipulation scenario, or a cell's stage, on its spec.

    The registered scenarios' spec is :meth:`ToolManipulationSpec.from_mapping` of
    ``SCENARIOS`` merged into ``COMMON`` and ``NOISE`` (the paper's degrees).

    ``s.inner_loop = "joint"`` runs every loop over the tool robot's joint 1
    (:mod:`servocell.scenarios.siso_inner`) instead of the designed ``T_in``.
    """
    grid = [(c, z) for c in s.controllers for z in s.zetas]
    inner = spec_inner(s)

    latency = s.latency_frames

    def build(c, idx):
        return tool_loop(
            _cell(s, len(idx)),
            s.wn_rad_s,
            np.array([grid[i][1] for i in idx]),
            c,
            blend_time=s.blend_time_s,
            observer_time=_observer_time(s, 1) if latency else s.observer_time_s,
            camera=_delayed_camera(s, len(idx)),
            inner=inner.diagram(),
        )

    seeds = np.full(len(grid), s.seed, dtype=np.int64) if latency else None
    where = _by_controller(s, [g[0] for g in grid], build, s.horizon_s, seeds)
    target = s.target_rad
    runs = [
        {"controller": c, "zeta": z, **_metrics(*where[i], target, s.output_dt_s)}
        for i, (c, z) in enumerate(grid)
    ]
    intervals = visible_intervals(s.q_v_rad, s.angle_of_view_rad, s.L_m, s.L_t_m)
    metrics: dict[str, Any] = {
        "runs": runs,
        "visibility_interval_deg": [[a / _DEG, b / _DEG] for a, b in intervals],
        "target_deg": in_file_unit(s.target_rad, "deg"),
        "target_note": "the paper does not state Scenario 1's target; 50 deg as in Scenario 2",
        "mode": where[0][0].mode,
        "dt_s": s.dt_s,
    }
    if inner.kind != "designed":  # the registered scenarios keep their metrics' keys
        metrics["inner_loop"] = {**inner.describe(), "engine": where[0][0].engine}
    if latency:
        metrics["latency_frames"] = latency
        metrics["latency_s"] = latency / s.frame_rate_hz
    fig_q, fig_x = _plot(where, grid, s)
    second = s.figures[1]
    figures = {"": fig_q, f"fig{second}" if isinstance(second, int) else str(second): fig_x}
    if s.noise:
        noise = _noise(s, inner)
        metrics["noise_runs"] = noise["runs"]
        metrics["noise_mode"] = "sampled"
        figures["noise"] = noise["figure"]
    return ScenarioResult(metrics, figures)


def _plot(where: list[tuple[Trajectory, int]], grid, s: ToolManipulationSpec):
    styles = {"feedforward_feedback": "-", "feedback_only": "--", "switching": ":"}
    figs = []
    for key, scale, ylabel, fig_no in (
        ("q_mf", 1 / _DEG, "tool angle q_mf (deg)", s.figures[0]),
        ("p_tx", 1.0, "tool tip X, P_TX (m)", s.figures[1]),
    ):
        fig, ax = figure(1, height=3.6)
        for (traj, b), (c, z) in zip(where, grid, strict=True):
            color = COLORS[s.zetas.index(z) % len(COLORS)]
            label = f"{c}, zeta = {z:g}"
            ax[0].plot(
                traj.t, traj.outputs[key][b] * scale, linestyle=styles[c], color=color, label=label
            )
        if key == "q_mf":
            ax[0].axhline(in_file_unit(s.target_rad, "deg"), color="k", lw=0.6)
        ax[0].set_xlabel("time (s)")
        ax[0].set_ylabel(ylabel)
        ax[0].set_title(
            f"{_figure_label(fig_no)}: q_v = {in_file_unit(s.q_v_rad, 'deg'):g} deg, "
            f"d = {in_file_unit(s.d_rad, 'deg'):g} deg "
            "(solid ff+fb, dashed fb only, dotted switching)",
            fontsize=9,
        )
        ax[0].legend(fontsize=6, ncol=3)
        ax[0].grid(alpha=0.3)
        fig.tight_layout()
        figs.append(fig)
    return figs


def _figure_label(fig_no: int | str) -> str:
    return f"Figure {fig_no}" if isinstance(fig_no, int) else str(fig_no)


def _noise(s: ToolManipulationSpec, inner: SisoInner) -> dict[str, Any]:
    grid = [(c, m) for m in s.noise_study_frames for c in s.controllers]
    frames = np.array([g[1] for g in grid], dtype=float)

    def build(c, idx):
        return tool_loop(
            _cell(s, len(idx)),
            s.wn_rad_s,
            s.noise_zeta,
            c,
            blend_time=s.blend_time_s,
            # the disturbance estimate must be slower than the measurement's latency
            observer_time=_observer_time(s, frames[idx]),
            camera=CameraMeasurement(
                s.frame_rate_hz,
                frames[idx],
                s.frame_noise_m,
                latency=s.latency_frames,
                name="frames",
            ),
            inner=inner.diagram(),
        )

    # one stream per run, from the scenario's seed
    seeds = np.random.SeedSequence(s.seed).generate_state(len(grid)).astype(np.int64)
    where = _by_controller(s, [g[0] for g in grid], build, s.noise_horizon_s, seeds)
    target = s.target_rad
    runs = []
    for (traj, b), (c, m) in zip(where, grid, strict=True):
        window = traj.t >= s.noise_horizon_s - 1.0
        base = _metrics(traj, b, target, s.output_dt_s)
        runs.append(
            {
                "controller": c,
                "zeta": s.noise_zeta,
                "frames": m,
                "frame_rate_hz": s.frame_rate_hz,
                "frame_noise_m": s.frame_noise_m,
                "averaging_latency_s": m / (2 * s.frame_rate_hz),
                **base,
                "steady_std_deg": float(np.std(traj.outputs["q_mf"][b, window]) / _DEG)
                if base["stable"]
                else None,
                "seed": s.seed,
            }
        )
    fig, ax = figure(1, height=3.0)
    for i, c in enumerate(s.controllers):
        rows = [r for r in runs if r["controller"] == c]
        ax[0].plot(
            [r["averaging_latency_s"] * 1e3 for r in rows],
            [r["settling_time_s"] if r["settling_time_s"] is not None else np.nan for r in rows],
            "o-",
            color=COLORS[i],
            label=c,
        )
    ax[0].set_xlabel("averaging latency M / (2 frame rate) (ms)")
    ax[0].set_ylabel("settling time (s)")
    ax[0].set_title(
        f"noisy camera, {s.frame_rate_hz:g} Hz, M = {list(s.noise_study_frames)} (sampled-data)",
        fontsize=9,
    )
    ax[0].legend(fontsize=7)
    ax[0].grid(alpha=0.3)
    fig.tight_layout()
    return {"runs": runs, "figure": fig}


def _make(sid: str, case: dict[str, Any]) -> None:
    params = {**COMMON, **case, **(NOISE if case["noise"] else {})}
    params["figures"] = list(case["figures"])

    def run(p: Mapping[str, Any]) -> ScenarioResult:
        # the noise study's defaults (fig23 has none), never over a given value
        return run_tool(ToolManipulationSpec.from_mapping({**NOISE, **p}), sid)

    register(
        sid,
        f"Tool manipulation, q_v = {case['q_v_deg']:g} deg, d = {case['d_deg']:g} deg "
        f"(Figures {case['figures'][0]}/{case['figures'][1]})",
        params,
        paper=f"Section 7.3, Figures {case['figures'][0]}-{case['figures'][1]}",
    )(run)


for _sid, _case in SCENARIOS.items():
    _make(_sid, _case)
