"""Benchmark ``iso9283``: the ISO 9283 study of one cell (5 poses x 30 cycles) and 100 cells.

Ours: :mod:`servocell.iso9283.monte_carlo`, stage 3 compiled and batched (per pose
over cells x cycles, in batches of ``BATCH_RUNS`` runs). The baseline, side by side in this
process: the same cell's study with one stage-3 simulation per pose and cycle
(:func:`servocell.iso9283.visual_servoing.cycle_studies` with ``batch_runs=1``,
compiled too), so the ratio is what batching gives. The batch size changes no
draw: the two studies' attained poses must agree (``max_abs_diff_positions_m``).

Figures (wall clock):

- ``one_cell_s`` / ``one_cell_runs_per_s``: stage 2 and the 150 stage-3 runs of one
  cell in a process that has run it once (builds loaded); stage 1 apart;
- ``first_run_warm_cache_s`` / ``first_run_cold_cache_s``: the same in a new process
  with the builds on disk, and with an empty cache (compiles included);
- ``scenario_s``: the registered ``iso9283`` scenario (10 cells, what ``make run``
  runs), warm; budget 20 s;
- ``monte_carlo_*``: 100 cells (15,000 stage-3 runs), warm.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from typing import Any

import numpy as np

CYCLES, MC_CELLS, SCENARIO_BUDGET_S = 30, 100, 20.0

_FIRST = """
import json, time
from servocell.scenarios.iso9283 import PARAMS
from servocell.pipeline.scene import default_scene
from servocell.iso9283 import cycle_plan, test_cube
from servocell.iso9283.monte_carlo import draw_cells, visual_servoing_studies
from servocell.iso9283.robot_alone import default_encoder_resolution
scene = default_scene(); T = scene.tool_target
cube = test_cube(T[:3, 3], 0.3, T[:3, :3], axes=scene.tool_base[:3, :3])
plan = cycle_plan(cube, 30, speed_fractions=(1.0,))
t0 = time.perf_counter()
cells = draw_cells(scene, 1, 1)
visual_servoing_studies(cells, plan, [1.34e-5] * 6, default_encoder_resolution(), 1)
print(json.dumps({"run_s": time.perf_counter() - t0, "stage1_s": cells.stage_seconds["stage1"]}))
"""


def _first_run(cache: str) -> dict[str, Any]:
    env = dict(os.environ, SERVOCELL_CACHE=cache)
    out = subprocess.run(
        [sys.executable, "-c", _FIRST], capture_output=True, text=True, check=True, env=env
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _mean_rp(study) -> float:
    return float(np.mean([p.RP_l for p in study.characteristics]))


def run(mc_cells: int = MC_CELLS) -> dict[str, Any]:
    """Time the batched studies and the per-run baseline; return the ``iso9283`` figures."""
    from servocell.iso9283 import cycle_plan, test_cube
    from servocell.iso9283.monte_carlo import draw_cells, interval, visual_servoing_studies
    from servocell.iso9283.robot_alone import default_encoder_resolution
    from servocell.iso9283.visual_servoing import cycle_studies
    from servocell.pipeline.scene import default_scene
    from servocell.scenarios import get

    scene = default_scene()
    T = scene.tool_target
    cube = test_cube(T[:3, 3], 0.3, T[:3, :3], axes=scene.tool_base[:3, :3])
    plan = cycle_plan(cube, CYCLES, speed_fractions=(1.0,))
    sigma, res = np.full(6, 1.34e-5), default_encoder_resolution()
    with tempfile.TemporaryDirectory() as cache:
        cold = _first_run(cache)
        warm_first = _first_run(cache)
        old = os.environ.get("SERVOCELL_CACHE")
        os.environ["SERVOCELL_CACHE"] = cache
        try:
            one = draw_cells(scene, 1, 1)
            visual_servoing_studies(one, plan, sigma, res, 1)  # builds loaded in this process
            one = draw_cells(scene, 1, 1)
            t1 = time.perf_counter()
            (ours,), _ = visual_servoing_studies(one, plan, sigma, res, 1)
            t2 = time.perf_counter()
            (base,), _ = cycle_studies(
                one.setups, one.d0, one.scales, plan, sigma, res, 1, batch_runs=1
            )
            t3 = time.perf_counter()
            get("iso9283")()
            t4 = time.perf_counter()
            many = draw_cells(scene, 2, mc_cells)
            studies, measured = visual_servoing_studies(many, plan, sigma, res, 2)
            t5 = time.perf_counter()
        finally:
            if old is None:
                os.environ.pop("SERVOCELL_CACHE", None)
            else:
                os.environ["SERVOCELL_CACHE"] = old
    runs = 5 * CYCLES
    one_s = (t2 - t1) + one.stage_seconds["stage2"]
    ap = np.array([np.mean([p.AP_p for p in s.characteristics]) for s in studies])
    rp = np.array([_mean_rp(s) for s in studies])
    return {
        "one_cell_s": one_s,
        "one_cell_stage1_s": one.stage_seconds["stage1"],
        "one_cell_runs_per_s": runs / (t2 - t1),
        "first_run_warm_cache_s": warm_first["run_s"],
        "first_run_cold_cache_s": cold["run_s"],
        "baseline_per_run_s": t3 - t2,
        "baseline_runs_per_s": runs / (t3 - t2),
        "ratio": (t3 - t2) / (t2 - t1),
        "max_abs_diff_positions_m": float(np.max(np.abs(ours.positions - base.positions))),
        "scenario_s": t4 - t3,
        "scenario_budget_s": SCENARIO_BUDGET_S,
        "scenario_goal_met": bool(t4 - t3 <= SCENARIO_BUDGET_S),
        "monte_carlo_cells": mc_cells,
        "monte_carlo_s": t5 - t4,
        "monte_carlo_runs_per_s": mc_cells * runs / (t5 - t4),
        "monte_carlo_cells_per_s": mc_cells / (t5 - t4),
        "monte_carlo_mean_AP_p_m": interval(ap),
        "monte_carlo_mean_RP_l_m": interval(rp),
        "monte_carlo_cells_all_cycles_measured": int(np.sum(np.all(measured == CYCLES, axis=1))),
    }


if __name__ == "__main__":
    n = int(sys.argv[1]) if len(sys.argv) > 1 else MC_CELLS
    print(json.dumps(run(n), indent=1))
