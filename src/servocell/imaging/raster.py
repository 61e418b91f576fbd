"""Rasterizing shapes seen through a camera: per-pixel rays, supersampled coverage.

The renderer's machinery (:mod:`servocell.imaging.render` for markers,
:mod:`servocell.imaging.checkerboard` for the target), through the same model as
:mod:`servocell.camera` (pinhole, skew, OpenCV lens distortion), in pixels. Every
pixel is traced backwards: its position is mapped to a ray of normalized coordinates
``(x, y, 1)`` (inverse distortion, Newton iteration of
:func:`servocell.camera.normalize`) and the ray is intersected with the plane of
each shape (:func:`ray_param`).

Conventions
-----------
- Pixel centres at integer coordinates (OpenCV's convention): pixel ``(i, j)``
  (row, column) covers ``u in [j - 0.5, j + 0.5]``, ``v in [i - 0.5, i + 0.5]``.
- Smooth illumination (:func:`illumination`): the whole image is multiplied by a
  vignetting factor ``1 - vignetting * (r / r_max)**2`` (``r`` the distance to the
  principal point, ``r_max`` the half-diagonal), which stands for uneven lighting
  and the lens' natural fall-off.

Anti-aliasing is by supersampling only where it matters (:func:`supersample_box`):
every pixel's four corners are classified first; a pixel whose corners disagree
(and its 8 neighbours, so that a boundary bulging between two corners is not
missed) gets ``supersample**2`` samples, the rest take their corners' value. Only
the bounding box of each projected shape is visited (:func:`pixel_box`).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import cv2
import numpy as np

from servocell._validate import as_array
from servocell.camera.models import PinholeCamera
from servocell.errors import InputError

__all__ = [
    "Shader",
    "background_frame",
    "blur",
    "box_planes",
    "check_pose",
    "corner_planes",
    "frame_size",
    "illumination",
    "pixel_box",
    "pixel_camera",
    "pixel_rays",
    "project_in_front",
    "ray_dot",
    "ray_param",
    "supersample_box",
]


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


def frame_size(cam: PinholeCamera) -> tuple[int, int]:
    w, h = cam.image_size  # type: ignore[misc]
    return round(w), round(h)


@functools.lru_cache(maxsize=8)
def _corner_grid(cam: PinholeCamera) -> np.ndarray:
    """Normalized coordinates (H+1, W+1, 2) of the pixel corners (cached per camera)."""
    grid = np.stack(corner_planes(cam), axis=-1)
    grid.flags.writeable = False
    return grid


#: Pixel sets larger than this check their rim for a lens fold first (a marker's box
#: of a few thousand corners costs as much to normalize as its rim alone).
_RIM_FIRST = 100_000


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
    try:
        if len(pixels) > _RIM_FIRST:
            # a fold shows on the image's rim (the corners are the farthest from the
            # centre): a whole frame's rim fails in a millisecond where its 1.3 million
            # corners would take a second to fail
            rim = (pixels[:, 0] == pixels[:, 0].min()) | (pixels[:, 0] == pixels[:, 0].max())
            rim |= (pixels[:, 1] == pixels[:, 1].min()) | (pixels[:, 1] == pixels[:, 1].max())
            cam.normalize(pixels[rim])
        return cam.normalize(pixels)  # the usual lens: cam.normalize's exact path
    except InputError:
        pass
    ideal = dataclasses.replace(cam, distortion=None).normalize(pixels)
    # a point inside the fold converges in a few steps from its distorted position
    return undistort(ideal, coeffs, outside="nan", max_iter=20)


@functools.lru_cache(maxsize=8)
def corner_planes(cam: PinholeCamera) -> tuple[np.ndarray, np.ndarray]:
    """The x and y planes (H+1, W+1) of the whole frame's pixel corners (cached).

    :func:`box_planes` of the whole frame. Arithmetic on a plane runs along rows; on
    an interleaved (..., 2) layout every broadcast loop is two values long.
    """
    w, h = frame_size(cam)
    planes = box_planes(cam, (0, h, 0, w))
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
def illumination(cam: PinholeCamera, vignetting: float) -> np.ndarray:
    w, h = frame_size(cam)
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    r2 = (u - cam.u0) ** 2 + (v - cam.v0) ** 2
    out = (1.0 - vignetting * r2 / (0.25 * (w * w + h * h))).astype(np.float32)
    out.flags.writeable = False
    return out


@functools.lru_cache(maxsize=8)
def background_frame(cam: PinholeCamera, vignetting: float, background: float) -> np.ndarray:
    """The empty frame: ``float32(background) * illumination`` (cached, read-only).

    The full frame's expression where the cover is 0 (``background + c * 0.0`` is
    ``background``), so a rendering that copies it is the same picture.
    """
    w, h = frame_size(cam)
    out = np.full((h, w), background, np.float32) * illumination(cam, vignetting)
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


def box_planes(
    cam: PinholeCamera, box: tuple[int, int, int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """The x and y planes (r1 - r0 + 1, c1 - c0 + 1) of the corners of ``box``'s pixels.

    The corners :func:`corner_planes` holds for the whole frame, computed for one box
    only: a marker's few hundred corners instead of a distorting lens's 1.3 million
    (about 1.2 s per camera), which matters when every cell of a Monte Carlo has its
    own true camera. Pass them to :func:`supersample_box` with ``origin=(r0, c0)``.
    """
    r0, r1, c0, c1 = box
    v, u = np.mgrid[r0 : r1 + 1, c0 : c1 + 1].astype(float) - 0.5
    xy = _corner_rays(cam, np.column_stack([u.ravel(), v.ravel()]))
    shape = (r1 - r0 + 1, c1 - c0 + 1)
    return (
        np.ascontiguousarray(xy[:, 0]).reshape(shape),
        np.ascontiguousarray(xy[:, 1]).reshape(shape),
    )


def supersample_box(
    planes: tuple[np.ndarray, np.ndarray],
    box: tuple[int, int, int, int],
    shade: Shader,
    ss: int,
    moments: bool,
    dilate: bool = True,
    origin: tuple[int, int] = (0, 0),
):
    """Mean of ``shade`` over each pixel of ``box`` = (r0, r1, c0, c1), half-open.

    ``planes`` are corner x and y planes, contiguous, whose element ``[0, 0]`` is the
    top-left corner of pixel ``origin`` = (row, column): the whole frame's
    (:func:`corner_planes`, origin (0, 0)) or the box's own (:func:`box_planes`,
    origin (r0, c0)); ``shade(x, y)`` maps normalized coordinates to
    piecewise-constant values. Returns the (r1 - r0, c1 - c0) mean, and, if
    ``moments``, the sums of value * u and value * v over the box (for area
    centroids), else ``None``. ``dilate`` also
    supersamples the neighbours of mixed pixels (needed for curved boundaries, which
    can bulge into a pixel between two corners; straight edges cannot).
    """
    r0, r1, c0, c1 = box
    o0, o1 = origin
    gx = planes[0][r0 - o0 : r1 + 1 - o0, c0 - o1 : c1 + 1 - o1]
    gy = planes[1][r0 - o0 : r1 + 1 - o0, c0 - o1 : c1 + 1 - o1]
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
        i00 = (r0 - o0 + iy) * stride + (c0 - o1 + ix)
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


@functools.lru_cache(maxsize=8)
def _coefficients(cam: PinholeCamera) -> np.ndarray | None:
    """The camera's 5 distortion coefficients, or None without distortion (cached)."""
    from servocell.camera.distortion import as_coefficients

    coeffs = as_coefficients("distortion", cam.distortion)
    return coeffs if np.any(coeffs) else None


def project_in_front(cam: PinholeCamera, pts: np.ndarray) -> np.ndarray:
    """``cam.project(pts)`` for (N, 3) points known to be in front, without its checks.

    The same operations as :func:`servocell.camera.pinhole.project`.
    """
    from servocell.camera.distortion import distort_unchecked

    xy = pts[:, :2] / pts[:, 2:3]
    coeffs = _coefficients(cam)
    if coeffs is not None:
        xy = distort_unchecked(xy, coeffs)
    return np.column_stack(
        [cam.fu * xy[:, 0] + cam.skew * xy[:, 1] + cam.u0, cam.fv * xy[:, 1] + cam.v0]
    )


def ray_param(x, y, point, normal):
    """Ray parameter ``t`` where rays ``t (x, y, 1)`` meet a plane (camera frame).

    ``t > 0`` marks the rays that hit the plane in front of the camera.
    """
    denom = normal[0] * x + normal[1] * y + normal[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        return float(normal @ point) / denom


def ray_dot(v, x, y):
    """``v . (x, y, 1)`` for arrays of normalized coordinates."""
    return v[0] * x + v[1] * y + v[2]


def pixel_box(cam: PinholeCamera, boundary_cam: np.ndarray, pad: int = 2):
    """Pixel box (r0, r1, c0, c1) around projected boundary points, clipped; None if out."""
    if np.any(boundary_cam[:, 2] <= 1e-9):
        return None, False
    uv = project_in_front(cam, boundary_cam)
    w, h = frame_size(cam)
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


def check_pose(name: str, T) -> np.ndarray:
    from servocell.camera.mounting import check_rigid

    return check_rigid(name, T)


def blur(image: np.ndarray, blur_px: float) -> np.ndarray:
    s = float(blur_px)
    if not np.isfinite(s) or s < 0.0:
        raise InputError("blur_px", "a standard deviation >= 0 px", blur_px)
    if s == 0.0:
        return image
    # reflect at the border: the scene continues beyond the image
    return cv2.GaussianBlur(image, (0, 0), s, borderType=cv2.BORDER_REFLECT)
