"""Each stage's parameters from a :class:`~servocell.cell.model.Cell`.

The stages are the paper's scenarios run on the user's cell; their run functions
take a flat parameter mapping (the one recorded in ``manifest.json`` and shown in
the report). :func:`stage_params` builds it from the cell and nothing else: every
value is a cell field (converted to the unit the run function takes) or a
constant of the stage's method. :data:`UNUSED` lists, per stage, the cell sections
and fields the stage does not read, with the reason; the field-coverage test
checks both lists against the stages' outputs.

Sampled stages take their steps from the frame rate (:func:`sampled_step`), so any
frame rate is a whole number of steps and output samples (a 30 Hz camera: output
every 1.0101 ms, steps of 0.3367 ms); their horizons are rounded up to a whole
number of output samples (:func:`on_grid`), and the parameters record the values
simulated.
"""

from __future__ import annotations

import math
from typing import Any

from servocell.cell.model import STAGES, Cell
from servocell.cell.scene import angle_of_view, in_file_unit, on_grid, sampled_step
from servocell.cell.specs import StageSpec
from servocell.cell.stage_specs import STAGE_SPECS

__all__ = ["UNUSED", "on_grid", "sampled_step", "stage_params", "stage_spec"]

#: The camera fields both SISO stages leave unused, and why (one metric image coordinate).
_SISO_CAMERA = {
    "camera.resolution_px": "SISO camera on the metric image plane (fu_m, angle of view); "
    "with camera.pixel_pitch_m set, the width sets the angle of view",
    "camera.fv_m": "SISO: one image coordinate",
    "camera.principal_point_px": "SISO: image coordinates from the optical axis",
    "camera.skew": "SISO: one image coordinate",
    "camera.distortion": "the SISO camera is a pinhole",
    "camera.read_noise_grey": "the SISO noise is per feature (camera.frame_noise_m)",
    "camera.calibration_error_fu_rel": "the SISO camera is the model (one metric coordinate)",
    "camera.calibration_error_pp_px": "SISO: image coordinates from the optical axis",
    "lighting": "the SISO noise is per feature (camera.frame_noise_m), not from images",
}

#: Cell fields (dotted, cell names) or whole sections a stage does not read, and why.
UNUSED: dict[str, dict[str, str]] = {
    "joint_loop": {
        "camera_robot": "the joint loop runs on the tool robot",
        "camera": "no camera in the joint loop",
        "lighting": "no camera in the joint loop",
        "stereo": "no camera in the joint loop",
        "hand_eye": "no camera in the joint loop",
        "reference": "no camera in the joint loop",
        "target": "the joint loop moves between joint angles (joint_loop.q_*)",
        "disturbances": "the joint loop's model is exact (Figure 11)",
        "goals": "no tool-pose goal for a joint move",
        "seed": "the joint loop has no random draw",
        "tool_robot.joint_limits_rad": "checked before the run; the loop does not clamp",
        "tool_robot.base_xyz_m": "the joint errors do not depend on where the base is",
        "tool_robot.base_rpy_rad": "gravity is along the base z axis in the joint-loop model",
        "tool_robot.tool_point_m": "the joint loop reports flange poses",
        "tool_robot.markers_m": "no camera in the joint loop",
        "tool_robot.marker_radius_m": "no camera in the joint loop",
        "control.wn_rad_s": "no outer loop",
        "control.zeta": "no outer loop",
        "control.blend_time_s": "no outer loop",
        "control.inner_loop": "the stage is the inner joint loop itself",
    },
    "camera_adjustment": {
        "camera_robot": "the SISO camera joint of Section 6 (phi, d) stands for the arm "
        "(camera_adjustment.inner_loop = 'joint' reads its model, payload, limits and home)",
        "tool_robot": "no tool in the camera adjustment",
        "stereo.baseline_m": "one camera (SISO)",
        "hand_eye": "the SISO geometry has the camera on the joint axis",
        "reference": "one reference point at angle phi",
        "target": "the SISO target is the image centre",
        "disturbances": "the SISO disturbance is camera_adjustment.d_deg "
        "(inner_loop = 'joint' reads link_mass_error)",
        "goals": "no tool-pose goal in the camera adjustment",
        **_SISO_CAMERA,
        "camera.frames_averaged": "the noise study compares camera_adjustment.noise_study_frames",
        "camera.energy_per_frame_j": "no energy cost in the camera adjustment",
        "control.zeta": "the dampings are camera_adjustment.zetas",
        "control.blend_time_s": "no bumpless switch in the SISO camera loop",
        "control.inner_loop": "the 6-DOF stages' option: camera_adjustment.inner_loop",
    },
    "tool_manipulation": {
        "camera_robot": "a static camera at q_v (Section 7)",
        "tool_robot": "the SISO tool joint of Section 7 (L_m, L_t_m) stands for the arm "
        "(tool_manipulation.inner_loop = 'joint' reads its model, payload and limits)",
        "stereo.baseline_m": "one camera (SISO)",
        "hand_eye": "the static camera's angle is tool_manipulation.q_v_deg",
        "reference": "the tool loop servoes the tool tip, not reference markers",
        "target": "the SISO target is tool_manipulation.target_deg",
        "disturbances": "the SISO disturbance is tool_manipulation.d_deg "
        "(inner_loop = 'joint' reads link_mass_error)",
        "goals": "the tool stage reports errors in joint angle, not a pose goal",
        **_SISO_CAMERA,
        "camera.frames_averaged": "the noise study compares tool_manipulation.noise_study_frames",
        "camera.energy_per_frame_j": "no energy cost in the tool stage",
        "control.zeta": "the dampings are tool_manipulation.zetas",
        "control.inner_loop": "the 6-DOF stages' option: tool_manipulation.inner_loop",
    },
    "pipeline": {
        "camera.frame_noise_m": "the pipeline measures rendered images, not noisy features",
        "camera.frames_averaged": "stage 1 chooses M from goals.feature_threshold_px",
        "goals.iso_ap_m": "ISO 9283 goals are the iso9283 stage's",
        "goals.iso_rp_m": "ISO 9283 goals are the iso9283 stage's",
    },
    "vs_6dof": {
        "camera.frame_noise_m": "the laws measure centroids of noisy images",
        "camera.energy_per_frame_j": "no energy cost in the law comparison",
        "target.start_offset_m": "the stage-3 start is vs_6dof.stage3_offset_mm",
        "control.blend_time_s": "the laws start with the tool in view",
        "control.inner_loop": "the laws drive the real joint loops",
        "disturbances.link_mass_error": "the laws' robots are the model",
        "goals": "the comparison reports errors and settling, no verdict",
        # the laws servo to pipeline's start viewpoint on its sphere, without stage 1
        "pipeline.elevation_range_rad": "no viewpoint search (stage 1 of the pipeline)",
        "pipeline.weight_time": "no viewpoint search (stage 1 of the pipeline)",
        "pipeline.weight_energy": "no viewpoint search (stage 1 of the pipeline)",
        "pipeline.noise_margin_px": "no viewpoint search (stage 1 of the pipeline)",
        "pipeline.stage2_horizon_s": "each stage runs vs_6dof.horizon_s",
        "pipeline.stage3_settle_s": "each stage runs vs_6dof.horizon_s",
    },
    "iso9283": {
        "camera.frame_noise_m": "the pipeline measures rendered images, not noisy features",
        "camera.frames_averaged": "stage 1 chooses M from goals.feature_threshold_px",
        "goals.position_m": "the ISO 9283 verdict is on AP_p and RP_l (goals.iso_*)",
        "goals.orientation_rad": "the ISO 9283 verdict is on AP_p and RP_l (goals.iso_*)",
        "pipeline.stage3_settle_s": "the cycles settle for iso9283.stage3_settle_s",
    },
}


#: The run's own fields, which no stage reads.
_RUN_FIELDS = {
    "name": "names the output files and the figures' titles, not a model quantity",
    "stages": "chooses which stages run, not how one runs",
}
for _stage, _unused in UNUSED.items():
    _unused.update(_RUN_FIELDS)
    for _other in STAGES:  # another stage's study section, unless some of it is listed
        if _other != _stage and not any(k.split(".")[0] == _other for k in _unused):
            _unused[_other] = f"the study settings of the {_other} stage"


def _deg(x: float) -> float:
    return in_file_unit(x, "deg")


def _siso(cell: Cell, study, dt_max: float) -> dict[str, Any]:
    """What the SISO camera and tool stages share: camera, loop, time grid, noise study."""
    cam = cell.camera
    dt, out_dt = sampled_step(cam.frame_rate_hz, dt_max)
    return {
        "fu_m": cam.fu_m,
        "angle_of_view_deg": _deg(angle_of_view(cam)),
        "tau_in_s": cell.control.tau_in_s,
        "wn_rad_s": cell.control.wn_rad_s,
        "horizon_s": on_grid(study.horizon_s, out_dt),
        "dt_s": dt,
        "output_dt_s": out_dt,
        "zetas": list(study.zetas),
        "frame_noise_m": cam.frame_noise_m,
        "noise_frame_rate_hz": cam.frame_rate_hz,
        "noise_frames": list(study.noise_study_frames),
        "noise_horizon_s": on_grid(study.horizon_s + 1.0, out_dt),
        "latency_frames": cam.latency_frames,
        "seed": cell.seed,
        "inner_loop": study.inner_loop,
    }


def _siso_joint(cell: Cell, robot, field: str, hold: tuple[float, ...]) -> dict[str, Any]:
    """The robot a SISO stage's ``inner_loop = "joint"`` turns (scenarios.siso_inner)."""
    limits = robot.joint_limits_rad
    return {
        "inner_robot": robot.model,
        **({"inner_flange_link": robot.flange_link} if robot.flange_link is not None else {}),
        "inner_robot_field": field,
        "inner_payload_kg": robot.payload_kg,
        "inner_hold_deg": [_deg(q) for q in hold],
        "inner_joint_limits_deg": None
        if limits is None
        else [[_deg(a), _deg(b)] for a, b in limits],
        "link_mass_error": cell.disturbances.link_mass_error,
    }


def _tool_manipulation(cell: Cell) -> dict[str, Any]:
    from servocell.scenarios import tool_manipulation
    from servocell.scenarios.siso_inner import TOOL_HOLD_DEG

    t = cell.tool_manipulation
    hold = tuple(math.radians(q) for q in TOOL_HOLD_DEG)
    joint = t.inner_loop == "joint"
    return {
        **tool_manipulation.COMMON,
        **tool_manipulation.NOISE,
        **_siso(cell, t, tool_manipulation.COMMON["dt_s"]),
        **(_siso_joint(cell, cell.tool_robot, "tool_robot.model", hold) if joint else {}),
        "q_v_deg": _deg(t.q_v_rad),
        "d_deg": _deg(t.d_rad),
        "target_deg": _deg(t.target_rad),
        "figures": [f"{cell.name} (user configuration)", "tip-x"],
        "noise": True,
        "L_m": t.L_m,
        "L_t_m": t.L_t_m,
        "blend_time_s": cell.control.blend_time_s,
        "controllers": list(t.controllers),
        "noise_zeta": t.zetas[0],
    }


_BUILDERS = {
    "tool_manipulation": _tool_manipulation,
    **{stage: spec.from_cell for stage, spec in STAGE_SPECS.items()},
}
assert set(_BUILDERS) == set(STAGES)


def stage_spec(cell: Cell, stage: str) -> StageSpec | dict[str, Any]:
    """What ``stage`` runs on for ``cell`` (the 6-DOF stages' scene: ``cell_scene``).

    The stage's :class:`~servocell.cell.specs.StageSpec` for the stages of
    :data:`~servocell.cell.stage_specs.STAGE_SPECS`; the flat parameter mapping for
    the others (not converted yet).
    """
    return _BUILDERS[stage](cell)


def stage_params(cell: Cell, stage: str) -> dict[str, Any]:
    """The flat record of what ``stage`` runs on (``manifest.json``'s ``params``)."""
    spec = stage_spec(cell, stage)
    return spec.as_record() if isinstance(spec, StageSpec) else spec
