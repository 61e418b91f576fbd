"""The two-robot cell of paper Figure 4 as data: robots, stereo camera, markers, target.

Everything a stage needs is in one frozen :class:`CellScene`; :func:`default_scene`
gives the issue's defaults. Frames (all transforms ``T_a_b`` map frame ``b`` to
``a``):

- world: z up; the camera robot's base at the origin, the tool robot's base 2.5 m
  away along +x, rotated 180 deg about z so the two robots face each other;
- flange: the last DH frame of each IRB 4600;
- camera: the stereo frame of :class:`~servocell.camera.StereoCamera` (baseline
  centre, z optical axis, x right, y down; the paper's "left" camera at x = +b/2),
  mounted on the camera robot's flange by ``T_flange_camera`` (looking along the
  flange z axis);
- tool: the tool point (the tip that must reach the target) on the tool robot's
  flange, ``T_flange_tool``.

The *model* of the hand-eye mounting is ``T_flange_camera`` (the calibration
result); the *true* mounting differs from it by ``hand_eye_error_mm`` /
``hand_eye_error_deg`` in a seeded direction (:func:`true_mounting`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from servocell import transforms as tr
from servocell.camera import StereoCamera
from servocell.camera.cell_camera import camera_model
from servocell.cell.model import Cell
from servocell.cell.scene import in_file_unit, pose
from servocell.imaging import NoiseField
from servocell.robots.dynamic_params import DynamicParams, with_payload
from servocell.robots.dynamics import Dynamics
from servocell.robots.interface import Robot

__all__ = [
    "CellScene",
    "ClippedNoiseField",
    "camera_rng",
    "camera_vector",
    "cell_lighting",
    "cell_scene",
    "default_scene",
    "lighting_field",
    "look_at",
    "stereo_with",
    "true_camera",
    "true_mounting",
    "viewpoint_pose",
]

_DEG = math.pi / 180.0


@dataclass(frozen=True)
class ClippedNoiseField:
    """A :class:`~servocell.imaging.NoiseField` clipped to ``[lo, hi]`` grey levels.

    The issue asks for a noise level from 1 to 8 grey levels (8-bit) over the
    reachable camera poses: the lamp model gives the smooth shape, the clip the
    range (a saturating auto-gain and a floor of the sensor's own noise).

    Parameters
    ----------
    field : NoiseField
        The smooth field (lamp and temperature).
    lo, hi : float
        Range of the read-noise standard deviation, grey levels.
    """

    field: NoiseField
    lo: float = 1.0
    hi: float = 8.0

    def sigma(self, pose: np.ndarray) -> float | np.ndarray:
        """Read-noise std, grey levels, at camera pose(s) (4, 4) or position(s) (3,)."""
        out = np.clip(self.field.sigma(pose), self.lo, self.hi)
        return float(out) if np.ndim(out) == 0 else out


def look_at(position: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Camera pose ``T_world_camera`` (4, 4) at ``position`` looking at ``target`` (m).

    The optical axis z points at the target; the image's y axis (down) is the
    world's down direction projected on the image plane (roll fixed: the image's
    horizon is level). Undefined for a camera looking straight up or down.
    """
    z = np.asarray(target, float) - np.asarray(position, float)
    z /= np.linalg.norm(z)
    down = np.array([0.0, 0.0, -1.0])
    y = down - (down @ z) * z
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    return tr.homogeneous(np.column_stack([x, y, z]), position)


def viewpoint_pose(centre: np.ndarray, radius: float, az: float, el: float) -> np.ndarray:
    """Camera pose (4, 4) on a sphere about ``centre`` looking at it.

    Parameters
    ----------
    centre : (3,) ndarray, m
    radius : float, m
    az, el : float, rad
        Azimuth about world z (from +x) and elevation of the camera position as
        seen from the centre.
    """
    d = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    c = np.asarray(centre, float)
    return look_at(c + radius * d, c)


@dataclass(frozen=True, eq=False)
class CellScene:
    """The cell: two IRB 4600, a stereo camera, reference points, tool markers, target.

    Attributes
    ----------
    camera_base, tool_base : (4, 4) ndarray
        Robot base poses in the world, m.
    tool_flange_tool : (4, 4) ndarray
        Tool point on the tool robot's flange ``T_flange_tool``, m.
    stereo : StereoCamera
        Pixel camera (fu in px, 1280 x 1024 image, 120 deg angle of view) and baseline.
    T_flange_camera : (4, 4) ndarray
        Hand-eye mounting as calibrated (the model), m.
    hand_eye_error_mm, hand_eye_error_deg : float
        Size of the true mounting's difference from the model (calibration error).
    reference_points : (4, 3) ndarray
        Reference-point centres, world, m (corners of a square on the work plane).
    reference_radius : float
        Radius of the reference markers, m.
    tool_markers : (K, 3) ndarray
        Tool marker centres in the tool robot's *flange* frame, m (K = 3 by default).
    tool_marker_radius : float
        Radius of the tool markers, m.
    tool_target : (4, 4) ndarray
        Target pose of the tool point in the world ``T_world_tool``, m.
    tool_start_offset : (3,) ndarray
        Start position of the tool point minus the target's, world, m (orientation
        as the target).
    camera_home : (6,) ndarray
        Camera robot joints before stage 1, rad.
    noise_field : object with ``sigma(pose) -> float``
        The lighting's noise std (grey levels, 8-bit) at a camera pose (the lamp and
        auto-gain model of ``[lighting]``); the picture's noise adds the sensor's
        ``read_noise_grey`` in quadrature (:meth:`CellScene.pixel_noise`).
    read_noise_grey : float
        The sensor's own read noise, grey levels (8-bit), the floor under the lighting.
    distortion : (5,) tuple
        The lens's distortion ``(k1, k2, p1, p2, k3)`` (OpenCV's model), as calibrated:
        the true images are distorted by it and the estimator undistorts with it.
        ``stereo`` stays the distortion-free pinhole the estimator works in.
    latency_frames : int
        Frames between an exposure and the controller's use of its measurement (>= 1).
    calibration_error_fu_rel, calibration_error_pp_px : float
        Size of the camera calibration's error: the true focal lengths are the model's
        times ``1 +- calibration_error_fu_rel`` (seeded sign), the true principal point
        the model's plus ``calibration_error_pp_px`` px in a seeded direction
        (:func:`true_camera`).
    feature_threshold_px : float
        Required std of a marker centroid after averaging, px.
    frame_rate_hz : float
        Camera frame rate, Hz (its period must be a multiple of the loops' step).
    frame_energy_j : float
        Energy per frame taken (camera, lighting, processing), J.
    weight_time, weight_energy : float
        Cost weights: ``cost = weight_time * time_s + weight_energy * energy_j``.
    camera_payload_kg : float
        Camera mass on the camera robot's flange (dynamics for the energy), kg.
    marker_background, marker_foreground : float
        Grey levels (8-bit) of the rendered background and markers.
    sphere_radius : float
        Stage 1 viewpoint sphere radius about the reference square's centre, m.
    start_view_deg : (2,) tuple
        Stage 1 start viewpoint (azimuth, elevation), deg.
    elevation_range_deg : (2,) tuple
        Admissible elevations, deg (keeps the camera out of the tool's approach
        path above the target, which collisions would otherwise forbid).
    compliance_deg : float
        Stage 2 disturbance: camera-robot joint errors uniform in +-this, deg.
    tool_disturbance_deg : float
        Stage 3 disturbance: tool-robot joint errors uniform in +-this, deg.
    tau_in_s : float
        Inner joint-loop time constant, s (bandwidth 1/tau_in_s).
    wn, zeta : float
        Outer image-space loop natural frequency (rad/s) and damping.
    blend_time : float
        Bumpless-switch ramp time when the tool comes into view, s.
    goal_position_mm, goal_orientation_deg : float
        Accuracy goal of the tool at the end.
    inner_loop : {"joints", "designed"}
        Stages 2-3 inner loops: the real joint loops of Figure 10 on the robot
        plant (true robot; the estimated model in the interface), or the designed
        ``T_in`` (the paper's Section 6 simplification).
    link_mass_error : float
        The true robots' link masses and rotational inertias are the model's
        times a factor uniform in ``1 +- link_mass_error``, drawn per link and
        seed (our choice of a model error; 0 makes the model exact).
    camera_robot_model, tool_robot_model : str
        The robots: a built-in name or a robot file
        (:func:`servocell.robots.catalog.load_robot`; it must give masses).
    camera_joint_limits, tool_joint_limits : (6, 2) ndarray or None
        Joint limits (lower, upper), rad, replacing the model's (``None``: the model's).
    tool_payload_kg : float
        Tool mass at the tool robot's flange, kg.
    camera_flange_link, tool_flange_link : str or None
        A URDF robot's flange link (``None``: the default of
        :func:`servocell.robots.urdf.default_flange`).
    """

    camera_base: np.ndarray
    tool_base: np.ndarray
    tool_flange_tool: np.ndarray
    stereo: StereoCamera
    T_flange_camera: np.ndarray
    hand_eye_error_mm: float
    hand_eye_error_deg: float
    reference_points: np.ndarray
    reference_radius: float
    tool_markers: np.ndarray
    tool_marker_radius: float
    tool_target: np.ndarray
    tool_start_offset: np.ndarray
    camera_home: np.ndarray
    noise_field: object
    feature_threshold_px: float = 0.02
    frame_rate_hz: float = 50.0
    frame_energy_j: float = 5.0
    weight_time: float = 1.0
    weight_energy: float = 0.01
    camera_payload_kg: float = 2.0
    marker_background: float = 40.0
    marker_foreground: float = 200.0
    sphere_radius: float = 0.35
    start_view_deg: tuple[float, float] = (180.0, 45.0)
    elevation_range_deg: tuple[float, float] = (25.0, 60.0)
    compliance_deg: float = 0.1
    tool_disturbance_deg: float = 0.5
    tau_in_s: float = 0.01
    wn: float = 10.0
    zeta: float = 1.0
    blend_time: float = 0.05
    goal_position_mm: float = 0.1
    goal_orientation_deg: float = 0.05
    inner_loop: str = "joints"
    link_mass_error: float = 0.1
    camera_robot_model: str = "irb4600"
    tool_robot_model: str = "irb4600"
    camera_joint_limits: np.ndarray | None = None
    tool_joint_limits: np.ndarray | None = None
    tool_payload_kg: float = 0.0
    read_noise_grey: float = 0.0
    distortion: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)
    latency_frames: int = 1
    calibration_error_fu_rel: float = 0.0
    calibration_error_pp_px: float = 0.0
    camera_flange_link: str | None = None
    tool_flange_link: str | None = None
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def replace(self, **changes) -> CellScene:
        """A copy with some fields changed (the derived robots are rebuilt)."""
        return dataclasses.replace(self, _cache={}, **changes)

    def _model(self, which: str) -> tuple[Robot, DynamicParams]:
        """The robot (base, joint limits and tool applied) and its unloaded parameters."""
        key = "model_" + which
        if key not in self._cache:
            from servocell.robots.catalog import load_robot

            spec, base, limits, flange = (
                (
                    self.camera_robot_model,
                    self.camera_base,
                    self.camera_joint_limits,
                    self.camera_flange_link,
                )
                if which == "camera"
                else (
                    self.tool_robot_model,
                    self.tool_base,
                    self.tool_joint_limits,
                    self.tool_flange_link,
                )
            )
            # a cell's robot: check_cell refused a xacro model unless the runner allowed it
            robot, params = load_robot(
                spec,
                allow_xacro=True,
                flange_link=flange,
                flange_field=f"{which}_robot.flange_link",
            )
            if params is None:
                from servocell.errors import InputError

                raise InputError(f"{which}_robot.model", "a robot with link masses", spec)
            # with_* rebuild a URDF robot's model: a dataclass replace would not
            robot = robot.with_base(np.array(base, float))
            if limits is not None:
                robot = robot.with_qlim(np.asarray(limits, float))
            if which == "tool":
                robot = robot.with_tool(np.array(self.tool_flange_tool, float))
            self._cache[key] = (robot, params)
        return self._cache[key]

    @property
    def camera_robot(self) -> Robot:
        """The camera robot (flange as its end frame)."""
        return self._model("camera")[0]

    @property
    def tool_robot(self) -> Robot:
        """The tool robot with the tool point as its end frame (``fkine`` -> tool pose)."""
        return self._model("tool")[0]

    @property
    def camera_dynamics(self) -> Dynamics:
        """Rigid-body dynamics of the camera robot with the camera as payload (model)."""
        robot, params = self._model("camera")
        return Dynamics(robot.with_tool(np.eye(4)), with_payload(params, self.camera_payload_kg))

    @property
    def tool_dynamics(self) -> Dynamics:
        """Rigid-body dynamics of the tool robot with the tool as payload (model)."""
        robot, params = self._model("tool")
        return Dynamics(robot.with_tool(np.eye(4)), with_payload(params, self.tool_payload_kg))

    def robot_params(self, which: str) -> DynamicParams:
        """Dynamic parameters (model, no payload) of the ``"camera"`` or ``"tool"`` robot."""
        return self._model(which)[1]

    def rated_speed(self, which: str) -> np.ndarray:
        """Rated joint speeds (6,), rad/s, of ``"camera"`` or ``"tool"`` robot."""
        return np.array([a.rated_speed for a in self._model(which)[1].actuators])

    @property
    def square_centre(self) -> np.ndarray:
        """Centre (3,) of the reference points, world, m."""
        return np.mean(self.reference_points, axis=0)

    @property
    def markers_in_tool(self) -> np.ndarray:
        """Tool markers (K, 3) in the tool-point frame, m."""
        return tr.apply(tr.invert(self.tool_flange_tool), self.tool_markers)

    @property
    def tool_start(self) -> np.ndarray:
        """Start pose (4, 4) of the tool point, world."""
        T = np.array(self.tool_target, float)
        T[:3, 3] += self.tool_start_offset
        return T

    @property
    def fu_px(self) -> float:
        """Focal length, px."""
        return self.stereo.camera.fu

    @property
    def lens(self) -> StereoCamera:
        """The model camera with its lens distortion (the calibration as a whole), px."""
        cam = self.stereo.camera
        return StereoCamera(
            dataclasses.replace(cam, distortion=tuple(float(k) for k in self.distortion)),
            self.stereo.baseline,
        )

    def pixel_noise(self, T_world_camera: np.ndarray) -> float:
        """Pixel noise std, grey levels, of a picture taken at a camera pose (4, 4).

        The sensor's read noise and the lighting's noise are independent, so their
        variances add: ``hypot(read_noise_grey, noise_field.sigma(T))`` (with no read
        noise, the lighting's value exactly).
        """
        return float(
            math.hypot(self.read_noise_grey, float(self.noise_field.sigma(T_world_camera)))
        )


def true_mounting(scene: CellScene, rng: np.random.Generator) -> np.ndarray:
    """The true hand-eye mounting (4, 4): the model times a seeded small error.

    The error has exactly ``hand_eye_error_mm`` of translation and
    ``hand_eye_error_deg`` of rotation, about and along random unit directions.
    """
    a = rng.standard_normal(3)
    a /= np.linalg.norm(a)
    t = rng.standard_normal(3)
    t /= np.linalg.norm(t)
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec(a * scene.hand_eye_error_deg * _DEG).as_matrix()
    dT = tr.homogeneous(R, t * scene.hand_eye_error_mm * 1e-3)
    return np.asarray(scene.T_flange_camera) @ dT


def camera_vector(camera) -> np.ndarray:
    """The (10,) vector ``(fu, fv, u0, v0, skew, k1, k2, p1, p2, k3)`` of a pixel camera.

    What the measurement blocks take as the per-run *true* camera parameter.
    """
    k = np.zeros(5) if camera.distortion is None else np.asarray(camera.distortion, float)
    return np.concatenate([np.asarray(camera._intrinsics, float), k])


def true_camera(scene: CellScene, rng: np.random.Generator | None) -> np.ndarray:
    """The true camera (10,) (:func:`camera_vector`): the calibrated lens plus a seeded error.

    The focal lengths are the model's times ``1 + s calibration_error_fu_rel`` with a
    seeded sign ``s``; the principal point moves by exactly
    ``calibration_error_pp_px`` px in a seeded direction. The draws (two uniforms) are
    taken whatever the sizes, so a size changes nothing else; ``rng`` None: the model.
    """
    v = camera_vector(scene.lens.camera)
    if rng is None:
        return v
    sign, angle = rng.uniform(-1.0, 1.0), rng.uniform(0.0, 2.0 * math.pi)
    scale = 1.0 + math.copysign(scene.calibration_error_fu_rel, sign)
    v[0:2] *= scale
    v[2:4] += scene.calibration_error_pp_px * np.array([math.cos(angle), math.sin(angle)])
    return v


def stereo_with(stereo: StereoCamera, vector: np.ndarray) -> StereoCamera:
    """``stereo`` with the camera of a vector (10,) (:func:`camera_vector`): the true camera.

    Image size, angle of view and baseline are ``stereo``'s.
    """
    v = np.asarray(vector, float)
    cam = dataclasses.replace(
        stereo.camera,
        fu=float(v[0]),
        fv=float(v[1]),
        u0=float(v[2]),
        v0=float(v[3]),
        skew=float(v[4]),
        distortion=tuple(float(k) for k in v[5:10]),
    )
    return StereoCamera(cam, stereo.baseline)


def camera_rng(ss: np.random.SeedSequence) -> np.random.Generator:
    """The stream of the camera calibration's error: the fifth child of a run's seed.

    ``ss.spawn(5)[4]``, named by its spawn key (whatever ``ss`` has spawned already),
    so the four streams of :func:`~servocell.pipeline.run.run_pipeline` are those of a
    run without it and a run's draw can be taken again from its seed alone.
    """
    child = np.random.SeedSequence(
        ss.entropy, spawn_key=(*ss.spawn_key, 4), pool_size=ss.pool_size
    )
    return np.random.default_rng(child)


def lighting_field(
    centre: np.ndarray,
    *,
    lamp_distance_m: float = 0.45,
    lamp_az_el_deg: tuple[float, float] = (215.0, 65.0),
    noise_at_lamp_grey: float = 1.0,
    reference_distance_m: float = 0.1,
    lamp_reach_m: float = 0.1,
    temperature_gradient_k_per_m: float = 1.0,
    dark_fraction: float = 0.3,
    doubling_k: float = 6.0,
    range_grey: tuple[float, float] = (1.0, 8.0),
) -> ClippedNoiseField:
    """The lighting's read-noise field about the reference markers' centre (m).

    A lamp ``lamp_distance_m`` from the centre at the given azimuth and elevation;
    noise ``noise_at_lamp_grey`` at ``reference_distance_m`` from it, growing with the
    distance (auto-gain, ``lamp_reach_m``) and with height (temperature,
    ``temperature_gradient_k_per_m``), clipped to ``range_grey``
    (:class:`~servocell.imaging.NoiseField` for the model). The defaults are the
    paper cell's field (:func:`default_lighting`).
    """
    centre = np.asarray(centre, float)
    az, el = lamp_az_el_deg[0] * _DEG, lamp_az_el_deg[1] * _DEG
    lamp_dir = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    lamp = centre + lamp_distance_m * lamp_dir
    field_ = NoiseField(
        read_sigma=noise_at_lamp_grey,
        lamp_position=tuple(lamp),
        lamp_reach=lamp_reach_m,
        reference_distance=reference_distance_m,
        temperature_gradient=temperature_gradient_k_per_m,
        reference_height=float(lamp[2]),
        dark_fraction=dark_fraction,
        doubling_K=doubling_k,
    )
    return ClippedNoiseField(field_, float(range_grey[0]), float(range_grey[1]))


def default_lighting(centre: np.ndarray) -> ClippedNoiseField:
    """The default read-noise field about the reference markers' centre (m).

    A lamp 0.45 m from the centre at azimuth 215 deg, elevation 65 deg; read noise
    1 grey level at 0.1 m from it, growing with the distance (auto-gain, reach
    0.1 m) and a little with height (temperature, 1 K/m), clipped to 1..8 grey
    levels.
    """
    return lighting_field(centre)


def default_scene() -> CellScene:
    """The scene of the default :class:`~servocell.cell.Cell` (change it there, or here
    with :meth:`CellScene.replace`). Its values:

    - camera robot base at the world origin; tool robot base at (2.5, 0, 0), rotated
      180 deg about z (facing the camera robot);
    - the paper's lens: fu = 2.8 mm, 120 deg angle of view, on a 1280 x 1024 sensor
      whose pixel pitch makes the 1280 px span the 120 deg horizontal view,
      ``pitch = 2 fu tan(60 deg) / 1280 = 7.58 um`` (fu = 369.5 px), principal
      point at the image centre; stereo baseline 0.12 m; mounted 0.08 m in front
      of the camera robot's flange, looking along its z axis; hand-eye calibration
      error 0.19 mm / 0.015 deg (what scenario camera-calibration measures);
    - work plane at z = 0.7 m half way between the robots; the four reference
      points (4 mm radius markers) at the corners of a 0.1 m square centred on
      (1.25, 0, 0.7); the tool target 2 cm above the square's centre, the tool
      pointing down;
    - tool: the tool point 0.2 m along the flange z axis; three markers (4 mm
      radius) 6 cm above the tool point, a non-isosceles triangle;
    - the tool starts 0.3 m straight above its target (out of view from the
      admissible viewpoints);
    - noise field: a lamp 0.45 m from the square's centre at azimuth 215 deg,
      elevation 65 deg, read noise 1 grey level at 0.1 m from it, growing with
      the distance (auto-gain, reach 0.1 m) and a little with height
      (temperature, 1 K/m), clipped to 1..8 grey levels;
    - 0.02 px feature threshold, 50 fps, 5 J per frame, cost weights 1 /s and
      0.01 /J (100 J weigh as much as 1 s).
    """
    # one source of the defaults: the cell's (servocell.cell.model); the paper's
    # camera: no lens distortion, the lighting's noise alone (no sensor floor on top),
    # one frame of latency, an exact calibration (the registered scenarios' results)
    return cell_scene(Cell()).replace(read_noise_grey=0.0, distortion=(0.0,) * 5, latency_frames=1)


def hand_eye_pose(cell: Cell) -> np.ndarray:
    """The model of the camera's mounting (4, 4): from ``hand_eye.file`` or its xyz / rpy."""
    if cell.hand_eye.file is not None:
        from servocell.camera.hand_eye_file import load_hand_eye

        return load_hand_eye(cell.hand_eye.file)
    return pose(cell.hand_eye.xyz_m, cell.hand_eye.rpy_rad)


def cell_lighting(cell: Cell, centre: np.ndarray) -> ClippedNoiseField:
    """The lighting field of a cell's ``[lighting]`` about the markers' centre (m)."""
    lt = cell.lighting
    return lighting_field(
        centre,
        lamp_distance_m=lt.lamp_distance_m,
        lamp_az_el_deg=tuple(in_file_unit(a, "deg") for a in lt.lamp_direction_rad),
        noise_at_lamp_grey=lt.noise_near_lamp_grey,
        reference_distance_m=lt.reference_distance_m,
        lamp_reach_m=lt.lamp_reach_m,
        temperature_gradient_k_per_m=lt.temperature_gradient_k_per_m,
        range_grey=lt.noise_range_grey,
    )


def cell_scene(cell: Cell) -> CellScene:
    """The 6-DOF scene (:class:`~servocell.pipeline.scene.CellScene`) of a cell.

    The lighting (``[lighting]``, :func:`lighting_field`) is placed relative to the
    reference markers; the marker grey levels are the pipeline's own model, not cell
    fields. The camera is the user's: lens distortion, read noise, latency and the
    calibration's error.
    """

    def deg(x: float) -> float:
        return in_file_unit(x, "deg")

    refs = np.asarray(cell.reference.points_m, float)
    limits = {
        name: None if lim is None else np.asarray(lim, float)
        for name, lim in (
            ("camera", cell.camera_robot.joint_limits_rad),
            ("tool", cell.tool_robot.joint_limits_rad),
        )
    }
    return CellScene(
        camera_base=pose(cell.camera_robot.base_xyz_m, cell.camera_robot.base_rpy_rad),
        tool_base=pose(cell.tool_robot.base_xyz_m, cell.tool_robot.base_rpy_rad),
        tool_flange_tool=tr.homogeneous(None, np.asarray(cell.tool_robot.tool_point_m, float)),
        stereo=StereoCamera(camera_model(cell.camera).to_pixels(), cell.stereo.baseline_m),
        T_flange_camera=hand_eye_pose(cell),
        hand_eye_error_mm=in_file_unit(cell.hand_eye.error_m, "mm"),
        hand_eye_error_deg=deg(cell.hand_eye.error_rad),
        reference_points=refs,
        reference_radius=cell.reference.radius_m,
        tool_markers=np.asarray(cell.tool_robot.markers_m, float),
        tool_marker_radius=cell.tool_robot.marker_radius_m,
        tool_target=pose(cell.target.xyz_m, cell.target.rpy_rad),
        tool_start_offset=np.asarray(cell.target.start_offset_m, float),
        camera_home=np.asarray(cell.camera_robot.home_rad, float),
        noise_field=cell_lighting(cell, refs.mean(axis=0)),
        read_noise_grey=cell.camera.read_noise_grey,
        distortion=tuple(float(k) for k in cell.camera.distortion),
        latency_frames=int(cell.camera.latency_frames),
        calibration_error_fu_rel=cell.camera.calibration_error_fu_rel,
        calibration_error_pp_px=cell.camera.calibration_error_pp_px,
        feature_threshold_px=cell.goals.feature_threshold_px,
        frame_rate_hz=cell.camera.frame_rate_hz,
        frame_energy_j=cell.camera.energy_per_frame_j,
        weight_time=cell.pipeline.weight_time,
        weight_energy=cell.pipeline.weight_energy,
        camera_payload_kg=cell.camera_robot.payload_kg,
        sphere_radius=cell.pipeline.sphere_radius_m,
        start_view_deg=tuple(deg(v) for v in cell.pipeline.start_view_rad),
        elevation_range_deg=tuple(deg(v) for v in cell.pipeline.elevation_range_rad),
        compliance_deg=deg(cell.disturbances.camera_joint_rad),
        tool_disturbance_deg=deg(cell.disturbances.tool_joint_rad),
        tau_in_s=cell.control.tau_in_s,
        wn=cell.control.wn_rad_s,
        zeta=cell.control.zeta,
        blend_time=cell.control.blend_time_s,
        goal_position_mm=in_file_unit(cell.goals.position_m, "mm"),
        goal_orientation_deg=deg(cell.goals.orientation_rad),
        inner_loop=cell.control.inner_loop,
        link_mass_error=cell.disturbances.link_mass_error,
        camera_robot_model=cell.camera_robot.model,
        tool_robot_model=cell.tool_robot.model,
        camera_joint_limits=limits["camera"],
        tool_joint_limits=limits["tool"],
        tool_payload_kg=cell.tool_robot.payload_kg,
        camera_flange_link=cell.camera_robot.flange_link,
        tool_flange_link=cell.tool_robot.flange_link,
    )
