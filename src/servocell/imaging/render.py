"""Rendered camera images of circular markers: what a camera sees of the reference points.

What a camera of :mod:`servocell.camera` sees of flat discs, through the same model
(pinhole, skew, OpenCV lens distortion), in pixels, traced pixel by pixel and
anti-aliased by :mod:`servocell.imaging.raster` (whose conventions hold: pixel
centres at integer coordinates, smooth vignetting). The checkerboard target is
:mod:`servocell.imaging.checkerboard`'s.

Conventions
-----------
- Grey levels are floats on the 8-bit scale (0 black, 255 white); quantization is
  the noise model's job (:func:`servocell.imaging.noise.add_noise`).
- Markers are **light on dark**: flat discs (retro-reflective dots under a ring
  light) of level ``foreground`` on a ``background`` of lower level. A marker is a
  *disc* of a given radius lying on a plane; by default the plane faces the camera
  (its normal points at the optical centre), so a marker images as a near-ellipse
  whose shape depends on where it is in the field (perspective and distortion).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from servocell._validate import as_array, positive
from servocell.camera.models import PinholeCamera
from servocell.errors import InputError
from servocell.imaging.raster import (
    background_frame,
    blur,
    box_planes,
    check_pose,
    frame_size,
    illumination,
    pixel_box,
    pixel_camera,
    project_in_front,
    ray_dot,
    ray_param,
    supersample_box,
)

__all__ = [
    "Marker",
    "Rendering",
    "markers_window",
    "reference_markers",
    "render_markers",
    "tool_fiducials",
]


#: A calibrated 640x480 webcam-class camera with a moderate lens (pixels): the
#: camera of the imaging scenarios, benchmarks and tests.
EXAMPLE_CAMERA = PinholeCamera(
    600.0,
    605.0,
    322.0,
    238.0,
    distortion=(-0.2, 0.08, 0.001, -0.0005, 0.0),
    image_size=(640, 480),
    unit="px",
)


@dataclass(frozen=True)
class Marker:
    """A flat circular marker in the world.

    Parameters
    ----------
    centre : (3,) tuple of float
        Centre of the disc in the world frame, m.
    radius : float
        Disc radius, m, > 0.
    name : str
        Identifier (``"R1"`` ... ``"R4"`` for reference points, ``"F1"`` ... for
        tool fiducials).
    normal : (3,) tuple of float, optional
        Unit normal of the disc's plane in the world frame. ``None``: the disc faces
        the camera that looks at it (normal towards the optical centre).
    """

    centre: tuple[float, float, float]
    radius: float
    name: str = ""
    normal: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        c = as_array("centre", self.centre, (3,))
        object.__setattr__(self, "centre", tuple(float(x) for x in c))
        object.__setattr__(self, "radius", positive("radius", self.radius))
        if self.normal is not None:
            n = as_array("normal", self.normal, (3,))
            norm = float(np.linalg.norm(n))
            if norm == 0.0:
                raise InputError("normal", "a non-zero vector", self.normal)
            object.__setattr__(self, "normal", tuple(float(x) for x in n / norm))


def reference_markers(
    centre: Sequence[float] = (0.0, 0.0, 0.0), side: float = 0.2, radius: float = 0.01
) -> tuple[Marker, ...]:
    """The four reference points: a square of markers in the world xy plane.

    Parameters
    ----------
    centre : (3,) sequence of float
        Centre of the square, world frame, m.
    side : float
        Side of the square, m.
    radius : float
        Marker radius, m.

    Returns
    -------
    tuple of 4 Marker
        ``R1 .. R4`` at ``centre + (-s, -s), (+s, -s), (+s, +s), (-s, +s)``, ``s = side/2``.
    """
    c = as_array("centre", centre, (3,))
    s = positive("side", side) / 2.0
    offsets = ((-s, -s), (s, -s), (s, s), (-s, s))
    return tuple(
        Marker(tuple(c + np.array([dx, dy, 0.0])), radius, f"R{k + 1}")
        for k, (dx, dy) in enumerate(offsets)
    )


def tool_fiducials(
    centre: Sequence[float] = (0.0, 0.0, 0.0), size: float = 0.06, radius: float = 0.006
) -> tuple[Marker, ...]:
    """The three tool fiducials: an isosceles triangle of smaller markers.

    The triangle is not equilateral, so its three markers can be told apart by
    their arrangement as well as by prediction.

    Parameters
    ----------
    centre : (3,) sequence of float
        Reference position of the triangle, world frame, m.
    size : float
        Base of the triangle, m; its height is ``1.5 * size``.
    radius : float
        Marker radius, m.

    Returns
    -------
    tuple of 3 Marker
        ``F1`` (apex), ``F2``, ``F3`` (base).
    """
    c = as_array("centre", centre, (3,))
    s = positive("size", size)
    offsets = ((0.0, -s), (-s / 2.0, s / 2.0), (s / 2.0, s / 2.0))
    return tuple(
        Marker(tuple(c + np.array([dx, dy, 0.0])), radius, f"F{k + 1}")
        for k, (dx, dy) in enumerate(offsets)
    )


@dataclass
class Rendering:
    """A rendered image and its ground truth.

    Attributes
    ----------
    image : (H, W) ndarray of float32
        Noise-free grey levels, 8-bit scale.
    centroids : (M, 2) ndarray
        Area centroid ``(u, v)`` of each marker's image (of the part inside the
        image), px, from the supersampled coverage: the quantity a centroid
        estimator should find. NaN for markers not imaged.
    centres : (M, 2) ndarray
        Projection of each marker's centre, px (differs from ``centroids`` by the
        perspective and distortion of the disc, typically by hundredths of a pixel).
        NaN for markers behind the camera.
    radii_px : (M,) ndarray
        Equivalent radius ``sqrt(area / pi)`` of each marker's image, px.
    visible : (M,) ndarray of bool
        Whole marker inside the image and in front of the camera.
    names : tuple of str
        Marker names, in order.
    origin : (int, int)
        Frame row and column of ``image[0, 0]``: (0, 0) for the whole frame, the
        window's corner for a rendering of the markers' region only
        (``render_markers(..., margin_px=)``). Pixel coordinates (``centroids``,
        ``centres``) are the frame's either way.
    """

    image: np.ndarray
    centroids: np.ndarray
    centres: np.ndarray
    radii_px: np.ndarray
    visible: np.ndarray
    names: tuple[str, ...] = ()
    origin: tuple[int, int] = (0, 0)


def markers_window(
    centres: np.ndarray, radii_px: np.ndarray, frame: tuple[int, int], margin_px: int
) -> tuple[int, int, int, int]:
    """The markers' region of a frame: ``(r0, r1, c0, c1)``, half-open, px.

    The bounding box of the imaged markers (each its projected centre +- its
    equivalent radius), grown by ``margin_px`` on each side and clipped to the
    frame ``(H, W)``; the whole frame when no marker is imaged (or the margin
    reaches past every edge).
    """
    h, w = frame
    ok = np.isfinite(radii_px) & np.all(np.isfinite(centres), axis=1)
    if not np.any(ok):
        return 0, h, 0, w
    c, r = centres[ok], radii_px[ok]
    c0 = max(0, math.floor(float(np.min(c[:, 0] - r))) - margin_px)
    c1 = min(w, math.ceil(float(np.max(c[:, 0] + r))) + 1 + margin_px)
    r0 = max(0, math.floor(float(np.min(c[:, 1] - r))) - margin_px)
    r1 = min(h, math.ceil(float(np.max(c[:, 1] + r))) + 1 + margin_px)
    return r0, r1, c0, c1


#: The 72 directions of a marker's boundary circle, (72, 1) cosines and sines.
_RIM_COS, _RIM_SIN = (
    f(np.linspace(0.0, 2.0 * np.pi, 72, endpoint=False))[:, None] for f in (np.cos, np.sin)
)
_RIM_COS.flags.writeable = False
_RIM_SIN.flags.writeable = False


def _cross(a, b) -> np.ndarray:
    """``np.cross`` of two 3-vectors: its products and differences, without its overhead."""
    a0, a1, a2 = (float(v) for v in a)
    b0, b1, b2 = (float(v) for v in b)
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def render_markers(
    camera: PinholeCamera,
    T_camera_world: np.ndarray,
    markers: Sequence[Marker],
    *,
    background: float = 40.0,
    foreground: float = 200.0,
    vignetting: float = 0.25,
    supersample: int = 4,
    blur_px: float = 0.0,
    margin_px: int | None = None,
) -> Rendering:
    """Render light circular markers on a dark background.

    Parameters
    ----------
    camera : PinholeCamera
        Camera with ``image_size`` (pixels, or metres with ``pixel_pitch``).
    T_camera_world : (4, 4) array_like
        World-to-camera transform (maps world coordinates to the camera frame), m.
    markers : sequence of Marker
        The discs to draw, world frame.
    background, foreground : float
        Grey levels (8-bit scale) of the background and of the markers before
        vignetting.
    vignetting : float
        Relative fall-off of the illumination at the image corners, in [0, 1).
    supersample : int
        Samples per pixel side on boundary pixels (4: 16 samples per pixel).
    blur_px : float
        Standard deviation of a Gaussian lens blur (point-spread function), px; 0:
        none. A symmetric blur keeps each marker's intensity centroid, so the truth
        (area centroids) still holds, but the support of the centroid estimator
        (radius + 2.5 px) should exceed the blurred rim: keep ``blur_px`` <= 0.7.
    margin_px : int, optional
        Render only the markers' region (:func:`markers_window` with this margin,
        px, >= 0): the same pixels as that part of the whole frame, at the cost of
        the region (``Rendering.origin`` says where it lies). None: the whole frame.

    Returns
    -------
    Rendering
        Image (H, W) float32 (or the region's) and per-marker truth (area
        centroids, projected centres, equivalent radii, visibility).
    """
    cam = pixel_camera(camera)
    T = check_pose("T_camera_world", T_camera_world)
    if not 0.0 <= float(vignetting) < 1.0:
        raise InputError("vignetting", "a value in [0, 1)", vignetting)
    ss = int(supersample)
    if ss < 1:
        raise InputError("supersample", "an integer >= 1", supersample)
    if margin_px is not None and (
        isinstance(margin_px, bool) or not isinstance(margin_px, int) or margin_px < 0
    ):
        raise InputError("margin_px", "an integer >= 0 (px) or None", margin_px)
    return render_markers_unchecked(
        cam,
        T,
        tuple(markers),
        background,
        foreground,
        vignetting,
        ss,
        blur_px,
        margin_px=margin_px,
    )


def render_markers_unchecked(
    cam: PinholeCamera,
    T: np.ndarray,
    markers: tuple[Marker, ...],
    background: float,
    foreground: float,
    vignetting: float,
    ss: int,
    blur_px: float,
    truth: bool = True,
    margin_px: int | None = None,
) -> Rendering:
    """:func:`render_markers` on checked inputs: a pixel camera and a rigid (4, 4) pose.

    For callers that build the pose themselves (the HIL sensor renders each frame
    at a pose made by :func:`~servocell.imaging.hil.siso_camera_pose`). ``truth=False``
    skips what only the ground truth needs (projected centres, area centroids: NaN);
    the image and the radii are the same (``margin_px`` needs the centres: truth).
    """
    w, h = frame_size(cam)
    m = len(markers)
    centroids = np.full((m, 2), np.nan)
    centres = np.full((m, 2), np.nan)
    radii = np.full(m, np.nan)
    visible = np.zeros(m, bool)
    tiles: list[tuple[tuple[int, int, int, int], np.ndarray]] = []
    R, t0 = T[:3, :3], T[:3, 3]
    for k, mk in enumerate(markers):
        c = R @ np.asarray(mk.centre) + t0  # transforms.apply's arithmetic, unchecked
        if mk.normal is None:
            n = -c / np.linalg.norm(c)
        else:
            n = R @ np.asarray(mk.normal)
        if truth and c[2] > 0:
            centres[k] = project_in_front(cam, c[None])[0]
        # boundary circle, slightly enlarged so the box surely contains the disc
        e1 = _cross(n, (1.0, 0.0, 0.0) if abs(n[0]) < 0.9 else (0.0, 1.0, 0.0))
        e1 /= np.linalg.norm(e1)
        e2 = _cross(n, e1)
        rim = c + 1.02 * mk.radius * (_RIM_COS * e1 + _RIM_SIN * e2)
        box, inside = pixel_box(cam, rim)
        if box is None:
            continue
        r2 = mk.radius**2

        cc = float(c @ c)

        def shade(x, y, c=c, n=n, r2=r2, cc=cc):
            t = ray_param(x, y, c, n)
            # |t (x, y, 1) - c|^2, expanded to avoid (..., 3) temporaries
            d2 = t * t * (x * x + y * y + 1.0) - 2.0 * t * ray_dot(c, x, y) + cc
            return (t > 0.0) & (d2 <= r2)

        cov, su, sv = supersample_box(
            box_planes(cam, box), box, shade, ss, moments=truth, origin=box[::2]
        )
        area = float(cov.sum())
        if area <= 0.0:
            continue
        tiles.append((box, cov))
        if truth:
            centroids[k] = (su / area, sv / area)
        radii[k] = np.sqrt(area / np.pi)
        visible[k] = inside
    window = (
        (0, h, 0, w) if margin_px is None else markers_window(centres, radii, (h, w), margin_px)
    )
    blurred = float(blur_px) != 0.0
    # a blur spreads each marker past its box: it needs the whole frame's cover
    wr0, wr1, wc0, wc1 = (0, h, 0, w) if blurred else window
    cover = np.zeros((wr1 - wr0, wc1 - wc0), np.float64)
    boxes = []
    for (b0, b1, d0, d1), cov in tiles:  # each box clipped to the window
        r0, r1, c0, c1 = max(b0, wr0), min(b1, wr1), max(d0, wc0), min(d1, wc1)
        if r0 >= r1 or c0 >= c1:
            continue
        region = cover[r0 - wr0 : r1 - wr0, c0 - wc0 : c1 - wc0]
        # overlapping markers do not add up
        np.maximum(region, cov[r0 - b0 : r1 - b0, c0 - d0 : c1 - d0], out=region)
        boxes.append((r0, r1, c0, c1))
    if not blurred:
        # unblurred: outside the markers' boxes the picture is the shaded background,
        # computed once per camera; inside, the same expression as the full frame
        illum = illumination(cam, float(vignetting))
        image = background_frame(cam, float(vignetting), float(background))[
            wr0:wr1, wc0:wc1
        ].copy()
        for r0, r1, c0, c1 in boxes:
            inside = cover[r0 - wr0 : r1 - wr0, c0 - wc0 : c1 - wc0]
            tile = (background + (foreground - background) * inside).astype(np.float32)
            image[r0 - wr0 : r1 - wr0, c0 - wc0 : c1 - wc0] = tile * illum[r0:r1, c0:c1]
    else:
        image = (background + (foreground - background) * cover).astype(np.float32)
        image = blur(image, blur_px)
        image *= illumination(cam, float(vignetting))
        image = np.ascontiguousarray(image[window[0] : window[1], window[2] : window[3]])
    names = tuple(mk.name for mk in markers)
    return Rendering(image, centroids, centres, radii, visible, names, (window[0], window[2]))
