"""The user's cell as frozen dataclasses of SI values (:class:`Cell`).

One class per section of the configuration file, one field per quantity; the file
(:mod:`servocell.config.file`), the schema (``servocell schema``) and every stage read
these fields and nothing else. Each field carries its documentation, range and
file unit (:func:`~servocell.cell.quantity.quantity`); angles are radians and
lengths metres here, degrees and metres (or mm where the name says so) in the
file.

The defaults are the paper's cell (two ABB IRB 4600 2.5 m apart, the 2.8 mm /
120 deg stereo camera, the Section 6-7 controllers) with a 50 Hz camera, the rate
of the paper's Section 7 noise study and of the 6-DOF pipeline (Section 6's noise
study runs at 100 Hz: set ``camera.frame_rate_hz = 100`` to reproduce it).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

from servocell.cell.quantity import DEG, Joints, Vec3, quantity, radians
from servocell.cell.studies import (
    CameraAdjustmentStudy,
    Iso9283Study,
    JointLoopStudy,
    PipelineStudy,
    ToolManipulationStudy,
    VS6DofStudy,
)

#: The analyses a cell can run, in the order they run.
STAGES = (
    "joint_loop",
    "camera_adjustment",
    "tool_manipulation",
    "pipeline",
    "vs_6dof",
    "iso9283",
)


def _robot_model(default: str):
    return quantity(
        default,
        "robot model: irb4600, ur5, a DH table *.toml or a *.urdf / *.xacro file "
        "(relative to the cell file)",
    )


def _flange_link():
    return quantity(
        None,
        "a URDF robot's flange link (the tool and camera hang on it); unset: the chain's "
        "one leaf link, or tool0 (ROS-Industrial) when there are several; refused for a "
        "built-in robot or a DH table",
    )


def _base_xyz(default: Vec3):
    return quantity(
        default, "robot base position in the world (z up)", "m", ge=-20, le=20, length=3
    )


def _base_rpy(default: Vec3):
    return quantity(
        default,
        "robot base orientation in the world, roll-pitch-yaw (fixed x, y, z axes)",
        "rad",
        file_unit="deg",
        ge=-360,
        le=360,
        length=3,
    )


def _joint_limits():
    return quantity(
        None,
        "joint limits (lower, upper) per joint; unset: the model's",
        "rad",
        file_unit="deg",
        ge=-720,
        le=720,
        length=2,
        min_items=6,
        max_items=6,
    )


@dataclass(frozen=True)
class CameraRobot:
    """The robot that carries the stereo camera (paper Figure 4, left)."""

    model: str = _robot_model("irb4600")
    flange_link: str | None = _flange_link()
    base_xyz_m: Vec3 = _base_xyz((0.0, 0.0, 0.0))
    base_rpy_rad: Vec3 = _base_rpy((0.0, 0.0, 0.0))
    joint_limits_rad: tuple[tuple[float, float], ...] | None = _joint_limits()
    payload_kg: float = quantity(
        2.0, "mass at the flange: the camera and its mount", "kg", ge=0, le=500
    )
    home_rad: Joints = quantity(
        radians(0.0, 0.0, 0.0, 0.0, 30.0, 0.0),
        "joint angles before stage 1 (and the seed of its inverse kinematics)",
        "rad",
        file_unit="deg",
        ge=-720,
        le=720,
        length=6,
    )


@dataclass(frozen=True)
class ToolRobot:
    """The robot that holds the tool (paper Figure 4, right)."""

    model: str = _robot_model("irb4600")
    flange_link: str | None = _flange_link()
    base_xyz_m: Vec3 = _base_xyz((2.5, 0.0, 0.0))
    base_rpy_rad: Vec3 = _base_rpy(radians(0.0, 0.0, 180.0))
    joint_limits_rad: tuple[tuple[float, float], ...] | None = _joint_limits()
    payload_kg: float = quantity(0.0, "mass of the tool at the flange", "kg", ge=0, le=500)
    tool_point_m: Vec3 = quantity(
        (0.0, 0.0, 0.2),
        "the tool point (the tip that must reach the target) in the flange frame",
        "m",
        ge=-5,
        le=5,
        length=3,
    )
    markers_m: tuple[Vec3, ...] = quantity(
        ((0.04, 0.0, 0.14), (-0.02, 0.035, 0.14), (-0.025, -0.03, 0.14)),
        "tool marker centres in the flange frame (at least 3, not collinear)",
        "m",
        ge=-5,
        le=5,
        length=3,
        min_items=3,
        max_items=32,
    )
    marker_radius_m: float = quantity(0.004, "radius of the tool markers", "m", gt=0, le=0.1)


@dataclass(frozen=True)
class Camera:
    """One camera of the stereo pair (both are alike): sensor, lens, timing, noise."""

    file: str | None = quantity(
        None,
        "calibration file (OpenCV YAML/XML, ROS 1/2 camera_info; relative to the cell file): "
        "sets resolution_px, fu_m, fv_m, principal_point_px, skew and distortion (fx, fy "
        "times pixel_pitch_m, then required); unset: those fields",
    )
    resolution_px: tuple[int, int] = quantity(
        (1280, 1024), "image width and height", "px", ge=16, le=20000, length=2
    )
    fu_m: float = quantity(
        2.8e-3, "focal length (horizontal) on the metric image plane", "m", ge=1e-4, le=1.0
    )
    fv_m: float | None = quantity(
        None, "vertical focal length; unset: fu_m (square pixels)", "m", ge=1e-4, le=1.0
    )
    pixel_pitch_m: float | None = quantity(
        None,
        "pixel pitch; unset: the pitch whose image width spans angle_of_view_deg",
        "m",
        ge=1e-7,
        le=1e-3,
    )
    angle_of_view_rad: float | None = quantity(
        None,
        "full horizontal angle of view; unset: from the pitch and resolution, or "
        "120 deg (the paper's lens) if the pitch is unset too",
        "rad",
        file_unit="deg",
        ge=1,
        lt=180,
    )
    principal_point_px: tuple[float, float] | None = quantity(
        None, "principal point (u0, v0); unset: the image centre", "px", ge=0, le=20000, length=2
    )
    skew: float = quantity(
        0.0, "skew of the pixel axes (s of the intrinsic matrix)", "px", ge=-1e4, le=1e4
    )
    distortion: tuple[float, float, float, float, float] = quantity(
        (-0.08, 0.012, 0.0, 0.0, 0.0),
        "lens distortion (k1, k2, p1, p2, k3), OpenCV's radial-tangential model",
        "",
        ge=-10,
        le=10,
        length=5,
    )
    frame_rate_hz: float = quantity(
        50.0, "frames per second (any positive rate)", "Hz", ge=0.1, le=2000
    )
    frame_noise_m: float = quantity(
        1e-6,
        "std of a feature position in one frame, on the metric image plane",
        "m",
        ge=0,
        le=1e-3,
    )
    read_noise_grey: float = quantity(
        4.0, "std of the pixel read noise in one frame (8-bit grey levels)", "grey", ge=0, le=50
    )
    frames_averaged: int = quantity(4, "frames averaged per measurement (M)", "", ge=1, le=1000)
    latency_frames: int = quantity(
        1, "frames between exposure and the measurement", "", ge=0, le=10
    )
    energy_per_frame_j: float = quantity(
        5.0, "energy per frame taken (camera, lighting, processing)", "J", ge=0, le=1e4
    )
    calibration_error_fu_rel: float = quantity(
        0.0,
        "error of the calibrated focal lengths, relative (true = model x (1 +- this), "
        "seeded sign, like hand_eye.error_mm)",
        "",
        ge=0,
        le=0.2,
    )
    calibration_error_pp_px: float = quantity(
        0.0,
        "error of the calibrated principal point (true minus model), seeded direction",
        "px",
        ge=0,
        le=500,
    )


@dataclass(frozen=True)
class Stereo:
    """The stereo rig: two cameras side by side on the camera robot."""

    baseline_m: float = quantity(
        0.12, "distance between the two optical centres", "m", ge=0.001, le=2
    )
    file: str | None = quantity(
        None,
        "stereo calibration (OpenCV stereoCalibrate YAML/XML: M1/K1, D1, M2/K2, D2, R, T; "
        "relative to the cell file): sets baseline_m = |T| and the camera fields camera.file "
        "sets (two alike cameras with parallel axes, else refused); unset: them",
    )


@dataclass(frozen=True)
class Lighting:
    """The lamp over the reference markers: the pixel noise it causes, by camera pose.

    The camera's auto-gain amplifies the read noise where the lamp lights less (far from
    it), and the dark noise grows with the temperature (with height); the result is
    clipped to ``noise_range_grey``. The pictures' noise adds ``camera.read_noise_grey``
    (the sensor's own floor) in quadrature. The defaults are the paper cell's lamp.
    """

    lamp_distance_m: float = quantity(
        0.45, "lamp distance from the reference markers' centre", "m", gt=0, le=100
    )
    lamp_direction_rad: tuple[float, float] = quantity(
        radians(215.0, 65.0),
        "lamp direction from the reference markers' centre (azimuth, elevation)",
        "rad",
        file_unit="deg",
        ge=-360,
        le=360,
        length=2,
    )
    noise_near_lamp_grey: float = quantity(
        1.0,
        "lighting noise at reference_distance_m from the lamp (8-bit grey levels)",
        "grey",
        gt=0,
        le=50,
    )
    reference_distance_m: float = quantity(
        0.1, "lamp distance of noise_near_lamp_grey", "m", gt=0, le=100
    )
    lamp_reach_m: float = quantity(
        0.1, "distance over which the lamp's illuminance halves", "m", gt=0, le=100
    )
    temperature_gradient_k_per_m: float = quantity(
        1.0, "temperature rise per metre of height (dark noise)", "K/m", ge=-100, le=100
    )
    noise_range_grey: tuple[float, float] = quantity(
        (1.0, 8.0),
        "the lighting noise's range (lowest, highest): the auto-gain's limits",
        "grey",
        ge=0,
        le=255,
        length=2,
    )


@dataclass(frozen=True)
class HandEye:
    """The camera's mounting on the camera robot's flange (the hand-eye calibration)."""

    xyz_m: Vec3 = quantity(
        (0.0, 0.0, 0.08),
        "stereo frame origin in the flange frame (the calibration result)",
        "m",
        ge=-2,
        le=2,
        length=3,
    )
    rpy_rad: Vec3 = quantity(
        (0.0, 0.0, 0.0),
        "stereo frame orientation in the flange frame, roll-pitch-yaw",
        "rad",
        file_unit="deg",
        ge=-360,
        le=360,
        length=3,
    )
    file: str | None = quantity(
        None,
        "hand-eye calibration result (OpenCV YAML/XML: T_flange_camera, or "
        "R_cam2gripper and t_cam2gripper; relative to the cell file); replaces xyz_m and "
        "rpy_deg; unset: them",
    )
    error_m: float = quantity(
        1.9e-4,
        "translation error of the calibration (true mounting minus model), seeded direction",
        "m",
        file_unit="mm",
        ge=0,
        le=100,
    )
    error_rad: float = quantity(
        0.015 * DEG,
        "rotation error of the calibration, seeded axis",
        "rad",
        file_unit="deg",
        ge=0,
        le=10,
    )


def _square(centre: Vec3, half: float) -> tuple[Vec3, ...]:
    x, y, z = centre
    return tuple(
        (x + sx * half, y + sy * half, z) for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))
    )


@dataclass(frozen=True)
class Reference:
    """The reference markers on the work plane (stage 2 servoes the camera on them)."""

    points_m: tuple[Vec3, ...] = quantity(
        _square((1.25, 0.0, 0.7), 0.05),
        "reference marker centres in the world (at least 4, not collinear)",
        "m",
        ge=-20,
        le=20,
        length=3,
        min_items=4,
        max_items=32,
    )
    radius_m: float = quantity(0.004, "radius of the reference markers", "m", gt=0, le=0.1)


@dataclass(frozen=True)
class Target:
    """Where the tool point must go, and where it starts."""

    xyz_m: Vec3 = quantity(
        (1.25, 0.0, 0.72),
        "target position of the tool point in the world",
        "m",
        ge=-20,
        le=20,
        length=3,
    )
    rpy_rad: Vec3 = quantity(
        radians(180.0, 0.0, 0.0),
        "target orientation of the tool frame, roll-pitch-yaw (180, 0, 0: pointing down)",
        "rad",
        file_unit="deg",
        ge=-360,
        le=360,
        length=3,
    )
    start_offset_m: Vec3 = quantity(
        (0.0, 0.0, 0.3),
        "start position of the tool point minus the target's (world; same orientation)",
        "m",
        ge=-5,
        le=5,
        length=3,
    )


@dataclass(frozen=True)
class Disturbances:
    """What the model does not know: joint errors and the robots' true masses."""

    camera_joint_rad: float = quantity(
        0.1 * DEG,
        "camera-robot joint errors, uniform in +- this (compliance)",
        "rad",
        file_unit="deg",
        ge=0,
        le=5,
    )
    tool_joint_rad: float = quantity(
        0.5 * DEG,
        "tool-robot joint disturbances, uniform in +- this",
        "rad",
        file_unit="deg",
        ge=0,
        le=10,
    )
    link_mass_error: float = quantity(
        0.1,
        "true link masses and inertias are the model's times U(1 - e, 1 + e), per link",
        "",
        ge=0,
        le=0.9,
    )


@dataclass(frozen=True)
class Control:
    """The controllers: the inner joint loops and the image-space outer loop."""

    tau_in_s: float = quantity(
        0.01, "inner joint-loop time constant (bandwidth 1 / tau_in_s)", "s", ge=1e-3, le=1.0
    )
    wn_rad_s: float = quantity(10.0, "outer-loop natural frequency", "rad/s", ge=0.01, le=1000)
    zeta: float = quantity(1.0, "outer-loop damping ratio", "", ge=0.01, le=20)
    blend_time_s: float = quantity(
        0.05, "bumpless-switch ramp when the tool comes into view", "s", gt=0, le=10
    )
    inner_loop: Literal["joints", "designed"] = quantity(
        "joints",
        "6-DOF stages' inner loops: the real joint loops on the robot plant, or the designed T_in",
    )


@dataclass(frozen=True)
class Goals:
    """What the cell must achieve (the verdicts of the report)."""

    position_m: float = quantity(
        1e-4, "tool position error at the end", "m", file_unit="mm", gt=0, le=1000
    )
    orientation_rad: float = quantity(
        0.05 * DEG, "tool orientation error at the end", "rad", file_unit="deg", gt=0, le=90
    )
    feature_threshold_px: float = quantity(
        0.02,
        "std of a marker centroid after averaging (stage 1 chooses M for it)",
        "px",
        ge=1e-3,
        le=10,
    )
    iso_ap_m: float = quantity(
        1e-4, "ISO 9283 pose accuracy AP_p per pose", "m", file_unit="mm", gt=0, le=100
    )
    iso_rp_m: float = quantity(
        5e-5, "ISO 9283 pose repeatability RP_l per pose", "m", file_unit="mm", gt=0, le=100
    )


@dataclass(frozen=True)
class Cell:
    """A whole cell: robots, camera, layout, uncertainties, controllers, goals, stages.

    Build one with :func:`servocell.config.load_cell` (a TOML file) or directly
    (``Cell(camera=Camera(frame_rate_hz=30.0))``); :meth:`replace` changes fields by
    dotted path.
    """

    name: str = quantity("cell", "prefix of the output files")
    seed: int = quantity(0, "seed of every random draw of the run", "", ge=0, lt=2**63)
    stages: tuple[str, ...] = quantity(
        ("pipeline",),
        "analyses to run (each once, in this order)",
        min_items=1,
        max_items=len(STAGES),
    )
    camera_robot: CameraRobot = CameraRobot()
    tool_robot: ToolRobot = ToolRobot()
    camera: Camera = Camera()
    stereo: Stereo = Stereo()
    lighting: Lighting = Lighting()
    hand_eye: HandEye = HandEye()
    reference: Reference = Reference()
    target: Target = Target()
    disturbances: Disturbances = Disturbances()
    control: Control = Control()
    goals: Goals = Goals()
    joint_loop: JointLoopStudy = JointLoopStudy()
    camera_adjustment: CameraAdjustmentStudy = CameraAdjustmentStudy()
    tool_manipulation: ToolManipulationStudy = ToolManipulationStudy()
    pipeline: PipelineStudy = PipelineStudy()
    vs_6dof: VS6DofStudy = VS6DofStudy()
    iso9283: Iso9283Study = Iso9283Study()

    def replace(self, **changes) -> Cell:
        """A copy with fields changed by dotted path: ``cell.replace(**{"camera.fu_m": 4e-3})``.

        Values are SI (the cell's units). Unknown paths raise ``KeyError``; the
        result is not validated (use :func:`servocell.config.check_cell`).
        """
        out = self
        for path, value in changes.items():
            out = _replace_path(out, path.split("."), value)
        return out


def _replace_path(obj, parts: list[str], value):
    name = parts[0]
    if not dataclasses.is_dataclass(obj) or name not in {f.name for f in dataclasses.fields(obj)}:
        raise KeyError(".".join(parts))
    if len(parts) == 1:
        return dataclasses.replace(obj, **{name: value})
    return dataclasses.replace(obj, **{name: _replace_path(getattr(obj, name), parts[1:], value)})


#: Section classes by their name in the file.
SECTIONS = {
    f.name: type(f.default)
    for f in dataclasses.fields(Cell)
    if dataclasses.is_dataclass(f.default)
}
