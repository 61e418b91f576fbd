"""Camera objects: frozen dataclasses holding parameters over the pure functions.

See :mod:`servocell.camera.pinhole` for the frame and image conventions and
:mod:`servocell.camera.stereo` for the stereo geometry.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from servocell._validate import as_array, positive
from servocell.camera import mounting, pinhole, stereo
from servocell.camera.distortion import as_coefficients
from servocell.errors import InputError

Unit = Literal["m", "px"]


@dataclass(frozen=True)
class PinholeCamera:
    """A pinhole camera with optional lens distortion and field of view.

    Parameters
    ----------
    fu, fv : float
        Focal lengths, image units, > 0 (the paper: 2.8e-3 m).
    u0, v0 : float
        Principal point, image units (origin at the image's upper-left corner).
    skew : float
        Skew coefficient ``s_c`` of Eq. 1, image units.
    distortion : tuple of 4 or 5 floats, optional
        OpenCV-ordered ``(k1, k2, p1, p2[, k3])`` on normalized coordinates; stored
        as 5 values. ``None``: no distortion.
    angle_of_view : float, optional
        Full angle of view, rad, in (0, pi) (the paper's lens: 120 deg).
    image_size : (width, height), optional
        Image extent, image units.
    unit : {"m", "px"}
        What the image units are: metres on the metric image plane or pixels.
    pixel_pitch : float, optional
        Sensor pixel size, m/px, used by :meth:`to_pixels` and :meth:`to_metres`.
    """

    fu: float
    fv: float
    u0: float = 0.0
    v0: float = 0.0
    skew: float = 0.0
    distortion: tuple[float, ...] | None = None
    angle_of_view: float | None = None
    image_size: tuple[float, float] | None = None
    unit: Unit = "m"
    pixel_pitch: float | None = field(default=None)

    def __post_init__(self) -> None:
        intr = pinhole.check_intrinsics(self.fu, self.fv, self.u0, self.v0, self.skew)
        for name, value in zip(("fu", "fv", "u0", "v0", "skew"), intr, strict=True):
            object.__setattr__(self, name, value)
        if self.distortion is not None:
            coeffs = as_coefficients("distortion", self.distortion)
            object.__setattr__(self, "distortion", tuple(float(c) for c in coeffs))
        if self.angle_of_view is not None:
            aov = pinhole.check_angle_of_view(self.angle_of_view)
            object.__setattr__(self, "angle_of_view", aov)
        if self.image_size is not None:
            object.__setattr__(self, "image_size", pinhole.check_image_size(self.image_size))
        if self.unit not in ("m", "px"):
            raise InputError("unit", "'m' or 'px'", self.unit)
        if self.pixel_pitch is not None:
            object.__setattr__(self, "pixel_pitch", positive("pixel_pitch", self.pixel_pitch))

    @classmethod
    def from_matrix(cls, K: np.ndarray, **kwargs: Any) -> PinholeCamera:
        """Build a camera from a (3, 3) camera matrix ``K`` (e.g. OpenCV's).

        ``kwargs`` are the other fields (``distortion``, ``image_size``, ...).
        """
        K = as_array("K", K, (3, 3))
        if not np.allclose(K[2], [0.0, 0.0, 1.0]) or K[1, 0] != 0.0:
            raise InputError("K", "[[fu, skew, u0], [0, fv, v0], [0, 0, 1]]", K)
        return cls(K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1], **kwargs)

    @property
    def matrix(self) -> np.ndarray:
        """Camera matrix ``K`` (3, 3), image units."""
        return pinhole.intrinsic_matrix(self.fu, self.fv, self.u0, self.v0, self.skew)

    @property
    def _intrinsics(self) -> tuple[float, float, float, float, float]:
        return (self.fu, self.fv, self.u0, self.v0, self.skew)

    def project(self, points: np.ndarray) -> np.ndarray:
        """Project camera-frame points (N, 3), m, ``Z > 0``, to image points (N, 2)."""
        return pinhole.project(points, *self._intrinsics, self.distortion)

    def normalize(self, image_points: np.ndarray) -> np.ndarray:
        """Ideal normalized coordinates (N, 2) of observed image points (N, 2)."""
        return pinhole.normalize(image_points, *self._intrinsics, self.distortion)

    def undistort(self, image_points: np.ndarray) -> np.ndarray:
        """Distortion-free image points (N, 2) of observed image points (N, 2)."""
        return pinhole.undistort_points(image_points, *self._intrinsics, self.distortion)

    def in_view(self, points: np.ndarray) -> np.ndarray:
        """Mask (N,) of camera-frame points (N, 3), m, that the camera sees.

        A point is seen when ``Z > 0``, within half the angle of view of the optical
        axis (if ``angle_of_view`` is set) and projecting inside the image (if
        ``image_size`` is set). Points behind the camera give ``False``, not an error.
        A strongly distorting lens can fold rays from far outside its calibrated field
        back into the image; set ``angle_of_view`` too to exclude them.
        """
        pts = as_array("points", points, (None, 3))
        mask = pts[:, 2] > 0.0
        if self.angle_of_view is not None:
            mask &= pinhole.in_view(pts, self.angle_of_view)
        if self.image_size is not None and np.any(mask):
            idx = np.flatnonzero(mask)
            mask[idx] = pinhole.in_image(self.project(pts[idx]), self.image_size)
        return mask

    def to_pixels(self, pixel_pitch: float | None = None) -> PinholeCamera:
        """The same camera with intrinsics and image size in pixels.

        Parameters
        ----------
        pixel_pitch : float, optional
            m/px; defaults to the camera's ``pixel_pitch``.
        """
        if self.unit == "px":
            return self
        pitch = self._pitch(pixel_pitch)
        return self._scaled(1.0 / pitch, "px", pitch)

    def to_metres(self, pixel_pitch: float | None = None) -> PinholeCamera:
        """The same camera with intrinsics and image size in metres (metric image plane)."""
        if self.unit == "m":
            return self
        pitch = self._pitch(pixel_pitch)
        return self._scaled(pitch, "m", pitch)

    def _pitch(self, pixel_pitch: float | None) -> float:
        if pixel_pitch is None:
            if self.pixel_pitch is None:
                raise InputError("pixel_pitch", "a pixel pitch in m/px", None)
            return self.pixel_pitch
        return positive("pixel_pitch", pixel_pitch)

    def _scaled(self, factor: float, unit: Unit, pitch: float) -> PinholeCamera:
        # Distortion and angle of view act on normalized coordinates and angles, so
        # only the quantities measured on the image plane scale.
        size = self.image_size
        return dataclasses.replace(
            self,
            fu=self.fu * factor,
            fv=self.fv * factor,
            u0=self.u0 * factor,
            v0=self.v0 * factor,
            skew=self.skew * factor,
            image_size=None if size is None else (size[0] * factor, size[1] * factor),
            unit=unit,
            pixel_pitch=pitch,
        )


def paper_camera() -> PinholeCamera:
    """The paper's camera (Section 6.4): fu = fv = 2.8 mm, 120 deg angle of view.

    Metric image plane, no skew, offsets or distortion (the paper gives none).
    """
    return PinholeCamera(fu=2.8e-3, fv=2.8e-3, angle_of_view=math.radians(120.0), unit="m")


@dataclass(frozen=True)
class StereoCamera:
    """Two identical parallel cameras a baseline apart (paper Eqs. 1-2).

    Points are in the baseline-centred frame. The camera the paper calls *left* has
    its optical centre at ``x = +b/2``, the *right* one at ``x = -b/2`` (x to the
    right of the image), so the disparity ``u_r - u_l = b fu / Z`` is positive.

    Parameters
    ----------
    camera : PinholeCamera
        Intrinsics (and distortion) shared by both cameras.
    baseline : float
        Distance between the optical centres, m, > 0.
    """

    camera: PinholeCamera
    baseline: float

    def __post_init__(self) -> None:
        if not isinstance(self.camera, PinholeCamera):
            raise InputError("camera", "a PinholeCamera", self.camera)
        object.__setattr__(self, "baseline", positive("baseline", self.baseline))

    @property
    def left_centre(self) -> np.ndarray:
        """Optical centre (3,) of the left camera in the stereo frame, m."""
        return np.array([self.baseline / 2.0, 0.0, 0.0])

    @property
    def right_centre(self) -> np.ndarray:
        """Optical centre (3,) of the right camera in the stereo frame, m."""
        return np.array([-self.baseline / 2.0, 0.0, 0.0])

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project stereo-frame points (N, 3), m, to ``(left (N, 2), right (N, 2))``."""
        c = self.camera
        return stereo.project_stereo(points, self.baseline, *c._intrinsics, c.distortion)

    def triangulate(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        """Stereo-frame points (N, 3), m, from matched image points (N, 2) each.

        Distorted images are undistorted first, then Eqs. 1-2 are inverted exactly.
        """
        c = self.camera
        return stereo.triangulate(left, right, self.baseline, *c._intrinsics, c.distortion)

    def in_view(self, points: np.ndarray) -> np.ndarray:
        """Mask (N,) of stereo-frame points (N, 3) seen by both cameras."""
        pts = as_array("points", points, (None, 3))
        return self.camera.in_view(pts - self.left_centre) & self.camera.in_view(
            pts - self.right_centre
        )


@dataclass(frozen=True, eq=False)
class MountedCamera:
    """A camera (pinhole or stereo) fixed on a robot flange.

    Parameters
    ----------
    camera : PinholeCamera or StereoCamera
        The camera; for a stereo camera the camera frame is the baseline-centred one.
    T_flange_camera : (4, 4) array_like
        Rigid mounting of the camera frame on the flange, m.
    """

    camera: PinholeCamera | StereoCamera
    T_flange_camera: np.ndarray

    def __post_init__(self) -> None:
        T = mounting.check_rigid("T_flange_camera", self.T_flange_camera).copy()
        T.flags.writeable = False  # frozen means frozen, including the array
        object.__setattr__(self, "T_flange_camera", T)

    def pose(self, T_world_flange: np.ndarray) -> np.ndarray:
        """Camera pose ``T_world_camera`` (4, 4) for a flange pose (4, 4)."""
        return mounting.camera_pose(T_world_flange, self.T_flange_camera)

    def to_camera(self, points_world: np.ndarray, T_world_flange: np.ndarray) -> np.ndarray:
        """World points (N, 3), m, in the camera frame (N, 3), m."""
        return mounting.world_to_camera(points_world, T_world_flange, self.T_flange_camera)

    def project(
        self, points_world: np.ndarray, T_world_flange: np.ndarray
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Project world points (N, 3), m, seen from the flange pose ``T_world_flange``.

        Returns what ``camera.project`` returns: (N, 2), or ``(left, right)`` for a
        stereo camera. Raises ``InputError`` (field ``points``) for points behind it.
        """
        return self.camera.project(self.to_camera(points_world, T_world_flange))

    def in_view(self, points_world: np.ndarray, T_world_flange: np.ndarray) -> np.ndarray:
        """Mask (N,) of world points the camera sees from ``T_world_flange``."""
        return self.camera.in_view(self.to_camera(points_world, T_world_flange))
