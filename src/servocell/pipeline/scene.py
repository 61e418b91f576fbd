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
from servocell.cell.scene import pose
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


#: Grey levels (8-bit) of the rendered background and markers: the pipeline's own
#: image model of the cell's retro-reflective markers, not a cell field.
MARKER_BACKGROUND_GREY = 40.0
MARKER_FOREGROUND_GREY = 200.0


@dataclass(frozen=True, eq=False)
class CellScene:
    """A cell's 6-DOF scene: the :class:`~servocell.cell.model.Cell` and what is derived from it.

    Every quantity of the cell is read from ``cell`` under its own name and SI unit
    (``scene.cell.disturbances.camera_joint_rad``); the scene adds only the objects
    built from it once: poses, the pixel camera, the lighting field and the robots
    (built on first use and cached).

    Attributes
    ----------
    cell : Cell
        The cell (SI units, radians).
    camera_base, tool_base : (4, 4) ndarray
        Robot base poses in the world (``*_robot.base_xyz_m`` / ``base_rpy_rad``), m.
    tool_flange_tool : (4, 4) ndarray
        Tool point on the tool robot's flange ``T_flange_tool``, m.
    stereo : StereoCamera
        The model pixel camera (distortion-free pinhole of ``camera``) and baseline.
    T_flange_camera : (4, 4) ndarray
        Hand-eye mounting as calibrated (the model; ``hand_eye.file`` or its xyz / rpy), m.
    tool_target : (4, 4) ndarray
        Target pose of the tool point in the world ``T_world_tool``, m (the cell's
        ``target``; a stage may move it, e.g. to an ISO 9283 pose).
    noise_field : object with ``sigma(pose) -> float``
        The lighting's noise std (grey levels, 8-bit) at a camera pose (the lamp and
        auto-gain model of ``[lighting]``); the picture's noise adds the sensor's
        ``camera.read_noise_grey`` in quadrature (:meth:`CellScene.pixel_noise`).
    """

    cell: Cell
    camera_base: np.ndarray
    tool_base: np.ndarray
    tool_flange_tool: np.ndarray
    stereo: StereoCamera
    T_flange_camera: np.ndarray
    tool_target: np.ndarray
    noise_field: object
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def replace(self, **changes) -> CellScene:
        """A copy with some derived objects changed (the robots are rebuilt)."""
        return dataclasses.replace(self, _cache={}, **changes)

    def with_cell(self, **changes) -> CellScene:
        """The scene of the cell with fields changed by dotted path (SI), built anew.

        ``scene.with_cell(**{"disturbances.link_mass_error": 0.2})``: every derived
        object comes from the changed cell (:func:`cell_scene`).
        """
        return cell_scene(self.cell.replace(**changes))

    def derived(self, key: tuple, make):
        """A value derived from this scene alone, made on first use and kept with it.

        ``key`` names the value (its first entry the module asking, e.g.
        ``("stage1.locate", az, el)``); ``make()`` computes it. For what many runs of
        one scene recompute alike (a Monte Carlo's cells share their viewpoints' IK);
        the caller copies what it will change.
        """
        key = ("derived", *key)
        if key not in self._cache:
            self._cache[key] = make()
        return self._cache[key]

    def _model(self, which: str) -> tuple[Robot, DynamicParams]:
        """The robot (base, joint limits and tool applied) and its unloaded parameters."""
        key = "model_" + which
        if key not in self._cache:
            from servocell.robots.catalog import load_robot

            spec = self.cell.camera_robot if which == "camera" else self.cell.tool_robot
            base = self.camera_base if which == "camera" else self.tool_base
            # a cell's robot: check_cell refused a xacro model unless the runner allowed it
            robot, params = load_robot(
                spec.model,
                allow_xacro=True,
                flange_link=spec.flange_link,
                flange_field=f"{which}_robot.flange_link",
            )
            if params is None:
                from servocell.errors import InputError

                raise InputError(f"{which}_robot.model", "a robot with link masses", spec.model)
            # with_* rebuild a URDF robot's model: a dataclass replace would not
            robot = robot.with_base(np.array(base, float))
            if spec.joint_limits_rad is not None:
                robot = robot.with_qlim(np.asarray(spec.joint_limits_rad, float))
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
        payload = self.cell.camera_robot.payload_kg
        return Dynamics(robot.with_tool(np.eye(4)), with_payload(params, payload))

    @property
    def tool_dynamics(self) -> Dynamics:
        """Rigid-body dynamics of the tool robot with the tool as payload (model)."""
        robot, params = self._model("tool")
        payload = self.cell.tool_robot.payload_kg
        return Dynamics(robot.with_tool(np.eye(4)), with_payload(params, payload))

    def robot_params(self, which: str) -> DynamicParams:
        """Dynamic parameters (model, no payload) of the ``"camera"`` or ``"tool"`` robot."""
        return self._model(which)[1]

    def rated_speed(self, which: str) -> np.ndarray:
        """Rated joint speeds (6,), rad/s, of ``"camera"`` or ``"tool"`` robot."""
        return np.array([a.rated_speed for a in self._model(which)[1].actuators])

    @property
    def reference_points(self) -> np.ndarray:
        """``cell.reference.points_m`` as an (N, 3) array, world, m."""
        return np.asarray(self.cell.reference.points_m, float)

    @property
    def camera_home(self) -> np.ndarray:
        """``cell.camera_robot.home_rad`` as a (6,) array, rad."""
        return np.asarray(self.cell.camera_robot.home_rad, float)

    @property
    def square_centre(self) -> np.ndarray:
        """Centre (3,) of the reference points, world, m."""
        return np.mean(self.reference_points, axis=0)

    @property
    def markers_in_tool(self) -> np.ndarray:
        """Tool markers (K, 3) in the tool-point frame, m."""
        markers = np.asarray(self.cell.tool_robot.markers_m, float)
        return tr.apply(tr.invert(self.tool_flange_tool), markers)

    @property
    def tool_start(self) -> np.ndarray:
        """Start pose (4, 4) of the tool point: the target moved by ``target.start_offset_m``."""
        T = np.array(self.tool_target, float)
        T[:3, 3] += np.asarray(self.cell.target.start_offset_m, float)
        return T

    @property
    def fu_px(self) -> float:
        """Focal length, px."""
        return self.stereo.camera.fu

    @property
    def lens(self) -> StereoCamera:
        """The model camera with its lens distortion (the calibration as a whole), px."""
        cam = self.stereo.camera
        distortion = tuple(float(k) for k in self.cell.camera.distortion)
        return StereoCamera(dataclasses.replace(cam, distortion=distortion), self.stereo.baseline)

    def pixel_noise(self, T_world_camera: np.ndarray) -> float:
        """Pixel noise std, grey levels, of a picture taken at a camera pose (4, 4).

        The sensor's read noise and the lighting's noise are independent, so their
        variances add: ``hypot(camera.read_noise_grey, noise_field.sigma(T))`` (with no
        read noise, the lighting's value exactly).
        """
        sigma = float(self.noise_field.sigma(T_world_camera))
        return float(math.hypot(self.cell.camera.read_noise_grey, sigma))


def true_mounting(scene: CellScene, rng: np.random.Generator) -> np.ndarray:
    """The true hand-eye mounting (4, 4): the model times a seeded small error.

    The error has exactly ``hand_eye.error_m`` of translation and
    ``hand_eye.error_rad`` of rotation, about and along random unit directions.
    """
    a = rng.standard_normal(3)
    a /= np.linalg.norm(a)
    t = rng.standard_normal(3)
    t /= np.linalg.norm(t)
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec(a * scene.cell.hand_eye.error_rad).as_matrix()
    dT = tr.homogeneous(R, t * scene.cell.hand_eye.error_m)
    return np.asarray(scene.T_flange_camera) @ dT


def camera_vector(camera) -> np.ndarray:
    """The (10,) vector ``(fu, fv, u0, v0, skew, k1, k2, p1, p2, k3)`` of a pixel camera.

    What the measurement blocks take as the per-run *true* camera parameter.
    """
    k = np.zeros(5) if camera.distortion is None else np.asarray(camera.distortion, float)
    return np.concatenate([np.asarray(camera._intrinsics, float), k])


def true_camera(scene: CellScene, rng: np.random.Generator | None) -> np.ndarray:
    """The true camera (10,) (:func:`camera_vector`): the calibrated lens plus a seeded error.

    The focal lengths are the model's times ``1 + s camera.calibration_error_fu_rel``
    with a seeded sign ``s``; the principal point moves by exactly
    ``camera.calibration_error_pp_px`` px in a seeded direction. The draws (two uniforms) are
    taken whatever the sizes, so a size changes nothing else; ``rng`` None: the model.
    """
    v = camera_vector(scene.lens.camera)
    if rng is None:
        return v
    sign, angle = rng.uniform(-1.0, 1.0), rng.uniform(0.0, 2.0 * math.pi)
    cam = scene.cell.camera
    scale = 1.0 + math.copysign(cam.calibration_error_fu_rel, sign)
    v[0:2] *= scale
    v[2:4] += cam.calibration_error_pp_px * np.array([math.cos(angle), math.sin(angle)])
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
    lamp_distance_m: float,
    lamp_direction_rad: tuple[float, float],
    noise_near_lamp_grey: float,
    reference_distance_m: float,
    lamp_reach_m: float,
    temperature_gradient_k_per_m: float,
    noise_range_grey: tuple[float, float],
    dark_fraction: float = 0.3,
    doubling_k: float = 6.0,
) -> ClippedNoiseField:
    """The lighting's read-noise field about the reference markers' centre (m).

    The parameters keep the names and units of the cell's ``[lighting]`` fields
    (:class:`~servocell.cell.model.Lighting`): a lamp ``lamp_distance_m`` from the
    centre at ``lamp_direction_rad`` (azimuth, elevation; rad); noise
    ``noise_near_lamp_grey`` at ``reference_distance_m`` from it, growing with the
    distance (auto-gain, ``lamp_reach_m``) and with height (temperature,
    ``temperature_gradient_k_per_m``), clipped to ``noise_range_grey``. ``dark_fraction``
    and ``doubling_k`` are constants of the noise model
    (:class:`~servocell.imaging.NoiseField`).
    """
    centre = np.asarray(centre, float)
    az, el = lamp_direction_rad
    lamp_dir = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    lamp = centre + lamp_distance_m * lamp_dir
    field_ = NoiseField(
        read_sigma=noise_near_lamp_grey,
        lamp_position=tuple(lamp),
        lamp_reach=lamp_reach_m,
        reference_distance=reference_distance_m,
        temperature_gradient=temperature_gradient_k_per_m,
        reference_height=float(lamp[2]),
        dark_fraction=dark_fraction,
        doubling_K=doubling_k,
    )
    return ClippedNoiseField(field_, float(noise_range_grey[0]), float(noise_range_grey[1]))


def default_lighting(centre: np.ndarray) -> ClippedNoiseField:
    """The default cell's read-noise field about the reference markers' centre (m).

    :func:`cell_lighting` of the default :class:`~servocell.cell.model.Cell`: a lamp
    0.45 m from the centre at azimuth 215 deg, elevation 65 deg; read noise 1 grey
    level at 0.1 m from it, growing with the distance (auto-gain, reach 0.1 m) and a
    little with height (temperature, 1 K/m), clipped to 1..8 grey levels.
    """
    return cell_lighting(Cell(), centre)


#: The default cell with the paper's camera: no lens distortion, the lighting's noise
#: alone (no sensor floor on top), one frame of latency (the registered scenarios' cell).
PAPER_CAMERA_CELL = Cell().replace(
    **{
        "camera.read_noise_grey": 0.0,
        "camera.distortion": (0.0,) * 5,
        "camera.latency_frames": 1,
    }
)


def default_scene() -> CellScene:
    """The scene of :data:`PAPER_CAMERA_CELL`, the default cell with the paper's camera
    (change a field with :meth:`CellScene.with_cell`). Its values:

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
    # one source of the defaults: the cell's (servocell.cell.model)
    return cell_scene(PAPER_CAMERA_CELL)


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
        lamp_direction_rad=lt.lamp_direction_rad,
        noise_near_lamp_grey=lt.noise_near_lamp_grey,
        reference_distance_m=lt.reference_distance_m,
        lamp_reach_m=lt.lamp_reach_m,
        temperature_gradient_k_per_m=lt.temperature_gradient_k_per_m,
        noise_range_grey=lt.noise_range_grey,
    )


def cell_scene(cell: Cell) -> CellScene:
    """The 6-DOF scene (:class:`~servocell.pipeline.scene.CellScene`) of a cell.

    The lighting (``[lighting]``, :func:`lighting_field`) is placed relative to the
    reference markers; the marker grey levels are the pipeline's own model, not cell
    fields. The camera is the user's: lens distortion, read noise, latency and the
    calibration's error.
    """
    refs = np.asarray(cell.reference.points_m, float)
    return CellScene(
        cell=cell,
        camera_base=pose(cell.camera_robot.base_xyz_m, cell.camera_robot.base_rpy_rad),
        tool_base=pose(cell.tool_robot.base_xyz_m, cell.tool_robot.base_rpy_rad),
        tool_flange_tool=tr.homogeneous(None, np.asarray(cell.tool_robot.tool_point_m, float)),
        stereo=StereoCamera(camera_model(cell.camera).to_pixels(), cell.stereo.baseline_m),
        T_flange_camera=hand_eye_pose(cell),
        tool_target=pose(cell.target.xyz_m, cell.target.rpy_rad),
        noise_field=cell_lighting(cell, refs.mean(axis=0)),
    )
