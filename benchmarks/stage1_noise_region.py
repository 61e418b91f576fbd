"""Benchmark ``stage1_noise_region``: stage 1's noise estimate on the markers' region
against the whole frame, the same cells side by side.

Stage 1 estimates the pixel noise from one picture per candidate pose; since the
noise is drawn only where it is estimated, the region sets the cost.
``pipeline.noise_margin_px`` (default 128 px around the markers' images) against the
whole frame (a margin past every edge, the paper's full 1280 x 1024 picture) on the
same seeds of the cell with the camera's distortion and read noise (``Cell()``), and
of the same cell with a noisier sensor (:data:`CELLS`):

- per seed, whether stage 1 chose the same viewpoint and the same ``M`` (then stages
  2 and 3, which draw from their own streams, give the same numbers bit for bit);
- the chosen ``M``'s distribution and the final tool position / orientation errors'
  (two-sample Kolmogorov-Smirnov p-values, scipy), their medians and 95th
  percentiles;
- the relative difference of the sigma estimates at the chosen pose, and stage 1's
  wall-clock seconds for both (the ratio).

This is the evidence the default rests on; ``python benchmarks/stage1_noise_region.py
[SEEDS]`` prints it.
"""

from __future__ import annotations

import json
import sys
import time
from typing import Any

import numpy as np
from scipy import stats

from servocell.cell.model import Cell
from servocell.pipeline.run import draw_cell, run_cells
from servocell.pipeline.scene import cell_scene, stereo_with
from servocell.pipeline.stage1 import pattern_search

SEEDS = 40
WHOLE_FRAME_PX = 100_000


def _stage1(scene, seed: int):
    cell = draw_cell(scene, np.random.SeedSequence(int(seed)))  # run_cells' draws
    t0 = time.perf_counter()
    stereo = stereo_with(scene.stereo, cell.camera)
    best = pattern_search(scene, cell.stage1_rng, stereo=stereo).best
    return best, time.perf_counter() - t0


def _summary(cells: list[dict[str, Any]], key: str, scale: float = 1.0) -> list[float]:
    v = np.array([c[key] for c in cells]) * scale
    return [float(np.median(v)), float(np.percentile(v, 95))]


#: The cells compared: the default (M = 2 everywhere) and a noisier sensor, whose M
#: is larger and varies between poses, so a boundary of M can be crossed.
CELLS = {
    "default": {},
    "read_noise_12_grey": {"camera.read_noise_grey": 12.0},
}


def run(n_seeds: int = SEEDS) -> dict[str, Any]:
    """Both regions on seeds ``1 .. n_seeds`` of each of :data:`CELLS`."""
    return {name: _compare(Cell().replace(**changes), n_seeds) for name, changes in CELLS.items()}


def _compare(cell: Cell, n_seeds: int) -> dict[str, Any]:
    """The figures above for one cell."""
    roi = cell_scene(cell)
    whole = roi.with_cell(**{"pipeline.noise_margin_px": WHOLE_FRAME_PX})
    seeds = list(range(1, n_seeds + 1))
    _stage1(roi, 0), _stage1(whole, 0)  # warm: lens maps, builds
    same_view = same_m = 0
    rel, t_roi, t_whole, m_roi, m_whole = [], [], [], [], []
    for seed in seeds:
        a, ta = _stage1(roi, seed)
        b, tb = _stage1(whole, seed)
        same_view += (a.az_deg, a.el_deg) == (b.az_deg, b.el_deg)
        same_m += a.M == b.M
        m_roi.append(a.M)
        m_whole.append(b.M)
        rel.append(abs(a.sigma_est - b.sigma_est) / b.sigma_est)
        t_roi.append(ta)
        t_whole.append(tb)
    cells_roi, cells_whole = run_cells(roi, seeds), run_cells(whole, seeds)
    ks = {
        key: float(
            stats.ks_2samp([c[key] for c in cells_roi], [c[key] for c in cells_whole]).pvalue
        )
        for key in ("stage3_tool_position_error_m", "stage3_tool_orientation_error_deg")
    }
    return {
        "seeds": n_seeds,
        "noise_margin_px": roi.cell.pipeline.noise_margin_px,
        "same_viewpoint_fraction": same_view / n_seeds,
        "same_M_fraction": same_m / n_seeds,
        "M_values_region": sorted(set(m_roi)),
        "M_values_whole_frame": sorted(set(m_whole)),
        "M_mean_region_whole": [float(np.mean(m_roi)), float(np.mean(m_whole))],
        "sigma_estimate_relative_difference_median_max": [
            float(np.median(rel)),
            float(np.max(rel)),
        ],
        "ks_pvalue": ks,
        "tool_position_error_mm_p50_p95": {
            "region": _summary(cells_roi, "stage3_tool_position_error_m", 1e3),
            "whole_frame": _summary(cells_whole, "stage3_tool_position_error_m", 1e3),
        },
        "tool_orientation_error_deg_p50_p95": {
            "region": _summary(cells_roi, "stage3_tool_orientation_error_deg"),
            "whole_frame": _summary(cells_whole, "stage3_tool_orientation_error_deg"),
        },
        "stage1_seconds_median": {
            "region": float(np.median(t_roi)),
            "whole_frame": float(np.median(t_whole)),
        },
        "ratio": float(np.median(t_whole) / np.median(t_roi)),
    }


if __name__ == "__main__":
    print(json.dumps(run(int(sys.argv[1]) if len(sys.argv) > 1 else SEEDS), indent=1))
