"""Stereo calibration files: one OpenCV stereo file, or a ROS stereo pair's two camera_info.

:func:`load_stereo_calibration` reads an OpenCV stereo file: both intrinsics
(``M1``/``D1``/``M2``/``D2`` as OpenCV's stereo sample names them, or ``K1``/``K2``),
``R``, ``T`` and ``image_width``/``image_height``; or the two ROS camera_info files of
a stereo calibration (pose from their rectification and projection matrices). Each
camera is held to the ranges of :func:`~servocell.camera.calibration_file.load_calibration`,
``|T|`` to that of ``stereo.baseline_m``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from servocell.camera.calibrated import CalibratedStereo
from servocell.camera.calibration_file import load_calibration
from servocell.camera.calibration_ranges import checked_camera, file_ranges
from servocell.camera.calibration_text import read_text, shown
from servocell.camera.opencv_file import OpenCVFile, is_opencv, read_distortion
from servocell.camera.ros_camera_info import ros_rectification
from servocell.errors import Described, InputError

__all__ = ["load_stereo_calibration", "read_stereo"]


def _ros_stereo(first: Path, second: Path) -> CalibratedStereo:
    """A stereo rig from the two camera_info files of a ROS stereo calibration.

    ROS stores each camera's rectification ``R_i`` (camera frame -> rectified frame)
    and rectified projection ``P_i = K' [I | t_i]`` with ``t_i = (Tx / fx', Ty / fy',
    0)``, the rectified frame of camera 1 being the stereo frame. So
    ``X_r2 = R_1 X1 + t_2 - t_1`` and ``X2 = R_2^T X_r2``: ``R = R_2^T R_1``,
    ``T = R_2^T (t_2 - t_1)``.
    """
    cams = [load_calibration(first), load_calibration(second)]
    (R1, P1), (R2, P2) = ros_rectification(first), ros_rectification(second)

    def shift(P: np.ndarray) -> np.ndarray:
        return np.array([P[0, 3] / P[0, 0], P[1, 3] / P[1, 1], 0.0])

    R = R2.T @ R1
    T = R2.T @ (shift(P2) - shift(P1))
    field = f"{shown(second)}: projection_matrix (Tx)"
    _check_baseline(field, T)
    try:
        return CalibratedStereo(cams[0], cams[1], R, T)
    except InputError as err:
        where = second if err.field == "T" else first
        raise InputError(
            f"{shown(where)}: projection_matrix (Tx)", err.expected, err.got
        ) from None


def _check_baseline(field: str, T: np.ndarray) -> None:
    """``|T|`` within the range of ``stereo.baseline_m`` (each component first: no overflow)."""
    rng = file_ranges()["baseline_m"]
    T = np.asarray(T, dtype=float).ravel()
    if T.size == 3 and np.all(np.abs(T) <= rng.hi) and float(np.linalg.norm(T)) in rng:
        return
    norm = float(np.linalg.norm(T)) if np.all(np.abs(T) <= rng.hi) else math.inf
    raise InputError(
        field,
        f"a translation of 3 values whose length (the baseline) is {rng.describe()}",
        Described(f"{T.tolist()} (length {norm:g} m)") if T.size <= 6 else T,
    )


def load_stereo_calibration(
    path: Path | str, second: Path | str | None = None
) -> CalibratedStereo:
    """Read a stereo calibration into a :class:`CalibratedStereo`.

    Two forms:

    - one OpenCV stereo file (``path``): ``M1``, ``D1``, ``M2``, ``D2`` (or ``K1``,
      ``K2`` for the camera matrices), ``R`` (3 x 3) and ``T`` (3 values) as
      ``cv2.stereoCalibrate`` returns them (``X2 = R X1 + T``), ``image_width`` and
      ``image_height`` (shared by both cameras);
    - the two ROS camera_info files of a stereo calibration (``path`` the left/first
      camera, ``second`` the right one): the relative pose is recovered from their
      rectification and projection matrices (``R = R2^T R1``, ``T = R2^T (t2 - t1)``
      with ``t_i = (Tx / fx', Ty / fy', 0)`` from ``P_i``).

    Each camera is held to the ranges :func:`load_calibration` applies, ``|T|`` to
    that of ``stereo.baseline_m``.

    Raises
    ------
    InputError
        Missing or malformed keys (the field is ``<file>: <key>``), ``R`` not a
        rotation, ``T`` zero or out of range.
    """
    if second is not None:
        return _ros_stereo(Path(path), Path(second))
    return read_stereo(Path(path))[0]


def read_stereo(path: Path) -> tuple[CalibratedStereo, tuple[str, str]]:
    """An OpenCV stereo file's rig and its two camera-matrix keys (``M1``/``K1``, ...)."""
    text = read_text(path, "stereo calibration", missing_field="path")
    if not is_opencv(path, text):
        raise InputError(shown(path), "an OpenCV FileStorage YAML or XML file", "another format")
    f = OpenCVFile(path, text)
    size = (f.integer("image_width"), f.integer("image_height"))
    cams, kkeys = [], []
    for i in (1, 2):
        kkey = f"M{i}" if f.has(f"M{i}") or not f.has(f"K{i}") else f"K{i}"
        kkeys.append(kkey)
        K = f.matrix(kkey, (3, 3))
        D = read_distortion(f, f"D{i}")
        keys = {"K": kkey, "distortion": f"D{i}", "image_size": "image_width/image_height"}
        cams.append(checked_camera(K, D, size, None, f"camera {i}", f.field, keys))
    R = f.matrix("R", (3, 3))
    T = f.matrix("T", None, most=3).ravel()
    _check_baseline(f.field("T"), T)
    try:
        return CalibratedStereo(cams[0], cams[1], R, T), (kkeys[0], kkeys[1])
    except InputError as err:
        raise InputError(f.field(err.field), err.expected, err.got) from None
