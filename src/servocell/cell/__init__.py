"""The user's cell: one typed description that every stage and sweep reads.

The data model only, at the bottom of the package beside the models (layer 1: it
imports nothing of servocell but layer 0's :mod:`servocell.transforms`,
:mod:`servocell.errors` and :mod:`servocell.names`):

- :mod:`~servocell.cell.model`: :class:`Cell` and its sections (frozen dataclasses of
  SI values, each field with its unit, range and description);
- :mod:`~servocell.cell.quantity`: what a field is (unit, range, file name) and the
  conversions between the file's units and SI;
- :mod:`~servocell.cell.scene`: the few derived numbers every stage agrees on
  (pixel pitch, angle of view, a pose from xyz and roll-pitch-yaw, the time grid on
  the frame period);
- :mod:`~servocell.cell.specs` and :mod:`~servocell.cell.stage_specs`: each stage's
  typed, frozen spec, every field traced to the ``Cell`` field it comes from or
  declared a constant of the stage's method.

Reading a cell file is :mod:`servocell.config` (it reads the robot and camera files
a cell names, so it sits above the models); each stage's spec (or, for the SISO
stages, its flat parameters) comes from :mod:`servocell.scenarios.cell_stages`; the
6-DOF scene from :func:`servocell.pipeline.scene.cell_scene`.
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
