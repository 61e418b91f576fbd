"""A calibration file as the cell's camera fields (``camera.file``, ``stereo.file``).

:func:`load_cell_camera` and :func:`load_cell_stereo` give a file
(:func:`~servocell.camera.calibration_file.load_calibration`,
:func:`~servocell.camera.stereo_file.load_stereo_calibration`) as the cell's camera
fields (:func:`servocell.config.file.with_files`): the cell's five-coefficient lens,
and for a rig two alike cameras with parallel axes within the ``STEREO_*``
tolerances (else refused naming the key and the figure).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from servocell.camera.calibrated import CalibratedCamera, CalibratedStereo, distort_rational
from servocell.camera.calibration_file import load_calibration
from servocell.camera.calibration_ranges import check_in_range
from servocell.camera.calibration_text import shown
from servocell.camera.stereo_file import read_stereo
from servocell.errors import Described, InputError

__all__ = [
    "STEREO_AXIS_TOLERANCE_RAD",
    "STEREO_DISTORTION_TOLERANCE_PX",
    "STEREO_DISTORTION_TOLERANCE_RELATIVE",
    "STEREO_FOCAL_TOLERANCE",
    "STEREO_PRINCIPAL_POINT_TOLERANCE",
    "STEREO_ROTATION_TOLERANCE_RAD",
    "CellCamera",
    "CellStereo",
    "load_cell_camera",
    "load_cell_stereo",
]


#: The cell's rig (:class:`servocell.cell.model.Stereo`) is two alike cameras with
#: parallel axes ``stereo.baseline_m`` apart along x; a stereo calibration is held to it
#: within these, else refused (a real rig's ``stereoCalibrate`` rotation is a few tenths
#: of a degree; 1 deg of toe-in shifts a disparity by ``fx * 0.017`` px).
STEREO_ROTATION_TOLERANCE_RAD = math.radians(1.0)
#: Largest angle between ``T`` and the x axis (the cameras side by side).
STEREO_AXIS_TOLERANCE_RAD = math.radians(2.0)
#: Largest relative difference of the two cameras' focal lengths.
STEREO_FOCAL_TOLERANCE = 0.02
#: Largest difference of the two principal points, as a fraction of the image width.
STEREO_PRINCIPAL_POINT_TOLERANCE = 0.02
#: Largest difference of the two lenses' distortion anywhere in the image: this many px,
#: or this fraction of the lens's own largest distortion if that is more (a wide lens's
#: polynomial is steep at the corners: 0.001 of k1 moves them 3 px at 118 deg).
STEREO_DISTORTION_TOLERANCE_PX = 3.0
STEREO_DISTORTION_TOLERANCE_RELATIVE = 0.05


@dataclass(frozen=True)
class CellCamera:
    """A calibration as the cell's camera fields hold it (pixels; see ``camera.file``).

    Attributes
    ----------
    resolution_px : (int, int)
        Image width and height, px.
    fx_px, fy_px : float
        Focal lengths, px (the cell's ``fu_m``, ``fv_m`` are these times the pitch).
    principal_point_px : (float, float)
        ``(cx, cy)``, px.
    skew_px : float
        ``K[0, 1]``, px.
    distortion : tuple of 5 floats
        ``(k1, k2, p1, p2, k3)``, as ``camera.distortion``.
    """

    resolution_px: tuple[int, int]
    fx_px: float
    fy_px: float
    principal_point_px: tuple[float, float]
    skew_px: float
    distortion: tuple[float, float, float, float, float]


@dataclass(frozen=True)
class CellStereo:
    """A stereo calibration as the cell's rig: one camera for both, and the baseline, m."""

    camera: CellCamera
    baseline_m: float


def _as_cell_camera(cam: CalibratedCamera, field: str) -> CellCamera:
    """The cell's fields of ``cam``; a lens beyond the cell's five coefficients refused."""
    c = np.asarray(cam.coefficients, dtype=float)
    if np.any(c[5:]):
        raise InputError(
            field,
            "the five coefficients (k1, k2, p1, p2, k3) camera.distortion holds: a "
            "rational_polynomial lens only with k4 = k5 = k6 = 0",
            Described(f"{cam.model} with k4, k5, k6 = {c[5:].tolist()}"),
        )
    check_in_range(field, c[:5], "distortion", "coefficients")
    K = np.asarray(cam.K)
    return CellCamera(
        resolution_px=cam.image_size,
        fx_px=float(K[0, 0]),
        fy_px=float(K[1, 1]),
        principal_point_px=(float(K[0, 2]), float(K[1, 2])),
        skew_px=float(K[0, 1]),
        distortion=tuple(float(x) for x in c[:5]),  # type: ignore[arg-type]
    )


def load_cell_camera(path: Path | str) -> CellCamera:
    """A camera calibration file (:func:`load_calibration`) as the cell's camera fields.

    Raises
    ------
    InputError
        What :func:`load_calibration` refuses, and a lens the cell's five-coefficient
        ``camera.distortion`` cannot hold (the field is ``<file>: <key>``).
    """
    path = Path(path)
    return _as_cell_camera(load_calibration(path), f"{shown(path)}: distortion coefficients")


def load_cell_stereo(path: Path | str) -> CellStereo:
    """An OpenCV stereo calibration as the cell's rig.

    Read by :func:`~servocell.camera.stereo_file.load_stereo_calibration`.

    The cell's rig is two alike cameras with parallel axes: the baseline is ``|T|``
    and the camera the mean of the two (matrices and distortion coefficients), after
    the rig is checked to be such a pair within the ``STEREO_*`` tolerances.

    Raises
    ------
    InputError
        What :func:`~servocell.camera.stereo_file.load_stereo_calibration` refuses; a
        rotation between the cameras over :data:`STEREO_ROTATION_TOLERANCE_RAD`, a
        ``T`` off the x axis, cameras that differ (focal lengths, principal points,
        lenses), each naming the file's key and the figure; a lens the cell cannot
        hold.
    """
    path = Path(path)
    rig, (_, second_key) = read_stereo(path)
    _check_parallel_pair(rig, lambda key: f"{shown(path)}: {key}", second_key)
    first, second = rig.first, rig.second
    mean = CalibratedCamera(
        (np.asarray(first.K) + np.asarray(second.K)) / 2.0,
        (first.coefficients + second.coefficients) / 2.0,
        first.image_size,
        name="mean of cameras 1 and 2",
    )
    return CellStereo(_as_cell_camera(mean, f"{shown(path)}: D1, D2"), rig.baseline)


def _check_parallel_pair(rig: CalibratedStereo, where: Callable[[str], str], key2: str) -> None:
    """Refuse a rig the cell's parallel pair of alike cameras cannot stand for."""
    angle = float(np.linalg.norm(cv2.Rodrigues(np.asarray(rig.R))[0]))
    if angle > STEREO_ROTATION_TOLERANCE_RAD:
        raise InputError(
            where("R"),
            "cameras with parallel axes (the cell's rig), a rotation between them of at most "
            f"{math.degrees(STEREO_ROTATION_TOLERANCE_RAD):g} deg",
            Described(f"a rotation of {math.degrees(angle):.4g} deg"),
        )
    T = np.asarray(rig.T, dtype=float)
    off = math.acos(min(1.0, abs(T[0]) / float(np.linalg.norm(T))))
    if off > STEREO_AXIS_TOLERANCE_RAD:
        raise InputError(
            where("T"),
            "cameras side by side (the cell's rig): a translation within "
            f"{math.degrees(STEREO_AXIS_TOLERANCE_RAD):g} deg of the x axis",
            Described(f"{T.tolist()} m, {math.degrees(off):.3g} deg off the x axis"),
        )
    K1, K2 = np.asarray(rig.first.K), np.asarray(rig.second.K)
    f1, f2 = np.diag(K1)[:2], np.diag(K2)[:2]
    rel = float(np.max(np.abs(f2 - f1) / ((f1 + f2) / 2.0)))
    if rel > STEREO_FOCAL_TOLERANCE:
        raise InputError(
            where(key2),
            f"camera 2's focal lengths within {STEREO_FOCAL_TOLERANCE:.0%} of camera 1's "
            "(the cell's two cameras are alike)",
            Described(f"fx, fy {f2.tolist()} px against {f1.tolist()} px ({rel:.2%} apart)"),
        )
    limit = STEREO_PRINCIPAL_POINT_TOLERANCE * rig.first.width
    shift = float(np.max(np.abs(K2[:2, 2] - K1[:2, 2])))
    if shift > limit:
        raise InputError(
            where(f"{key2} (cx, cy)"),
            f"camera 2's principal point within {limit:g} px of camera 1's "
            f"({STEREO_PRINCIPAL_POINT_TOLERANCE:.0%} of the width)",
            Described(f"{K2[:2, 2].tolist()} px against {K1[:2, 2].tolist()} px"),
        )
    apart, own = _distortion_difference_px(rig.first, rig.second)
    limit = max(STEREO_DISTORTION_TOLERANCE_PX, STEREO_DISTORTION_TOLERANCE_RELATIVE * own)
    if apart > limit:
        raise InputError(
            where("D2"),
            f"camera 2's lens distortion within {limit:.3g} px of camera 1's across the "
            f"image ({STEREO_DISTORTION_TOLERANCE_PX:g} px or "
            f"{STEREO_DISTORTION_TOLERANCE_RELATIVE:.0%} of camera 1's largest distortion, "
            f"{own:.3g} px; the cell's two cameras are alike)",
            Described(f"{apart:.3g} px apart"),
        )


def _distortion_difference_px(
    first: CalibratedCamera, second: CalibratedCamera
) -> tuple[float, float]:
    """How far apart the two lenses put camera 1's rays, and camera 1's own distortion, px.

    A 9 x 9 grid of pixels (corners included) is undistorted by camera 1, and each
    ray distorted by both lenses at camera 1's focal lengths: a difference of
    coefficients that moves no pixel does not count. Returns the largest difference
    and the largest distortion of camera 1 (distorted against ideal pixel).
    """
    w, h = first.image_size
    u, v = np.meshgrid(np.linspace(0, w, 9), np.linspace(0, h, 9))
    rays = first.normalize(np.column_stack([u.ravel(), v.ravel()]))
    d1 = distort_rational(rays, first.coefficients)
    d2 = distort_rational(rays, second.coefficients)
    f = np.diag(np.asarray(first.K))[:2]
    return float(np.max(np.linalg.norm((d2 - d1) * f, axis=1))), float(
        np.max(np.linalg.norm((d1 - rays) * f, axis=1))
    )
