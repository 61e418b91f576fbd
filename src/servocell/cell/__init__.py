"""The user's cell: one typed description that every stage, sweep and report reads.

- :mod:`~servocell.cell.model`: :class:`Cell` and its sections (frozen dataclasses of
  SI values, each field with its unit, range and description);
- :mod:`~servocell.cell.file`: the TOML file, one to one with the cell (strict
  validation, errors naming the dotted field);
- :mod:`~servocell.cell.scene`: cameras and poses built from it
  (:func:`cell_scene`, from :mod:`servocell.pipeline.scene`: the 6-DOF scene);
- :mod:`~servocell.cell.stages`: each stage's parameters from it, and what each
  stage does not read (:data:`UNUSED`);
- :mod:`~servocell.cell.schema`: every field listed (``servocell schema``).
"""

from servocell.cell.file import CellConfig, ConfigError, check_cell, load_cell, parse_cell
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
from servocell.cell.scene import angle_of_view, camera_model, pixel_pitch
from servocell.cell.stages import UNUSED, stage_params

__all__ = [
    "SECTIONS",
    "STAGES",
    "UNUSED",
    "Camera",
    "CameraRobot",
    "Cell",
    "CellConfig",
    "ConfigError",
    "Control",
    "Disturbances",
    "Goals",
    "HandEye",
    "Reference",
    "Stereo",
    "Target",
    "ToolRobot",
    "angle_of_view",
    "camera_model",
    "cell_scene",
    "check_cell",
    "load_cell",
    "parse_cell",
    "pixel_pitch",
    "stage_params",
]


def __getattr__(name: str):
    # cell_scene builds the pipeline's CellScene, whose module imports this package's
    # model: a lazy attribute keeps `import servocell.cell` free of the pipeline
    if name == "cell_scene":
        from servocell.pipeline.scene import cell_scene

        return cell_scene
    raise AttributeError(f"module 'servocell.cell' has no attribute {name!r}")
