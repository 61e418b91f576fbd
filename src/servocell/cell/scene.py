"""The numbers every stage derives alike from a :class:`~servocell.cell.model.Cell`.

Pixel pitch, angle of view, poses and a stage's time grid on the frame period,
pure functions of the cell's values; the models built from them (the camera, the 6-DOF scene) are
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

__all__ = [
    "angle_of_view",
    "in_file_unit",
    "on_grid",
    "pixel_pitch",
    "pose",
    "sampled_step",
    "time_grid",
]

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


def time_grid(
    period: float, dt: float, output_dt: float, horizon: float
) -> tuple[float, float, float]:
    """Step, output spacing and horizon (s) adjusted so each is a multiple of the last.

    ``simulate`` needs the frame period to be a multiple of the step, and the
    horizon and output spacing multiples of the step: the step is shrunk to
    ``period / ceil(period / dt)`` (any frame rate works), the output spacing and
    horizon rounded to whole steps (the horizon up).
    """
    n = max(1, math.ceil(period / dt - 1e-9))
    dt = period / n
    every = max(1, round(output_dt / dt))
    out = every * dt
    horizon = math.ceil(horizon / out - 1e-9) * out
    return dt, out, horizon


def sampled_step(frame_rate_hz: float, dt_max: float) -> tuple[float, float]:
    """Integration step and output step (s) for a camera at ``frame_rate_hz``.

    The output step is the frame period split into the whole number of parts
    nearest 1 ms (at least one); the integration step splits the output step into
    the fewest parts no longer than ``dt_max``. So every frame falls on a step and
    on an output sample: 50 and 100 Hz give the paper's 1 ms / 0.5 ms, 30 Hz gives
    1.0101 ms / 0.3367 ms.
    """
    period = 1.0 / frame_rate_hz
    out = period / max(1, round(period / 1e-3))
    return out / max(1, math.ceil(out / dt_max - 1e-9)), out


def on_grid(horizon_s: float, step_s: float) -> float:
    """``horizon_s`` rounded up to a whole number of ``step_s`` (unchanged if it is one)."""
    n = math.ceil(horizon_s / step_s - 1e-9)
    return horizon_s if math.isclose(n * step_s, horizon_s, rel_tol=1e-12) else n * step_s
