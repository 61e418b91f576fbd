"""Marker features: sub-pixel centroids, identification, and the camera pose (PnP).

Pipeline of :func:`find_markers` (markers light on dark, as rendered by
:mod:`servocell.imaging.render`):

1. **Detection** (OpenCV), in the box around the predictions widened by the gate
   and 40 px: a 3x3 Gaussian blur against noise fragmenting the blobs, a threshold
   halfway between the background (the median) and the brightest level, and
   ``cv2.connectedComponentsWithStats`` (8-connected); blobs smaller than
   ``min_area_px`` are dropped.
2. **Identification**: blobs are matched to the *predicted* image positions of the
   named markers (from the camera model and the commanded pose, as the paper's
   control loop has them) by an optimal assignment (Hungarian method) gated at
   ``max_distance_px``. A marker predicted outside the image, with no blob within
   the gate, or cut by the image border raises :class:`MarkerNotFoundError`.
3. **Sub-pixel centroid** (:func:`weighted_centroid`): in a square window of half
   side ``ceil(r + 6.5)`` px (``r`` the blob's equivalent radius) placed at the
   blob's rounded position, a background plane is fitted to the outer ring and the
   intensity-weighted centroid of ``w = I - B`` is taken over a support disc of
   radius ``r + 2.5`` px, the weights flat-fielded by the plane (multiplicative
   shading cancels). The weights are *not* clipped at zero, so the noise enters
   linearly, the estimate is unbiased to first order and its standard deviation is
   :func:`servocell.imaging.averaging.centroid_std`.

Camera pose: :func:`estimate_pose` wraps ``cv2.solvePnP`` and returns
``T_camera_world`` (maps world coordinates to the camera frame, the renderer's
convention; invert it for the camera's pose in the world).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import linear_sum_assignment

from servocell import transforms
from servocell._validate import as_array, positive
from servocell.camera.models import PinholeCamera
from servocell.errors import InputError, ServocellError

__all__ = [
    "Blob",
    "MarkerMeasurement",
    "MarkerNotFoundError",
    "detect_blobs",
    "estimate_pose",
    "find_markers",
    "half_window_for",
    "refine_centroids",
    "support_radius_for",
    "weighted_centroid",
    "window_geometry",
]


class MarkerNotFoundError(ServocellError, LookupError):
    """A marker expected in the image is missing, out of the image or cut by its border.

    Attributes
    ----------
    name : str
        The marker's name.
    predicted : (2,) ndarray or None
        Where it was expected, px.
    """

    def __init__(self, name: str, reason: str, predicted: np.ndarray | None = None) -> None:
        self.name = name
        self.predicted = None if predicted is None else np.asarray(predicted, float)
        where = ""
        if self.predicted is not None:
            where = f" (predicted at u={self.predicted[0]:.1f}, v={self.predicted[1]:.1f} px)"
        super().__init__(f"marker {name!r}: {reason}{where}")


@dataclass(frozen=True)
class Blob:
    """A bright connected component.

    Attributes
    ----------
    centroid : (2,) ndarray
        Binary-region centroid ``(u, v)``, px.
    area_px : int
        Pixels in the component.
    bbox : (int, int, int, int)
        ``(left, top, width, height)``, px.
    """

    centroid: np.ndarray
    area_px: int
    bbox: tuple[int, int, int, int]

    @property
    def radius_px(self) -> float:
        """Equivalent radius ``sqrt(area / pi)``, px."""
        return math.sqrt(self.area_px / math.pi)


@dataclass(frozen=True)
class MarkerMeasurement:
    """A marker's measured image position.

    Attributes
    ----------
    name : str
    centroid : (2,) ndarray
        Intensity-weighted centroid ``(u, v)``, px.
    half_window : int
        Half side of the estimation window, px.
    support_radius : float
        Radius of the centroid's support disc, px.
    signal : float
        Sum of the weights ``S``, grey levels x px (``contrast * pi * r**2``).
    background : float
        Window-border mean ``b``, grey levels.
    radius_px : float
        Equivalent radius of the detected blob, px.
    """

    name: str
    centroid: np.ndarray
    half_window: int
    support_radius: float
    signal: float
    background: float
    radius_px: float


def support_radius_for(radius_px: float) -> float:
    """Radius of the centroid's support for a marker of image radius ``r``: r + 2.5 px.

    Enough for the anti-aliased rim (1 px) plus a window placed up to 0.5 px off
    plus margin, and no more: every extra pixel only adds noise.
    """
    return positive("radius_px", radius_px) + 2.5


def half_window_for(radius_px: float) -> int:
    """Half side of the window of a marker of image radius ``r``: ceil(r + 6.5) px.

    The window holds the support disc and a background ring at least 3 px wide.
    """
    return math.ceil(support_radius_for(radius_px) + 4.0)


@functools.lru_cache(maxsize=64)
def window_geometry(half_window: int, support_radius: float):
    """Pixel offsets and masks of a centroid window (cached).

    Returns
    -------
    x, y : (n, n) ndarray
        Column and row offsets from the window centre, px (``n = 2 h + 1``).
    inner : (n, n) ndarray of bool
        Support: ``hypot(x, y) <= support_radius``.
    ring : (n, n) ndarray of bool
        Background ring: ``hypot(x, y) > support_radius + 1``.
    fit : (3, n_ring) ndarray
        Least-squares operator giving the background plane ``(b, b_x, b_y)`` from the
        ring's values.
    """
    h = int(half_window)
    y, x = np.mgrid[-h : h + 1, -h : h + 1].astype(np.float64)
    d = np.hypot(x, y)
    inner = d <= support_radius
    ring = d > support_radius + 1.0
    if ring.sum() < 12 or not inner.any():
        raise InputError(
            "half_window", f"a window wider than the support radius {support_radius} + 2", h
        )
    A = np.column_stack([np.ones(ring.sum()), x[ring], y[ring]])
    fit = np.linalg.pinv(A)
    for arr in (x, y, inner, ring, fit):
        arr.flags.writeable = False
    return x, y, inner, ring, fit


def weighted_centroid(
    crops: np.ndarray, support_radius: float, *, flat_field: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Background-subtracted intensity-weighted centroids of square crops.

    In each window a background plane ``B = b + b_x x + b_y y`` is fitted (least
    squares) to the ring of pixels beyond ``support_radius + 1`` from the window
    centre, and the centroid is ``sum(x w) / sum(w)`` over the support disc with
    ``w = I - B``, not clipped at 0 (noise enters linearly: no bias from clipping).
    The plane removes a background gradient (uneven lighting) that would otherwise
    pull the centroid by ``gradient * sum(x**2) / S``. With ``flat_field`` the weights
    are divided by ``B / b``: under multiplicative shading (markers and background lit
    by the same light) this also removes the shading of the marker itself.

    Parameters
    ----------
    crops : (..., 2 h + 1, 2 h + 1) array_like
        Windows around markers (any leading batch shape), grey levels.
    support_radius : float
        Radius of the support disc, px (see :func:`support_radius_for`).
    flat_field : bool
        Divide the weights by the relative background level (assumes a zero black
        level).

    Returns
    -------
    centroid : (..., 2) ndarray
        ``(u, v)`` relative to the window centre, px.
    signal : (...,) ndarray
        Sum of the weights ``S``, grey levels x px (``contrast * pi * r**2``).
    background : (...,) ndarray
        Background level ``b`` at the window centre, grey levels.
    """
    c = np.asarray(crops, dtype=np.float64)
    if c.ndim < 2 or c.shape[-1] != c.shape[-2] or c.shape[-1] % 2 == 0 or c.shape[-1] < 3:
        raise InputError("crops", "(..., 2h+1, 2h+1) square windows", f"shape {c.shape}")
    x, y, inner, ring, fit = window_geometry(c.shape[-1] // 2, float(support_radius))
    coef = c[..., ring] @ fit.T  # (..., 3): b, b_x, b_y
    xi, yi = x[inner], y[inner]
    B = coef[..., :1] + coef[..., 1:2] * xi + coef[..., 2:3] * yi
    w = c[..., inner] - B
    if flat_field and np.all(coef[..., 0] > 0.0) and np.all(B > 0.0):
        w *= coef[..., :1] / B
    S = w.sum(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        cen = np.stack([(w * xi).sum(-1) / S, (w * yi).sum(-1) / S], axis=-1)
    return cen, S, coef[..., 0]


def detect_blobs(
    image: np.ndarray, *, threshold: float | None = None, min_area_px: int = 5
) -> list[Blob]:
    """Bright connected components of an image.

    Parameters
    ----------
    image : (H, W) array_like
        Grey levels (float, uint8 or uint16).
    threshold : float, optional
        Grey level separating markers from background; default halfway between the
        image median and its brightest (blurred) level.
    min_area_px : int
        Smallest component kept, px.

    Returns
    -------
    list of Blob
    """
    img = np.asarray(image)
    if img.ndim != 2:
        raise InputError("image", "a 2-D (H, W) image", f"shape {img.shape}")
    f = img.astype(np.float32, copy=False)
    blur = cv2.GaussianBlur(f, (3, 3), 0)
    if threshold is None:
        bg = float(np.median(blur[::4, ::4]))
        threshold = bg + 0.5 * (float(blur.max()) - bg)
    mask = (blur > float(threshold)).astype(np.uint8)
    n, _, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
    blobs = []
    for k in range(1, n):
        area = int(stats[k, cv2.CC_STAT_AREA])
        if area >= min_area_px:
            bbox = tuple(int(v) for v in stats[k, :4])
            blobs.append(Blob(cents[k].astype(float), area, bbox))  # type: ignore[arg-type]
    return blobs


def refine_centroids(
    image: np.ndarray,
    initial: np.ndarray,
    radii_px: float | Sequence[float],
    names: Sequence[str] | None = None,
) -> list[MarkerMeasurement]:
    """Sub-pixel intensity-weighted centroids in windows at initial positions.

    Parameters
    ----------
    image : (H, W) array_like
        Grey levels.
    initial : (M, 2) array_like
        Rough positions ``(u, v)``, px; each window is centred at the rounded value.
    radii_px : float or (M,) sequence of float
        Image radii of the markers, px: they set each window
        (:func:`half_window_for`) and support (:func:`support_radius_for`).
    names : sequence of str, optional
        Marker names for the results and errors.

    Returns
    -------
    list of MarkerMeasurement

    Raises
    ------
    MarkerNotFoundError
        A window does not fit inside the image, or holds no signal.
    """
    img = np.asarray(image)
    if img.ndim != 2:
        raise InputError("image", "a 2-D (H, W) image", f"shape {img.shape}")
    init = as_array("initial", initial, (None, 2))
    m = init.shape[0]
    radii = np.broadcast_to(as_array("radii_px", radii_px), (m,))
    names = [f"M{k + 1}" for k in range(m)] if names is None else list(names)
    H, W = img.shape
    out = []
    for k in range(m):
        h = half_window_for(radii[k])
        support = support_radius_for(radii[k])
        cu, cv = (int(np.rint(x)) for x in init[k])
        if cu - h < 0 or cv - h < 0 or cu + h >= W or cv + h >= H:
            raise MarkerNotFoundError(
                names[k], f"its {2 * h + 1}-px window is cut by the image border", init[k]
            )
        crop = img[cv - h : cv + h + 1, cu - h : cu + h + 1]
        cen, S, b = weighted_centroid(crop, support)
        if not S > 0.0:
            raise MarkerNotFoundError(names[k], "no signal above the background", init[k])
        out.append(
            MarkerMeasurement(
                names[k],
                cen + np.array([cu, cv]),
                h,
                support,
                float(S),
                float(b),
                float(radii[k]),
            )
        )
    return out


def find_markers(
    image: np.ndarray,
    predicted: np.ndarray,
    names: Sequence[str] | None = None,
    *,
    max_distance_px: float = 20.0,
    threshold: float | None = None,
    min_area_px: int = 5,
) -> list[MarkerMeasurement]:
    """Detect, identify and locate named markers with sub-pixel accuracy.

    Parameters
    ----------
    image : (H, W) array_like
        Grey levels, markers light on dark.
    predicted : (M, 2) array_like
        Expected positions ``(u, v)`` of the M markers, px (e.g.
        ``camera.project`` of their centres at the commanded pose).
    names : sequence of M str, optional
        Marker names (``"R1"`` ...), used in results and errors.
    max_distance_px : float
        Gate: a blob farther than this from a prediction cannot be that marker.
    threshold : float, optional
        Detection threshold, grey levels (see :func:`detect_blobs`).
    min_area_px : int
        Smallest blob, px.

    Returns
    -------
    list of M MarkerMeasurement
        In the order of ``predicted``.

    Raises
    ------
    MarkerNotFoundError
        A marker predicted outside the image, with no blob within the gate, or whose
        blob touches the image border (partly out of view).
    """
    img = np.asarray(image)
    if img.ndim != 2:
        raise InputError("image", "a 2-D (H, W) image", f"shape {img.shape}")
    pred = as_array("predicted", predicted, (None, 2), finite=False)
    m = pred.shape[0]
    names = [f"M{k + 1}" for k in range(m)] if names is None else list(names)
    if len(names) != m:
        raise InputError("names", f"{m} names (one per prediction)", names)
    gate = positive("max_distance_px", max_distance_px)
    H, W = img.shape
    for k in range(m):
        u, v = pred[k]
        if not (np.isfinite(u) and np.isfinite(v)) or not (
            -0.5 <= u <= W - 0.5 and -0.5 <= v <= H - 0.5
        ):
            raise MarkerNotFoundError(names[k], "predicted outside the image", pred[k])
    # detect only where markers can be: the box around the predictions widened by the
    # gate and a generous marker size (a third of the full-frame work, same answer)
    pad = int(np.ceil(gate)) + 40
    c0 = max(int(np.floor(pred[:, 0].min())) - pad, 0)
    c1 = min(int(np.ceil(pred[:, 0].max())) + pad + 1, W)
    r0 = max(int(np.floor(pred[:, 1].min())) - pad, 0)
    r1 = min(int(np.ceil(pred[:, 1].max())) + pad + 1, H)
    roi = img[r0:r1, c0:c1]
    blobs = []
    for b in detect_blobs(roi, threshold=threshold, min_area_px=min_area_px):
        x, y, w, h = b.bbox
        on_roi_edge = (
            (x == 0 and c0 > 0)
            or (y == 0 and r0 > 0)
            or (x + w == roi.shape[1] and c1 < W)
            or (y + h == roi.shape[0] and r1 < H)
        )
        if not on_roi_edge:  # a blob cut by the box, not the image, is no marker here
            blobs.append(Blob(b.centroid + np.array([c0, r0]), b.area_px, (x + c0, y + r0, w, h)))
    if blobs:
        cents = np.array([b.centroid for b in blobs])
        dist = np.linalg.norm(pred[:, None, :] - cents[None, :, :], axis=-1)
        cost = np.where(dist <= gate, dist, 1e6)
        rows, cols = linear_sum_assignment(cost)
        match = {int(r): int(c) for r, c in zip(rows, cols, strict=True) if dist[r, c] <= gate}
    else:
        match = {}
    initial, radii = np.empty((m, 2)), np.empty(m)
    for k in range(m):
        if k not in match:
            raise MarkerNotFoundError(
                names[k], f"no blob within {gate:g} px of the prediction", pred[k]
            )
        blob = blobs[match[k]]
        x, y, w, h = blob.bbox
        if x == 0 or y == 0 or x + w == W or y + h == H:
            raise MarkerNotFoundError(names[k], "cut by the image border", pred[k])
        initial[k] = blob.centroid
        radii[k] = blob.radius_px
    return refine_centroids(img, initial, radii, names)


def estimate_pose(
    image_points: np.ndarray,
    world_points: np.ndarray,
    camera: PinholeCamera,
) -> np.ndarray:
    """Camera pose from n >= 4 point correspondences (``cv2.solvePnP``).

    Coplanar points (the four reference points) use OpenCV's IPPE solver, others
    SQPnP; both are then refined by Levenberg-Marquardt on the reprojection error.

    Parameters
    ----------
    image_points : (n, 2) array_like
        Measured (distorted) image positions, px.
    world_points : (n, 3) array_like
        The same points in the world frame, m.
    camera : PinholeCamera
        Pixel camera (its distortion is used; OpenCV ignores skew, so it must be 0).

    Returns
    -------
    (4, 4) ndarray
        ``T_camera_world``: maps world coordinates to the camera frame, m.
    """
    uv = as_array("image_points", image_points, (None, 2))
    xyz = as_array("world_points", world_points, (None, 3))
    if uv.shape[0] != xyz.shape[0] or uv.shape[0] < 4:
        raise InputError(
            "image_points", "n >= 4 points matching world_points", f"{uv.shape[0]} points"
        )
    if not isinstance(camera, PinholeCamera) or camera.unit != "px":
        raise InputError("camera", "a PinholeCamera in pixels", camera)
    if camera.skew != 0.0:
        raise InputError("camera", "skew = 0 (OpenCV's PnP ignores skew)", camera.skew)
    K = camera.matrix
    dist = np.zeros(5) if camera.distortion is None else np.asarray(camera.distortion)
    centred = xyz - xyz.mean(axis=0)
    planar = np.linalg.svd(centred, compute_uv=False)[-1] < 1e-9 * max(1.0, np.abs(xyz).max())
    flag = cv2.SOLVEPNP_IPPE if planar else cv2.SOLVEPNP_SQPNP
    ok, rvec, tvec = cv2.solvePnP(xyz, uv, K, dist, flags=flag)
    if not ok:
        raise InputError("image_points", "correspondences PnP can solve", "no solution")
    rvec, tvec = cv2.solvePnPRefineLM(xyz, uv, K, dist, rvec, tvec)
    R, _ = cv2.Rodrigues(rvec)
    return transforms.homogeneous(R, tvec.ravel())
