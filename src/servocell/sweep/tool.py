"""The sweepable SISO tool-manipulation loop (Section 7, Figures 20-26).

Uncertain per sample: the joint disturbance ``d_deg``, the damping ratio ``zeta``,
the camera angle ``q_v_deg`` and the target ``target_deg``, all per-run parameters
of one compiled diagram (:func:`servocell.loops.tool_siso.tool_loop`): a chunk is
one ``simulate`` call, one build for any geometry. Every sample's result depends on
its own parameters only (each run is its own native call), so the chunking changes
no number.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from servocell.errors import InputError
from servocell.metrics import step_metrics
from servocell.sweep.registry import register_sweep
from servocell.sweep.scenario import ParameterSpec, SweepScenario

_DEG = np.pi / 180.0


class ToolSettings(BaseModel):
    """``[settings]`` of the ``tool-manipulation`` sweep (times in s, lengths in m)."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)
    controller: Literal["feedforward_feedback", "feedback_only", "switching"] = "switching"
    horizon_s: float = Field(2.0, gt=0)
    dt_s: float = Field(5e-4, gt=0)
    output_dt_s: float = Field(1e-3, gt=0)
    fu_m: float = Field(2.8e-3, gt=0, le=1.0)
    L_m: float = Field(1.0, gt=0, le=10.0)
    L_t_m: float = Field(0.135, gt=0, le=10.0)
    tau_in_s: float = Field(0.01, gt=0, le=10.0)
    wn_rad_s: float = Field(10.0, gt=0, le=1e4)
    band: float = Field(0.02, gt=0, lt=1)


PARAMETERS: dict[str, ParameterSpec] = {
    "d_deg": ParameterSpec(15.0, "deg", -60.0, 60.0, description="joint disturbance d_qm"),
    "zeta": ParameterSpec(1.0, "-", 0.0, 20.0, open_low=True, description="damping ratio"),
    "q_v_deg": ParameterSpec(-65.0, "deg", -85.0, 85.0, description="camera angle"),
    "target_deg": ParameterSpec(50.0, "deg", -170.0, 170.0, description="target tool angle"),
}

METRICS = {
    "final_error_deg": "q_mf(T) - target, deg",
    "overshoot_pct": "largest excursion past the target, % of the distance",
    "settling_time_s": "last time outside the 2 % band, s (NaN: not settled)",
    "rise_time_s": "first time 90 % of the distance is covered, s",
    "time_out_of_view_s": "time the tool spent out of the camera's view, s",
    "settled": "inside the band at the horizon",
    "stable": "did not diverge",
    "failed": "unstable, or out of the camera's view at the end",
}


def evaluate(
    settings: ToolSettings,
    params: Mapping[str, np.ndarray],
    rngs: Sequence[np.random.Generator],
) -> dict[str, np.ndarray]:
    """Simulate a chunk of tool moves; metrics per sample, each (B,)."""
    from servocell import sim
    from servocell.loops.tool_siso import ToolCell, tool_loop

    cell = ToolCell(
        params["q_v_deg"] * _DEG,
        params["d_deg"] * _DEG,
        params["target_deg"] * _DEG,
        fu=settings.fu_m,
        L=settings.L_m,
        L_t=settings.L_t_m,
        tau_in_s=settings.tau_in_s,
    )
    loop = tool_loop(cell, settings.wn_rad_s, params["zeta"], settings.controller)
    # compiled: each run is its own native call, so a sample's numbers do not depend
    # on its chunk
    traj = sim.simulate(loop, settings.horizon_s, settings.dt_s, output_dt=settings.output_dt_s)
    stable = traj.stable
    m = step_metrics(traj.t, traj.outputs["q_mf"], cell.target, band=settings.band)
    out = {
        "final_error_deg": m["final_error"] / _DEG,
        "overshoot_pct": m["overshoot_pct"],
        "settling_time_s": m["settling_time_s"],
        "rise_time_s": m["rise_time_s"],
        "time_out_of_view_s": np.sum(traj.outputs["in_view"] < 0.5, axis=1) * settings.output_dt_s,
    }
    out = {k: np.where(stable, v, np.nan) for k, v in out.items()}
    out["settled"] = m["settled"] & stable
    out["stable"] = stable.copy()
    # a tool that ends out of view was never corrected by the camera
    out["failed"] = ~stable | (traj.outputs["in_view"][:, -1] < 0.5)
    return out


def _check(cfg, settings: ToolSettings) -> None:
    if settings.L_t_m >= settings.L_m:
        raise InputError(
            "settings.L_t_m",
            f"a tool shorter than settings.L_m = {settings.L_m:g}",
            settings.L_t_m,
        )


TOOL_MANIPULATION = register_sweep(
    SweepScenario(
        name="tool-manipulation",
        description="SISO tool manipulation with feedforward, feedback and feature estimation",
        parameters=PARAMETERS,
        metrics=METRICS,
        bool_metrics=frozenset({"settled", "stable", "failed"}),
        default_metrics=("final_error_deg", "settling_time_s", "overshoot_pct", "stable"),
        settings=ToolSettings,
        evaluate=evaluate,
        check_extra=_check,
        # measured on a quiet machine with a warm compile cache: 1000-step chunks of
        # 4, 64, 256 samples took 0.027, 0.25, 1.02 s (see servocell.sweep.cost)
        step_cost_s=4e-6,
        call_step_cost_s=1.5e-5,
        record_bytes=256.0,
    )
)
