"""The registry of sweepable scenarios: name -> :class:`SweepScenario`, loaded lazily.

The built-in scenarios are known by name and module (:data:`BUILTIN`); a
scenario's module is imported the first time its name is asked for, and
registers itself with :func:`register_sweep`. The registry imports none of them,
so a scenario module can import the registry (and the sweep's configuration)
without an import circle, and asking for one scenario does not load the others.

Add a scenario (``pipeline`` ...) with :func:`register_sweep`, or list a built-in
one in :data:`BUILTIN`. The types (:class:`ParameterSpec`, :class:`SweepScenario`)
are in :mod:`servocell.sweep.scenario` and re-exported here.
"""

from __future__ import annotations

import importlib

from servocell.errors import InputError
from servocell.sweep.scenario import Evaluator, ParameterSpec, SweepScenario

__all__ = [
    "BUILTIN",
    "SCENARIOS",
    "Evaluator",
    "ParameterSpec",
    "SweepScenario",
    "get_scenario",
    "names",
    "register_sweep",
]

#: built-in scenario name -> the module that registers it when imported
BUILTIN: dict[str, str] = {
    "camera-adjustment": "servocell.sweep.camera",
    "cell": "servocell.sweep.cell",
    "fig11-mismatch": "servocell.sweep.joint",
    "tool-manipulation": "servocell.sweep.tool",
}

#: the scenarios registered so far (built-in ones appear once asked for)
SCENARIOS: dict[str, SweepScenario] = {}


def register_sweep(scenario: SweepScenario) -> SweepScenario:
    """Add a sweepable scenario to :data:`SCENARIOS` (replacing one of the same name)."""
    SCENARIOS[scenario.name] = scenario
    return scenario


def names() -> list[str]:
    """Every scenario name: the registered ones and the built-in ones not yet loaded."""
    return sorted(set(SCENARIOS) | set(BUILTIN))


def get_scenario(name: str) -> SweepScenario:
    """The sweepable scenario ``name`` (its module is imported on first use).

    Raises
    ------
    InputError
        ``scenario: expected one of ...``.
    """
    if name not in SCENARIOS and name in BUILTIN:
        importlib.import_module(BUILTIN[name])
    if name not in SCENARIOS:
        raise InputError("scenario", f"one of {', '.join(names())}", name)
    return SCENARIOS[name]
