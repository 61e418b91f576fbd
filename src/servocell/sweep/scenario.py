"""What a sweepable scenario is: its uncertain parameters and its chunk evaluator.

A sweepable scenario declares its uncertain parameters (nominal value, domain,
unit), its settings (a pydantic model), the metrics it can report and an
``evaluate`` function that runs one *chunk* of samples at once::

    evaluate(settings, params, rngs) -> {metric: (B,) ndarray}

``params`` maps every parameter name to a (B,) array (drawn or nominal), ``rngs``
holds each sample's own :class:`numpy.random.Generator` (already advanced past the
parameter draws) for whatever else is random in a sample (image noise). The chunk
must give each sample the same numbers whatever else is in the chunk: that is what
makes a sweep independent of chunk size, worker count and completion order.
The names under which scenarios are found are in :mod:`servocell.sweep.registry`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from pydantic import BaseModel, ValidationError

from servocell.errors import InputError
from servocell.names import renamed_hint
from servocell.sweep.field_errors import expected_text, field_path

if TYPE_CHECKING:
    from servocell.sweep.config import SweepConfig

__all__ = ["Evaluator", "ParameterSpec", "SweepScenario"]

Evaluator = Callable[[Any, Mapping[str, np.ndarray], Sequence[np.random.Generator]], dict]


@dataclass(frozen=True)
class ParameterSpec:
    """One uncertain parameter of a scenario.

    Attributes
    ----------
    nominal : float
        Value used when the sweep neither samples it nor sets it in ``[nominal]``.
    unit : str
        SI unit or ``deg``/``-``, as in the parameter's name.
    low, high : float
        Domain; ``open_low``/``open_high`` exclude the bound itself.
    integer : bool
        Whole numbers only (drawn with ``Generator.integers``; no normal).
    description : str
    """

    nominal: float
    unit: str
    low: float = -math.inf
    high: float = math.inf
    open_low: bool = False
    open_high: bool = False
    integer: bool = False
    description: str = ""

    def domain(self) -> str:
        """The domain as text, e.g. ``(0, inf)``."""
        lo = "(" if self.open_low or self.low == -math.inf else "["
        hi = ")" if self.open_high or self.high == math.inf else "]"
        kind = "whole numbers in " if self.integer else ""
        return f"{kind}{lo}{self.low:g}, {self.high:g}{hi}"

    def contains(self, lo: float, hi: float) -> bool:
        """True when ``[lo, hi]`` lies inside the domain."""
        ok_lo = lo > self.low if self.open_low else lo >= self.low
        ok_hi = hi < self.high if self.open_high else hi <= self.high
        return bool(ok_lo and ok_hi)


@dataclass(frozen=True)
class SweepScenario:
    """A scenario that can be swept.

    Attributes
    ----------
    name : str
    description : str
    parameters : mapping of str to ParameterSpec
    metrics : mapping of str to str
        Metric name -> description; names ending in a unit carry it.
    bool_metrics : frozenset of str
        Metrics that are True/False per sample (their mean is a rate).
    default_metrics : tuple of str
    settings : type of pydantic.BaseModel
        The scenario's ``[settings]`` table.
    evaluate : callable
        ``evaluate(settings, params, rngs) -> {metric: (B,) ndarray}``; it must return
        every metric in ``metrics`` plus ``failed`` (bool: the sample counts against
        the failure rate).
    check_extra : callable, optional
        ``check_extra(config, settings)`` for cross-field rules (raises InputError).
    prepare : callable, optional
        ``prepare(config, settings) -> settings`` resolves sweep-level choices (for
        the camera: the realization) once, so every chunk runs the same loop.
    step_cost_s : float
        CPU time of one integration step of one sample, s (measured, for the cost
        estimate of :mod:`servocell.sweep.cost`).
    record_bytes : float
        Memory one sample's recorded trajectory takes per output point, bytes.
    call_step_cost_s : float
        CPU time of one integration step of one ``simulate`` call, whatever its
        batch (the fixed cost of a step), s.
    simulate_calls : callable, optional
        ``simulate_calls(config, chunk_size)``: how many ``simulate`` calls the whole
        sweep makes (default: one per chunk).
    """

    name: str
    description: str
    parameters: Mapping[str, ParameterSpec]
    metrics: Mapping[str, str]
    bool_metrics: frozenset[str]
    default_metrics: tuple[str, ...]
    settings: type[BaseModel]
    evaluate: Evaluator
    check_extra: Callable[[SweepConfig, BaseModel], None] | None = field(default=None)
    prepare: Callable[[SweepConfig, BaseModel], BaseModel] | None = field(default=None)
    step_cost_s: float = 1e-6
    record_bytes: float = 64.0
    call_step_cost_s: float = 0.0
    simulate_calls: Callable[[SweepConfig, int], float] | None = field(default=None)
    cost: Callable[[SweepConfig, int], Any] | None = field(default=None)

    def bind(self, cfg: SweepConfig, *, allow_xacro: bool = False) -> SweepScenario:
        """The scenario as it runs ``cfg``: itself, or (for a scenario whose parameters
        and metrics depend on the sweep file, such as ``cell``) a copy made for ``cfg``.

        ``allow_xacro``: the runner accepts a ``*.xacro`` robot file (only the ``cell``
        scenario loads robot files; the others ignore it).
        """
        return self

    def expanded_xacro(self) -> dict[str, str]:
        """URDF texts of xacro robots this bound sweep expanded, handed to its workers
        (``cell``: :meth:`servocell.sweep.cell.CellSweepScenario.expanded_xacro`)."""
        return {}

    def digest(self, cfg: SweepConfig) -> str:
        """What makes two runs the same sweep (``--resume`` refuses another one): the
        sweep's own digest, plus whatever the scenario reads besides the sweep file."""
        return cfg.digest()

    def resolved_settings(self, cfg: SweepConfig) -> BaseModel:
        """The validated settings of ``cfg`` with sweep-level choices resolved."""
        settings = self.parse_settings(cfg.settings)
        return settings if self.prepare is None else self.prepare(cfg, settings)

    def parse_settings(self, raw: Mapping[str, Any]) -> BaseModel:
        """Validate the ``[settings]`` table (errors name ``settings.<field>``)."""
        try:
            return self.settings.model_validate(dict(raw))
        except ValidationError as exc:
            err = exc.errors()[0]
            got = "nothing" if err.get("type") == "missing" else err.get("input")
            raise InputError(
                "settings." + field_path(err["loc"]) if err["loc"] else "settings",
                expected_text(err),
                got,
            ) from None

    def metric_names(self, cfg: SweepConfig) -> list[str]:
        """The metrics the sweep collects, in the scenario's order."""
        chosen = cfg.metrics if cfg.metrics is not None else list(self.default_metrics)
        return [m for m in self.metrics if m in chosen]

    def preflight(self, cfg: SweepConfig) -> None:
        """Checks that need the scenario itself, run once before the first sample.

        Nothing for a scenario whose metrics are declared (:meth:`check` covers them);
        the ``cell`` scenario runs its base cell once to check the metric paths.

        Raises
        ------
        InputError
            Naming the offending field.
        """

    def check(self, cfg: SweepConfig) -> None:
        """Check a sweep against this scenario: names, domains, metrics, settings.

        Raises
        ------
        InputError
            Naming the offending field.
        """
        names = ", ".join(self.parameters)

        def spec_of(table: str, key: str) -> ParameterSpec:
            spec = self.parameters.get(key)
            if spec is None:
                raise InputError(
                    f"{table}.{key}",
                    f"a parameter of {self.name} ({names}){renamed_hint(key)}",
                    key,
                )
            return spec

        for key, value in cfg.nominal.items():
            spec = spec_of("nominal", key)
            if not spec.contains(value, value) or (spec.integer and value != round(value)):
                raise InputError(f"nominal.{key}", f"a value in {spec.domain()}", value)
            if key in cfg.parameters:  # one of the two would be silently ignored
                raise InputError(
                    f"nominal.{key}",
                    f"a parameter that is not also swept (it has a [parameters.{key}] table)",
                    value,
                )
        for key, dist in cfg.parameters.items():
            spec = spec_of("parameters", key)
            if spec.integer and dist.distribution == "normal":
                raise InputError(
                    f"parameters.{key}.distribution",
                    "'uniform' or 'samples' (a whole-number parameter)",
                    "normal",
                )
            if spec.integer and dist.distribution == "samples":
                bad = [v for v in dist.values if v != round(v)]
                if bad:
                    raise InputError(f"parameters.{key}.values", "whole numbers", bad[0])
            if spec.integer and dist.distribution == "uniform":
                for bound in ("low", "high"):
                    v = getattr(dist, bound)
                    if v != round(v):
                        raise InputError(f"parameters.{key}.{bound}", "a whole number", v)
            lo, hi = dist.support()
            if not spec.contains(lo, hi):
                hint = (
                    " (truncate the normal with low/high)" if dist.distribution == "normal" else ""
                )
                raise InputError(
                    f"parameters.{key}",
                    f"a distribution inside the domain {spec.domain()}{hint}",
                    f"values in [{lo:g}, {hi:g}]",
                )
        known = ", ".join(self.metrics)
        for i, m in enumerate(cfg.metrics or []):
            if m not in self.metrics:
                raise InputError(f"metrics[{i}]", f"names among {known}", m)
        settings = self.parse_settings(cfg.settings)
        check_time_grid(settings)
        if self.check_extra is not None:
            self.check_extra(cfg, settings)


#: More steps than any run could take (the cost check refuses far fewer); above it
#: the step count is not even a finite integer.
_MAX_GRID_STEPS = 1e12


def check_time_grid(settings: BaseModel) -> None:
    """``dt_s`` and ``output_dt_s`` divide ``horizon_s``, and ``output_dt_s`` is a multiple
    of ``dt_s`` (for settings that have them); the simulator needs both.

    Raises
    ------
    InputError
        ``settings.dt_s`` or ``settings.output_dt_s``.
    """
    horizon = getattr(settings, "horizon_s", None)
    dt = getattr(settings, "dt_s", None)
    out_dt = getattr(settings, "output_dt_s", None)
    if horizon is None or dt is None:
        return
    if dt > horizon:
        raise InputError("settings.dt_s", f"a step no longer than horizon_s = {horizon:g}", dt)
    for name, v in (("dt_s", dt), ("output_dt_s", out_dt)):
        if v is None:
            continue
        # a step so small that the count overflows (a subnormal dt_s) is no grid either
        steps = horizon / v
        if not steps <= _MAX_GRID_STEPS:
            raise InputError(
                f"settings.{name}", f"a step of at least horizon_s / {_MAX_GRID_STEPS:g}", v
            )
        if not math.isclose(round(steps) * v, horizon, rel_tol=1e-9):
            raise InputError(f"settings.{name}", f"a step that divides horizon_s = {horizon:g}", v)
    if out_dt is not None:
        every = out_dt / dt
        if round(every) < 1 or not math.isclose(round(every), every, rel_tol=1e-9):
            raise InputError(
                "settings.output_dt_s", f"a multiple of dt_s = {dt:g}", settings.output_dt_s
            )
