"""The same ISO 9283 study with the camera loop: stage 3 of the pipeline per pose and cycle.

For every pose of the cube and every cycle, stage 3 of the pipeline
(:func:`servocell.pipeline.stage3.run_stage3_batch`, one batch per pose over cells
and cycles: :func:`cycle_studies`) drives the tool robot from its start (the target
plus the scene's ``tool_start_offset``, the same approach every cycle) to the pose,
with the static
camera where stages 1 and 2 left it (:func:`cell_setup`): feedforward inverse
kinematics plus stereo feedback on the tool markers, image noise and frame
averaging included. The attained pose is the true tool pose at the end of the
horizon.

The arm's error is what stage 3 models: a joint disturbance ``d`` added to the
commanded joints. Per cycle ``d = d0 + U(-res/2, res/2) + N(0, sigma^2)``: a fixed
joint offset of the cell ``d0`` (its kinematic error as stage 3 sees it), the encoder
count and the joint repeatability noise of :class:`~servocell.iso9283.robot_alone.RobotAlone`.
:func:`joint_offset_robot` is the robot alone with exactly that error (a joint offset
is a DH ``offset`` error), so the two sides are the same cell.
Stage 3 knows no DH error other than joint offsets: the kinematic error left after
our calibration (:func:`~servocell.iso9283.robot_alone.after_calibration`) enters
only the robot-alone side.

Stage 3 moves at the rated speed only. It runs compiled over the real joint loops:
each pose's horizon is a build of its own (about 7 s to compile with a cold cache,
0.5 s to lower and load from a warm one), then 0.012 s per pose and cycle (50 runs
in 0.58 s measured on a shared 2-core machine), so the standard's 5 x 30 study of
one cell takes about 2 s once built.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from servocell._validate import as_array, positive, whole
from servocell.cores import thread_count
from servocell.errors import InputError
from servocell.iso9283.characteristics import pose_characteristics
from servocell.iso9283.cycle import CyclePlan
from servocell.iso9283.response import pose_overshoot, stabilization_time
from servocell.iso9283.robot_alone import CubeStudy, RobotAlone
from servocell.pipeline.run import PipelineResult
from servocell.pipeline.scene import CellScene, camera_vector
from servocell.pipeline.stage2 import link_scales
from servocell.pipeline.stage3 import run_stage3_batch
from servocell.robots import calibration as cal

__all__ = [
    "BATCH_RUNS",
    "CellSetup",
    "cell_setup",
    "check_study_inputs",
    "cycle_studies",
    "joint_offset_robot",
    "rated_speed_study",
    "visual_servoing_study",
]

#: Stage-3 runs per simulation in :func:`cycle_studies`. A run's inputs on
#: the step grid take about 0.3 MB (a settle of 1 s); a 300-run batch allocates about
#: 90 MB of them, plus its kinematics, fresh each time, and the kernel's page faults
#: cost about 1 s of system CPU per study on the shared 2-core machine. At about 60
#: runs the arrays stay small enough for the allocator to reuse them (system time
#: 0.2 s instead of 3.5 s over 3 studies of 10 cells x 30 cycles; the same bits).
BATCH_RUNS = 60


@dataclass(frozen=True, eq=False)
class CellSetup:
    """What stage 3 needs from stages 1 and 2.

    Attributes
    ----------
    scene : CellScene
    T_camera_model, T_camera_true : (4, 4) ndarray
        The camera pose the models give, and the true one, after stage 2.
    M : int
        Frames averaged.
    sigma_grey : float
        Pixel noise at the camera pose, grey levels.
    camera : (10,) ndarray or None
        The true camera (:func:`servocell.pipeline.scene.true_camera`); None: the
        calibrated lens.
    """

    scene: CellScene
    T_camera_model: np.ndarray
    T_camera_true: np.ndarray
    M: int
    sigma_grey: float
    camera: np.ndarray | None = None


def cell_setup(result: PipelineResult) -> CellSetup:
    """The camera of a pipeline run (:func:`servocell.pipeline.run.run_pipeline`)."""
    from servocell.pipeline.scene import camera_rng, true_camera

    best = result.stage1.best
    return CellSetup(
        result.scene,
        result.stage2.T_camera_model,
        result.stage2.T_camera_true,
        int(best.M),
        float(best.sigma_true),
        # the run's draw: its seed's fifth stream (run_pipeline)
        true_camera(result.scene, camera_rng(np.random.SeedSequence(result.seed))),
    )


def joint_offset_robot(
    scene: CellScene, d0, joint_sigma_rad, encoder_resolution_rad, label: str = "robot alone"
) -> RobotAlone:
    """The robot alone whose only kinematic error is the joint offset ``d0`` (6,) rad."""
    d0 = as_array("d0", d0, (6,))
    nominal = scene.tool_robot
    return RobotAlone(
        cal.joint_offset(nominal, d0),  # true FK(q) = nominal FK(q + d0)
        nominal,
        joint_sigma_rad=joint_sigma_rad,
        encoder_resolution_rad=encoder_resolution_rad,
        label=label,
    )


def check_study_inputs(
    joint_sigma_rad, encoder_resolution_rad, settle_s: float, stabilization_limit_m: float
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """A stage-3 study's arm noise and horizons, checked (in this order).

    Returns
    -------
    sigma, resolution : (6,) ndarray, rad
        ``joint_sigma_rad``, ``encoder_resolution_rad``.
    settle_s, limit : float
        ``settle_s`` (s) and ``stabilization_limit_m`` (m), both > 0.
    """
    sigma = as_array("joint_sigma_rad", joint_sigma_rad, (6,))
    res = as_array("encoder_resolution_rad", encoder_resolution_rad, (6,))
    return (
        sigma,
        res,
        positive("settle_s", settle_s),
        positive("stabilization_limit_m", stabilization_limit_m),
    )


def rated_speed_study(
    label: str,
    commanded: np.ndarray,
    positions: np.ndarray,
    orientations: np.ndarray,
    pst: np.ndarray,
    pso: np.ndarray,
    move: np.ndarray,
    limit: float,
    sigma: np.ndarray,
    seed: int,
) -> CubeStudy:
    """The :class:`CubeStudy` of one cell's unidirectional cycles at the rated speed only.

    Parameters
    ----------
    label : str
    commanded : (5, 4, 4) ndarray
        The cube's poses.
    positions, orientations : (5, n, 3), (5, n, 3, 3) ndarray
        The attained tool poses per pose and cycle, m.
    pst, pso, move : (5,) ndarray
        Per pose: stabilization time (s) and overshoot (m), the largest over the
        stabilization cycles, and the move time (s).
    limit : float
        The stabilization band, m.
    sigma : (6,) ndarray
        The joint repeatability noise, rad.
    seed : int
    """
    chars = [
        pose_characteristics(
            positions[k], commanded[k, :3, 3], orientations[k], commanded[k, :3, :3]
        )
        for k in range(5)
    ]
    return CubeStudy(
        label=label,
        commanded=commanded,
        positions=positions,
        orientations=orientations,
        characteristics=chars,
        vap_m=None,
        speed_fractions=(1.0,),
        stabilization_time_s={1.0: pst},
        overshoot_m={1.0: pso},
        move_s={1.0: move},
        cycle_time_s={1.0: move + pst},
        stabilization_limit_m=limit,
        joint_sigma_rad=sigma,
        seed=int(seed),
    )


def visual_servoing_study(
    setup: CellSetup,
    plan: CyclePlan,
    d0,
    joint_sigma_rad,
    encoder_resolution_rad,
    seed: int,
    *,
    settle_s: float = 1.0,
    stabilization_limit_m: float = 0.1e-3,
    label: str = "visual servoing",
) -> CubeStudy:
    """One cell's unidirectional cycles through stage 3 (:func:`cycle_studies`).

    The cell's true link factors are drawn once from ``seed``
    (:func:`servocell.pipeline.stage2.link_scales`): every cycle runs the same robot.

    Parameters
    ----------
    setup : CellSetup
    plan : CyclePlan
        Its cube and number of cycles are used (one move per pose and cycle, from
        the scene's start offset); speed: rated only.
    d0, joint_sigma_rad, encoder_resolution_rad : (6,) array_like, rad
        The arm's error model (module docstring).
    seed : int
        Seeds the per-cycle joint draws and every run's image noise.
    settle_s : float
        Stage 3 horizon after its feedforward move, s.
    stabilization_limit_m : float
        Band of the stabilization time, m.
    """
    whole("seed", seed, 0, "a non-negative int")
    d0 = as_array("d0", d0, (6,))
    # the cell's one true robot, from a stream of the seed the cycles do not draw from
    rng = np.random.default_rng(np.random.SeedSequence(int(seed)).spawn(3)[2])
    scales = link_scales(setup.scene, rng)
    (study,), _ = cycle_studies(
        [setup],
        d0[None],
        scales[None],
        plan,
        joint_sigma_rad,
        encoder_resolution_rad,
        seed,
        settle_s=settle_s,
        stabilization_limit_m=stabilization_limit_m,
        label=label,
    )
    return study


def cycle_studies(
    setups: list[CellSetup],
    d0: np.ndarray,
    scales: np.ndarray,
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
    """Cells' unidirectional ISO 9283 studies through stage 3, batched per pose.

    Per cell ``i`` and cycle the joint disturbance is ``d0[i] + U(-res/2, res/2) +
    N(0, sigma^2)`` (module docstring) on the cell's one true robot ``scales[i]``.

    Parameters
    ----------
    setups : list of CellSetup
        Each cell's camera after stage 2 (they share the first one's scene).
    d0 : (C, 6) array_like, rad
        Each cell's fixed joint offset of the tool robot.
    scales : (C, 2, 6) array_like
        Each cell's true link mass and inertia factors
        (:func:`servocell.pipeline.stage2.link_scales`).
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
    label : str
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
    whole("seed", seed, 0, "a non-negative int")
    sigma, res, settle_s, limit = check_study_inputs(
        joint_sigma_rad, encoder_resolution_rad, settle_s, stabilization_limit_m
    )
    threads = thread_count(threads)
    per = whole("batch_runs", batch_runs, 1, "a positive int")
    if not setups:
        raise InputError("setups", "at least one CellSetup", setups)
    C, n = len(setups), plan.cycles
    d0 = as_array("d0", d0, (C, 6))
    scales = as_array("scales", scales, (C, 2, 6))
    scene = setups[0].scene
    T_cmd = plan.cube.poses
    rng_joint, rng_seed = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    # (pose, cell, cycle): the batch of a pose is cells x cycles, cell-major
    d = (
        d0[None, :, None, :]
        + rng_joint.uniform(-0.5, 0.5, (5, C, n, 6)) * res
        + rng_joint.standard_normal((5, C, n, 6)) * sigma
    )
    seeds = rng_seed.integers(2**63 - 1, size=(5, C, n))
    Tm = np.repeat(np.array([s.T_camera_model for s in setups]), n, axis=0)
    Tt = np.repeat(np.array([s.T_camera_true for s in setups]), n, axis=0)
    M = np.repeat([s.M for s in setups], n)
    sg = np.repeat([s.sigma_grey for s in setups], n)
    cams = np.repeat(
        np.array(
            [camera_vector(scene.lens.camera) if s.camera is None else s.camera for s in setups]
        ),
        n,
        axis=0,
    )
    scales = np.repeat(scales, n, axis=0)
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
