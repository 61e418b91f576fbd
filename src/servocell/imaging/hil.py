"""The hardware-in-the-loop camera sensor (paper Section 4.5, Figure 9, lower path).

Figure 9 draws the high-precision camera sensor twice: the mathematical model
``u = fu tan(phi + q_vf)`` used for design and simulation (Eq. 41/43), and its
hardware-in-the-loop (HIL) equivalent that a real cell runs: take pictures, estimate
the noise, average M of them, estimate the features. :class:`HILCamera` is that
lower path for the SISO camera of Section 6 (Figure 13):

- **world / hardware side** (:meth:`HILCamera.render`, :meth:`HILCamera.frame`):
  the reference point is a flat disc (:class:`~servocell.imaging.render.Marker`)
  in the world X-Y plane at bearing ``phi`` and distance ``distance_m`` from the
  camera centre; the camera sits at the world origin and turns by ``q_vf`` about
  world Z. Frames are rendered with
  :func:`~servocell.imaging.render.render_markers` through a pixel camera and made
  noisy with :func:`~servocell.imaging.noise.add_noise` (seeded Generator, read
  noise ``sigma_grey`` grey levels, 8-bit quantization);
- **sensor / software side** (:meth:`HILCamera.estimate`): from an image and a
  *predicted* pixel position only, :func:`~servocell.imaging.features.find_markers`
  finds the marker's sub-pixel centroid, which is converted to the metric SISO
  coordinate ``u`` (horizontal image coordinate relative to the principal point,
  times the pixel pitch). The renderer's ground truth (``Rendering.centroids``,
  ``Rendering.centres``) is discarded at once: the sensor sees the image only, never
  the true projection. The prediction is supplied by the caller: the previous
  estimate while tracking, the model's expected position (nominal pose, no
  disturbance) at acquisition.

Geometry (world frame ``O X Y Z`` at the camera centre, Eq. 38-41 of the paper):
at ``q_vf = 0`` the optical axis (camera z) is world +X, the image's u axis (camera
x, right) is world +Y and its v axis (camera y, down) is world +Z; the camera turns
by ``q_vf`` about Z in the sense that moves a point's bearing from the optical axis
to ``phi + q_vf`` (the paper's "clockwise"), i.e.
``R_world_camera = Rz(-q_vf) [Y | Z | X]``. A point at bearing ``phi`` then
projects to ``u = fu tan(phi + q_vf)``, ``v = 0`` relative to the principal point:
exactly the mathematical model.

Perspective correction: a disc facing the camera, of angular radius ``alpha``
(``tan alpha = radius / distance``), images as an ellipse whose centre is *not* the
projection of the disc's centre: along u its edges are at ``tan(theta +- alpha)``,
so the (area and intensity) centroid is at
``x_m = t (1 + a**2) / (1 - t**2 a**2)`` with ``t = tan(theta)``, ``a = tan(alpha)``
(about ``fu tan(theta) sec(theta)**2 alpha**2``: 0.04 px at 20 deg for the default
marker). :func:`disc_centre_tangent` inverts it exactly, with the marker's known
angular radius (the reference points' positions and sizes are known in the cell).

Accuracy (noise-free, default marker): within 0.005 px of the true projection for
bearings up to 50 deg; near the edge of the 120 deg view the disc's image stretches by
``sec(theta)**2`` along u beyond the centroid support of ``find_markers`` (a circle of
the equivalent radius + 2.5 px) and the estimate biases (0.08 px at 55 deg).

Cost (measured on a loaded 2-core machine): a full 640 x 480 frame costs about
10-25 ms (mostly drawing and quantizing the noise); with a 160 x 120 readout window
(``readout_px``) about 4 ms per frame including the centroid search, which looks only
at a box around the prediction anyway.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from servocell import transforms
from servocell._validate import finite_float, positive, whole
from servocell.camera.models import PinholeCamera
from servocell.errors import InputError
from servocell.imaging.averaging import average_images, centroid_std
from servocell.imaging.features import MarkerMeasurement, find_markers
from servocell.imaging.noise import QUANTIZATION_SIGMA, add_noise, estimate_noise_sigma
from servocell.imaging.raster import pixel_camera
from servocell.imaging.render import Marker, render_markers, render_markers_unchecked

__all__ = [
    "HILCamera",
    "SensorEstimate",
    "disc_centre_tangent",
    "siso_camera",
    "siso_camera_pose",
    "siso_reference_marker",
]

#: A readout window on the sensor: ``(c0, r0, width, height)``, px.
Window = tuple[int, int, int, int]

#: World-from-camera rotation at q_vf = 0: camera x (u) = world Y, camera y (v) =
#: world Z, camera z (optical axis) = world X.
_R0 = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def siso_camera(
    fu: float = 2.8e-3,
    angle_of_view: float = math.radians(120.0),
    image_size_px: Sequence[int] = (640, 480),
) -> PinholeCamera:
    """The SISO camera as a metric camera with a pixel sensor.

    The pixel pitch is chosen so that the sensor's width spans the full angle of
    view: ``fu_px = (W / 2) / tan(angle_of_view / 2)`` and ``pitch = fu / fu_px``
    (640 px and 120 deg: fu_px = 184.75 px, pitch = 15.16 um). Square pixels, no
    skew, no distortion (the paper's pinhole), principal point at the image centre
    ``((W - 1) / 2, (H - 1) / 2)`` px (pixel centres at integers).

    Parameters
    ----------
    fu : float
        Focal length on the metric image plane, m.
    angle_of_view : float
        Full horizontal angle of view, rad, in (0, pi).
    image_size_px : (2,) sequence of int
        Sensor ``(width, height)``, px.

    Returns
    -------
    PinholeCamera
        ``unit="m"`` with ``pixel_pitch`` and ``image_size`` (metres) set;
        ``camera.to_pixels()`` is the renderer's camera.
    """
    fu = positive("fu", fu)
    aov = positive("angle_of_view", angle_of_view)
    if aov >= math.pi:
        raise InputError("angle_of_view", "an angle in (0, pi) rad", angle_of_view)
    size = tuple(int(s) for s in image_size_px)
    if len(size) != 2 or min(size) < 16:
        raise InputError("image_size_px", "(width, height) of at least 16 px each", image_size_px)
    w, h = size
    fu_px = (w / 2.0) / math.tan(aov / 2.0)
    pitch = fu / fu_px
    return PinholeCamera(
        fu,
        fu,
        (w - 1) / 2.0 * pitch,
        (h - 1) / 2.0 * pitch,
        angle_of_view=aov,
        image_size=(w * pitch, h * pitch),
        unit="m",
        pixel_pitch=pitch,
    )


def siso_camera_pose(q_vf: float) -> np.ndarray:
    """``T_camera_world`` (4, 4) of the SISO camera turned by ``q_vf`` rad about Z.

    The camera centre is the world origin; see the module docstring for the axes and
    the sign (a point's bearing from the optical axis becomes ``phi + q_vf``).
    """
    q = finite_float("q_vf", q_vf)
    R_world_camera = transforms.rotz(-q) @ _R0
    return transforms.invert(transforms.homogeneous(R_world_camera))


def siso_reference_marker(phi: float, distance: float = 1.0, radius: float = 0.025) -> Marker:
    """The reference point: a disc at bearing ``phi`` (rad) in the world X-Y plane.

    Parameters
    ----------
    phi : float
        Bearing from the world X axis, rad (Eq. 40).
    distance : float
        Distance from the camera centre, m.
    radius : float
        Disc radius, m (it faces the camera).
    """
    p = finite_float("phi", phi)
    d = positive("distance", distance)
    return Marker((d * math.cos(p), d * math.sin(p), 0.0), positive("radius", radius), "R")


def disc_centre_tangent(x_m: np.ndarray | float, tan_alpha: float) -> np.ndarray:
    """``tan(theta)`` of a facing disc's centre from its image centroid ``x_m``.

    Inverts ``x_m = t (1 + a**2) / (1 - t**2 a**2)`` (see the module docstring) in
    the numerically stable form
    ``t = 2 x_m / ((1 + a**2) + sqrt((1 + a**2)**2 + 4 x_m**2 a**2))``.

    Parameters
    ----------
    x_m : float or (N,) array_like
        Normalized horizontal coordinate of the centroid (``(u - u0) / fu``).
    tan_alpha : float
        Tangent of the disc's angular radius, ``radius / distance``, >= 0.

    Returns
    -------
    ndarray
        ``tan(theta)``, same shape as ``x_m``.
    """
    x = np.asarray(x_m, dtype=float)
    a2 = float(tan_alpha) ** 2
    k = 1.0 + a2
    return 2.0 * x / (k + np.sqrt(k * k + 4.0 * x * x * a2))


@dataclass(frozen=True)
class SensorEstimate:
    """One published feature estimate of the HIL sensor.

    Attributes
    ----------
    u : float
        The SISO feature: horizontal image coordinate relative to the principal
        point, m on the metric image plane (same unit as the math model's ``u``).
    centroid_px : (2,) ndarray
        Measured marker centroid ``(u, v)``, px (before the perspective correction):
        the next prediction while tracking.
    frames : int
        Frames averaged.
    measurement : MarkerMeasurement
        The centroid estimator's details (signal, background, radius).
    window : (c0, r0, width, height) or None
        Readout window of the frames, px (``None``: full sensor).
    """

    u: float
    centroid_px: np.ndarray
    frames: int
    measurement: MarkerMeasurement
    window: Window | None = None


@dataclass(frozen=True, eq=False)
class HILCamera:
    """Hardware-in-the-loop SISO camera: render, add noise, average, find the marker.

    Parameters
    ----------
    camera : PinholeCamera
        Metric camera with ``pixel_pitch`` and ``image_size`` (default
        :func:`siso_camera`: 2.8 mm, 120 deg, 640 x 480 px).
    sigma_grey : float
        Read-noise std of a frame, grey levels (8-bit scale), >= 0.
    distance_m : float
        Distance of the reference point from the camera centre, m.
    marker_radius_m : float
        Radius of the reference marker, m (default 0.025 m at 1 m: about 4.6 px).
    background, foreground : float
        Grey levels of the scene and the marker (before vignetting).
    vignetting : float
        Illumination fall-off at the image corners, in [0, 1).
    supersample : int
        Anti-aliasing samples per pixel side on marker boundaries (8 keeps the
        rendered centroid within ~0.003 px of the exact one).
    bits : {8, 16} or None
        Quantization of the frames (``None``: float frames, no rounding).
    gate_px : float
        Tracking gate: largest distance between the prediction and the marker, px.
    acquisition_gate_px : float
        Gate for the first search (prediction from the model, not a measurement).
    perspective_correction : bool
        Map the centroid to the projection of the disc's centre
        (:func:`disc_centre_tangent`) with the marker's known angular radius.
    readout_px : (int, int), optional
        Area-of-interest readout ``(width, height)``, px, as industrial cameras
        offer: while tracking, only a window of the sensor centred on the prediction
        (origin snapped to 4 px, kept inside the sensor) is read out, rendered and
        made noisy, which makes a frame several times cheaper. Acquisition always
        reads the full sensor. ``None``: full frames throughout. The window is the
        sensor software's choice, made from the prediction only.
    """

    camera: PinholeCamera = field(default_factory=siso_camera)
    sigma_grey: float = 4.0
    distance_m: float = 1.0
    marker_radius_m: float = 0.025
    background: float = 40.0
    foreground: float = 200.0
    vignetting: float = 0.25
    supersample: int = 8
    bits: int | None = 8
    gate_px: float = 30.0
    acquisition_gate_px: float = 200.0
    perspective_correction: bool = True
    readout_px: tuple[int, int] | None = None
    _pixel: PinholeCamera = field(init=False, repr=False)
    _illumination: np.ndarray = field(init=False, repr=False)
    _windows: dict = field(init=False, repr=False, default_factory=dict)
    _markers: dict = field(init=False, repr=False, compare=False, default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.camera, PinholeCamera) or self.camera.unit != "m":
            raise InputError("camera", "a metric PinholeCamera (unit 'm')", self.camera)
        if self.camera.pixel_pitch is None or self.camera.image_size is None:
            raise InputError("camera", "a camera with pixel_pitch and image_size", self.camera)
        if self.camera.distortion is not None or self.camera.skew != 0.0:
            raise InputError("camera", "an undistorted camera with zero skew", self.camera)
        s = finite_float("sigma_grey", self.sigma_grey)
        if s < 0.0:
            raise InputError("sigma_grey", "a standard deviation >= 0", self.sigma_grey)
        object.__setattr__(self, "distance_m", positive("distance_m", self.distance_m))
        object.__setattr__(
            self, "marker_radius_m", positive("marker_radius_m", self.marker_radius_m)
        )
        if self.marker_radius_m >= self.distance_m:
            raise InputError("marker_radius_m", "a radius below distance_m", self.marker_radius_m)
        ss = self.supersample
        whole("supersample", ss, 1, "an integer >= 1")
        object.__setattr__(self, "supersample", int(ss))
        object.__setattr__(self, "gate_px", positive("gate_px", self.gate_px))
        object.__setattr__(
            self, "acquisition_gate_px", positive("acquisition_gate_px", self.acquisition_gate_px)
        )
        object.__setattr__(self, "_pixel", pixel_camera(self.camera))
        if self.readout_px is not None:
            ro = tuple(int(v) for v in self.readout_px)
            w, h = (round(v) for v in self._pixel.image_size)  # type: ignore[union-attr]
            if len(ro) != 2 or not (32 <= ro[0] <= w and 32 <= ro[1] <= h):
                raise InputError(
                    "readout_px", f"(width, height) between 32 px and ({w}, {h})", self.readout_px
                )
            object.__setattr__(self, "readout_px", ro)
        # the renderer's vignetting over the whole sensor (an empty scene of level 1),
        # applied here so that a window and the full frame see the same shading
        flat = render_markers(
            self._pixel, np.eye(4), (), background=1.0, foreground=1.0, vignetting=self.vignetting
        ).image
        flat.flags.writeable = False
        object.__setattr__(self, "_illumination", flat)

    # ----------------------------------------------------------------- geometry
    @property
    def pixel(self) -> PinholeCamera:
        """The renderer's camera, in pixels."""
        return self._pixel

    @property
    def pixel_pitch(self) -> float:
        """Pixel pitch, m/px."""
        return float(self.camera.pixel_pitch)  # type: ignore[arg-type]

    @property
    def tan_alpha(self) -> float:
        """Tangent of the marker's angular radius, ``radius / distance``."""
        return self.marker_radius_m / self.distance_m

    def u_to_px(self, u: float) -> np.ndarray:
        """Pixel position ``(u_px, v_px)`` (2,) of a metric SISO coordinate ``u`` (m).

        The marker lies in the plane of the optical axis and the u axis, so
        ``v = v0``. Used for predictions (model positions or previous estimates).
        """
        cam = self._pixel
        return np.array([cam.u0 + float(u) / self.pixel_pitch, cam.v0])

    def centroid_to_u(self, centroid_px: np.ndarray) -> float:
        """The SISO coordinate ``u`` (m) of a measured centroid ``(u, v)`` px."""
        cam = self._pixel
        x = (float(centroid_px[0]) - cam.u0) / cam.fu
        if self.perspective_correction:
            x = float(disc_centre_tangent(x, self.tan_alpha))
        return x * self.camera.fu

    # ------------------------------------------------------- world / hardware side
    @property
    def sensor_size(self) -> tuple[int, int]:
        """Sensor ``(width, height)``, px."""
        w, h = self._pixel.image_size  # type: ignore[misc]
        return round(w), round(h)

    def readout_window(self, predicted_px: np.ndarray | None) -> Window | None:
        """Readout window ``(c0, r0, width, height)`` px around a prediction.

        ``None`` (the full sensor) without ``readout_px`` or without a prediction.
        """
        if self.readout_px is None or predicted_px is None:
            return None
        W, H = self.sensor_size
        w, h = self.readout_px
        u, v = (float(c) for c in np.asarray(predicted_px, dtype=float).reshape(2))
        if not (np.isfinite(u) and np.isfinite(v)):
            return None
        c0 = min(max(4 * round((u - w / 2) / 4), 0), W - w)
        r0 = min(max(4 * round((v - h / 2) / 4), 0), H - h)
        return (int(c0), int(r0), int(w), int(h))

    def render(self, phi: float, q_vf: float, window: Window | None = None) -> np.ndarray:
        """Noise-free image of the reference point at the pose, float32 grey levels.

        This is the physical scene: it uses the true bearing and joint angle. The
        renderer's ground truth (centroids, centres) is dropped here and never
        reaches the estimator.

        Parameters
        ----------
        phi, q_vf : float
            Bearing of the reference point and joint angle, rad.
        window : (c0, r0, width, height), optional
            Readout window, px (see :meth:`readout_window`); default the full sensor.

        Returns
        -------
        (H, W) or (height, width) ndarray of float32
        """
        marker = self._marker(phi)
        cam = self._pixel
        illum = self._illumination
        if window is not None:
            c0, r0, w, h = window
            cam = self._window_camera(window)
            illum = illum[r0 : r0 + h, c0 : c0 + w]
        # the pose is rigid by construction: rendered without render_markers' checks
        rendering = render_markers_unchecked(
            cam,
            siso_camera_pose(q_vf),
            (marker,),
            self.background,
            self.foreground,
            0.0,
            self.supersample,
            0.0,
            truth=False,  # dropped here anyway
        )
        return rendering.image * illum

    def _marker(self, phi: float) -> Marker:
        """The reference marker at bearing ``phi`` (one per bearing, kept)."""
        phi = finite_float("phi", phi)  # a hashable key; bad input an InputError
        marker = self._markers.get(phi)
        if marker is None:
            marker = siso_reference_marker(phi, self.distance_m, self.marker_radius_m)
            self._markers[phi] = marker
        return marker

    def _window_camera(self, window: Window) -> PinholeCamera:
        """The pixel camera of a readout window (one per window, kept)."""
        cam = self._windows.get(window)
        if cam is None:
            c0, r0, w, h = window
            # a pinhole window is the same camera with a shifted principal point
            full = self._pixel
            cam = dataclasses.replace(full, u0=full.u0 - c0, v0=full.v0 - r0, image_size=(w, h))
            self._windows[window] = cam
        return cam

    def frame(
        self,
        phi: float,
        q_vf: float,
        rng: np.random.Generator,
        size: int | None = None,
        window: Window | None = None,
    ) -> np.ndarray:
        """Noisy frame(s) at the pose: (H, W), or (size, H, W) at one pose.

        Read noise ``sigma_grey`` and quantization to ``bits``
        (:func:`~servocell.imaging.noise.add_noise`); ``window`` as in :meth:`render`.
        """
        img = self.render(phi, q_vf, window)
        return add_noise(img, self.sigma_grey, rng, bits=self.bits, size=size)

    # ------------------------------------------------------- sensor / software side
    def estimate(
        self,
        image: np.ndarray,
        predicted_px: np.ndarray,
        *,
        acquisition: bool = False,
        window: Window | None = None,
    ) -> tuple[float, MarkerMeasurement]:
        """Feature estimate from an (averaged) image and a predicted position only.

        Parameters
        ----------
        image : (H, W) array_like
            Grey levels (one frame or the mean of several).
        predicted_px : (2,) array_like
            Where the marker is expected, px: the previous estimate, or the model's
            expected position at acquisition.
        acquisition : bool
            Use the wide acquisition gate instead of the tracking gate.
        window : (c0, r0, width, height), optional
            Where ``image`` sits on the sensor (a readout window), px.

        Returns
        -------
        u : float
            Metric SISO coordinate, m.
        measurement : MarkerMeasurement
            Centroid (sensor px) and the estimator's details.

        Raises
        ------
        MarkerNotFoundError
            No marker within the gate, or the marker is cut by the image border.
        """
        gate = self.acquisition_gate_px if acquisition else self.gate_px
        origin = np.zeros(2) if window is None else np.array(window[:2], dtype=float)
        pred = np.asarray(predicted_px, dtype=float).reshape(1, 2) - origin
        m = find_markers(image, pred, ["R"], max_distance_px=gate)[0]
        if window is not None:
            m = dataclasses.replace(m, centroid=m.centroid + origin)
        return self.centroid_to_u(m.centroid), m

    def noise_sigma(self, frame: np.ndarray) -> float:
        """Noise level estimated from one frame, grey levels (Section 4.2, step 1)."""
        return float(estimate_noise_sigma(frame))

    def measure(
        self,
        phi: float,
        q_vf: float,
        frames: int,
        rng: np.random.Generator,
        predicted_px: np.ndarray,
        *,
        acquisition: bool = False,
    ) -> SensorEstimate:
        """Take ``frames`` pictures at a static pose, average them, estimate ``u``.

        The scene is rendered once (the pose does not change) and ``frames`` noisy
        frames are drawn from it, averaged by
        :func:`~servocell.imaging.averaging.average_images` and handed to
        :meth:`estimate` with ``predicted_px``.
        """
        n = int(frames)
        if n < 1 or n != frames:
            raise InputError("frames", "a whole number >= 1", frames)
        window = None if acquisition else self.readout_window(predicted_px)
        stack = self.frame(phi, q_vf, rng, size=n, window=window)
        return self._publish(average_images(stack), n, predicted_px, acquisition, window)

    def _publish(
        self,
        image: np.ndarray,
        n: int,
        predicted_px: np.ndarray,
        acquisition: bool,
        window: Window | None,
    ) -> SensorEstimate:
        u, m = self.estimate(image, predicted_px, acquisition=acquisition, window=window)
        return SensorEstimate(u, m.centroid.copy(), n, m, window)

    def average_and_estimate(
        self,
        frames: Sequence[np.ndarray],
        predicted_px: np.ndarray,
        *,
        acquisition: bool = False,
        window: Window | None = None,
    ) -> SensorEstimate:
        """Average frames taken at successive instants and estimate ``u``.

        While the camera moves, the mean image holds the marker at the frames'
        positions: to first order its centroid is their mean, so the estimate lags
        by about ``(M - 1) / 2`` frames (averaging latency). ``window``: where the
        frames sit on the sensor (all the same).
        """
        return self._publish(
            average_images(list(frames)), len(frames), predicted_px, acquisition, window
        )

    def feature_std(
        self,
        phi: float,
        q_vf: float,
        frames: int = 1,
        *,
        sigma_grey: float | None = None,
        predicted_px: np.ndarray | None = None,
    ) -> float:
        """Predicted std of the estimate ``u`` at a pose, m (centroid law, Eq. 9).

        The noise-free image at the pose is measured (signal, background, radius),
        :func:`~servocell.imaging.averaging.centroid_std` gives the centroid's std
        for the read noise (plus the 8-bit rounding, ``QUANTIZATION_SIGMA``, in
        quadrature), converted to metres and divided by ``sqrt(frames)``. Evaluation
        helper: it renders the scene at the given (true) pose.

        Parameters
        ----------
        phi, q_vf : float
            Pose, rad.
        frames : int
            Frames averaged.
        sigma_grey : float, optional
            Pixel noise std, grey levels; default the read noise with the rounding.
        predicted_px : (2,) array_like, optional
            Where to look; default the model position of ``phi + q_vf``.
        """
        if sigma_grey is None:
            q = QUANTIZATION_SIGMA if self.bits is not None else 0.0
            sigma_grey = math.hypot(self.sigma_grey, q)
        if predicted_px is None:
            predicted_px = self.u_to_px(self.camera.fu * math.tan(phi + q_vf))
        _u, m = self.estimate(self.render(phi, q_vf), predicted_px, acquisition=True)
        contrast = m.signal / (math.pi * m.radius_px**2)
        std_px = centroid_std(sigma_grey, contrast, m.radius_px, background=m.background)
        # d u / d x_px = pitch * dt/dx (the perspective correction's slope, ~1)
        return std_px * self.pixel_pitch * self._slope(m.centroid[0]) / math.sqrt(int(frames))

    def _slope(self, u_px: float) -> float:
        if not self.perspective_correction:
            return 1.0
        x = (float(u_px) - self._pixel.u0) / self._pixel.fu
        h = 1e-6
        return float(
            (
                disc_centre_tangent(x + h, self.tan_alpha)
                - disc_centre_tangent(x - h, self.tan_alpha)
            )
            / (2 * h)
        )
