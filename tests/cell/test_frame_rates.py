"""Any positive frame rate runs in every stage (issue 27, item 3).

``camera.frame_rate_hz`` takes 0.1 .. 2000 Hz (cell/model.py). vs_6dof refused every
rate whose period is no whole number of its 1 ms steps (a 15 Hz camera: ``error:
camera.period: expected a multiple of dt = 0.001 s``, later an up-front refusal that
stopped every stage of the run) and any latency above one frame. Now every sampled
stage takes its steps from the frame period; the checks here: the time grids, the
preflight of all six stages, and runs of the stages at rates of no whole number of
milliseconds and at the range ends.
"""

from __future__ import annotations

import json
import math

import matplotlib.pyplot as plt
import pytest
from typer.testing import CliRunner

from servocell.cell import Cell
from servocell.cell.model import STAGES
from servocell.cli import app
from servocell.pipeline.scene import cell_scene
from servocell.preflight import preflight
from servocell.scenarios.cell_stages import stage_params, stage_spec
from servocell.userrun import scenarios_for

pytestmark = [
    pytest.mark.filterwarnings("ignore::servocell.sim.codegen.CompilerFallbackWarning"),
    pytest.mark.usefixtures("interpreter_without_layout"),
]

#: Rates of no whole number of ms (15, 7, 333 Hz) and the ends of the field's range.
RATES = (0.1, 7.0, 15.0, 333.0, 2000.0)

SMALL = {
    "camera_adjustment.horizon_s": 0.2,
    "camera_adjustment.zetas": (1.0,),
    "camera_adjustment.zeta_sweep": (0.9,),
    "camera_adjustment.noise_study_frames": (1, 2),
    "tool_manipulation.horizon_s": 0.2,
    "tool_manipulation.zetas": (1.0,),
    "tool_manipulation.controllers": ("feedforward_feedback", "switching"),
    "tool_manipulation.noise_study_frames": (1,),
    "pipeline.stage2_horizon_s": 0.1,
    "pipeline.stage3_settle_s": 0.1,
    "vs_6dof.horizon_s": 0.5,
    "iso9283.cells": 1,
    "iso9283.cycles": 2,
    "iso9283.stage3_settle_s": 0.2,
}


def _cell(rate: float, **more) -> Cell:
    return Cell().replace(**SMALL, **{"camera.frame_rate_hz": rate}, **more)


def _whole(x: float) -> bool:
    return math.isclose(x, round(x), rel_tol=0, abs_tol=1e-6) and round(x) >= 1


@pytest.mark.parametrize("rate", RATES)
@pytest.mark.parametrize("stage", ["camera_adjustment", "tool_manipulation", "vs_6dof"])
def test_sampled_stages_step_on_the_frame_period(stage, rate):
    """The frame period is whole steps; output spacing and horizon whole output samples."""
    p = stage_params(_cell(rate), stage)
    period, dt, out = 1.0 / rate, p["dt_s"], p["output_dt_s"]
    assert _whole(period / dt), (period, dt)
    assert _whole(out / dt) and _whole(p["horizon_s"] / out)
    assert dt <= 1e-3 + 1e-12  # never coarser than the stage's own step
    # the horizon simulated is the one asked, rounded up by less than an output sample
    asked = getattr(_cell(rate), stage).horizon_s
    assert asked - 1e-9 <= p["horizon_s"] < asked + out


@pytest.mark.parametrize("rate", RATES)
def test_every_stage_passes_the_preflight_at_any_rate(rate):
    cell = _cell(rate, stages=STAGES, **{"camera.latency_frames": 10})
    preflight(cell)  # refuses by raising
    # and every stage is then run at that rate and latency
    chosen = scenarios_for(cell)
    assert [sc.id for sc in chosen] == [f"{cell.name}-{s.replace('_', '-')}" for s in STAGES]
    assert chosen[STAGES.index("vs_6dof")].params["latency_frames"] == 10


def _metrics(stage: str, cell: Cell) -> dict:
    from servocell.scenarios import camera_adjustment, iso9283, pipeline, tool_manipulation
    from servocell.scenarios import vs_6dof as vs

    p = stage_spec(cell, stage)
    run = {
        "camera_adjustment": lambda: camera_adjustment.run_case(p, "c").metrics,
        "tool_manipulation": lambda: tool_manipulation.run_tool(p, "t").metrics,
        "pipeline": lambda: pipeline.run_on(p, cell_scene(cell)).metrics,
        "vs_6dof": lambda: vs.compare_laws(p, scene=cell_scene(cell)).metrics,
        "iso9283": lambda: iso9283.run_on(p, cell_scene(cell)).metrics,
    }[stage]
    try:
        return run()
    finally:
        plt.close("all")


@pytest.mark.parametrize("rate", RATES)
@pytest.mark.parametrize("stage", ["camera_adjustment", "tool_manipulation"])
def test_siso_stages_run_at_any_rate(stage, rate):
    metrics = _metrics(stage, _cell(rate, **{"camera.latency_frames": 2}))
    assert metrics["runs"] and metrics["latency_frames"] == 2
    assert metrics["latency_s"] == pytest.approx(2 / rate)


@pytest.mark.parametrize("rate", RATES)
def test_vs_6dof_runs_at_any_rate_and_latency(rate):
    """The issue's 15 Hz camera, rates of no whole number of ms, the range ends."""
    metrics = _metrics("vs_6dof", _cell(rate, **{"camera.latency_frames": 3}))
    assert metrics["frame_rate_hz"] == rate
    assert _whole(1.0 / rate / metrics["dt_s"])
    assert len(metrics["runs"]) > 0 and all("stable" in r for r in metrics["runs"])


@pytest.mark.parametrize("stage", ["pipeline", "iso9283"])
def test_the_pipeline_stages_run_at_15_hz(stage):
    assert _metrics(stage, _cell(15.0))


def test_a_15_hz_multi_stage_run_writes_its_report(tmp_path):
    """The issue's repro: a 15 Hz camera (latency 3) no longer stops any stage."""
    cell = tmp_path / "cell.toml"
    cell.write_text(
        'name = "c15"\nstages = ["camera_adjustment", "vs_6dof"]\n'
        "[camera]\nframe_rate_hz = 15.0\nlatency_frames = 3\n"
        "[camera_adjustment]\nzetas = [1.0]\nzeta_sweep = [1.0]\nhorizon_s = 0.2\n"
        "noise_study_frames = [1]\n[vs_6dof]\nhorizon_s = 0.5\n"
    )
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["run", str(cell), "--out", str(out), "--quiet"])
    assert result.exit_code == 0, result.output
    assert (out / "report.html").is_file()
    manifest = json.loads((out / "manifest.json").read_text())
    assert "camera.period" not in json.dumps(manifest)
