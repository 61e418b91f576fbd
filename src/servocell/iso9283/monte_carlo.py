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

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from servocell._validate import as_array
from servocell.cores import usable_cores
from servocell.errors import InputError
from servocell.iso9283.cycle import CyclePlan
from servocell.iso9283.response import pose_overshoot, stabilization_time
from servocell.iso9283.robot_alone import CubeStudy
from servocell.iso9283.visual_servoing import CellSetup, check_study_inputs, rated_speed_study
from servocell.pipeline.run import draw_cell, run_stage2_cells
from servocell.pipeline.scene import CellScene, camera_vector, stereo_with
from servocell.pipeline.stage1 import pattern_search
from servocell.pipeline.stage3 import run_stage3_batch

__all__ = ["BATCH_RUNS", "DrawnCells", "draw_cells", "interval", "visual_servoing_studies"]

#: Stage-3 runs per simulation in :func:`visual_servoing_studies`. A run's inputs on
#: the step grid take about 0.3 MB (a settle of 1 s); a 300-run batch allocates about
#: 90 MB of them, plus its kinematics, fresh each time, and the kernel's page faults
#: cost about 1 s of system CPU per study on the shared 2-core machine. At about 60
#: runs the arrays stay small enough for the allocator to reuse them (system time
#: 0.2 s instead of 3.5 s over 3 studies of 10 cells x 30 cycles; the same bits).
BATCH_RUNS = 60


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

    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError("seed", "a non-negative int", seed)
    if isinstance(cells, bool) or not isinstance(cells, (int, np.integer)) or cells < 1:
        raise InputError("cells", "a positive int", cells)
    threads = _threads(threads)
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
    """Every cell's unidirectional ISO 9283 study through stage 3, batched per pose.

    Parameters
    ----------
    cells : DrawnCells
    plan : CyclePlan
        Its cube and number of cycles ``n``; rated speed only.
    joint_sigma_rad, encoder_resolution_rad : (6,) array_like, rad
        Joint repeatability noise (std) and encoder count.
    seed : int
        Seeds the per-cycle joint draws and every run's image noise.
    settle_s : float
        Stage 3 horizon after its feedforward move, s.
    stabilization_limit_m : float
        Band of the stabilization time, m.
    threads : int, optional
        Threads each stage-3 batch runs on (default every available core,
        :func:`servocell.cores.usable_cores`; the same results for any number).
    batch_runs : int
        Runs per stage-3 simulation (default :data:`BATCH_RUNS`): the same results
        for any value, only the memory and the time differ.
    keep : dict, optional
        Filled with the stage-3 results the 3-D replay shows, by ``(pose, cell,
        cycle)`` (indices from 0): per pose, cell 0's first cycle and the first cycle
        (cell-major) in which the tool never came into view, if any.

    Returns
    -------
    studies : list of CubeStudy
        One per cell; PSt and PSo the largest over the plan's stabilization cycles.
    measured : (C, 5) ndarray of int
        Per cell and pose, the cycles in which all markers came into view (the
        camera loop took over); in the others the tool stays where the
        feedforward and the joint error put it.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError("seed", "a non-negative int", seed)
    sigma, res, settle_s, limit = check_study_inputs(
        joint_sigma_rad, encoder_resolution_rad, settle_s, stabilization_limit_m
    )
    threads = _threads(threads)
    if (
        isinstance(batch_runs, bool)
        or not isinstance(batch_runs, (int, np.integer))
        or batch_runs < 1
    ):
        raise InputError("batch_runs", "a positive int", batch_runs)
    per = int(batch_runs)
    C, n = len(cells.setups), plan.cycles
    scene = cells.setups[0].scene
    T_cmd = plan.cube.poses
    rng_joint, rng_seed = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    # (pose, cell, cycle): the batch of a pose is cells x cycles, cell-major
    d = (
        cells.d0[None, :, None, :]
        + rng_joint.uniform(-0.5, 0.5, (5, C, n, 6)) * res
        + rng_joint.standard_normal((5, C, n, 6)) * sigma
    )
    seeds = rng_seed.integers(2**63 - 1, size=(5, C, n))
    Tm = np.repeat(np.array([s.T_camera_model for s in cells.setups]), n, axis=0)
    Tt = np.repeat(np.array([s.T_camera_true for s in cells.setups]), n, axis=0)
    M = np.repeat([s.M for s in cells.setups], n)
    sg = np.repeat([s.sigma_grey for s in cells.setups], n)
    cams = np.repeat(
        np.array(
            [
                camera_vector(scene.lens.camera) if s.camera is None else s.camera
                for s in cells.setups
            ]
        ),
        n,
        axis=0,
    )
    scales = np.repeat(cells.scales, n, axis=0)
    positions = np.zeros((C, 5, n, 3))
    orientations = np.zeros((C, 5, n, 3, 3))
    pst, pso, move = np.zeros((C, 5)), np.zeros((C, 5)), np.zeros(5)
    measured = np.zeros((C, 5), dtype=int)
    d = d.reshape(5, C * n, 6)
    seeds = seeds.reshape(5, C * n)
    for k in range(5):
        scene_k = dataclasses.replace(scene, tool_target=T_cmd[k])
        runs = []
        for start in range(0, C * n, per):
            b = slice(start, start + per)
            runs += run_stage3_batch(
                scene_k,
                Tm[b],
                Tt[b],
                M[b],
                sg[b],
                d[k, b],
                seeds[k, b],
                scales=scales[b],
                settle_s=settle_s,
                threads=threads,
                camera=cams[b],
            )
        move[k] = runs[0].move_s
        if keep is not None:
            keep[(k, 0, 0)] = runs[0]
            lost = next((j for j, r in enumerate(runs) if r.entered_view_s is None), None)
            if lost is not None:
                keep[(k, lost // n, lost % n)] = runs[lost]
        for i in range(C):
            for c in range(n):
                r = runs[i * n + c]
                positions[i, k, c] = r.final_tool_pose[:3, 3]
                orientations[i, k, c] = r.final_tool_pose[:3, :3]
                measured[i, k] += r.entered_view_s is not None
                if c < plan.stabilization_cycles:
                    pst[i, k] = max(
                        pst[i, k], stabilization_time(r.t, r.tool_positions, r.move_s, limit)
                    )
                    pso[i, k] = max(pso[i, k], pose_overshoot(r.tool_positions))
    studies = [
        rated_speed_study(
            label,
            T_cmd,
            positions[i],
            orientations[i],
            pst[i],
            pso[i],
            move.copy(),
            limit,
            sigma,
            seed,
        )
        for i in range(C)
    ]
    return studies, measured


def _threads(threads: int | None) -> int:
    if threads is None:
        return usable_cores()
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise InputError("threads", "a positive int or None", threads)
    return int(threads)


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
