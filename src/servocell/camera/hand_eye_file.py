"""A hand-eye calibration result from a file: the camera's pose on the flange.

An OpenCV FileStorage file (YAML or XML) with either

- ``T_flange_camera``: the 4 x 4 pose of the camera (stereo) frame in the flange
  frame, metres; or
- ``R_cam2gripper`` (3 x 3) and ``t_cam2gripper`` (3 x 1, metres): what
  ``cv2.calibrateHandEye`` returns, written with ``cv2.FileStorage``.

The rotation must be orthonormal with determinant +1 (to 1e-6); the translation is
held to the range of ``hand_eye.xyz_m`` (what the same mounting written inline may
be), as :func:`servocell.camera.calibration_ranges.file_ranges` gives it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from servocell.camera.calibration_ranges import check_in_range
from servocell.camera.calibration_text import read_text
from servocell.camera.opencv_file import OpenCVFile
from servocell.errors import InputError

__all__ = ["load_hand_eye"]


def load_hand_eye(path: Path | str) -> np.ndarray:
    """The hand-eye pose ``T_flange_camera`` (4, 4), m, of a calibration file.

    Raises
    ------
    InputError
        Missing, unreadable or oversized file (a path too long included), a missing
        key, a wrong shape, a matrix that is not a rigid transform or a translation
        outside ``hand_eye.xyz_m``'s range (the field is ``<file>: <key>``).
    """
    path = Path(path)
    f = OpenCVFile(path, read_text(path, "hand-eye calibration"))
    if f.has("T_flange_camera"):
        key = "T_flange_camera"
        T = f.matrix(key, (4, 4))
        if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
            raise InputError(f.field(key), "a homogeneous transform (last row 0 0 0 1)", T[3])
        R, t = T[:3, :3], T[:3, 3]
        tkey = f"{key} (translation column)"
    else:
        key, tkey = "R_cam2gripper", "t_cam2gripper"
        R = f.matrix(key, (3, 3))
        t = f.matrix(tkey, (3, 1)).ravel()
    check_in_range(f.field(tkey), t, "mounting_m", "translation components")
    if not (np.allclose(R.T @ R, np.eye(3), atol=1e-6) and abs(np.linalg.det(R) - 1.0) < 1e-6):
        raise InputError(f.field(key), "a rotation (orthonormal, determinant +1)", R.tolist())
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = R, t
    return out
