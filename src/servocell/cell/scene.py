"""The numbers every stage derives alike from a :class:`~servocell.cell.model.Cell`.

Pixel pitch, angle of view and poses, pure functions of the cell's values; the
models built from them (the camera, the 6-DOF scene) are
:func:`servocell.camera.cell_camera.camera_model` and
:func:`servocell.pipeline.scene.cell_scene`, so every stage sees the same camera and
the same layout.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from servocell import transforms as tr
from servocell.cell.model import Camera
from servocell.cell.quantity import FILE_UNITS, significant

__all__ = ["angle_of_view", "in_file_unit", "pixel_pitch", "pose"]

#: The paper's lens: its angle of view when neither the pitch nor the angle is given.
PAPER_ANGLE_OF_VIEW_RAD = math.radians(120.0)


def pose(xyz: tuple[float, float, float], rpy: tuple[float, float, float]) -> np.ndarray:
    """Homogeneous pose (4, 4) from a position (m) and roll-pitch-yaw about fixed x, y, z (rad)."""
    roll, pitch, yaw = rpy
    if roll == pitch == 0.0:  # exact for the common case of a pure yaw (no round-off in R)
        R = tr.rotz(yaw)
    elif pitch == yaw == 0.0:
        R = tr.rotx(roll)
    else:
        R = Rotation.from_euler("xyz", rpy).as_matrix()
    return tr.homogeneous(R, np.asarray(xyz, float))


def pixel_pitch(cam: Camera) -> float:
    """Pixel pitch, m: the given one, or the one whose width spans the angle of view."""
    if cam.pixel_pitch_m is not None:
        return cam.pixel_pitch_m
    aov = PAPER_ANGLE_OF_VIEW_RAD if cam.angle_of_view_rad is None else cam.angle_of_view_rad
    return 2.0 * cam.fu_m * math.tan(aov / 2.0) / cam.resolution_px[0]


def angle_of_view(cam: Camera) -> float:
    """Full horizontal angle of view, rad (given, or from pitch, width and fu)."""
    if cam.angle_of_view_rad is not None:
        return cam.angle_of_view_rad
    if cam.pixel_pitch_m is None:
        return PAPER_ANGLE_OF_VIEW_RAD
    return 2.0 * math.atan(cam.resolution_px[0] * cam.pixel_pitch_m / (2.0 * cam.fu_m))


def in_file_unit(value: float, unit: str) -> float:
    """An SI value back in the file's unit (``"deg"`` or ``"mm"``), to 12 significant digits.

    The stages that take degrees or mm get back what the user wrote (60 deg, not
    59.99999999999999 after the round trip through radians).
    """
    return significant(value / FILE_UNITS[unit][0])
