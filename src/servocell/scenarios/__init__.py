"""Registered scenarios. Importing this package registers every scenario module."""

# Scenario modules register themselves on import; the order here is the report order.
# (added as the modules land)
from servocell.scenarios import robot_calibration  # noqa: F401
from servocell.scenarios.registry import (
    Scenario,
    ScenarioResult,
    all_scenarios,
    get,
    ids,
    register,
)

__all__ = ["Scenario", "ScenarioResult", "all_scenarios", "get", "ids", "register"]
