"""The sequential procedure of paper Figure 5: stage 1, then 2, then 3, with the budget.

One seed drives everything through independent streams
(``numpy.random.SeedSequence(seed).spawn``): hand-eye error, stage 1 pictures,
stage 2 compliance and noise, stage 3 disturbance and noise, and (a fifth stream,
spawned after them) the camera calibration's error. Changing a stage's settings
does not change the random draws of the others.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import multiprocessing as mp
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from servocell.cores import usable_cores
from servocell.pipeline.budget import budget_vs_distance, precision_budget, two_marker_case
from servocell.pipeline.scene import (
    CellScene,
    camera_rng,
    default_scene,
    stereo_with,
    true_camera,
    true_mounting,
)
from servocell.pipeline.sensing import LEFT
from servocell.pipeline.stage1 import Stage1Result, Viewpoint, pattern_search
from servocell.pipeline.stage2 import (
    Stage2Result,
    image_jacobian,
    run_stage2,
    run_stage2_batch,
    stage_draws,
)
from servocell.pipeline.stage3 import Stage3Result, run_stage3, run_stage3_batch
from servocell.workers import worker_init

__all__ = [
    "CellDraws",
    "PipelineResult",
    "draw_cell",
    "run_cells",
    "run_pipeline",
    "run_stage2_cells",
]


@dataclass
class PipelineResult:
    """Everything the procedure produced.

    Attributes
    ----------
    scene : CellScene
    seed : int
    stage1, stage2, stage3 : the stage results
    budget : dict
        :func:`servocell.pipeline.budget.precision_budget` at the chosen pose.
    two_markers : dict
        :func:`servocell.pipeline.budget.two_marker_case`.
    metrics : dict
        JSON-ready figures (see :func:`run_pipeline`).
    seconds : dict
        Wall-clock seconds of each stage (``stage1``, ``stage2``, ``stage3``,
        ``rest``); not part of the metrics (they describe the machine).
    """

    scene: CellScene
    seed: int
    stage1: Stage1Result
    stage2: Stage2Result
    stage3: Stage3Result
    budget: dict[str, Any]
    two_markers: dict[str, Any]
    metrics: dict[str, Any]
    seconds: dict[str, float] = field(default_factory=dict)


def run_pipeline(
    scene: CellScene | None = None,
    seed: int = 20261213,
    *,
    stage2_horizon_s: float = 2.0,
    stage3_settle_s: float = 2.0,
    engine: str = "auto",
) -> PipelineResult:
    """Run the three stages on ``scene`` (default :func:`default_scene`).

    Metrics: ``stage1_pose_q_deg``, ``stage1_images_to_average``,
    ``stage1_time_s`` and ``stage1_energy_j`` (the cost terms at the chosen pose),
    ``stage1_cost``, ``stage2_reference_error_px`` (noise-free true image of the
    references minus ``p_R``, RMS over the 16 coordinates),
    ``stage2_camera_pose_error_mm`` / ``_deg`` (true camera pose against the
    model's), ``stage3_tool_position_error_m`` / ``stage3_tool_orientation_error_deg``
    (true tool against the true target, at the end), ``stageN_duration_s``, the
    budget under ``budget``, ``goal_met``, the seed, the inner loops
    (``inner_loop``: the real joint loops on the robot plant, or ``T_in``) and the
    model error ``link_mass_error``. ``engine`` is the simulator's for stages 2-3.
    """
    scene = default_scene() if scene is None else scene
    ss = np.random.SeedSequence(seed)
    r_mount, r1, r2, r3 = (np.random.default_rng(s) for s in ss.spawn(4))
    X_true = true_mounting(scene, r_mount)
    cam_true = true_camera(scene, camera_rng(ss))

    t0 = time.perf_counter()
    s1 = pattern_search(scene, r1, stereo=stereo_with(scene.stereo, cam_true))
    best = s1.best
    q_v = best.q
    t1 = time.perf_counter()
    s2 = run_stage2(
        scene,
        q_v,
        best.M,
        best.sigma_true,
        X_true,
        r2,
        horizon_s=stage2_horizon_s,
        engine=engine,
        camera=cam_true,
    )
    t2 = time.perf_counter()
    s3 = run_stage3(
        scene,
        s2.T_camera_model,
        s2.T_camera_true,
        best.M,
        best.sigma_true,
        r3,
        settle_s=stage3_settle_s,
        engine=engine,
        camera=cam_true,
    )
    t3 = time.perf_counter()
    budget = precision_budget(
        scene,
        best.M,
        best.sigma_true,
        s2.T_camera_model,
        q_v,
        final_position_error_m=s3.final_position_error_m,
        final_orientation_error_deg=s3.final_orientation_error_deg,
    )
    two = two_marker_case(scene)
    J16 = image_jacobian(scene, q_v)
    sv16 = np.linalg.svd(J16, compute_uv=False)
    sv8 = np.linalg.svd(J16[LEFT(4)], compute_uv=False)
    metrics: dict[str, Any] = {
        "seed": seed,
        "stage1_pose_q_deg": [round(math.degrees(x), 4) for x in q_v],
        "stage1_viewpoint_az_el_deg": [best.az_deg, best.el_deg],
        "stage1_sigma_estimated_grey": best.sigma_est,
        "stage1_sigma_true_grey": best.sigma_true,
        "stage1_images_to_average": int(best.M),
        "stage1_time_s": best.time_s,
        "stage1_energy_j": best.energy_j,
        "stage1_cost": best.cost,
        "stage1_poses_visited": len(s1.visited),
        "stage1_poses_admissible": sum(v.admissible for v in s1.visited),
        "stage1_duration_s": s1.duration_s,
        "stage2_compliance_deg": [float(x) for x in s2.compliance_deg],
        "stage2_initial_camera_pose_error_mm": s2.initial_position_error_mm,
        "stage2_initial_camera_pose_error_deg": s2.initial_orientation_error_deg,
        "stage2_reference_error_px": s2.final_reference_error_px,
        "stage2_camera_pose_error_mm": s2.final_position_error_mm,
        "stage2_camera_pose_error_deg": s2.final_orientation_error_deg,
        "stage2_features_used": s2.features_used,
        "stage2_jacobian_cond_16": s2.cond_16,
        "stage2_jacobian_cond_8": s2.cond_8,
        "stage2_twist_jacobian_cond_16": s2.cond_twist_16,
        "stage2_twist_jacobian_cond_8": s2.cond_twist_8,
        "stage2_jacobian_smallest_sv_16": float(sv16[-1]),
        "stage2_jacobian_smallest_sv_8": float(sv8[-1]),
        "stage2_duration_s": s2.duration_s,
        "stage3_disturbance_deg": [float(x) for x in s3.disturbance_deg],
        "stage3_start_in_view": s3.start_in_view,
        "stage3_entered_view_s": s3.entered_view_s,
        "stage3_tool_position_error_m": s3.final_position_error_m,
        "stage3_tool_orientation_error_deg": s3.final_orientation_error_deg,
        "stage3_tool_position_rms_tail_m": s3.rms_position_error_m,
        "stage3_tool_orientation_rms_tail_deg": s3.rms_orientation_error_deg,
        "stage3_move_s": s3.move_s,
        "stage3_duration_s": s3.duration_s,
        "inner_loop": s2.inner_loop,
        "link_mass_error": scene.cell.disturbances.link_mass_error,
        "goal_met": budget["goal_met"],
        "budget": budget,
        "budget_vs_distance": budget_vs_distance(scene, best.az_deg, best.el_deg),
        "two_markers": two,
    }
    seconds = {
        "stage1": t1 - t0,
        "stage2": t2 - t1,
        "stage3": t3 - t2,
        "rest": time.perf_counter() - t3,
    }
    return PipelineResult(scene, seed, s1, s2, s3, budget, two, metrics, seconds)


@dataclass(frozen=True, eq=False)
class CellDraws:
    """One cell's draws from its seed, split into streams as :func:`run_pipeline` splits it.

    Attributes
    ----------
    stage1_rng : numpy.random.Generator
        Stage 1's stream (its pictures' noise), nothing drawn from it yet.
    T_flange_camera_true : (4, 4) ndarray
        The true hand-eye mounting (:func:`~servocell.pipeline.scene.true_mounting`), m.
    camera : (10,) ndarray
        The true camera (:func:`~servocell.pipeline.scene.true_camera`).
    compliance, stage2_scales, stage2_seed : (6,) ndarray rad, (2, 6) ndarray, int
        Stage 2's draws (:func:`~servocell.pipeline.stage2.stage_draws`).
    disturbance, stage3_scales, stage3_seed : (6,) ndarray rad, (2, 6) ndarray, int
        Stage 3's.
    """

    stage1_rng: np.random.Generator
    T_flange_camera_true: np.ndarray
    camera: np.ndarray
    compliance: np.ndarray
    stage2_scales: np.ndarray
    stage2_seed: int
    disturbance: np.ndarray
    stage3_scales: np.ndarray
    stage3_seed: int


def draw_cell(scene: CellScene, ss: np.random.SeedSequence) -> CellDraws:
    """The draws of the cell of ``ss``: what :func:`run_pipeline` draws for its seed.

    The streams ``ss.spawn(4)`` (mounting, stage 1, stage 2, stage 3) and the camera's
    (:func:`~servocell.pipeline.scene.camera_rng`); stages 2 and 3 draw in the order
    :func:`~servocell.pipeline.stage2.run_stage2` and
    :func:`~servocell.pipeline.stage3.run_stage3` do.
    """
    r_mount, r1, r2, r3 = (np.random.default_rng(s) for s in ss.spawn(4))
    X_true = true_mounting(scene, r_mount)
    cam = true_camera(scene, camera_rng(ss))
    delta, sc2, seed2 = stage_draws(scene, r2, scene.cell.disturbances.camera_joint_rad)
    d, sc3, seed3 = stage_draws(scene, r3, scene.cell.disturbances.tool_joint_rad)
    return CellDraws(r1, X_true, cam, delta, sc2, seed2, d, sc3, seed3)


def run_stage2_cells(
    scene: CellScene,
    cells: Sequence[CellDraws],
    q_v: np.ndarray,
    M,
    sigma_grey,
    **options,
) -> list[Stage2Result]:
    """:func:`~servocell.pipeline.stage2.run_stage2_batch` of drawn cells, one run each.

    Each run takes its cell's true mounting, compliance, link factors, noise seed and
    true camera; ``q_v`` (C, 6) rad, ``M`` (C,) and ``sigma_grey`` (C,) grey levels are
    stage 1's; ``options`` go to the batch as they are.
    """
    return run_stage2_batch(
        scene,
        q_v,
        M,
        sigma_grey,
        np.array([c.T_flange_camera_true for c in cells]),
        np.array([c.compliance for c in cells]),
        [c.stage2_seed for c in cells],
        scales=np.array([c.stage2_scales for c in cells]),
        camera=np.array([c.camera for c in cells]),
        **options,
    )


def run_cells(
    scene: CellScene | None = None,
    seeds: Sequence[int] = (20261213,),
    *,
    stage2_horizon_s: float = 2.0,
    stage3_settle_s: float = 2.0,
    engine: str = "auto",
    workers: int | None = None,
) -> list[dict[str, Any]]:
    """A Monte Carlo of whole cells: one cell per seed, stages 2 and 3 each as one batch.

    Every cell draws exactly what :func:`run_pipeline` draws for its seed (the same
    streams in the same order), so cell ``i`` gives the stage results of
    ``run_pipeline(scene, seeds[i])``; only stage 1 runs cell by cell, on ``workers``
    processes (default :func:`servocell.cores.usable_cores`; 1: in this process).
    Each cell's stage 1 depends on its seed alone, so the results do not depend on
    the number of workers.

    Returns
    -------
    list of dict
        Per cell: ``seed``, ``stage1_images_to_average``, ``stage2_camera_pose_error_mm``,
        ``stage2_camera_pose_error_deg``, ``stage3_tool_position_error_m``,
        ``stage3_tool_orientation_error_deg``, ``stage3_tool_position_rms_tail_m``,
        ``goal_met`` (the final tool error within the scene's goal).
    """
    scene = default_scene() if scene is None else scene
    cells = [draw_cell(scene, np.random.SeedSequence(int(seed))) for seed in seeds]
    bests = _stage1_bests(scene, seeds, cells, workers)
    s2 = run_stage2_cells(
        scene,
        cells,
        np.array([b.q for b in bests]),
        [b.M for b in bests],
        [b.sigma_true for b in bests],
        horizon_s=stage2_horizon_s,
        engine=engine,
    )
    s3 = run_stage3_batch(
        scene,
        np.array([r.T_camera_model for r in s2]),
        np.array([r.T_camera_true for r in s2]),
        [b.M for b in bests],
        [b.sigma_true for b in bests],
        np.array([c.disturbance for c in cells]),
        [c.stage3_seed for c in cells],
        scales=np.array([c.stage3_scales for c in cells]),
        settle_s=stage3_settle_s,
        engine=engine,
        camera=np.array([c.camera for c in cells]),
    )
    out = []
    for seed, best, a, b in zip(seeds, bests, s2, s3, strict=True):
        out.append(
            {
                "seed": int(seed),
                "stage1_images_to_average": int(best.M),
                "stage2_camera_pose_error_mm": a.final_position_error_mm,
                "stage2_camera_pose_error_deg": a.final_orientation_error_deg,
                "stage3_tool_position_error_m": b.final_position_error_m,
                "stage3_tool_orientation_error_deg": b.final_orientation_error_deg,
                "stage3_tool_position_rms_tail_m": b.rms_position_error_m,
                "goal_met": bool(
                    b.final_position_error_m <= scene.cell.goals.position_m
                    and math.radians(b.final_orientation_error_deg)
                    <= scene.cell.goals.orientation_rad
                ),
            }
        )
    return out


#: The scene of a stage-1 worker process (inherited at the fork, never pickled).
_WORKER_SCENE: list[CellScene] = []


def _set_worker_scene(scene: CellScene) -> None:
    worker_init(cores=1)  # one core each: the workers share the machine
    _WORKER_SCENE[:] = [scene]


def _search(scene: CellScene, cell: CellDraws) -> Viewpoint:
    """Stage 1's chosen viewpoint of a drawn cell (its stream and true camera)."""
    return pattern_search(
        scene, cell.stage1_rng, stereo=stereo_with(scene.stereo, cell.camera)
    ).best


def _stage1_best(seed: int) -> Viewpoint:
    """A worker's :func:`_search` of the cell of ``seed`` (drawn here, as run_pipeline's)."""
    scene = _WORKER_SCENE[0]
    return _search(scene, draw_cell(scene, np.random.SeedSequence(int(seed))))


def _stage1_bests(
    scene: CellScene, seeds: Sequence[int], cells: Sequence[CellDraws], workers: int | None
) -> list[Viewpoint]:
    """:func:`_search` of every cell (drawn from ``seeds``), in order, on up to ``workers``
    processes.

    Forked workers share the parent's scene and compiled builds as they are and draw
    their cells again from the seeds; a worker per core, and none for fewer than two
    cells per worker (the fork and the hand-back would cost more than they save).
    """
    n = usable_cores() if workers is None else int(workers)
    n = min(n, len(seeds) // 2)
    if n < 2:
        return [_search(scene, c) for c in cells]
    with cf.ProcessPoolExecutor(
        max_workers=n,
        mp_context=mp.get_context("fork"),
        initializer=_set_worker_scene,
        initargs=(scene,),
    ) as pool:
        return list(pool.map(_stage1_best, [int(s) for s in seeds]))
