"""The user's cell: one typed description that every stage and sweep reads.

The data model only, at the bottom of the package beside the models (layer 1: it
imports nothing of servocell but :mod:`servocell.transforms`):

- :mod:`~servocell.cell.model`: :class:`Cell` and its sections (frozen dataclasses of
  SI values, each field with its unit, range and description);
- :mod:`~servocell.cell.quantity`: what a field is (unit, range, file name) and the
  conversions between the file's units and SI;
- :mod:`~servocell.cell.scene`: the few derived numbers every stage agrees on
  (pixel pitch, angle of view, a pose from xyz and roll-pitch-yaw).

Reading a cell file is :mod:`servocell.config` (it reads the robot and camera files
a cell names, so it sits above the models); each stage's parameters come from
:mod:`servocell.scenarios.cell_stages`; the 6-DOF scene from
:func:`servocell.pipeline.scene.cell_scene`.
"""

from servocell.cell.model import (
    SECTIONS,
    STAGES,
    Camera,
    CameraRobot,
    Cell,
    Control,
    Disturbances,
    Goals,
    HandEye,
    Reference,
    Stereo,
    Target,
    ToolRobot,
)
from servocell.cell.scene import angle_of_view, pixel_pitch

__all__ = [
    "SECTIONS",
    "STAGES",
    "Camera",
    "CameraRobot",
    "Cell",
    "Control",
    "Disturbances",
    "Goals",
    "HandEye",
    "Reference",
    "Stereo",
    "Target",
    "ToolRobot",
    "angle_of_view",
    "pixel_pitch",
]
