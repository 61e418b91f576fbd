"""Stage 1, optimal camera pose (paper Section 4.2, Figure 6).

At a candidate pose the camera takes *one* picture, estimates the pixel noise
``sigma`` from it (:func:`servocell.imaging.estimate_noise_sigma`), turns it into
the number ``M`` of frames to average so every reference marker's centroid std
falls below the feature threshold (:func:`servocell.imaging.images_required_for_centroid`,
for the smallest marker image), and prices the pose:

- time = the joint move from the camera robot's home joints to the pose
  (:func:`~servocell.geometry.move_duration`: a synchronized quintic at
  the rated axis speeds, the joint loop tracking it) + ``M / frame_rate``;
- energy = ``integral sum_i |tau_i qd_i| dt`` over that move (``tau`` from the
  estimated IRB 4600 dynamics with the camera's payload, inverse dynamics at 200
  samples; braking is not recovered) + ``M * frame_energy``;
- cost = ``weight_time * time + weight_energy * energy``.

The cost is that of reaching the pose *from home*, so it is a function of the
pose alone and the search's own exploratory moves do not change it; those are
counted in the stage's duration instead.

Moving algorithm (the paper leaves it open): a pattern (compass) search over
viewpoints on a sphere of radius ``sphere_radius`` about the reference square's
centre, the camera looking at the centre with its horizon level. From the start
viewpoint ``(az, el)`` it visits the four neighbours ``(az +- s, el)``,
``(az, el +- s)`` (one picture each), moves to the best if it lowers the cost,
and halves ``s`` when none does; it stops when ``s`` falls below ``min_step``.
A viewpoint is admissible when its elevation is in ``elevation_range_deg``, the
flange pose (camera pose times the inverse mounting) has an inverse-kinematics
solution within the limits (the one nearest the home joints is used), and all
four reference points are in both cameras' views and images. Inadmissible
viewpoints cost infinity and take no picture. Replace :func:`pattern_search`'s
``evaluate`` to change the price, or call :func:`evaluate_viewpoint` from your
own search.

The picture: the left camera's 1280 x 1024 image of the four reference markers
(:func:`servocell.imaging.render_markers`) through the true camera's lens
(distortion and calibration error), 8-bit, with the pixel noise at the camera pose
(:meth:`~servocell.pipeline.scene.CellScene.pixel_noise`: the sensor's read noise and
the lighting's in quadrature). Its noise is drawn and estimated on the markers' region
only (:func:`noise_region`: their images' box grown by ``pipeline.noise_margin_px``,
128 px by default, about 10 % of the frame at the start viewpoint; a margin past the
frame's edges takes the whole frame, the paper's picture). The noise is the same over
the frame, so the region gives the same estimate with a larger spread (0.4 % of sigma
against 0.1 % for the whole frame at the default pose); ``benchmarks/stage1_noise_region.py``
holds the Monte Carlo evidence that the chosen ``M`` and the final precision are
unchanged in distribution. Only the corners of the markers' pixels are traced through
the lens (:func:`servocell.imaging.raster.box_planes`), not the whole frame's 1.3
million (1.2 s per true camera before).
The search spreads the work over threads: a picture's noise estimate runs in one
worker while the next candidate's picture is rendered here (:func:`evaluate_viewpoints`),
and for large regions a second worker draws the noise of the pictures to come
(:class:`~servocell.imaging.DrawAhead`). The draws come in stream order and those never
used are undone, so the search, its pictures and ``rng``'s final state are the serial
search's, bit for bit (tested).
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from servocell import transforms as tr
from servocell.camera import StereoCamera
from servocell.cell.scene import in_file_unit
from servocell.cores import usable_cores
from servocell.errors import UnreachablePoseError
from servocell.geometry import move_duration, quintic
from servocell.imaging import (
    DrawAhead,
    Marker,
    add_noise,
    apply_noise,
    estimate_noise_sigma,
    images_required_for_centroid,
    markers_window,
    render_markers,
)
from servocell.pipeline.scene import (
    MARKER_BACKGROUND_GREY,
    MARKER_FOREGROUND_GREY,
    CellScene,
    viewpoint_pose,
)
from servocell.pipeline.sensing import seen

__all__ = [
    "Stage1Result",
    "Viewpoint",
    "evaluate_viewpoint",
    "evaluate_viewpoints",
    "move_energy",
    "noise_region",
    "pattern_search",
]

_DEG = math.pi / 180.0


@dataclass
class Viewpoint:
    """One evaluated viewpoint.

    Attributes
    ----------
    az_deg, el_deg : float
    admissible : bool
    q : (6,) ndarray or None, rad
    T_camera : (4, 4) ndarray, camera pose (model)
    sigma_true, sigma_est : float, grey levels
    M : int
    time_s, energy_j, cost : float
    move_s, move_energy_j : float
    """

    az_deg: float
    el_deg: float
    admissible: bool
    q: np.ndarray | None = None
    T_camera: np.ndarray | None = None
    sigma_true: float = math.nan
    sigma_est: float = math.nan
    M: int = 0
    time_s: float = math.inf
    energy_j: float = math.inf
    cost: float = math.inf
    move_s: float = math.nan
    move_energy_j: float = math.nan


@dataclass
class Stage1Result:
    """Stage 1 outcome.

    Attributes
    ----------
    best : Viewpoint
        The chosen pose: ``q_v = best.q``, ``M = best.M``.
    visited : list of Viewpoint
        Every viewpoint evaluated, in order (inadmissible ones included).
    duration_s : float
        Real duration of the search: the moves home -> start -> each visited pose
        in turn -> best, one frame per picture, and the final ``M`` frames.
    trace_t, trace_pos : (K,), (K, 3) ndarray
        Camera position (model) at the start of each leg, for the timeline.
    path_q : (K, 6) ndarray
        The camera robot's joints, rad, at the end of each leg from ``trace_t[k - 1]``
        (``path_q[0]`` is home): home, each pictured pose in turn, best (the replay's
        moves, :mod:`servocell.replay`).
    """

    best: Viewpoint
    visited: list[Viewpoint]
    duration_s: float
    trace_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    trace_pos: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    path_q: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))


def move_energy(dynamics, q0, q1, duration: float, n: int = 200) -> float:
    """``integral sum_i |tau_i qd_i| dt``, J, over a quintic move (200 samples)."""
    t = np.linspace(0.0, duration, n)
    q, qd, qdd = quintic(q0, q1, duration, t)
    power = np.sum(np.abs(dynamics.inverse_batch(q, qd, qdd) * qd), axis=1)
    return float(np.trapezoid(power, t))


def _reference_markers(scene: CellScene) -> list[Marker]:
    return [
        Marker(tuple(p), scene.cell.reference.radius_m, f"R{k + 1}")
        for k, p in enumerate(scene.reference_points)
    ]


def _render(
    scene: CellScene,
    T_world_camera: np.ndarray,
    stereo: StereoCamera | None = None,
    margin_px: int | None = None,
):
    """The noise-free left-camera rendering of the reference markers.

    ``stereo``: the true camera (its lens distortion and intrinsics); default the
    calibrated lens, :attr:`CellScene.lens`. ``margin_px``: only the markers'
    region (:func:`noise_region`'s pixels); None: the whole frame.
    """
    stereo = scene.lens if stereo is None else stereo
    left = T_world_camera @ tr.homogeneous(None, [stereo.baseline / 2.0, 0.0, 0.0])
    return render_markers(
        stereo.camera,
        tr.invert(left),
        _reference_markers(scene),
        background=MARKER_BACKGROUND_GREY,
        foreground=MARKER_FOREGROUND_GREY,
        margin_px=margin_px,
    )


def take_picture(
    scene: CellScene,
    T_world_camera: np.ndarray,
    sigma: float,
    rng: np.random.Generator,
    stereo: StereoCamera | None = None,
):
    """The 8-bit left-camera picture stage 1 takes: ``(image, rendering)``.

    ``image`` is the part of the frame whose noise stage 1 estimates
    (:func:`noise_region` with ``pipeline.noise_margin_px``; the whole frame for a
    margin past its edges), ``rendering`` the whole noise-free frame and its truth.
    """
    r = _render(scene, T_world_camera, stereo)
    return add_noise(_region_image(scene, r), sigma, rng), r


def _region_image(scene: CellScene, rendering) -> np.ndarray:
    return rendering.image[noise_region(rendering, scene.cell.pipeline.noise_margin_px)]


def _locate(scene: CellScene, az_deg: float, el_deg: float) -> Viewpoint:
    """The viewpoint's pose, admissibility and joints (no picture, no random draw).

    A function of the scene alone: made once per scene and viewpoint (every cell of
    a Monte Carlo visits the same first viewpoints), a fresh copy each call.
    """

    def located() -> Viewpoint:
        vp = _locate_anew(scene, az_deg, el_deg)
        for a in (vp.T_camera, vp.q):  # shared by every copy: read-only
            if isinstance(a, np.ndarray):
                a.flags.writeable = False
        return vp

    made = scene.derived(("stage1.locate", az_deg, el_deg), located)
    return dataclasses.replace(made)


def _locate_anew(scene: CellScene, az_deg: float, el_deg: float) -> Viewpoint:
    vp = Viewpoint(az_deg, el_deg, False)
    lo, hi = (in_file_unit(a, "deg") for a in scene.cell.pipeline.elevation_range_rad)
    if not lo <= el_deg <= hi:
        return vp
    T_cam = viewpoint_pose(
        scene.square_centre, scene.cell.pipeline.sphere_radius_m, az_deg * _DEG, el_deg * _DEG
    )
    vp.T_camera = T_cam
    if not seen(scene, T_cam, scene.reference_points):
        return vp
    try:
        sols = scene.camera_robot.ikine(
            T_cam @ tr.invert(scene.T_flange_camera), q_ref=scene.camera_home
        )
    except UnreachablePoseError:
        return vp
    if len(sols) == 0:
        return vp
    vp.q = sols[0]
    vp.admissible = True
    vp.sigma_true = scene.pixel_noise(vp.T_camera)
    return vp


def _estimate(image: np.ndarray, sigma: float, draws: np.ndarray) -> float:
    """sigma_est of the picture these draws make (the part that may run in a thread)."""
    return float(estimate_noise_sigma(apply_noise(image, sigma, draws)))


def noise_region(rendering, margin_px: int) -> tuple[slice, slice]:
    """The part of a picture whose noise stage 1 estimates: ``(rows, columns)``.

    The bounding box of the markers' images (each its projected centre +- its
    equivalent radius), grown by ``margin_px`` on each side and clipped to the
    frame; the whole frame when no marker is imaged or the margin reaches past
    every edge. Only this region is drawn and estimated, so the noise draws and the
    estimate cost scale with its area, not the sensor's.

    Parameters
    ----------
    rendering : servocell.imaging.Rendering
        The noise-free picture and its markers' ``centres`` and ``radii_px``.
    margin_px : int
        Margin around the markers' box, px (``pipeline.noise_margin_px``).
    """
    r0, r1, c0, c1 = markers_window(
        rendering.centres, rendering.radii_px, np.shape(rendering.image), margin_px
    )
    return slice(r0, r1), slice(c0, c1)


def _price(scene: CellScene, vp: Viewpoint, sigma_est: float, r_min: float, dynamics) -> Viewpoint:
    """Fill in ``M``, time, energy and cost of an admissible viewpoint."""
    vp.sigma_est = sigma_est
    vp.M = images_required_for_centroid(
        vp.sigma_est,
        scene.cell.goals.feature_threshold_px,
        MARKER_FOREGROUND_GREY - MARKER_BACKGROUND_GREY,
        r_min,
        background=MARKER_BACKGROUND_GREY,
    )
    speed = scene.rated_speed("camera")
    vp.move_s = move_duration(scene.camera_home, vp.q, speed)
    dyn = dynamics if dynamics is not None else scene.camera_dynamics
    vp.move_energy_j = move_energy(dyn, scene.camera_home, vp.q, vp.move_s)
    vp.time_s = vp.move_s + vp.M / scene.cell.camera.frame_rate_hz
    vp.energy_j = vp.move_energy_j + vp.M * scene.cell.camera.energy_per_frame_j
    vp.cost = (
        scene.cell.pipeline.weight_time * vp.time_s
        + scene.cell.pipeline.weight_energy * vp.energy_j
    )
    return vp


def _true_r_min(scene: CellScene, T_cam: np.ndarray) -> float:
    pc = tr.apply(tr.invert(T_cam), scene.reference_points)
    return float(np.min(scene.fu_px * scene.cell.reference.radius_m / np.linalg.norm(pc, axis=1)))


def evaluate_viewpoints(
    scene: CellScene,
    views: list[tuple[float, float]],
    rng: np.random.Generator,
    dynamics=None,
    *,
    picture: bool = True,
    pool: cf.Executor | None = None,
    stereo: StereoCamera | None = None,
) -> list[Viewpoint]:
    """:func:`evaluate_viewpoint` of each ``(az_deg, el_deg)``, in order.

    The same as evaluating them one by one (the pictures' noise is drawn from
    ``rng`` in the same order), but with ``pool`` a picture's noise estimate runs
    there while the next picture is rendered and drawn here. ``stereo``: the true
    camera that takes the pictures (default the calibrated lens).
    """
    return _evaluate(
        scene,
        views,
        lambda shape: rng.standard_normal(shape, dtype=np.float32),
        dynamics,
        picture=picture,
        pool=pool,
        stereo=stereo,
    )


def _evaluate(
    scene: CellScene,
    views: list[tuple[float, float]],
    draw: Callable[[tuple[int, ...]], np.ndarray],
    dynamics,
    *,
    picture: bool,
    pool: cf.Executor | None,
    stereo: StereoCamera | None = None,
) -> list[Viewpoint]:
    """:func:`evaluate_viewpoints` with ``draw(shape)`` giving each picture's normals."""
    out = [_locate(scene, az, el) for az, el in views]
    pending: dict[int, tuple[cf.Future | float, float]] = {}
    shots = [i for i, vp in enumerate(out) if vp.admissible]
    if not picture:
        for i in shots:
            pending[i] = (out[i].sigma_true, _true_r_min(scene, out[i].T_camera))
        shots = []
    # the renderings draw nothing at random: on the pool they come in order, side by
    # side, while the noise of the first ones is drawn here and estimated there
    margin = scene.cell.pipeline.noise_margin_px  # only the region stage 1 estimates

    def render(i: int):
        return _render(scene, out[i].T_camera, stereo, margin)

    renderings = pool.map(render, shots) if pool is not None else map(render, shots)
    for i, rendering in zip(shots, renderings, strict=True):
        image = rendering.image
        draws = draw(np.shape(image))  # add_noise's draws, in stream order
        r_min = float(np.nanmin(rendering.radii_px))
        job = (
            pool.submit(_estimate, image, out[i].sigma_true, draws)
            if pool is not None
            else _estimate(image, out[i].sigma_true, draws)
        )
        pending[i] = (job, r_min)
    for i, (job, r_min) in pending.items():
        sigma_est = job.result() if isinstance(job, cf.Future) else job
        _price(scene, out[i], sigma_est, r_min, dynamics)
    return out


def evaluate_viewpoint(
    scene: CellScene,
    az_deg: float,
    el_deg: float,
    rng: np.random.Generator,
    dynamics=None,
    *,
    picture: bool = True,
) -> Viewpoint:
    """Price one viewpoint: IK, visibility, one picture, sigma, M, time, energy, cost.

    ``picture=False`` skips the rendering and uses the field's true sigma (for
    tests of the search itself).
    """
    return evaluate_viewpoints(scene, [(az_deg, el_deg)], rng, dynamics, picture=picture)[0]


def pattern_search(
    scene: CellScene,
    rng: np.random.Generator,
    *,
    step_deg: float = 10.0,
    min_step_deg: float = 2.5,
    picture: bool = True,
    max_evaluations: int = 200,
    stereo: StereoCamera | None = None,
) -> Stage1Result:
    """The moving algorithm: compass search on the viewpoint sphere (module docstring).

    ``stereo``: the true camera that takes the pictures (its lens distortion and
    calibration error, :func:`~servocell.pipeline.scene.stereo_with`); default the
    calibrated lens.
    """
    dyn = scene.camera_dynamics
    cache: dict[tuple[float, float], Viewpoint] = {}
    visited: list[Viewpoint] = []

    def key(az: float, el: float) -> tuple[float, float]:
        return (round(az % 360.0, 6), round(el, 6))

    def evaluate(views: list[tuple[float, float]], pool, draws: DrawAhead) -> list[Viewpoint]:
        fresh, seen_keys = [], set()
        for v in views:
            k = key(*v)
            if k not in cache and k not in seen_keys:
                fresh.append(v)
                seen_keys.add(k)
        for v, vp in zip(
            fresh,
            _evaluate(scene, fresh, draws.take, dyn, picture=picture, pool=pool, stereo=stereo),
            strict=True,
        ):
            cache[key(*v)] = vp
            visited.append(vp)
        return [cache[key(*v)] for v in views]

    # one worker estimates a picture's noise while the next is rendered here, another
    # draws the noise of the pictures to come (numpy's draws and OpenCV's filters
    # release the GIL); the draws come in stream order and the ones never used are
    # undone, so the results and rng's final state are those of a serial search
    with cf.ThreadPoolExecutor(max_workers=usable_cores()) as pool, DrawAhead(rng) as draws:
        az, el = (in_file_unit(a, "deg") for a in scene.cell.pipeline.start_view_rad)
        (current,) = evaluate([(az, el)], pool, draws)
        if not current.admissible:
            raise UnreachablePoseError(f"stage 1 start viewpoint (az, el) = {(az, el)} deg")
        s = float(step_deg)
        while s >= min_step_deg and len(visited) < max_evaluations:
            cands = evaluate(
                [
                    (current.az_deg + da, current.el_deg + de)
                    for da, de in ((s, 0.0), (-s, 0.0), (0.0, s), (0.0, -s))
                ],
                pool,
                draws,
            )
            best = min(cands, key=lambda v: v.cost)
            if best.cost < current.cost:
                current = best
            else:
                s /= 2.0
    # the real duration: the robot goes home -> each pictured pose in turn -> best
    speed = scene.rated_speed("camera")
    path = [scene.camera_home] + [v.q for v in visited if v.admissible] + [current.q]
    t, times, pos = 0.0, [0.0], []
    robot = scene.camera_robot
    for k in range(1, len(path)):
        pos.append((robot.fkine(path[k - 1]) @ scene.T_flange_camera)[:3, 3])
        t += move_duration(path[k - 1], path[k], speed)
        if k < len(path) - 1:
            t += 1.0 / scene.cell.camera.frame_rate_hz  # the one picture
        times.append(t)
    pos.append((robot.fkine(path[-1]) @ scene.T_flange_camera)[:3, 3])
    t += current.M / scene.cell.camera.frame_rate_hz
    return Stage1Result(current, visited, t, np.array(times), np.array(pos), np.array(path))
