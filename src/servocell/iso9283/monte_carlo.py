"""The ISO 9283 study of many cells at once: stage 3 batched over cells x cycles per pose.

A *cell* is one draw of the configured uncertainties: the hand-eye error (the
camera's true mounting), stage 2's compliance, link mass factors and image noise,
and stage 3's fixed joint offset ``d0`` (the arm's kinematic error as stage 3 sees
it), link mass factors and image noise. Every cell runs stage 2 (one batch for all
cells) and then the ISO 9283 cycles through stage 3: for each pose of the cube
:func:`~servocell.pipeline.stage3.run_stage3_batch` over all cells and cycles, in
batches of :data:`BATCH_RUNS` runs (the build depends on the pose through
its feedforward move, not on the cell).

Stage 1 (the camera viewpoint and the number of frames averaged) runs once, on
the first cell's stream, and every cell uses its result: it is the cell's design,
chosen once when the cell is built, and it costs about 1.7 s per cell here, which
10 cells cannot afford inside the scenario's 20 s (a deviation from
:func:`servocell.pipeline.run.run_cells`, which searches per cell).

Per cycle the arm's joints are ``d0 + U(-res/2, res/2) + N(0, sigma^2)`` (encoder
count and joint repeatability noise, as :mod:`~servocell.iso9283.visual_servoing`),
and each cell's robot alone is :func:`~servocell.iso9283.visual_servoing.joint_offset_robot`
with its ``d0``, so both sides of a cell share its error.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from servocell._validate import as_array, whole
from servocell.cores import thread_count
from servocell.errors import InputError
from servocell.iso9283.cycle import CyclePlan
from servocell.iso9283.robot_alone import CubeStudy
from servocell.iso9283.visual_servoing import BATCH_RUNS, CellSetup, cycle_studies
from servocell.pipeline.run import draw_cell, run_stage2_cells
from servocell.pipeline.scene import CellScene, stereo_with
from servocell.pipeline.stage1 import pattern_search

__all__ = ["BATCH_RUNS", "DrawnCells", "draw_cells", "interval", "visual_servoing_studies"]


@dataclass(frozen=True, eq=False)
class DrawnCells:
    """Cells drawn from the scene's uncertainties, after stages 1 and 2.

    Attributes
    ----------
    setups : list of CellSetup
        Each cell's camera (model and true pose after stage 2), M and pixel noise.
    d0 : (C, 6) ndarray, rad
        Each cell's fixed joint offset of the tool robot.
    scales : (C, 2, 6) ndarray
        Each cell's true link mass and inertia factors (stage 3).
    camera_error_mm, camera_error_deg : (C,) ndarray
        True camera pose against the model's after stage 2.
    stage_seconds : dict
        Wall-clock seconds of stage 1 and of the stage-2 batch.
    q_camera : (C, 6) ndarray, rad
        Each cell's camera robot's true joints after stage 2 (the 3-D replay's).
    """

    setups: list[CellSetup]
    d0: np.ndarray
    scales: np.ndarray
    camera_error_mm: np.ndarray
    camera_error_deg: np.ndarray
    stage_seconds: dict
    q_camera: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))


def draw_cells(
    scene: CellScene,
    seed: int,
    cells: int,
    *,
    stage2_horizon_s: float = 2.0,
    threads: int | None = None,
) -> DrawnCells:
    """Draw ``cells`` cells (module docstring); cell ``i`` uses stream ``i`` of ``seed``.

    Each cell's stream is split as :func:`~servocell.pipeline.run.run_pipeline` splits
    its seed (mounting, stage 1, stage 2, stage 3), and stages 2-3 draw in its order
    (:func:`~servocell.pipeline.run.draw_cell`). Stage 3's noise seeds come from the
    study's seed (:func:`visual_servoing_studies`), so a cell's ``stage3_seed`` is
    drawn and not used.
    ``threads``: of the stage-2 batch (default every available core; the same
    results for any number).
    """
    import time

    whole("seed", seed, 0, "a non-negative int")
    whole("cells", cells, 1, "a positive int")
    threads = thread_count(threads)
    streams = np.random.SeedSequence(int(seed)).spawn(int(cells))
    draws = []
    t0 = time.perf_counter()
    best = None
    for i, s in enumerate(streams):
        cell = draw_cell(scene, s)
        if i == 0:
            stereo = stereo_with(scene.stereo, cell.camera)
            best = pattern_search(scene, cell.stage1_rng, stereo=stereo).best
        draws.append(cell)
    t1 = time.perf_counter()
    C = len(draws)
    s2 = run_stage2_cells(
        scene,
        draws,
        np.broadcast_to(best.q, (C, 6)),
        [best.M] * C,
        [best.sigma_true] * C,
        horizon_s=stage2_horizon_s,
        threads=threads,
    )
    t2 = time.perf_counter()
    setups = [
        CellSetup(
            scene,
            r.T_camera_model,
            r.T_camera_true,
            int(best.M),
            float(best.sigma_true),
            d.camera,
        )
        for r, d in zip(s2, draws, strict=True)
    ]
    return DrawnCells(
        setups=setups,
        d0=np.array([d.disturbance for d in draws]),
        scales=np.array([d.stage3_scales for d in draws]),
        camera_error_mm=np.array([r.final_position_error_mm for r in s2]),
        camera_error_deg=np.array([r.final_orientation_error_deg for r in s2]),
        stage_seconds={"stage1": t1 - t0, "stage2": t2 - t1},
        q_camera=np.array([r.q_true[-1] for r in s2]),
    )


def visual_servoing_studies(
    cells: DrawnCells,
    plan: CyclePlan,
    joint_sigma_rad,
    encoder_resolution_rad,
    seed: int,
    *,
    settle_s: float = 1.0,
    stabilization_limit_m: float = 0.1e-3,
    label: str = "visual servoing",
    threads: int | None = None,
    batch_runs: int = BATCH_RUNS,
    keep: dict | None = None,
) -> tuple[list[CubeStudy], np.ndarray]:
    """Every drawn cell's unidirectional ISO 9283 study through stage 3, batched per pose.

    :func:`~servocell.iso9283.visual_servoing.cycle_studies` of the cells' setups,
    fixed joint offsets ``d0`` and link factors ``scales``; the other parameters and
    the returns (``studies``, one per cell, and ``measured`` (C, 5)) are as there.
    """
    return cycle_studies(
        cells.setups,
        cells.d0,
        cells.scales,
        plan,
        joint_sigma_rad,
        encoder_resolution_rad,
        seed,
        settle_s=settle_s,
        stabilization_limit_m=stabilization_limit_m,
        label=label,
        threads=threads,
        batch_runs=batch_runs,
        keep=keep,
    )


def interval(values, level: float = 0.9, *, boot: int = 2000, seed: int = 0) -> dict:
    """Spread and mean interval of per-cell values ``(C,)``.

    Returns ``mean``, ``low`` / ``high`` (the central ``level`` percentiles of the
    cells: where a cell falls) and ``mean_low`` / ``mean_high`` (a percentile
    bootstrap interval of the mean at ``level``, ``boot`` resamples, seeded).
    """
    v = as_array("values", values, (None,))
    if not 0.0 < level < 1.0:
        raise InputError("level", "a fraction in (0, 1)", level)
    q = 100.0 * np.array([(1.0 - level) / 2.0, (1.0 + level) / 2.0])
    rng = np.random.default_rng(seed)
    means = v[rng.integers(0, v.size, (int(boot), v.size))].mean(axis=1)
    lo, hi = np.percentile(v, q)
    mlo, mhi = np.percentile(means, q)
    return {
        "cells": int(v.size),
        "level": float(level),
        "mean": float(v.mean()),
        "low": float(lo),
        "high": float(hi),
        "mean_low": float(mlo),
        "mean_high": float(mhi),
    }
