"""The scenario registry: every reproducible paper figure has an id.

The CLI, the report and the tests all read this registry, so a scenario is
defined once: its id, title, parameters (as data) and the function that runs it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from servocell.errors import InputError, UnknownScenarioError


@dataclass
class ScenarioResult:
    """What a scenario run returns.

    Attributes
    ----------
    metrics : dict
        JSON-ready figures; time-response scenarios put one dict per run under
        ``"runs"`` (see ``servocell.metrics``).
    figures : dict of str to matplotlib Figure
        ``""`` is written as ``<id>.png``; any other name as ``<id>-<name>.png``.
    files : dict of str to bytes
        Data files written beside the figures as ``<id>-<name>`` (a 6-DOF stage's
        replay, ``replay.json``: :mod:`servocell.replay`); not metrics.
    """

    metrics: dict[str, Any]
    figures: dict[str, Any] = field(default_factory=dict)
    files: dict[str, bytes] = field(default_factory=dict)


@dataclass(frozen=True)
class Scenario:
    """A registered, reproducible scenario.

    Attributes
    ----------
    id : str
        Short identifier, e.g. ``"fig11"``; used as file name stem.
    title : str
        One line for listings and the report.
    params : Mapping
        The scenario's parameters, as data (read-only).
    run : callable
        ``run(params) -> ScenarioResult``.
    paper : str
        Where it comes from in the seed paper (section, figure), or "" for our own.
    """

    id: str
    title: str
    params: Mapping[str, Any]
    run: Callable[[Mapping[str, Any]], ScenarioResult]
    paper: str = ""

    def __call__(self, **overrides: Any) -> ScenarioResult:
        """Run with the registered parameters, optionally overriding some."""
        unknown = set(overrides) - set(self.params)
        if unknown:
            raise InputError(
                f"{self.id} parameters",
                f"names among {sorted(self.params)}",
                sorted(unknown),
            )
        return self.run({**self.params, **overrides})


_REGISTRY: dict[str, Scenario] = {}


def register(
    id: str, title: str, params: Mapping[str, Any], paper: str = ""
) -> Callable[[Callable[[Mapping[str, Any]], ScenarioResult]], Scenario]:
    """Decorator that registers ``run(params) -> ScenarioResult`` under ``id``."""

    def wrap(fn: Callable[[Mapping[str, Any]], ScenarioResult]) -> Scenario:
        if id in _REGISTRY:
            raise ValueError(f"scenario id {id!r} is registered twice")
        scenario = Scenario(id, title, MappingProxyType(dict(params)), fn, paper)
        _REGISTRY[id] = scenario
        return scenario

    return wrap


#: Paper figures drawn from another scenario's runs (DESIGN.md: one scenario, two figures)
WRITTEN_BY = {"fig24": "fig23", "fig26": "fig25"}


def ids() -> list[str]:
    """Registered ids, in registration (report) order."""
    return list(_REGISTRY)


def get(scenario_id: str) -> Scenario:
    """The scenario registered as ``scenario_id``."""
    try:
        return _REGISTRY[scenario_id]
    except KeyError:
        owner = WRITTEN_BY.get(scenario_id)
        hint = f"{scenario_id} is a figure of {owner}: run {owner}" if owner else ""
        raise UnknownScenarioError(scenario_id, ids(), hint) from None


def all_scenarios() -> list[Scenario]:
    """Every registered scenario, in order."""
    return list(_REGISTRY.values())
