"""Rendered camera images: circular markers and a planar checkerboard.

What a camera of :mod:`servocell.camera` sees, through the same model (pinhole,
skew, OpenCV lens distortion), in pixels. Every pixel is traced backwards: its
position is mapped to a ray of normalized coordinates ``(x, y, 1)`` (inverse
distortion, Newton iteration of :func:`servocell.camera.normalize`) and the ray is
intersected with the plane of each marker or of the target.

Conventions
-----------
- Pixel centres at integer coordinates (OpenCV's convention): pixel ``(i, j)``
  (row, column) covers ``u in [j - 0.5, j + 0.5]``, ``v in [i - 0.5, i + 0.5]``.
- Grey levels are floats on the 8-bit scale (0 black, 255 white); quantization is
  the noise model's job (:func:`servocell.imaging.noise.add_noise`).
- Markers are **light on dark**: flat discs (retro-reflective dots under a ring
  light) of level ``foreground`` on a ``background`` of lower level. A marker is a
  *disc* of a given radius lying on a plane; by default the plane faces the camera
  (its normal points at the optical centre), so a marker images as a near-ellipse
  whose shape depends on where it is in the field (perspective and distortion).
- Smooth illumination: the whole image is multiplied by a vignetting factor
  ``1 - vignetting * (r / r_max)**2`` (``r`` the distance to the principal point,
  ``r_max`` the half-diagonal), which stands for uneven lighting and the lens'
  natural fall-off.

Anti-aliasing is by supersampling only where it matters: every pixel's four
corners are classified first; a pixel whose corners disagree (and its 8
neighbours, so that a boundary bulging between two corners is not missed) gets
``supersample**2`` samples, the rest take their corners' value. Only the bounding
box of each projected shape is visited.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from servocell._validate import as_array, positive
from servocell.camera.models import PinholeCamera
from servocell.errors import InputError

__all__ = [
    "Checkerboard",
    "Marker",
    "Rendering",
    "pixel_camera",
    "pixel_rays",
    "reference_markers",
    "render_checkerboard",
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


@dataclass(frozen=True)
class Checkerboard:
    """A planar checkerboard target on a white panel.

    Board frame: origin at the outer corner of the first square, x along the
    ``squares[0]`` squares, y along the ``squares[1]`` ones, z = 0 on the board
    (its normal ``+z`` points away from the printed side's viewer, as OpenCV's).
    Square ``(i, j)`` (column, row) is black when ``i + j`` is even. The panel extends
    ``margin`` squares beyond the pattern on each side.

    Parameters
    ----------
    squares : (int, int)
        Squares along x and y; the inner corners OpenCV looks for are
        ``pattern_size = (squares[0] - 1, squares[1] - 1)``.
    square : float
        Side of a square, m.
    margin : float
        White border, in squares.
    """

    squares: tuple[int, int] = (10, 7)
    square: float = 0.03
    margin: float = 1.0

    def __post_init__(self) -> None:
        sq = tuple(int(s) for s in self.squares)
        if len(sq) != 2 or min(sq) < 3:
            raise InputError("squares", "two counts >= 3", self.squares)
        object.__setattr__(self, "squares", sq)
        object.__setattr__(self, "square", positive("square", self.square))

    @property
    def pattern_size(self) -> tuple[int, int]:
        """Inner corners ``(columns, rows)``, as OpenCV's ``patternSize``."""
        return (self.squares[0] - 1, self.squares[1] - 1)

    def object_points(self) -> np.ndarray:
        """Inner corners (P, 3) in the board frame, m, row by row (OpenCV's order)."""
        nx, ny = self.pattern_size
        j, i = np.mgrid[1 : ny + 1, 1 : nx + 1]
        pts = np.column_stack([i.ravel(), j.ravel(), np.zeros(i.size)]) * self.square
        return pts

    def outline(self) -> np.ndarray:
        """Corners (4, 3) of the white panel in the board frame, m."""
        m = self.margin * self.square
        w, h = self.squares[0] * self.square, self.squares[1] * self.square
        return np.array([[-m, -m, 0.0], [w + m, -m, 0.0], [w + m, h + m, 0.0], [-m, h + m, 0.0]])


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
    """

    image: np.ndarray
    centroids: np.ndarray
    centres: np.ndarray
    radii_px: np.ndarray
    visible: np.ndarray
    names: tuple[str, ...] = ()


def pixel_camera(camera: PinholeCamera) -> PinholeCamera:
    """Return ``camera`` in pixels with an integer image size (the renderer's input).

    Raises
    ------
    InputError
        No ``image_size``, or a metric camera without ``pixel_pitch``.
    """
    if not isinstance(camera, PinholeCamera):
        raise InputError("camera", "a PinholeCamera", camera)
    cam = camera.to_pixels() if camera.unit == "m" else camera
    if cam.image_size is None:
        raise InputError("camera", "a camera with image_size set", camera)
    return cam


def _size(cam: PinholeCamera) -> tuple[int, int]:
    w, h = cam.image_size  # type: ignore[misc]
    return round(w), round(h)


@functools.lru_cache(maxsize=8)
def _corner_grid(cam: PinholeCamera) -> np.ndarray:
    """Normalized coordinates (H+1, W+1, 2) of the pixel corners (cached per camera)."""
    w, h = _size(cam)
    v, u = np.mgrid[0 : h + 1, 0 : w + 1].astype(float) - 0.5
    xy = _corner_rays(cam, np.column_stack([u.ravel(), v.ravel()]))
    grid = xy.reshape(h + 1, w + 1, 2)
    grid.flags.writeable = False
    return grid


def _corner_rays(cam: PinholeCamera, pixels: np.ndarray) -> np.ndarray:
    """Normalized coordinates (N, 2) of pixels; NaN where no ray reaches (beyond the fold).

    A strong barrel lens (say k1 = -0.4 on a 120 deg view) folds: past some radius its
    distortion map turns back, and the image corners are images of no ray. Those
    pixels see nothing (the background), as a real sensor outside the lens's image
    circle does, instead of refusing the camera.
    """
    from servocell.camera.distortion import undistort

    coeffs = _coefficients(cam)
    if coeffs is None:
        return cam.normalize(pixels)
    # a fold shows on the image's rim (the corners are the farthest from the centre);
    # checking the rim first keeps the usual lens on cam.normalize's exact path
    rim = (pixels[:, 0] == pixels[:, 0].min()) | (pixels[:, 0] == pixels[:, 0].max())
    rim |= (pixels[:, 1] == pixels[:, 1].min()) | (pixels[:, 1] == pixels[:, 1].max())
    try:
        cam.normalize(pixels[rim])
        return cam.normalize(pixels)
    except InputError:
        pass
    ideal = dataclasses.replace(cam, distortion=None).normalize(pixels)
    # a point inside the fold converges in a few steps from its distorted position
    return undistort(ideal, coeffs, outside="nan", max_iter=20)


@functools.lru_cache(maxsize=8)
def _corner_planes(cam: PinholeCamera) -> tuple[np.ndarray, np.ndarray]:
    """The x and y planes (H+1, W+1) of :func:`_corner_grid`, each contiguous (cached).

    Arithmetic on a plane runs along rows; on the grid's interleaved (..., 2) layout
    every broadcast loop is two values long.
    """
    grid = _corner_grid(cam)
    planes = (np.ascontiguousarray(grid[..., 0]), np.ascontiguousarray(grid[..., 1]))
    for plane in planes:
        plane.flags.writeable = False
    return planes


@functools.lru_cache(maxsize=8)
def _subpixel_weights(ss: int) -> tuple[np.ndarray, ...]:
    """Sample offsets in a pixel: ``a, b, 1 - a, 1 - b`` per row / column (ss,) ...

    ... and their ``(1, ss*ss)`` layout over the samples (u fastest: sample
    ``i ss + j`` is at ``(a_j, b_i)``), the last two of the six.
    """
    c = (np.arange(ss) + 0.5) / ss
    bb, aa = np.meshgrid(c, c, indexing="ij")
    weights = (c, c.copy(), 1 - c, 1 - c, aa.ravel()[None, :], bb.ravel()[None, :])
    for w in weights:
        w.flags.writeable = False
    return weights


@functools.lru_cache(maxsize=8)
def _illumination(cam: PinholeCamera, vignetting: float) -> np.ndarray:
    w, h = _size(cam)
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    r2 = (u - cam.u0) ** 2 + (v - cam.v0) ** 2
    out = (1.0 - vignetting * r2 / (0.25 * (w * w + h * h))).astype(np.float32)
    out.flags.writeable = False
    return out


@functools.lru_cache(maxsize=8)
def _background(cam: PinholeCamera, vignetting: float, background: float) -> np.ndarray:
    """The empty frame: ``float32(background) * illumination`` (cached, read-only).

    The full frame's expression where the cover is 0 (``background + c * 0.0`` is
    ``background``), so a rendering that copies it is the same picture.
    """
    w, h = _size(cam)
    out = np.full((h, w), background, np.float32) * _illumination(cam, vignetting)
    out.flags.writeable = False
    return out


def pixel_rays(camera: PinholeCamera, image_points: np.ndarray) -> np.ndarray:
    """Normalized ray coordinates (N, 2) of pixel positions (N, 2), px.

    Bilinear interpolation of the cached pixel-corner map (exact at pixel corners;
    elsewhere within about 1e-4 px of Newton's inverse for a usual lens).
    """
    cam = pixel_camera(camera)
    uv = as_array("image_points", image_points, (None, 2))
    return _interp(_corner_grid(cam), uv[:, 0], uv[:, 1])


def _interp(grid: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    gh, gw = grid.shape[:2]
    fu, fv = u + 0.5, v + 0.5
    j = np.clip(np.floor(fu).astype(int), 0, gw - 2)
    i = np.clip(np.floor(fv).astype(int), 0, gh - 2)
    a, b = (fu - j)[..., None], (fv - i)[..., None]
    return (1 - b) * ((1 - a) * grid[i, j] + a * grid[i, j + 1]) + b * (
        (1 - a) * grid[i + 1, j] + a * grid[i + 1, j + 1]
    )


Shader = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _supersample(
    planes: tuple[np.ndarray, np.ndarray],
    box: tuple[int, int, int, int],
    shade: Shader,
    ss: int,
    moments: bool,
    dilate: bool = True,
):
    """Mean of ``shade`` over each pixel of ``box`` = (r0, r1, c0, c1), half-open.

    ``planes`` are the corner grid's x and y planes (:func:`_corner_planes`);
    ``shade(x, y)`` maps normalized coordinates to piecewise-constant values. Returns
    the (r1 - r0, c1 - c0) mean, and, if ``moments``, the sums of value * u and
    value * v over the box (for area centroids), else ``None``. ``dilate`` also
    supersamples the neighbours of mixed pixels (needed for curved boundaries, which
    can bulge into a pixel between two corners; straight edges cannot).
    """
    r0, r1, c0, c1 = box
    gx = planes[0][r0 : r1 + 1, c0 : c1 + 1]
    gy = planes[1][r0 : r1 + 1, c0 : c1 + 1]
    corner = shade(gx, gy)
    out = corner[:-1, :-1].astype(np.float64)
    mixed = (
        (corner[:-1, :-1] != corner[1:, :-1])
        | (corner[:-1, :-1] != corner[:-1, 1:])
        | (corner[:-1, :-1] != corner[1:, 1:])
    )
    if dilate:
        mixed = cv2.dilate(mixed.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    iy, ix = np.nonzero(mixed)
    su = sv = None
    if moments:
        # the unmixed pixels in C order, their values times their column / row
        ky, kx = np.nonzero(~mixed)
        flat = out[ky, kx]
        su = float(np.sum(flat * (c0 + kx)))
        sv = float(np.sum(flat * (r0 + ky)))
    if iy.size:
        a, b, a1, b1, aa, bb = _subpixel_weights(ss)
        b, b1 = b[:, None], b1[:, None]  # (ss, 1): the rows of a pixel's samples

        # the mixed pixels' top-left corners as flat indices into the whole planes
        # (contiguous): four 1-D takes per plane instead of 2-D fancy indexing
        stride = planes[0].shape[1]
        i00 = (r0 + iy) * stride + (c0 + ix)
        i10 = i00 + stride

        def lerp(plane):  # bilinear between the pixel's corners, (n, ss*ss)
            flat = plane.ravel()
            g00, g01 = flat.take(i00)[:, None], flat.take(i00 + 1)[:, None]
            g10, g11 = flat.take(i10)[:, None], flat.take(i10 + 1)[:, None]
            # (1 - b) ((1 - a) g00 + a g01) + b ((1 - a) g10 + a g11): the inner
            # terms depend on a only, so they are formed once per column (n, ss)
            top = (a1 * g00 + a * g01)[:, None, :]
            bottom = (a1 * g10 + a * g11)[:, None, :]
            return (b1 * top + b * bottom).reshape(len(iy), ss * ss)

        val = shade(lerp(planes[0]), lerp(planes[1])).astype(np.float64)  # (n, ss*ss)
        out[iy, ix] = val.mean(axis=1)
        if moments:
            us = (c0 + ix)[:, None] - 0.5 + aa
            vs = (r0 + iy)[:, None] - 0.5 + bb
            su += float(np.sum(val * us)) / ss**2
            sv += float(np.sum(val * vs)) / ss**2
    return out, su, sv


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


@functools.lru_cache(maxsize=8)
def _coefficients(cam: PinholeCamera) -> np.ndarray | None:
    """The camera's 5 distortion coefficients, or None without distortion (cached)."""
    from servocell.camera.distortion import as_coefficients

    coeffs = as_coefficients("distortion", cam.distortion)
    return coeffs if np.any(coeffs) else None


def _project(cam: PinholeCamera, pts: np.ndarray) -> np.ndarray:
    """``cam.project(pts)`` for (N, 3) points known to be in front, without its checks.

    The same operations as :func:`servocell.camera.pinhole.project`.
    """
    from servocell.camera.distortion import _distort

    xy = pts[:, :2] / pts[:, 2:3]
    coeffs = _coefficients(cam)
    if coeffs is not None:
        xy = _distort(xy, coeffs)
    return np.column_stack(
        [cam.fu * xy[:, 0] + cam.skew * xy[:, 1] + cam.u0, cam.fv * xy[:, 1] + cam.v0]
    )


def _ray_param(x, y, point, normal):
    """Ray parameter ``t`` where rays ``t (x, y, 1)`` meet a plane (camera frame).

    ``t > 0`` marks the rays that hit the plane in front of the camera.
    """
    denom = normal[0] * x + normal[1] * y + normal[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        return float(normal @ point) / denom


def _dot(v, x, y):
    """``v . (x, y, 1)`` for arrays of normalized coordinates."""
    return v[0] * x + v[1] * y + v[2]


def _box(cam: PinholeCamera, boundary_cam: np.ndarray, pad: int = 2):
    """Pixel box (r0, r1, c0, c1) around projected boundary points, clipped; None if out."""
    if np.any(boundary_cam[:, 2] <= 1e-9):
        return None, False
    uv = _project(cam, boundary_cam)
    w, h = _size(cam)
    inside = bool(
        np.all(uv[:, 0] >= -0.5) and np.all(uv[:, 0] <= w - 0.5)
        and np.all(uv[:, 1] >= -0.5) and np.all(uv[:, 1] <= h - 0.5)
    )  # fmt: skip
    c0 = max(int(np.floor(uv[:, 0].min())) - pad, 0)
    c1 = min(int(np.ceil(uv[:, 0].max())) + pad + 1, w)
    r0 = max(int(np.floor(uv[:, 1].min())) - pad, 0)
    r1 = min(int(np.ceil(uv[:, 1].max())) + pad + 1, h)
    if c0 >= c1 or r0 >= r1:
        return None, False
    return (r0, r1, c0, c1), inside


def _check_pose(name: str, T) -> np.ndarray:
    from servocell.camera.mounting import check_rigid

    return check_rigid(name, T)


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

    Returns
    -------
    Rendering
        Image (H, W) float32 and per-marker truth (area centroids, projected
        centres, equivalent radii, visibility).
    """
    cam = pixel_camera(camera)
    T = _check_pose("T_camera_world", T_camera_world)
    if not 0.0 <= float(vignetting) < 1.0:
        raise InputError("vignetting", "a value in [0, 1)", vignetting)
    ss = int(supersample)
    if ss < 1:
        raise InputError("supersample", "an integer >= 1", supersample)
    return _render_markers(cam, T, tuple(markers), background, foreground, vignetting, ss, blur_px)


def _render_markers(
    cam: PinholeCamera,
    T: np.ndarray,
    markers: tuple[Marker, ...],
    background: float,
    foreground: float,
    vignetting: float,
    ss: int,
    blur_px: float,
    truth: bool = True,
) -> Rendering:
    """:func:`render_markers` on checked inputs: a pixel camera and a rigid (4, 4) pose.

    For callers that build the pose themselves (the HIL sensor renders each frame
    at a pose made by :func:`~servocell.imaging.hil.siso_camera_pose`). ``truth=False``
    skips what only the ground truth needs (projected centres, area centroids: NaN);
    the image and the radii are the same.
    """
    w, h = _size(cam)
    planes = _corner_planes(cam)
    cover = np.zeros((h, w), np.float64)
    m = len(markers)
    centroids = np.full((m, 2), np.nan)
    centres = np.full((m, 2), np.nan)
    radii = np.full(m, np.nan)
    visible = np.zeros(m, bool)
    boxes: list[tuple[int, int, int, int]] = []
    R, t0 = T[:3, :3], T[:3, 3]
    for k, mk in enumerate(markers):
        c = R @ np.asarray(mk.centre) + t0  # transforms.apply's arithmetic, unchecked
        if mk.normal is None:
            n = -c / np.linalg.norm(c)
        else:
            n = R @ np.asarray(mk.normal)
        if truth and c[2] > 0:
            centres[k] = _project(cam, c[None])[0]
        # boundary circle, slightly enlarged so the box surely contains the disc
        e1 = _cross(n, (1.0, 0.0, 0.0) if abs(n[0]) < 0.9 else (0.0, 1.0, 0.0))
        e1 /= np.linalg.norm(e1)
        e2 = _cross(n, e1)
        rim = c + 1.02 * mk.radius * (_RIM_COS * e1 + _RIM_SIN * e2)
        box, inside = _box(cam, rim)
        if box is None:
            continue
        r2 = mk.radius**2

        cc = float(c @ c)

        def shade(x, y, c=c, n=n, r2=r2, cc=cc):
            t = _ray_param(x, y, c, n)
            # |t (x, y, 1) - c|^2, expanded to avoid (..., 3) temporaries
            d2 = t * t * (x * x + y * y + 1.0) - 2.0 * t * _dot(c, x, y) + cc
            return (t > 0.0) & (d2 <= r2)

        cov, su, sv = _supersample(planes, box, shade, ss, moments=truth)
        area = float(cov.sum())
        if area <= 0.0:
            continue
        r0, r1, c0, c1 = box
        region = cover[r0:r1, c0:c1]
        np.maximum(region, cov, out=region)  # overlapping markers do not add up
        boxes.append(box)
        if truth:
            centroids[k] = (su / area, sv / area)
        radii[k] = np.sqrt(area / np.pi)
        visible[k] = inside
    if float(blur_px) == 0.0:
        # unblurred: outside the markers' boxes the picture is the shaded background,
        # computed once per camera; inside, the same expression as the full frame
        illum = _illumination(cam, float(vignetting))
        image = _background(cam, float(vignetting), float(background)).copy()
        for r0, r1, c0, c1 in boxes:
            tile = (background + (foreground - background) * cover[r0:r1, c0:c1]).astype(
                np.float32
            )
            image[r0:r1, c0:c1] = tile * illum[r0:r1, c0:c1]
    else:
        image = (background + (foreground - background) * cover).astype(np.float32)
        image = _blur(image, blur_px)
        image *= _illumination(cam, float(vignetting))
    return Rendering(image, centroids, centres, radii, visible, tuple(mk.name for mk in markers))


def _even(k: np.ndarray) -> np.ndarray:
    """``k % 2 == 0`` for whole-number floats ``k``, without ``np.remainder``'s cost.

    ``floor(k / 2) * 2 == k`` is exact for whole numbers below 2**53 (halving and
    doubling are exact); NaN gives False as ``%`` does (infinities, True, are never
    inside the pattern where the caller uses the answer).
    """
    return np.floor(k * 0.5) * 2.0 == k


def render_checkerboard(
    camera: PinholeCamera,
    T_camera_board: np.ndarray,
    board: Checkerboard,
    *,
    black: float = 30.0,
    white: float = 220.0,
    background: float = 110.0,
    vignetting: float = 0.25,
    supersample: int = 4,
    blur_px: float = 0.0,
) -> np.ndarray:
    """Render a checkerboard target on its white panel.

    Parameters
    ----------
    camera : PinholeCamera
        Camera with ``image_size``.
    T_camera_board : (4, 4) array_like
        Board-to-camera transform (board frame of :class:`Checkerboard`), m.
    board : Checkerboard
        The target.
    black, white, background : float
        Grey levels (8-bit scale) of the black squares, the white squares and panel,
        and the scene behind the panel.
    vignetting : float
        Relative illumination fall-off at the image corners.
    supersample : int
        Samples per pixel side on boundary pixels.
    blur_px : float
        Standard deviation of a Gaussian lens blur, px; 0: none. Real optics blur
        a little; sub-pixel corner detectors (``cv2.cornerSubPix``) are biased by
        several hundredths of a pixel on perfectly sharp, box-filtered corners and
        less on slightly blurred ones (0.7 px halves it).

    Returns
    -------
    (H, W) ndarray of float32
        Noise-free grey levels, 8-bit scale.
    """
    cam = pixel_camera(camera)
    T = _check_pose("T_camera_board", T_camera_board)
    w, h = _size(cam)
    image = np.full((h, w), background, np.float64)
    R, t = T[:3, :3], T[:3, 3]
    n = R[:, 2]
    ex, ey = R[:, 0], R[:, 1]
    sq = board.square
    nx, ny = board.squares
    m = board.margin * sq
    # panel outline, densely sampled so distortion is followed
    s = np.linspace(0.0, 1.0, 25)
    o = board.outline()
    rim = np.concatenate([o[i] + s[:, None] * (o[(i + 1) % 4] - o[i]) for i in range(4)])
    box, _ = _box(cam, rim @ R.T + t)
    if box is not None:
        tex, tey = float(t @ ex), float(t @ ey)
        levels = np.array([background, white, black], dtype=np.float64)

        nt = float(n @ t)
        lo, hi_x, hi_y = -m, nx * sq + m, ny * sq + m
        w_x, w_y = nx * sq, ny * sq

        def shade(x, y):
            # _ray_param and _dot's operations, into three buffers instead of a fresh
            # array per operation (the corner grid is a whole image's worth)
            s, bx, by = np.multiply(x, n[0]), np.multiply(x, ex[0]), np.multiply(x, ey[0])
            tmp = np.multiply(y, n[1])
            s += tmp
            s += n[2]
            with np.errstate(divide="ignore", invalid="ignore"):
                np.divide(nt, s, out=s)
                for b, e, off in ((bx, ex, tex), (by, ey, tey)):
                    np.multiply(y, e[1], out=tmp)
                    b += tmp
                    b += e[2]
                    b *= s
                    b -= off
            flag = np.empty(x.shape, bool)
            panel = s > 0
            for b, lower, upper in ((bx, lo, hi_x), (by, lo, hi_y)):
                panel &= np.greater_equal(b, lower, out=flag)
                panel &= np.less_equal(b, upper, out=flag)
            pattern = np.greater_equal(bx, 0, out=np.empty(x.shape, bool))
            pattern &= np.less(bx, w_x, out=flag)
            pattern &= np.greater_equal(by, 0, out=flag)
            pattern &= np.less(by, w_y, out=flag)
            with np.errstate(invalid="ignore"):
                k = np.floor(np.divide(bx, sq, out=bx), out=bx)
                k += np.floor(np.divide(by, sq, out=by), out=by)
                pattern &= _even(k)
            # 0 background, 1 white (panel), 2 black: the levels of the nested where
            code = panel.astype(np.uint8)
            code += panel & pattern
            return levels.take(code)

        val, _, _ = _supersample(
            _corner_planes(cam), box, shade, int(supersample), False, dilate=False
        )
        r0, r1, c0, c1 = box
        image[r0:r1, c0:c1] = val
    image = _blur(image.astype(np.float32), blur_px)
    image *= _illumination(cam, float(vignetting))
    return image


def _blur(image: np.ndarray, blur_px: float) -> np.ndarray:
    s = float(blur_px)
    if not np.isfinite(s) or s < 0.0:
        raise InputError("blur_px", "a standard deviation >= 0 px", blur_px)
    if s == 0.0:
        return image
    # reflect at the border: the scene continues beyond the image
    return cv2.GaussianBlur(image, (0, 0), s, borderType=cv2.BORDER_REFLECT)
