"""The same ISO 9283 study with the camera loop: stage 3 of the pipeline per pose and cycle.

For every pose of the cube and every cycle, :func:`servocell.pipeline.stage3.run_stage3`
drives the tool robot from its start (the target plus the scene's
``tool_start_offset``, the same approach every cycle) to the pose, with the static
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

from servocell._validate import as_array, positive
from servocell.errors import InputError
from servocell.iso9283.characteristics import pose_characteristics
from servocell.iso9283.cycle import CyclePlan
from servocell.iso9283.response import pose_overshoot, stabilization_time
from servocell.iso9283.robot_alone import CubeStudy, RobotAlone
from servocell.pipeline.run import PipelineResult
from servocell.pipeline.scene import CellScene
from servocell.pipeline.stage3 import run_stage3
from servocell.robots import calibration as cal

__all__ = [
    "CellSetup",
    "cell_setup",
    "check_study_inputs",
    "joint_offset_robot",
    "rated_speed_study",
    "visual_servoing_study",
]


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
    """Run the plan's unidirectional cycles through stage 3 (module docstring).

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
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError("seed", "a non-negative int", seed)
    d0 = as_array("d0", d0, (6,))
    sigma, res, settle_s, limit = check_study_inputs(
        joint_sigma_rad, encoder_resolution_rad, settle_s, stabilization_limit_m
    )
    n = plan.cycles
    streams = np.random.SeedSequence(int(seed)).spawn(1 + 5 * n)
    rng_joint = np.random.default_rng(streams[0])
    T_cmd = plan.cube.poses
    positions = np.zeros((5, n, 3))
    orientations = np.zeros((5, n, 3, 3))
    pst, pso, move = np.zeros(5), np.zeros(5), np.zeros(5)
    for k in range(5):
        scene_k = dataclasses.replace(setup.scene, tool_target=T_cmd[k])
        for c in range(n):
            d = d0 + rng_joint.uniform(-0.5, 0.5, 6) * res + rng_joint.standard_normal(6) * sigma
            r = run_stage3(
                scene_k,
                setup.T_camera_model,
                setup.T_camera_true,
                setup.M,
                setup.sigma_grey,
                np.random.default_rng(streams[1 + k * n + c]),
                settle_s=settle_s,
                disturbance=d,
                camera=setup.camera,
            )
            positions[k, c] = r.final_tool_pose[:3, 3]
            orientations[k, c] = r.final_tool_pose[:3, :3]
            # the standard's stabilization cycles: the largest over the first ones
            if c < plan.stabilization_cycles:
                pst[k] = max(pst[k], stabilization_time(r.t, r.tool_positions, r.move_s, limit))
                pso[k] = max(pso[k], pose_overshoot(r.tool_positions))
                move[k] = r.move_s
    return rated_speed_study(
        label, T_cmd, positions, orientations, pst, pso, move, limit, sigma, seed
    )
