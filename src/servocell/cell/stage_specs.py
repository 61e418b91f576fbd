"""Each stage's spec: the typed, frozen inputs a stage runs on, built from a :class:`Cell`.

One :class:`~servocell.cell.specs.StageSpec` per stage; every field keeps the cell's
name and SI unit and says which cell field(s) it comes from, or which constant of
the stage's method it is (:func:`~servocell.cell.specs.from_cell`,
:func:`~servocell.cell.specs.method`). ``Spec.from_cell(cell)`` builds the spec of a
user's cell; the paper's registered scenarios build theirs from their flat
parameters (:meth:`~servocell.cell.specs.StageSpec.from_mapping`); ``manifest.json``
records :meth:`~servocell.cell.specs.StageSpec.as_record`.

The SISO stages' real-joint option (``inner_loop = "joint"``) reads the robot's
fields into the spec's ``inner_*`` fields; with the designed ``T_in`` they are
``None`` (the stage reads no robot).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from servocell.cell.model import Cell
from servocell.cell.quantity import radians
from servocell.cell.scene import angle_of_view, on_grid, sampled_step, time_grid
from servocell.cell.specs import StageSpec, from_cell, method

__all__ = [
    "STAGE_SPECS",
    "CameraAdjustmentSpec",
    "Iso9283Spec",
    "JointLoopSpec",
    "PipelineSpec",
    "ToolManipulationSpec",
    "VS6DofSpec",
]


@dataclass(frozen=True)
class JointLoopSpec(StageSpec):
    """Stage ``joint_loop``: the Figure 10 loop on the tool robot (step, quintic, saturated).

    Also the paper's ``fig11`` (its IRB 4600, which ignores the robot fields).
    """

    STAGE: ClassVar[str] = "joint_loop"
    ALIASES: ClassVar = {"robot": "model"}

    model: str = from_cell("tool_robot.model")
    flange_link: str | None = from_cell("tool_robot.flange_link")
    payload_kg: float = from_cell("tool_robot.payload_kg")
    joint_limits_rad: tuple[tuple[float, float], ...] | None = from_cell(
        "tool_robot.joint_limits_rad"
    )
    q_start_rad: tuple[float, ...] = from_cell("joint_loop.q_start_rad")
    q_target_rad: tuple[float, ...] = from_cell("joint_loop.q_target_rad")
    tau_in_s: float = from_cell("control.tau_in_s")
    horizon_s: float = from_cell("joint_loop.horizon_s")
    quintic_duration_s: float = from_cell("joint_loop.quintic_duration_s")
    quintic_horizon_s: float = from_cell(
        "joint_loop.quintic_duration_s",
        "joint_loop.horizon_s",
        why="the quintic move, then the step's horizon to settle",
    )
    saturated_horizon_s: float = from_cell(
        "joint_loop.horizon_s", why="at least 3 s: the torque-saturated step is slower"
    )
    torque_limit_factor: float = from_cell("joint_loop.torque_limit_factor")
    dt_s: float = method("the RK4 step of the joint loop (Figure 11's)", 2.5e-4)
    output_dt_s: float = method("the output sample of Figure 11", 1e-3)
    sample_period_s: float = method(
        "fig11's sampled-data variant: encoders, Tustin controller and held torque", 1e-3
    )

    @classmethod
    def derived(cls, cell: Cell) -> dict[str, float]:
        """The quintic's and the saturated step's horizons."""
        j = cell.joint_loop
        return {
            "quintic_horizon_s": j.quintic_duration_s + j.horizon_s,
            "saturated_horizon_s": max(3.0, j.horizon_s),
        }


@dataclass(frozen=True)
class PipelineSpec(StageSpec):
    """Stage ``pipeline``: the whole cell of Figure 4 (its scene is the cell's ``cell_scene``)."""

    STAGE: ClassVar[str] = "pipeline"

    seed: int = from_cell("seed")
    stage2_horizon_s: float = from_cell("pipeline.stage2_horizon_s")
    stage3_settle_s: float = from_cell("pipeline.stage3_settle_s")


@dataclass(frozen=True)
class Iso9283Spec(StageSpec):
    """Stage ``iso9283``: ISO 9283 on the tool robot, alone and under stage 3."""

    STAGE: ClassVar[str] = "iso9283"
    # the registered scenario's keys (the file units of the goals' fields)
    ALIASES: ClassVar = {"target_ap_mm": "iso_ap_mm", "target_rp_mm": "iso_rp_mm"}

    seed: int = from_cell("seed")
    cells: int = from_cell("iso9283.cells")
    cycles: int = from_cell("iso9283.cycles")
    cube_size_m: float = from_cell("iso9283.cube_size_m")
    stage3_settle_s: float = from_cell("iso9283.stage3_settle_s")
    stage2_horizon_s: float = from_cell("pipeline.stage2_horizon_s")
    rated_rp_m: float = from_cell("iso9283.rated_rp_m")
    encoder_counts_per_rev: int = from_cell("iso9283.encoder_counts_per_rev")
    iso_ap_m: float = from_cell("goals.iso_ap_m")
    iso_rp_m: float = from_cell("goals.iso_rp_m")
    calibrated_side: bool = from_cell("iso9283.calibrated_side")


_FRAME_GRID = "on the frame period (any rate): cell.scene.time_grid"
_USER_CELL = "a user's cell (the registered vs-6dof keeps the setup of its golden results)"


@dataclass(frozen=True)
class VS6DofSpec(StageSpec):
    """Stage ``vs_6dof``: the 6-DOF laws against the Youla cascade (stages 2 and 3).

    Also the registered ``vs-6dof`` (its flat parameters keep the paper's
    ``sigma_grey`` for ``read_noise_grey`` and the file's degrees and mm).
    """

    STAGE: ClassVar[str] = "vs_6dof"
    ALIASES: ClassVar = {"view_deg": "start_view_deg", "sigma_grey": "read_noise_grey"}
    #: The step and output spacing the grid starts from (s), shrunk to the frame period.
    DT_MAX_S: ClassVar[float] = 1e-3
    OUTPUT_DT_S: ClassVar[float] = 0.01

    seed: int = from_cell("seed")
    # the laws servo to the pipeline's start viewpoint (azimuth, elevation) on its sphere
    start_view_rad: tuple[float, float] = from_cell("pipeline.start_view_rad")
    stage2_offset_m: tuple[float, float, float] = from_cell("vs_6dof.stage2_offset_m")
    stage2_rotation_rad: tuple[float, float, float] = from_cell("vs_6dof.stage2_rotation_rad")
    stage3_offset_m: tuple[float, float, float] = from_cell("vs_6dof.stage3_offset_m")
    stage3_rotation_rad: tuple[float, float, float] = from_cell("vs_6dof.stage3_rotation_rad")
    frames_averaged: int = from_cell("camera.frames_averaged")
    read_noise_grey: float = from_cell("camera.read_noise_grey")
    distortion: tuple[float, ...] = from_cell("camera.distortion")
    latency_frames: int = from_cell("camera.latency_frames")
    joint_margin_rad: float = from_cell("vs_6dof.joint_margin_rad")
    horizon_s: float = from_cell(
        "vs_6dof.horizon_s", "camera.frame_rate_hz", why="rounded up " + _FRAME_GRID
    )
    dt_s: float = from_cell("camera.frame_rate_hz", why="1 ms, a whole fraction " + _FRAME_GRID)
    output_dt_s: float = from_cell("camera.frame_rate_hz", why="10 ms, whole steps " + _FRAME_GRID)
    retreat_rad: tuple[float, ...] = method(
        "stage 2's pure rotations about the optical axis (the retreat of IBVS)",
        radians(90.0, 180.0),
    )
    tail_s: float = method("the end of each run whose RMS error is reported", 0.3)
    settle_floor_m: float = method("initial position errors below this are not settled", 1e-3)
    settle_floor_rad: float = method(
        "initial orientation errors below this are not settled", radians(0.1)[0]
    )
    lighting: bool = method(
        "the frames' pixel noise from the read noise and the cell's lighting at the pose, in "
        + _USER_CELL,
        False,
    )
    calibration_error: bool = method(
        "the true camera off the laws' by the calibration's stated error, in " + _USER_CELL,
        False,
    )
    payloads: bool = method(
        "the robots carry camera_robot.payload_kg and tool_robot.payload_kg, in " + _USER_CELL,
        False,
    )

    @classmethod
    def derived(cls, cell: Cell) -> dict[str, float | bool]:
        """The time grid on the cell's frame period, and the user cell's camera and robots."""
        period = 1.0 / cell.camera.frame_rate_hz
        dt, out, horizon = time_grid(period, cls.DT_MAX_S, cls.OUTPUT_DT_S, cell.vs_6dof.horizon_s)
        return {
            "dt_s": dt,
            "output_dt_s": out,
            "horizon_s": horizon,
            "lighting": True,
            "calibration_error": True,
            "payloads": True,
        }


_SISO_GRID = "sampled_step(camera.frame_rate_hz, DT_MAX_S): every frame on a step and an output"
_JOINT_ONLY = "inner_loop = 'joint' only (None: the designed T_in reads no robot)"
#: The registered SISO scenarios' keys for the fields.
_SISO_ALIASES = {
    "noise_frame_rate_hz": "frame_rate_hz",
    "noise_frames": "noise_study_frames",
    "inner_robot": "inner_model",
}


def _angle_of_view_field():
    return from_cell(
        "camera.angle_of_view_rad",
        "camera.pixel_pitch_m",
        "camera.resolution_px",
        "camera.fu_m",
        why="given, or from the pixel pitch and the width (cell.scene.angle_of_view)",
    )


def _horizon_field(stage: str):
    return from_cell(
        f"{stage}.horizon_s",
        "camera.frame_rate_hz",
        why="rounded up to whole output samples (cell.scene.on_grid)",
    )


def _noise_horizon_field(stage: str):
    return from_cell(
        f"{stage}.horizon_s",
        "camera.frame_rate_hz",
        why="the noise study runs 1 s longer, on the output grid",
    )


def _title_field(more: str = ""):
    return from_cell(
        "name",
        why="the figures' title: the cell's name (a paper figure's number when registered)" + more,
    )


def _link_mass_error_field():
    return from_cell("disturbances.link_mass_error", why=_JOINT_ONLY, default=None)


def _siso_derived(cell: Cell, study, dt_max: float) -> dict[str, object]:
    """What the SISO stages derive alike: the angle of view and the time grid."""
    dt, out = sampled_step(cell.camera.frame_rate_hz, dt_max)
    return {
        "angle_of_view_rad": angle_of_view(cell.camera),
        "horizon_s": on_grid(study.horizon_s, out),
        "dt_s": dt,
        "output_dt_s": out,
        "noise_horizon_s": on_grid(study.horizon_s + 1.0, out),
        "figure": f"{cell.name} (user configuration)",
    }


def _siso_joint(cell: Cell, robot, hold: tuple[float, ...]) -> dict[str, object]:
    """The ``inner_*`` fields of a SISO stage turning ``robot``'s joint 1, the rest at ``hold``."""
    return {
        "inner_model": robot.model,
        "inner_flange_link": robot.flange_link,
        "inner_payload_kg": robot.payload_kg,
        "inner_hold_rad": hold,
        "inner_joint_limits_rad": robot.joint_limits_rad,
        "link_mass_error": cell.disturbances.link_mass_error,
    }


@dataclass(frozen=True)
class _SisoSpec(StageSpec):
    """The fields both SISO stages read alike: the camera, the loop, the seed."""

    ALIASES: ClassVar = _SISO_ALIASES
    #: The longest integration step (s), shrunk to divide the frame period.
    DT_MAX_S: ClassVar[float] = 5e-4

    seed: int = from_cell("seed")
    fu_m: float = from_cell("camera.fu_m")
    angle_of_view_rad: float = _angle_of_view_field()
    frame_rate_hz: float = from_cell("camera.frame_rate_hz")
    frame_noise_m: float = from_cell("camera.frame_noise_m")
    latency_frames: int = from_cell("camera.latency_frames")
    tau_in_s: float = from_cell("control.tau_in_s")
    wn_rad_s: float = from_cell("control.wn_rad_s")


def _inner_field(robot: str, name: str, more: str = "") -> object:
    """A SISO stage's ``inner_*`` field from ``robot``'s ``name`` (``None`` unless joint)."""
    return from_cell(f"{robot}.{name}", why=_JOINT_ONLY + more, default=None)


@dataclass(frozen=True)
class CameraAdjustmentSpec(_SisoSpec):
    """Stage ``camera_adjustment``: the SISO camera adjustment of Section 6 (Figures 15-19).

    Also the registered ``fig16`` to ``fig19`` (their flat parameters keep the file's
    degrees, ``noise_frame_rate_hz`` for ``frame_rate_hz`` and ``noise_frames`` for
    ``noise_study_frames``).
    """

    STAGE: ClassVar[str] = "camera_adjustment"

    phi_rad: float = from_cell("camera_adjustment.phi_rad")
    d_rad: float = from_cell("camera_adjustment.d_rad")
    tau_out_s: float = from_cell("camera_adjustment.tau_out_s")
    zetas: tuple[float, ...] = from_cell("camera_adjustment.zetas")
    zeta_sweep: tuple[float, ...] = from_cell("camera_adjustment.zeta_sweep")
    noise_study_frames: tuple[int, ...] = from_cell("camera_adjustment.noise_study_frames")
    inner_loop: str = from_cell("camera_adjustment.inner_loop")
    horizon_s: float = _horizon_field("camera_adjustment")
    dt_s: float = from_cell("camera.frame_rate_hz", why=_SISO_GRID)
    output_dt_s: float = from_cell("camera.frame_rate_hz", why=_SISO_GRID)
    noise_horizon_s: float = _noise_horizon_field("camera_adjustment")
    noise_window_s: float = from_cell(
        "camera_adjustment.horizon_s",
        why="the noise study's std over its last 2 s (the horizon, if shorter)",
    )
    noise_zetas: tuple[float, ...] = from_cell(
        "camera_adjustment.zetas", why="the noise study's dampings: the three smallest"
    )
    figure: int | str = _title_field()
    target_m: float = method("the SISO target: the image centre", 0.0)
    zeta_opt_max_overshoot_pct: float = method(
        "zeta_opt: the fastest settling among the runs overshooting at most this, %", 1.0
    )
    inner_robot_field: str = method(
        "the cell field the real joint's errors name", "camera_robot.model"
    )
    inner_model: str | None = _inner_field("camera_robot", "model")
    inner_flange_link: str | None = _inner_field("camera_robot", "flange_link")
    inner_payload_kg: float | None = _inner_field("camera_robot", "payload_kg")
    inner_hold_rad: tuple[float, ...] | None = _inner_field(
        "camera_robot", "home_rad", "; the other joints held at home"
    )
    inner_joint_limits_rad: tuple[tuple[float, float], ...] | None = _inner_field(
        "camera_robot", "joint_limits_rad"
    )
    link_mass_error: float | None = _link_mass_error_field()

    @classmethod
    def derived(cls, cell: Cell) -> dict[str, object]:
        """The angle of view, the time grid, the noise study's settings, the real joint's robot."""
        c = cell.camera_adjustment
        joint = c.inner_loop == "joint"
        return {
            **_siso_derived(cell, c, cls.DT_MAX_S),
            "noise_window_s": min(2.0, c.horizon_s),
            "noise_zetas": tuple(sorted(set(c.zetas))[:3]),
            **(_siso_joint(cell, cell.camera_robot, cell.camera_robot.home_rad) if joint else {}),
        }


@dataclass(frozen=True)
class ToolManipulationSpec(_SisoSpec):
    """Stage ``tool_manipulation``: the SISO tool manipulation of Section 7 (Figures 20-26).

    Also the registered ``fig23`` and ``fig25`` (flat parameters in the file's
    degrees, ``noise_frame_rate_hz`` and ``noise_frames``; ``fig23`` runs without
    the noise study).
    """

    STAGE: ClassVar[str] = "tool_manipulation"
    #: The tool robot's other joints with the real joint (it has no home field): upper
    #: arm upright, forearm level, wrist bent 30 deg (the camera robot's default home).
    HOLD_RAD: ClassVar[tuple[float, ...]] = radians(0.0, 0.0, 0.0, 0.0, 30.0, 0.0)

    blend_time_s: float = from_cell("control.blend_time_s")
    q_v_rad: float = from_cell("tool_manipulation.q_v_rad")
    d_rad: float = from_cell("tool_manipulation.d_rad")
    target_rad: float = from_cell("tool_manipulation.target_rad")
    L_m: float = from_cell("tool_manipulation.L_m")
    L_t_m: float = from_cell("tool_manipulation.L_t_m")
    zetas: tuple[float, ...] = from_cell("tool_manipulation.zetas")
    controllers: tuple[str, ...] = from_cell("tool_manipulation.controllers")
    noise_study_frames: tuple[int, ...] = from_cell("tool_manipulation.noise_study_frames")
    inner_loop: str = from_cell("tool_manipulation.inner_loop")
    horizon_s: float = _horizon_field("tool_manipulation")
    dt_s: float = from_cell("camera.frame_rate_hz", why=_SISO_GRID)
    output_dt_s: float = from_cell("camera.frame_rate_hz", why=_SISO_GRID)
    noise_horizon_s: float = _noise_horizon_field("tool_manipulation")
    noise_zeta: float = from_cell(
        "tool_manipulation.zetas", why="the noise study's damping: the first"
    )
    figures: tuple[int | str, int | str] = _title_field(
        "; the second figure, the tip's x (a paper figure's pair when registered)"
    )
    noise: bool = method("the noise study runs (the registered fig23 runs without it)", True)
    q_m0_rad: float = method("the tool joint's start angle", 0.0)
    observer_time_s: float = method(
        "the switching controller's disturbance observer: its shortest time constant", 0.005
    )
    inner_robot_field: str = method(
        "the cell field the real joint's errors name", "tool_robot.model"
    )
    inner_model: str | None = _inner_field("tool_robot", "model")
    inner_flange_link: str | None = _inner_field("tool_robot", "flange_link")
    inner_payload_kg: float | None = _inner_field("tool_robot", "payload_kg")
    inner_hold_rad: tuple[float, ...] | None = method(
        _JOINT_ONLY + "; the other joints held at HOLD_RAD", None
    )
    inner_joint_limits_rad: tuple[tuple[float, float], ...] | None = _inner_field(
        "tool_robot", "joint_limits_rad"
    )
    link_mass_error: float | None = _link_mass_error_field()

    @classmethod
    def derived(cls, cell: Cell) -> dict[str, object]:
        """The angle of view, the time grid, the noise study's damping, the real joint's robot."""
        t = cell.tool_manipulation
        joint = t.inner_loop == "joint"
        derived = _siso_derived(cell, t, cls.DT_MAX_S)
        title = derived.pop("figure")
        return {
            **derived,
            "figures": (title, "tip-x"),
            "noise_zeta": t.zetas[0],
            **(_siso_joint(cell, cell.tool_robot, cls.HOLD_RAD) if joint else {}),
        }


#: The stages that run on a spec, and their spec classes.
STAGE_SPECS: dict[str, type[StageSpec]] = {
    "joint_loop": JointLoopSpec,
    "pipeline": PipelineSpec,
    "vs_6dof": VS6DofSpec,
    "iso9283": Iso9283Spec,
    "camera_adjustment": CameraAdjustmentSpec,
    "tool_manipulation": ToolManipulationSpec,
}
