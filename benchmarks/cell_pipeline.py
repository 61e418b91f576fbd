"""Benchmark ``cell_pipeline``: one whole-cell run (stages 1-3, default scene) and a Monte Carlo.

Ours: :func:`servocell.pipeline.run.run_pipeline` with stages 2-3 compiled (the real
joint loops on the robot plant, the measurement blocks at the frame rate). The
baseline, side by side in this process: the same run with stages 2-3 on the numpy
engine (the same diagrams stepped in Python); the largest difference between their
answers is over the stage 2-3 final errors.

Figures (wall clock; best of a few repeats where stated):

- ``seconds_per_run``: a whole-cell run in a process that has run it once (warm:
  the compiled builds loaded), the median of 3 (``seconds_per_run_all`` lists them,
  ``seconds_per_run_spread`` is max - min), with the median run's split per stage;
  goal <= 0.3 s, stretch 0.1 s; ``load_average`` (1, 5, 15 min) before and after, since
  the machine may be shared;
- ``first_run_warm_cache_s``: the first run of a new process with the build on
  disk (lowering and loading included), and ``first_run_cold_cache_s``: the same
  with an empty cache (compiles included); both in subprocesses, imports apart;
- ``monte_carlo_samples_per_s``: ``run_cells`` over 100 seeds (stage 1 cell by
  cell on a forked worker per core, stages 2-3 each one compiled batch), warm
  cache, with the share of cells that meet the 0.1 mm / 0.05 deg goal (goal 5
  samples/s on 2 cores);
- ``real_camera``: the same run and a 20-seed Monte Carlo on the cell with the
  camera's distortion and read noise in the images (``Cell()``; each Monte Carlo cell
  has its own true camera), beside the same with stage 1's noise estimated on the
  whole frame (``pipeline.noise_margin_px`` past every edge, the paper's picture):
  ``whole_frame_seconds_per_run`` and the ratio; ``fresh_scene_seconds_per_run``, the
  run on scenes that have run nothing yet (a scene keeps its viewpoints' IK, so the
  repeated run above does not locate them again); beside its Monte Carlo, the same
  cells with every stage 1 in this process (``workers=1``). Issue 29's figures
  are these (the real camera's): ``real_camera.seconds_per_run`` (goal 0.3 s) and
  ``real_camera.monte_carlo_samples_per_s`` (goal 5).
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

from servocell.cell.model import Cell
from servocell.cores import usable_cores
from servocell.pipeline.run import run_cells, run_pipeline
from servocell.pipeline.scene import cell_scene

GOAL_S, STRETCH_S = 0.3, 0.1
MC_GOAL_PER_S = 5.0
MC_SAMPLES = 100
REAL_MC_SAMPLES = 20
_KEYS = (
    "stage2_camera_pose_error_mm",
    "stage2_camera_pose_error_deg",
    "stage3_tool_position_error_m",
    "stage3_tool_orientation_error_deg",
)

_FIRST = """
import json, time
t0 = time.perf_counter()
from servocell.pipeline.run import run_pipeline
t1 = time.perf_counter()
r = run_pipeline()
t2 = time.perf_counter()
print(json.dumps({"imports_s": t1 - t0, "run_s": t2 - t1, "engine": r.stage3.engine}))
"""


def _first_run(cache: str) -> dict[str, Any]:
    env = dict(os.environ, SERVOCELL_CACHE=cache)
    out = subprocess.run(
        [sys.executable, "-c", _FIRST], capture_output=True, text=True, check=True, env=env
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _median(fn, repeat: int = 3):
    """Median wall clock of ``repeat`` calls, every wall clock, the median call's result."""
    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = fn()
        runs.append((time.perf_counter() - t0, res))
    order = sorted(range(repeat), key=lambda i: runs[i][0])
    mid = order[repeat // 2]
    return runs[mid][0], [w for w, _ in runs], runs[mid][1]


def _real_camera() -> dict[str, Any]:
    """The run and a Monte Carlo on ``Cell()``, region and whole-frame stage 1."""
    region = cell_scene(Cell())
    whole = region.with_cell(**{"pipeline.noise_margin_px": 100_000})
    run_pipeline(region)
    ours_s, ours_all, ours = _median(lambda: run_pipeline(region))
    # a scene keeps its viewpoints' IK (CellScene.derived): the same run on scenes
    # that have run nothing yet (their robots built), as a user's single run is
    fresh = [cell_scene(Cell()) for _ in range(3)]
    for sc in fresh:
        sc.camera_robot, sc.tool_robot  # noqa: B018 (built on first use)
    scenes = iter(fresh)
    fresh_s, fresh_all, _ = _median(lambda: run_pipeline(next(scenes)))
    whole_s, _, _ = _median(lambda: run_pipeline(whole), repeat=1)
    t0 = time.perf_counter()
    run_cells(region, range(1, REAL_MC_SAMPLES + 1))
    mc_s = time.perf_counter() - t0
    t0 = time.perf_counter()  # the baseline: every cell's stage 1 in this process
    run_cells(region, range(1, REAL_MC_SAMPLES + 1), workers=1)
    serial_s = time.perf_counter() - t0
    return {
        "seconds_per_run": ours_s,
        "seconds_per_run_all": ours_all,
        "seconds_per_stage": {k: round(v, 4) for k, v in ours.seconds.items()},
        "goal_met": bool(ours_s <= GOAL_S),
        "fresh_scene_seconds_per_run": fresh_s,
        "fresh_scene_seconds_per_run_all": fresh_all,
        "fresh_scene_goal_met": bool(fresh_s <= GOAL_S),
        "whole_frame_seconds_per_run": whole_s,
        "ratio": whole_s / ours_s,
        "monte_carlo_samples": REAL_MC_SAMPLES,
        "monte_carlo_samples_per_s": REAL_MC_SAMPLES / mc_s,
        "monte_carlo_workers": usable_cores(),
        "monte_carlo_goal_met": bool(REAL_MC_SAMPLES / mc_s >= MC_GOAL_PER_S),
        "monte_carlo_one_process_samples_per_s": REAL_MC_SAMPLES / serial_s,
    }


def run(mc_samples: int = MC_SAMPLES) -> dict[str, Any]:
    """Time ours and the numpy baseline; return the ``cell_pipeline`` figures."""
    with tempfile.TemporaryDirectory() as cache:
        cold = _first_run(cache)  # compiles into the empty cache
        warm_first = _first_run(cache)  # loads from it
        old = os.environ.get("SERVOCELL_CACHE")
        os.environ["SERVOCELL_CACHE"] = cache
        try:
            load_before = os.getloadavg()
            run_pipeline()  # this process: build loaded once
            ours_s, ours_all, ours = _median(run_pipeline)
            base_s, _, base = _median(lambda: run_pipeline(engine="numpy"), repeat=1)
            t0 = time.perf_counter()
            cells = run_cells(seeds=range(1, mc_samples + 1))
            mc_s = time.perf_counter() - t0
            real = _real_camera()
            load_after = os.getloadavg()
        finally:
            if old is None:
                os.environ.pop("SERVOCELL_CACHE", None)
            else:
                os.environ["SERVOCELL_CACHE"] = old
    diff = max(abs(ours.metrics[k] - base.metrics[k]) for k in _KEYS)
    pos = np.array([c["stage3_tool_position_error_m"] for c in cells]) * 1e3
    ang = np.array([c["stage3_tool_orientation_error_deg"] for c in cells])
    return {
        "seconds_per_run": ours_s,
        "seconds_per_run_all": ours_all,
        "seconds_per_run_spread": max(ours_all) - min(ours_all),
        "load_average": {"before": list(load_before), "after": list(load_after)},
        "seconds_per_stage": {k: round(v, 4) for k, v in ours.seconds.items()},
        "engine": ours.stage3.engine,
        "goal_s": GOAL_S,
        "stretch_s": STRETCH_S,
        "goal_met": bool(ours_s <= GOAL_S),
        "first_run_warm_cache_s": warm_first["run_s"],
        "first_run_cold_cache_s": cold["run_s"],
        "imports_s": warm_first["imports_s"],
        "baseline_numpy_seconds_per_run": base_s,
        "baseline_seconds_per_stage": {k: round(v, 4) for k, v in base.seconds.items()},
        "ratio": base_s / ours_s,
        "max_difference_final_errors": diff,
        "monte_carlo_samples": mc_samples,
        "monte_carlo_s": mc_s,
        "monte_carlo_samples_per_s": mc_samples / mc_s,
        "monte_carlo_goal_per_s": MC_GOAL_PER_S,
        "monte_carlo_goal_met": bool(mc_samples / mc_s >= MC_GOAL_PER_S),
        "real_camera": real,
        "monte_carlo_goal_met_fraction": float(np.mean([c["goal_met"] for c in cells])),
        "monte_carlo_tool_position_error_mm_p50_p95_max": [
            float(np.percentile(pos, 50)),
            float(np.percentile(pos, 95)),
            float(pos.max()),
        ],
        "monte_carlo_tool_orientation_error_deg_p50_p95_max": [
            float(np.percentile(ang, 50)),
            float(np.percentile(ang, 95)),
            float(ang.max()),
        ],
    }


if __name__ == "__main__":
    n = int(sys.argv[1]) if len(sys.argv) > 1 else MC_SAMPLES
    print(json.dumps(run(n), indent=1))
