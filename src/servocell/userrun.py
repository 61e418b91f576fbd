"""Run a user's cell (``servocell run CELL.toml --out DIR``).

Each stage of the :class:`~servocell.cell.Cell` becomes an unregistered
:class:`~servocell.scenarios.registry.Scenario` built from the same run functions
as the paper's scenarios, with the parameters :func:`servocell.scenarios.cell_stages.stage_params`
derives from the cell (the 6-DOF stages on :func:`servocell.pipeline.scene.cell_scene`), so the
outputs (figures, ``metrics.json`` under ``<name>-<stage>``, the report) have the
same shape. :func:`preflight` runs every check that needs the models before any
stage runs or anything is written, the reach of every pose a 6-DOF stage solves for
included.

A stage that fails while running (an error the checks could not foresee) becomes
that stage's result, ``metrics["failed"]`` (:func:`failure_record`): the other stages,
their figures and the report are kept, and ``servocell run`` exits
:data:`STAGE_FAILED_EXIT`. Each stage also writes ``<id>-fields.json``
(:func:`fields_record`): the cell fields it read and its robots' names, for the report.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Iterable, Mapping
from types import MappingProxyType
from typing import Any

import numpy as np

from servocell._validate import joint_angles_within
from servocell.cell import Cell
from servocell.config import ConfigError
from servocell.cost import DEFAULT_MAX_HOURS, Cost, check_cost
from servocell.errors import Described, InputError, ServocellError
from servocell.pipeline.scene import cell_scene
from servocell.scenarios import (
    camera_adjustment,
    iso9283,
    joint_loop_robot,
    pipeline,
    tool_manipulation,
)
from servocell.scenarios.cell_stages import UNUSED, stage_params
from servocell.scenarios.registry import Scenario

#: Frames a pipeline measurement may average (stage 1's M); more is not a cell.
MAX_FRAMES_PER_MEASUREMENT = 100_000
#: Frames the pipeline's outer loop may take to settle (its noise budget's horizon).
MAX_SETTLING_FRAMES = 100_000

_SIX_DOF = ("pipeline", "vs_6dof", "iso9283")
#: The SISO stages with an inner-loop option (``<stage>.inner_loop``).
_SISO = ("camera_adjustment", "tool_manipulation")


#: The exit code of ``servocell run`` when a stage failed and the others were kept
#: (2: bad input refused before anything ran; 1: the environment, a full disk).
STAGE_FAILED_EXIT = 3
#: Each stage's record of the cell fields it read, written as ``<id>-fields.json``.
FIELDS_FILE = "fields.json"

#: The end of a stage's horizon whose error RMS the report holds against the goal.
TAIL_FRACTION = 0.2
#: The robot sections a stage reads, when it reads their model.
_ROBOTS = ("camera_robot", "tool_robot")


def _unused(stage: str, cell: Cell) -> dict[str, str]:
    """``UNUSED[stage]``, less what a SISO stage over the real joint reads of its robot."""
    out = dict(UNUSED[stage])
    if stage in _SISO and getattr(cell, stage).inner_loop == "joint":
        robot = "camera_robot" if stage == "camera_adjustment" else "tool_robot"
        # cell.stages._siso_joint: the robot's model, payload, limits (and the camera
        # robot's home) and the link mass error
        out.pop(robot, None)
        out.pop("disturbances", None)
        for f in dataclasses.fields(type(getattr(cell, robot))):
            if f.name not in ("model", "payload_kg", "joint_limits_rad", "home_rad"):
                out[f"{robot}.{f.name}"] = "the SISO joint loop turns one joint of the arm"
        for f in dataclasses.fields(type(cell.disturbances)):
            if f.name != "link_mass_error":
                out[f"disturbances.{f.name}"] = UNUSED[stage]["disturbances"]
    return out


def _robot_name(cell: Cell, which: str) -> str:
    """The name of the cell's ``which`` (``"camera"``, ``"tool"``) robot, as it loads."""
    return str(_load(cell, which).name)


def fields_record(
    cell: Cell, stage: str, robot_name: Callable[[str], str] | None = None
) -> dict[str, Any]:
    """What ``stage`` reads of the cell, for the report (``<id>-fields.json``).

    Keys: ``stage``; ``read`` (the file paths of the fields the stage reads, schema
    order); ``unused`` (file path to the reason, from
    :data:`servocell.scenarios.cell_stages.UNUSED`);
    ``robots`` (per robot section the stage reads: the robot's ``name``, its URDF's
    ``<robot name=...>`` or its table's name, and its ``source``, the model as the
    cell names it). ``robot_name("camera" | "tool")``: the loaded robot's name (default:
    loads it; :func:`scenarios_for` loads each robot once for all its stages).
    """
    from servocell.config.fields import fields

    if robot_name is None:
        robot_name = functools.partial(_robot_name, cell)

    unused = _unused(stage, cell)
    read, skipped = [], {}
    for f in fields():
        section = f.cell_path.partition(".")[0]
        why = unused.get(f.cell_path, unused.get(section) if "." in f.cell_path else None)
        if why is None:
            read.append(f.path)
        else:
            skipped[f.path] = why
    robots = {}
    for which in _ROBOTS:
        if f"{which}.model" in read:
            robots[which] = {
                "name": robot_name(which.removesuffix("_robot")),
                "source": str(getattr(cell, which).model),
            }
    return {
        "stage": stage,
        "read": read,
        "unused": skipped,
        "robots": robots,
        "from_files": file_values(cell),
    }


#: The fields a calibration file sets (cell.file.with_files), in the file's units (SI).
_FILE_FIELDS = {
    "camera.file": (
        "camera.resolution_px",
        "camera.fu_m",
        "camera.fv_m",
        "camera.principal_point_px",
        "camera.skew",
        "camera.distortion",
    ),
}
_FILE_FIELDS["stereo.file"] = (*_FILE_FIELDS["camera.file"], "stereo.baseline_m")


def file_values(cell: Cell) -> dict[str, dict[str, Any]]:
    """The values the cell's calibration file gave, by field: ``{"value", "file"}``.

    The report shows them in the cell's parameters (its config copy names only the
    file, and the report reads nothing outside the output folder).
    """
    source = "stereo.file" if cell.stereo.file else "camera.file" if cell.camera.file else None
    if source is None:
        return {}
    out = {}
    for path in _FILE_FIELDS[source]:
        section, _, key = path.partition(".")
        value = getattr(getattr(cell, section), key)
        out[path] = {"value": list(value) if isinstance(value, tuple) else value, "file": source}
    return out


def failure_record(exc: BaseException, stage: str) -> dict[str, Any]:
    """A stage's failure as data: the exception's type and message (never a traceback).

    A servocell error (bad input the up-front checks could not see, a pose the
    stage cannot reach) keeps its field; any other exception is unexpected and says so.
    """
    expected = isinstance(exc, ServocellError)
    message = str(exc) if expected else f"unexpected {type(exc).__name__}: {exc}"
    return {
        "stage": stage,
        "type": type(exc).__name__,
        "message": message or type(exc).__name__,
        "field": getattr(exc, "field", None) if isinstance(exc, InputError) else None,
        "unexpected": not expected,
    }


def _kept_on_failure(run: Callable, sid: str, stage: str, record: Mapping[str, Any]):
    """``run`` whose exception becomes the stage's result (``metrics["failed"]``).

    So the other stages' results, figures and the report are kept (issue 27, item 5).
    Metrics that cannot be stored (NaN) are such a failure too, found here rather
    than when the folder is written. ``KeyboardInterrupt`` (not an ``Exception``)
    still ends the run. Every result carries ``record`` as ``<id>-fields.json``.
    """
    import json

    import matplotlib.pyplot as plt

    from servocell.io import to_jsonable
    from servocell.scenarios.registry import ScenarioResult

    def guarded(p: Mapping[str, Any]):
        before = set(plt.get_fignums())
        try:
            result = run(p)
            to_jsonable(result.metrics, sid)
        except Exception as exc:  # any failure is the stage's: recorded, the run goes on
            for num in set(plt.get_fignums()) - before:  # the failed stage's figures
                plt.close(num)
            result = ScenarioResult({"failed": failure_record(exc, stage)})
        result.files[FIELDS_FILE] = json.dumps(record, indent=1).encode()
        return result

    return guarded


def failed_stages(metrics: Mapping[str, Any], ids: Iterable[str]) -> dict[str, str]:
    """The failure message of each of ``ids`` whose metrics record a failure."""
    out = {}
    for sid in ids:
        entry = metrics.get(sid)
        failed = entry.get("failed") if isinstance(entry, Mapping) else None
        if isinstance(failed, Mapping):
            out[sid] = str(failed.get("message", "failed"))
    return out


def _runner(stage: str, sid: str, cell: Cell, scene: Callable[[], Any]):
    def run(params: Mapping[str, Any]):
        # the figures' titles name the user's cell (not a key of the recorded parameters)
        p = {**params, "cell_name": cell.name, "tail_fraction": TAIL_FRACTION}
        if stage == "joint_loop":
            return joint_loop_robot.run_joint_loop(p)
        if stage == "camera_adjustment":
            return camera_adjustment.run_case(p, sid)
        if stage == "tool_manipulation":
            return tool_manipulation.run_tool(p, sid)
        if stage == "vs_6dof":
            from servocell.scenarios import vs_6dof

            return vs_6dof.compare_laws(p, scene=scene(), replay=True)
        if stage == "iso9283":
            return iso9283.run_on(p, scene(), replay=True)
        return pipeline.run_on(p, scene(), replay=True)

    if stage == next((s for s in cell.stages if s in _SIX_DOF), None):
        from servocell.pipeline.layout_figure import with_layout  # the first 6-DOF stage draws it

        return with_layout(run, scene)
    return run


def scenarios_for(cell: Cell) -> list[Scenario]:
    """The stages of a cell as scenarios with ids ``<name>-<stage>``."""
    # one 6-DOF scene (robots loaded once) for every stage that needs it, built on first use
    scene = functools.cache(lambda: cell_scene(cell))
    names = functools.cache(functools.partial(_robot_name, cell))  # each robot loaded once
    out = []
    for stage in cell.stages:
        sid = f"{cell.name}-{stage.replace('_', '-')}"
        params = MappingProxyType(stage_params(cell, stage))
        run = _kept_on_failure(
            _runner(stage, sid, cell, scene), sid, stage, fields_record(cell, stage, names)
        )
        out.append(Scenario(sid, f"{cell.name}: {stage.replace('_', ' ')}", params, run))
    return out


def checked_scenarios(cell: Cell, max_hours: float = DEFAULT_MAX_HOURS) -> list[Scenario]:
    """:func:`scenarios_for` after :func:`preflight` and the cost cap (nothing is run).

    Raises
    ------
    ConfigError
        A field the stages cannot run with.
    InputError
        ``--max-hours`` (or the memory): the estimate of :func:`run_cost` is over the cap.
    """
    preflight(cell)
    check_cost(run_cost(cell), max_hours)
    return scenarios_for(cell)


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
    for stage in stages & set(_SISO):
        if getattr(cell, stage).inner_loop == "joint":
            _check_siso_joint(cell, stage)
    if stages & {"pipeline", "iso9283"}:
        _check_pipeline_camera(cell)
    if stages & set(_SIX_DOF):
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


def _load(cell: Cell, which: str):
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
    from servocell.scenarios.siso_inner import siso_inner

    _load(cell, "camera" if stage == "camera_adjustment" else "tool")
    try:
        siso_inner(stage_params(cell, stage))
    except InputError as err:
        raise ConfigError(err.field, err.expected, err.got) from None


def _check_joint_loop(cell: Cell) -> None:
    robot = _load(cell, "tool")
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
        _load(cell, which)
    scene = cell_scene(cell)
    try:
        outer_controller(scene.tau_in_s, scene.wn, scene.zeta)
    except (ServocellError, ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        raise ConfigError(
            "control.wn_rad_s",
            f"an outer loop the Youla design can build (with zeta = {scene.zeta:g}, "
            f"tau_in_s = {scene.tau_in_s:g} s)",
            f"{scene.wn:g} ({exc})",
        ) from None
    # the noise budget integrates the loop's step response over 20 / (min(zeta, 1) wn)
    # at the frame rate (pipeline.budget.loop_noise_factor), once per viewpoint: a loop
    # that slow (wn 0.01 rad/s at 1 kHz took 3 minutes) is no servoing loop
    frames = 20.0 / (min(scene.zeta, 1.0) * scene.wn) * scene.frame_rate_hz
    if not frames <= MAX_SETTLING_FRAMES:
        raise ConfigError(
            "control.wn_rad_s",
            f"an outer loop settling within {MAX_SETTLING_FRAMES:,} frames "
            "(20 / (min(zeta, 1) wn) x camera.frame_rate_hz)",
            Described(
                f"{scene.wn:g} rad/s with zeta = {scene.zeta:g} at {scene.frame_rate_hz:g} Hz "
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
    az, el = scene.start_view_deg
    lo, hi = scene.elevation_range_deg
    if not lo <= el <= hi:
        raise ConfigError(
            "pipeline.start_view_deg",
            f"an elevation within pipeline.elevation_range_deg = [{lo:g}, {hi:g}]",
            [az, el],
        )
    T_cam = viewpoint_pose(
        scene.square_centre, scene.sphere_radius, math.radians(az), math.radians(el)
    )
    if not seen(scene, T_cam, scene.reference_points):
        raise ConfigError(
            "reference.points_m",
            "reference markers in view of both cameras from the stage-1 start viewpoint "
            "(decided by the camera's fu_m, fv_m, principal_point_px, skew, resolution_px "
            "and pixel_pitch_m or angle_of_view_deg, the stereo baseline_m and "
            f"pipeline.sphere_radius_m = {scene.sphere_radius:g} m)",
            Described(f"{len(scene.reference_points)} markers, not all in both images"),
        )
    vp = evaluate_viewpoint(scene, az, el, np.random.default_rng(cell.seed), picture=False)
    if not vp.admissible:
        raise ConfigError(
            "pipeline.start_view_deg",
            f"a stage-1 start viewpoint the camera robot ({cell.camera_robot.model}) reaches "
            "within its joint limits (decided by camera_robot.base_xyz_m, base_rpy_deg, "
            "joint_limits_deg, the mounting hand_eye.xyz_m, rpy_deg and "
            f"pipeline.sphere_radius_m = {scene.sphere_radius:g} m)",
            [az, el],
        )
    _check_tool_visible(cell, scene, seen)
    if not vp.M <= MAX_FRAMES_PER_MEASUREMENT:
        raise ConfigError(
            "goals.feature_threshold_px",
            f"a threshold reached by averaging at most {MAX_FRAMES_PER_MEASUREMENT:,} frames",
            f"{scene.feature_threshold_px:g} px (about {vp.M:.3g} frames at the start view)",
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
    from servocell.scenarios.vs_6dof import pose_offset

    p = stage_params(cell, "vs_6dof")
    az, el = p["view_deg"]
    T_goal = viewpoint_pose(
        scene.square_centre, scene.sphere_radius, math.radians(az), math.radians(el)
    )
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
    T_start = T_goal @ pose_offset(p["stage2_offset_mm"], p["stage2_rotation_deg"])
    _reach(
        scene.camera_robot,
        T_start @ X_inv,
        q_goal,
        "vs_6dof.stage2_offset_mm",
        "vs_6dof stage-2 start (camera robot)",
        f"vs_6dof.stage2_offset_mm, vs_6dof.stage2_rotation_deg, {view_by}",
    )
    T_target = np.asarray(scene.tool_target, float)
    R = pose_offset(np.zeros(3), p["stage3_rotation_deg"])[:3, :3]
    T3 = tr.homogeneous(
        R @ T_target[:3, :3],
        T_target[:3, 3] + np.asarray(p["stage3_offset_mm"], float) * 1e-3,
    )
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
    lo, hi = scene.elevation_range_deg
    for el in np.linspace(lo, hi, max(2, int(np.ceil((hi - lo) / 5.0)) + 1)):
        for az in np.arange(0.0, 360.0, 5.0):
            T = viewpoint_pose(
                scene.square_centre, scene.sphere_radius, math.radians(az), math.radians(el)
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


# CPU seconds per integration step of one simulation of B runs, c0 + c1 B, from the
# default stages timed on one core of a shared 2-core machine (joint loop 13 s for
# 38,000 steps; camera adjustment 5 s for 20,000; tool 14 s for 10,000)
_STEP_COST = {
    "joint_loop": (4e-4, 0.0),
    "camera_adjustment": (2.5e-4, 1e-6),
    "tool_manipulation": (1.5e-3, 6e-6),
    "pipeline": (2e-3, 0.0),
    # vs-6dof: two numpy simulations of 24 runs (12-21 s for 2 x 2500 steps measured)
    "vs_6dof": (5e-4, 1.2e-4),
    # iso9283: 300 stage-3 runs of 1,500 steps in 1.6 s, 30 in 0.23 s (compiled, warm)
    "iso9283": (1.5e-4, 4e-6),
}


# A SISO stage over the real joint (inner_loop = "joint"): the 6-DOF robot's dynamics in
# every run, compiled. Warm, per step of B runs 9e-6 + 2e-6 B s more than T_in (41 runs
# of 6,000 steps: 0.53 s vs 0.03 s, one process, alternating); each of the stage's
# diagrams is a C build the first time (cold cache: 11-50 s more for a whole stage,
# measured on the shared 2-core machine)
_JOINT_RUN_STEP_S = 2.5e-6
_JOINT_BUILD_S = 30.0


def _simulations(cell: Cell, stage: str) -> list[tuple[float, int]]:
    """(integration steps, batch) of each simulation a stage runs."""
    p = stage_params(cell, stage)
    if stage == "joint_loop":
        dt = p["dt_s"]
        horizons = [p["horizon_s"], p["horizon_s"], p["quintic_horizon_s"]]
        horizons += [p["saturated_horizon_s"]] * 2
        return [(h / dt, 1) for h in horizons]
    if stage == "camera_adjustment":
        dt, n = p["dt_s"], len(p["zetas"]) + len(p["zeta_sweep"])
        noise = len(p["noise_frames"]) * len(p["noise_zetas"])
        return [(p["horizon_s"] / dt, n)] * 2 + [(p["noise_horizon_s"] / dt, noise)]
    if stage == "tool_manipulation":
        dt = p["dt_s"]
        runs = len(p["zetas"]) * len(p["controllers"])
        noise = len(p["noise_frames"]) * len(p["controllers"])
        return [(p["horizon_s"] / dt, runs), (p["noise_horizon_s"] / dt, noise)]
    if stage == "vs_6dof":
        return [(p["horizon_s"] / p["dt_s"], 24)] * 2
    rate = cell.camera.frame_rate_hz
    dt = (1.0 / rate) / max(1, math.ceil((1.0 / rate) / 1e-3 - 1e-9))  # cascade.time_grid
    if stage == "iso9283":
        runs = p["cells"] * p["cycles"]
        # stage 2 for all cells, then one stage-3 batch per pose (move about 0.5 s)
        return [(p["stage2_horizon_s"] / dt, p["cells"])] + [
            ((p["stage3_settle_s"] + 0.6) / dt, runs)
        ] * 5
    return [(p["stage2_horizon_s"] / dt, 1), ((p["stage3_settle_s"] + 2.0) / dt, 1)]


def run_cost(cell: Cell) -> Cost:
    """Estimated CPU time and largest recording of a configuration's stages.

    Steps x runs of every simulation at a per-step cost calibrated on the default
    stages (:data:`_STEP_COST`); memory: each simulation's output points (1 ms apart)
    x runs x 64 bytes.
    """
    steps = seconds = memory = 0.0
    parts = []
    for stage in cell.stages:
        c0, c1 = _STEP_COST[stage]
        sims = _simulations(cell, stage)
        n = sum(k * b for k, b in sims)
        steps += n
        seconds += sum(k * (c0 + c1 * b) for k, b in sims)
        if stage in _SISO and getattr(cell, stage).inner_loop == "joint":
            seconds += n * _JOINT_RUN_STEP_S + _JOINT_BUILD_S
        memory = max([memory] + [k * b * 64.0 for k, b in sims])
        parts.append(f"{stage} {n:.3g}")
    return Cost(steps, seconds, memory, ", ".join(parts), "stages")
