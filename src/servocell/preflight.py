"""Every check of a cell that needs its models, before any stage runs or anything is written.

:func:`preflight` loads the cell's robots, designs the 6-DOF outer loop and solves
inverse kinematics for every pose a stage will ask for (the reach of iso9283's cube,
vs_6dof's and stage 3's starts), so a cell that cannot run is refused naming the field
that decides it (:class:`~servocell.config.ConfigError`) instead of failing mid-run.
"""

from __future__ import annotations

import math

import numpy as np

from servocell._validate import joint_angles_within
from servocell.cell import Cell
from servocell.cell.scene import in_file_unit
from servocell.config import ConfigError
from servocell.errors import Described, InputError, ServocellError
from servocell.pipeline.scene import cell_scene
from servocell.scenarios.cell_stages import stage_spec

__all__ = [
    "MAX_FRAMES_PER_MEASUREMENT",
    "MAX_SETTLING_FRAMES",
    "SISO_STAGES",
    "SIX_DOF_STAGES",
    "load_robot",
    "preflight",
]

#: Frames a pipeline measurement may average (stage 1's M); more is not a cell.
MAX_FRAMES_PER_MEASUREMENT = 100_000
#: Frames the pipeline's outer loop may take to settle (its noise budget's horizon).
MAX_SETTLING_FRAMES = 100_000

SIX_DOF_STAGES = ("pipeline", "vs_6dof", "iso9283")
#: The SISO stages with an inner-loop option (``<stage>.inner_loop``).
SISO_STAGES = ("camera_adjustment", "tool_manipulation")


def preflight(cell: Cell) -> None:
    """The checks that need the models, for every stage, before any stage runs.

    - the robots load, have six joints and link masses (a 6-DOF stage needs both,
      the joint loop the tool robot);
    - the joint loop's angles are inside the tool robot's joint limits;
    - a SISO stage over the real joint (``<stage>.inner_loop = "joint"``): its robot
      loads with six joints and masses and holds the stage's pose within its limits;
    - a 6-DOF stage's outer loop can be designed and settles within
      :data:`MAX_SETTLING_FRAMES` frames; the tool robot reaches the target and the
      tool's start pose by inverse kinematics within its joint limits; the stage-1
      start viewpoint is reachable with the reference markers in view; the frames
      stage 1 must average are not absurd;
    - every pose a 6-DOF stage solves inverse kinematics for (:func:`_check_stage_poses`:
      iso9283's cube P1-P5, vs_6dof's stage-2 and stage-3 poses) is reached within
      the joint limits, from the stage's own starting guesses.

    Raises
    ------
    ConfigError
        Naming the field.
    """
    stages = set(cell.stages)
    if "joint_loop" in stages:
        _check_joint_loop(cell)
    for stage in stages & set(SISO_STAGES):
        if getattr(cell, stage).inner_loop == "joint":
            _check_siso_joint(cell, stage)
    if stages & {"pipeline", "iso9283"}:
        _check_pipeline_camera(cell)
    if stages & set(SIX_DOF_STAGES):
        _check_six_dof(cell)
        _check_stage_poses(cell, stages)


def _check_pipeline_camera(cell: Cell) -> None:
    """The camera latency the pipeline and iso9283 stages can simulate.

    Their measurement is computed at a frame from that frame's image and applied from
    a later frame on (a shift register of ``camera.latency_frames`` errors), so a
    latency of 0 (the error applied at the instant of its own exposure) is refused.
    """
    stages = [s for s in cell.stages if s in ("pipeline", "iso9283")]
    if cell.camera.latency_frames < 1:
        raise ConfigError(
            "camera.latency_frames",
            f"1 to 10 frames in the {' and '.join(stages)} stage"
            f"{'s' if len(stages) > 1 else ''} (a frame's error is applied from the next "
            "frame on)",
            cell.camera.latency_frames,
        )


def load_robot(cell: Cell, which: str):
    """The cell's ``camera`` or ``tool`` robot (``which``), its six joints checked."""
    from servocell.robots.catalog import load_six_joint_robot

    section = getattr(cell, f"{which}_robot")
    # a cell's robot: check_cell refused a xacro model unless the runner allowed it
    robot, _ = load_six_joint_robot(
        section.model,
        f"{which}_robot.model",
        ConfigError,
        allow_xacro=True,
        flange_link=section.flange_link,
        flange_field=f"{which}_robot.flange_link",
    )
    return robot


def _check_siso_joint(cell: Cell, stage: str) -> None:
    """The robot a SISO stage's real joint turns loads, and holds its pose within limits."""
    from servocell.scenarios.siso_inner import spec_inner

    load_robot(cell, "camera" if stage == "camera_adjustment" else "tool")
    try:
        spec_inner(stage_spec(cell, stage))
    except InputError as err:
        raise ConfigError(err.field, err.expected, err.got) from None


def _check_joint_loop(cell: Cell) -> None:
    robot = load_robot(cell, "tool")
    lim = cell.tool_robot.joint_limits_rad
    qlim = robot.qlim if lim is None else np.asarray(lim, float)
    j = cell.joint_loop
    angles = {
        "q_start_deg": np.rad2deg(j.q_start_rad).tolist(),
        "q_target_deg": np.rad2deg(j.q_target_rad).tolist(),
    }
    joint_angles_within("joint_loop", angles, np.rad2deg(qlim), cell.tool_robot.model, ConfigError)


def _check_six_dof(cell: Cell) -> None:
    from servocell.errors import UnreachablePoseError
    from servocell.pipeline.cascade import outer_controller
    from servocell.pipeline.scene import viewpoint_pose
    from servocell.pipeline.sensing import seen
    from servocell.pipeline.stage1 import evaluate_viewpoint

    for which in ("camera", "tool"):
        load_robot(cell, which)
    scene = cell_scene(cell)
    try:
        outer_controller(cell.control.tau_in_s, cell.control.wn_rad_s, cell.control.zeta)
    except (ServocellError, ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        raise ConfigError(
            "control.wn_rad_s",
            f"an outer loop the Youla design can build (with zeta = {cell.control.zeta:g}, "
            f"tau_in_s = {cell.control.tau_in_s:g} s)",
            f"{cell.control.wn_rad_s:g} ({exc})",
        ) from None
    # the noise budget integrates the loop's step response over 20 / (min(zeta, 1) wn)
    # at the frame rate (pipeline.budget.loop_noise_factor), once per viewpoint: a loop
    # that slow (wn 0.01 rad/s at 1 kHz took 3 minutes) is no servoing loop
    frames = (
        20.0 / (min(cell.control.zeta, 1.0) * cell.control.wn_rad_s) * cell.camera.frame_rate_hz
    )
    if not frames <= MAX_SETTLING_FRAMES:
        raise ConfigError(
            "control.wn_rad_s",
            f"an outer loop settling within {MAX_SETTLING_FRAMES:,} frames "
            "(20 / (min(zeta, 1) wn) x camera.frame_rate_hz)",
            Described(
                f"{cell.control.wn_rad_s:g} rad/s with zeta = {cell.control.zeta:g} "
                f"at {cell.camera.frame_rate_hz:g} Hz "
                f"({frames:.3g} frames)"
            ),
        )
    robot = scene.tool_robot
    for field, T in (
        ("target.xyz_m", scene.tool_target),
        ("target.start_offset_m", scene.tool_start),
    ):
        try:
            robot.ikine(T)
        except UnreachablePoseError:
            raise ConfigError(
                field,
                f"a tool pose the tool robot ({cell.tool_robot.model}, base at "
                f"{list(cell.tool_robot.base_xyz_m)} m) reaches within its joint limits "
                "(decided by tool_robot.base_xyz_m, base_rpy_deg, joint_limits_deg, "
                "tool_point_m and target.xyz_m, rpy_deg, start_offset_m)",
                Described(f"tool point at {np.round(T[:3, 3], 4).tolist()} m"),
            ) from None
    az, el = (in_file_unit(a, "deg") for a in cell.pipeline.start_view_rad)
    lo, hi = (in_file_unit(a, "deg") for a in cell.pipeline.elevation_range_rad)
    if not lo <= el <= hi:
        raise ConfigError(
            "pipeline.start_view_deg",
            f"an elevation within pipeline.elevation_range_deg = [{lo:g}, {hi:g}]",
            [az, el],
        )
    T_cam = viewpoint_pose(
        scene.square_centre,
        cell.pipeline.sphere_radius_m,
        math.radians(az),
        math.radians(el),
    )
    if not seen(scene, T_cam, scene.reference_points):
        raise ConfigError(
            "reference.points_m",
            "reference markers in view of both cameras from the stage-1 start viewpoint "
            "(decided by the camera's fu_m, fv_m, principal_point_px, skew, resolution_px "
            "and pixel_pitch_m or angle_of_view_deg, the stereo baseline_m and "
            f"pipeline.sphere_radius_m = {cell.pipeline.sphere_radius_m:g} m)",
            Described(f"{len(scene.reference_points)} markers, not all in both images"),
        )
    vp = evaluate_viewpoint(scene, az, el, np.random.default_rng(cell.seed), picture=False)
    if not vp.admissible:
        raise ConfigError(
            "pipeline.start_view_deg",
            f"a stage-1 start viewpoint the camera robot ({cell.camera_robot.model}) reaches "
            "within its joint limits (decided by camera_robot.base_xyz_m, base_rpy_deg, "
            "joint_limits_deg, the mounting hand_eye.xyz_m, rpy_deg and "
            f"pipeline.sphere_radius_m = {cell.pipeline.sphere_radius_m:g} m)",
            [az, el],
        )
    _check_tool_visible(cell, scene, seen)
    if not vp.M <= MAX_FRAMES_PER_MEASUREMENT:
        raise ConfigError(
            "goals.feature_threshold_px",
            f"a threshold reached by averaging at most {MAX_FRAMES_PER_MEASUREMENT:,} frames",
            f"{cell.goals.feature_threshold_px:g} px (about {vp.M:.3g} frames at the start view)",
        )


def _reach(robot, T: np.ndarray, q_ref, field: str, what: str, decided_by: str) -> np.ndarray:
    """The joint angles (rad) of ``robot`` at pose ``T``, or a ConfigError naming ``field``.

    ``robot.ikine(T, q_ref=...)`` keeps to the robot's joint limits (the cell's
    ``joint_limits_deg`` where set); :meth:`within_limits` is asked again so that a
    solver that does not clamp cannot pass an out-of-limits solution.
    """
    from servocell.errors import UnreachablePoseError

    where = Described(f"{what} at {np.round(T[:3, 3], 4).tolist()} m")
    try:
        q = robot.ikine(T, q_ref=q_ref)[0]
    except UnreachablePoseError as exc:
        raise ConfigError(
            field,
            f"a pose the robot reaches within its joint limits (decided by {decided_by})",
            Described(f"{where}: {exc}"),
        ) from None
    if not robot.within_limits(q):
        raise ConfigError(
            field,
            f"a pose the robot reaches within its joint limits (decided by {decided_by})",
            Described(f"{where}: joint angles {np.round(np.rad2deg(q), 2).tolist()} deg"),
        )
    return q


#: What places the tool robot's poses, for the messages of :func:`_reach`.
_TOOL_PLACED_BY = (
    ", ".join(
        f"tool_robot.{f}" for f in ("model", "base_xyz_m", "base_rpy_deg", "joint_limits_deg")
    )
    + ", tool_robot.tool_point_m"
)
_CAMERA_PLACED_BY = (
    ", ".join(
        f"camera_robot.{f}" for f in ("model", "base_xyz_m", "base_rpy_deg", "joint_limits_deg")
    )
    + ", camera_robot.home_deg, hand_eye.xyz_m, hand_eye.rpy_deg"
)


def _check_stage_poses(cell: Cell, stages: set[str]) -> None:
    """Every pose a 6-DOF stage solves inverse kinematics for, solved here first.

    The same poses, from the same references, as the stages: iso9283's cube P1-P5
    (each from the previous one, :meth:`TestCube.joint_solutions`), vs_6dof's stage-2
    goal and start (camera robot) and stage-3 start and target (tool robot). The
    pipeline's target and start are :func:`_check_six_dof`'s. Each refusal names the
    field that moves the pose and the fields that decide the reach.
    """
    scene = cell_scene(cell)
    if "iso9283" in stages:
        _check_iso_cube(cell, scene)
    if "vs_6dof" in stages:
        _check_vs_6dof_poses(cell, scene)


def _check_iso_cube(cell: Cell, scene) -> None:
    from servocell.iso9283.cube import test_cube

    T = scene.tool_target
    cube = test_cube(T[:3, 3], cell.iso9283.cube_size_m, T[:3, :3], axes=scene.tool_base[:3, :3])
    ref = None  # as the stage: each pose from the previous solution
    for name, pose in zip(cube.names, cube.poses, strict=True):
        ref = _reach(
            scene.tool_robot,
            pose,
            ref,
            "iso9283.cube_size_m",
            f"ISO 9283 test cube pose {name} (cube of {cell.iso9283.cube_size_m:g} m centred "
            "on target.xyz_m)",
            f"iso9283.cube_size_m, target.xyz_m, target.rpy_deg, {_TOOL_PLACED_BY}",
        )


def _check_vs_6dof_poses(cell: Cell, scene) -> None:
    """The poses of ``vs_6dof._stage2`` and ``_stage3``, with their references."""
    from servocell import transforms as tr
    from servocell.pipeline.scene import viewpoint_pose
    from servocell.scenarios.vs_6dof import pose_offset, stage3_start

    spec = stage_spec(cell, "vs_6dof")
    az, el = spec.start_view_rad
    T_goal = viewpoint_pose(scene.square_centre, cell.pipeline.sphere_radius_m, az, el)
    X_inv = tr.invert(np.asarray(scene.T_flange_camera, float))
    view_by = (
        "pipeline.start_view_deg, pipeline.sphere_radius_m, reference.points_m, "
        + _CAMERA_PLACED_BY
    )
    q_goal = _reach(
        scene.camera_robot,
        T_goal @ X_inv,
        scene.camera_home,
        "pipeline.start_view_deg",
        "vs_6dof stage-2 goal viewpoint (camera robot)",
        view_by,
    )
    T_start = T_goal @ pose_offset(spec.stage2_offset_m, spec.stage2_rotation_rad)
    _reach(
        scene.camera_robot,
        T_start @ X_inv,
        q_goal,
        "vs_6dof.stage2_offset_mm",
        "vs_6dof stage-2 start (camera robot)",
        f"vs_6dof.stage2_offset_mm, vs_6dof.stage2_rotation_deg, {view_by}",
    )
    T_target = np.asarray(scene.tool_target, float)
    T3 = stage3_start(spec, T_target)
    q_neutral = np.radians([0.0, 0.0, 0.0, 0.0, 45.0, 0.0])  # vs_6dof._stage3's reference
    q0 = _reach(
        scene.tool_robot,
        T3,
        q_neutral,
        "vs_6dof.stage3_offset_mm",
        "vs_6dof stage-3 start (tool robot)",
        "vs_6dof.stage3_offset_mm, vs_6dof.stage3_rotation_deg, target.xyz_m, "
        f"target.rpy_deg, {_TOOL_PLACED_BY}",
    )
    _reach(
        scene.tool_robot,
        T_target,
        q0,
        "target.xyz_m",
        "vs_6dof stage-3 target (tool robot)",
        f"target.xyz_m, target.rpy_deg, {_TOOL_PLACED_BY}",
    )


def _check_tool_visible(cell: Cell, scene, seen) -> None:
    """Some viewpoint stage 1 may choose sees the tool markers at the target.

    Stage 1 searches the viewpoint sphere within the elevation range; the tool is
    seen at the end of stage 3 only if, at one of those viewpoints, both cameras see
    the reference markers and the tool markers at the target pose. Checked on a
    5-deg grid of the sphere (without the robot's reach, which stage 1 checks).
    """
    from servocell import transforms as tr
    from servocell.pipeline.scene import viewpoint_pose

    tool = tr.apply(scene.tool_target, scene.markers_in_tool)
    lo, hi = (in_file_unit(a, "deg") for a in cell.pipeline.elevation_range_rad)
    for el in np.linspace(lo, hi, max(2, int(np.ceil((hi - lo) / 5.0)) + 1)):
        for az in np.arange(0.0, 360.0, 5.0):
            T = viewpoint_pose(
                scene.square_centre,
                cell.pipeline.sphere_radius_m,
                math.radians(az),
                math.radians(el),
            )
            if seen(scene, T, scene.reference_points) and seen(scene, T, tool):
                return
    raise ConfigError(
        "tool_robot.markers_m",
        "tool markers that, at the target, some stage-1 viewpoint sees with the reference "
        "markers (decided by tool_robot.tool_point_m, markers_m, target.xyz_m, rpy_deg, the "
        "camera's fu_m, fv_m, principal_point_px, skew, resolution_px, pixel_pitch_m or "
        "angle_of_view_deg, stereo.baseline_m, pipeline.sphere_radius_m and "
        "elevation_range_deg)",
        Described(f"none of the viewpoints at {lo:g}..{hi:g} deg elevation sees them"),
    )
