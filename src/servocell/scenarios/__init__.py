"""Registered scenarios. Importing this package registers every scenario module."""

from servocell.scenarios.registry import (
    Scenario,
    ScenarioResult,
    all_scenarios,
    get,
    ids,
    register,
)

# Scenario modules register themselves on import; the order here is the report order.
# (added as the modules land)

__all__ = ["Scenario", "ScenarioResult", "all_scenarios", "get", "ids", "register"]
