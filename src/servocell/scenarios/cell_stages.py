"""Each stage's spec from a :class:`~servocell.cell.model.Cell`, and what it leaves unread.

The stages are the paper's scenarios run on the user's cell; each runs on its
typed, frozen spec (:func:`stage_spec`, :mod:`servocell.cell.stage_specs`), whose
flat record (:func:`stage_params`) ``manifest.json`` holds and the report shows.
:data:`UNUSED` lists, per stage, the cell sections and fields the stage does not
read, with the reason; the field-coverage test checks both against the stages'
outputs.

Sampled stages take their steps from the frame rate
(:func:`~servocell.cell.scene.sampled_step`, re-exported here), so any frame rate is
a whole number of steps and output samples (a 30 Hz camera: output every 1.0101 ms,
steps of 0.3367 ms); their horizons are rounded up to a whole number of output
samples (:func:`~servocell.cell.scene.on_grid`), and the specs hold the values
simulated.
"""

from __future__ import annotations

from typing import Any

from servocell.cell.model import STAGES, Cell
from servocell.cell.scene import on_grid, sampled_step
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


def stage_spec(cell: Cell, stage: str) -> StageSpec:
    """What ``stage`` runs on for ``cell``: its :class:`~servocell.cell.specs.StageSpec`.

    The 6-DOF stages' scene is ``cell_scene``; the spec classes are
    :data:`~servocell.cell.stage_specs.STAGE_SPECS`.
    """
    return STAGE_SPECS[stage].from_cell(cell)


def stage_params(cell: Cell, stage: str) -> dict[str, Any]:
    """The flat record of what ``stage`` runs on (``manifest.json``'s ``params``)."""
    return stage_spec(cell, stage).as_record()
