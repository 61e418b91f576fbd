"""The ranges a calibration or hand-eye file's values get: those of the same values in a cell.

:func:`file_ranges` reads them from the cell's declarations (one range source);
:func:`check_in_range` holds values to one of them and :func:`check_camera` a
loaded camera's numbers (focal lengths, skew, principal point, distortion, image
size) to theirs, the errors naming the file's keys; :func:`checked_camera` builds a
file's camera and checks it so (what every calibration-file reader does).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import numpy as np

from servocell.camera.calibrated import CalibratedCamera
from servocell.cell import model as m
from servocell.cell.quantity import Range, declared_range
from servocell.errors import InputError

__all__ = [
    "RATIONAL_DISTORTION_BOUND",
    "check_camera",
    "check_in_range",
    "checked_camera",
    "file_ranges",
]


#: Largest coefficient of a distortion model longer than the cell's five (see
#: :func:`file_ranges`).
RATIONAL_DISTORTION_BOUND = 1e4


@functools.cache
def file_ranges() -> dict[str, Range]:
    """The ranges of the values a calibration or hand-eye file gives, from the cell's.

    One range source: each is the range of the cell field holding the same value
    inline (:mod:`servocell.cell.model`); where the cell has no field for a file's
    quantity the bound is derived from the related fields, as said below.

    Returns
    -------
    dict
        ``focal_px``, ``skew_px``, ``principal_point_px``, ``distortion``,
        ``image_size_px``, ``baseline_m``, ``mounting_m``.
    """
    fu = declared_range(m.Camera, "fu_m", "camera")
    pitch = declared_range(m.Camera, "pixel_pitch_m", "camera")
    return {
        # a file's fx, fy are px, the cell's fu_m, fv_m metres on a pitch: fx = fu_m /
        # pixel_pitch_m, so the range is fu_m's over pixel_pitch_m's (both inclusive)
        "focal_px": Range(
            fu.lo / pitch.hi,
            fu.hi / pitch.lo,
            unit="px",
            source="camera.fu_m / camera.pixel_pitch_m at their ranges",
        ),
        "skew_px": declared_range(m.Camera, "skew", "camera"),
        # and inside the image, as check_cell asks of camera.principal_point_px
        "principal_point_px": declared_range(m.Camera, "principal_point_px", "camera"),
        # the five-coefficient model, as the cell's camera.distortion holds it
        "distortion": declared_range(m.Camera, "distortion", "camera"),
        # a longer model (rational, thin prism, tilted) has no cell field: its numerator
        # and denominator coefficients can both be large while their ratio stays
        # moderate (k1 = 26.8 with k4 = 27.2 is a real calibration), so only nonsense
        # such as 1e200 is refused
        "distortion_long": Range(
            -RATIONAL_DISTORTION_BOUND,
            RATIONAL_DISTORTION_BOUND,
            source="a coefficient of a model longer than camera.distortion's five",
        ),
        "image_size_px": declared_range(m.Camera, "resolution_px", "camera"),
        # a general stereo pose's |T| is the parallel pair's baseline
        "baseline_m": declared_range(m.Stereo, "baseline_m", "stereo"),
        "mounting_m": declared_range(m.HandEye, "xyz_m", "hand_eye"),
    }


def check_in_range(field: str, values: Any, name: str, what: str = "values") -> None:
    """Refuse any of ``values`` outside ``file_ranges()[name]`` (NaN included).

    Raises
    ------
    InputError
        ``field``, expected ``what`` within the range (naming the cell field it comes
        from), got the values.
    """
    rng = file_ranges()[name]
    arr = np.atleast_1d(np.asarray(values, dtype=float))
    if not all(x in rng for x in arr.ravel()):
        got = arr.tolist() if arr.size > 1 else float(arr.ravel()[0])
        raise InputError(field, f"{what} {rng.describe()}", got)


def check_camera(cam: CalibratedCamera, where: Callable[[str], str], keys: dict) -> None:
    """A loaded camera's numbers within the cell's ranges (the errors name the file's keys)."""
    K = np.asarray(cam.K)
    w, h = cam.image_size
    size_field = where(keys["image_size"])
    check_in_range(size_field, [w, h], "image_size_px", "an image width and height")
    kfield = where(keys["K"])
    check_in_range(f"{kfield} (fx, fy)", [K[0, 0], K[1, 1]], "focal_px", "focal lengths")
    check_in_range(f"{kfield} (skew)", K[0, 1], "skew_px", "a skew")
    cx, cy = K[0, 2], K[1, 2]
    if not (0 < cx < w and 0 < cy < h):
        raise InputError(
            f"{kfield} (cx, cy)",
            f"a principal point inside the {w} x {h} image (as camera.principal_point_px)",
            [float(cx), float(cy)],
        )
    D = np.atleast_1d(np.asarray(cam.distortion, dtype=float))
    name = "distortion" if D.size <= 5 else "distortion_long"
    check_in_range(where(keys["distortion"]), D, name, "coefficients")


def checked_camera(
    K: Any,
    D: Any,
    size: tuple[int, int],
    model: str | None,
    name: str,
    where: Callable[[str], str],
    keys: dict,
) -> CalibratedCamera:
    """Build a file's camera and hold it to the cell's ranges, the errors naming its keys.

    Parameters
    ----------
    K, D, size, model, name
        As :class:`~servocell.camera.calibrated.CalibratedCamera` takes them.
    where : callable
        A file key -> the field an error names (the file and the key).
    keys : dict
        The camera's field (``K``, ``distortion``, ``image_size``, optionally
        ``distortion_model``) -> the file's key holding it.

    Raises
    ------
    InputError
        The camera's own error or :func:`check_camera`'s, its field the file's key.
    """
    try:
        cam = CalibratedCamera(K, D, size, model, name)
    except InputError as err:
        raise InputError(where(keys.get(err.field, err.field)), err.expected, err.got) from None
    check_camera(cam, where, keys)
    return cam
