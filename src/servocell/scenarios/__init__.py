"""Registered scenarios. Importing this package registers every paper scenario module.

The import order below is the registry's order, which is the report's order: the
paper's order of sections. The example sweep (``sweep-camera-adjustment``) runs a
sweep, a layer above the scenarios, so :mod:`servocell.reproduce` registers it
(:mod:`servocell.sweep.example`): import ``servocell.reproduce`` for every scenario
``make run`` reproduces.
"""

from servocell.scenarios.registry import (
    Scenario,
    ScenarioResult,
    all_scenarios,
    get,
    ids,
    register,
)

# isort: off
from servocell.scenarios import camera_calibration  # noqa: F401  Section 2.1
from servocell.scenarios import robot_calibration  # noqa: F401  Section 2.2
from servocell.scenarios import image_averaging  # noqa: F401  Section 2.3, Figure 2
from servocell.scenarios import fig11  # noqa: F401  Section 5, Figure 11
from servocell.scenarios import camera_adjustment  # noqa: F401  Section 6.4, Figs. 16-19
from servocell.scenarios import camera_hil  # noqa: F401  Section 4.5 (Figure 9) on case 1
from servocell.scenarios import ibvs_siso  # noqa: F401  Section 3 against Section 6
from servocell.scenarios import vs_6dof  # noqa: F401  Section 3 against Sections 6-7, 6 DOF
from servocell.scenarios import tool_manipulation  # noqa: F401  Section 7.3, Figs. 23-26
from servocell.scenarios import pipeline  # noqa: F401  Section 4, Figures 4-9, whole cell
from servocell.scenarios import iso9283  # noqa: F401  the cell as ISO 9283 measures it (ours)

# isort: on

__all__ = ["Scenario", "ScenarioResult", "all_scenarios", "get", "ids", "register"]
