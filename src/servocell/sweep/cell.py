"""The ``cell`` sweep: any field of a cell file varied, one stage run per sample.

A sweep file names a base cell file and one of its stages in ``[settings]``, and
varies cell fields by their dotted *file* path (the names ``servocell schema``
lists, in the file's units)::

    scenario = "cell"
    samples = 200

    [settings]
    cell = "paper_cell.toml"   # relative to this sweep file (or absolute)
    stage = "camera_adjustment"
    seed_per_sample = true              # each sample's cell.seed from its own stream

    [nominal]
    "camera_adjustment.horizon_s" = 1.0  # fixed changes to the base cell

    [parameters."camera.frame_noise_m"]
    distribution = "uniform"
    low = 5e-7
    high = 4e-6

    [parameters."tool_robot.base_xyz_m.0"]   # element 0 of a vector (0-based)
    distribution = "normal"
    mean = 2.5
    std = 0.01

An element of a vector field is addressed by its 0-based index after the field
(``tool_robot.base_xyz_m.0``; rows of a table by two: ``tool_robot.markers_m.2.1``).

Each sample is the base file's tables with the ``[nominal]`` and sampled values
written in, ``stages = [<stage>]``, validated as any cell file is
(:func:`servocell.config.parse_cell`: ranges and cross-field checks, then
:func:`servocell.preflight.preflight`); a sample the cell refuses raises its
``ConfigError``, so it fails alone with that message (the runner splits the chunk
down to it) and is listed among the sweep's failures. The stage runs through
userrun's runner (:func:`servocell.userrun.scenarios_for`, no 6-DOF figures) and
its metrics are flattened to numbers by dotted metric path (``runs.0.overshoot_pct``,
``zeta_opt``; booleans as 0/1, so their mean is a rate; ``None`` as NaN; text left
out). ``metrics = [...]`` picks some; without it every number is collected (the
names come from the first sample a process runs, or from one run of the base cell).
A chosen path the stage does not have is refused before the first sample
(:meth:`CellSweepScenario.preflight`: one run of the base cell, with the close
matches); were it to appear anyway, it fails the first sample a process runs and
every later one at once.
A sample is ``failed`` when one of its runs is not ``stable``.

The cost of a sweep is :func:`servocell.userrun.run_cost` summed over the samples'
cells (the first :data:`COST_SAMPLES` drawn, scaled to the whole sweep).

A base cell whose robot (``camera_robot.model``, ``tool_robot.model``: text, so
never swept) is a ``*.xacro`` file is refused unless the runner allows it
(``servocell sweep SWEEP.toml --allow-xacro``, ``allow_xacro=True`` in
:meth:`CellSweepScenario.bind`; never the sweep file). Allowed, each such file is
expanded once when the sweep is bound, in the confined child of
:mod:`servocell.robots.xacro_sandbox`; every sample of that process, and every
worker it hands the texts to (:meth:`CellSweepScenario.expanded_xacro`), loads the
robot from that text (:func:`~servocell.robots.xacro_sandbox.given_expansions`).
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import functools
import hashlib
import json
import math
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from servocell.errors import InputError
from servocell.sweep.registry import register_sweep
from servocell.sweep.scenario import ParameterSpec, SweepScenario

__all__ = [
    "CELL",
    "CellField",
    "CellSweepSettings",
    "cell_field",
    "flatten_metrics",
    "run_sample",
    "sample_cells",
]

#: Samples whose cells :func:`servocell.userrun.run_cost` prices (the rest scaled from them).
COST_SAMPLES = 1000
_SEED_MAX = 2**63 - 1


class CellSweepSettings(BaseModel):
    """``[settings]`` of a ``cell`` sweep.

    Attributes
    ----------
    cell : str
        The base cell file (TOML): as read from the sweep file, relative to that
        file (:func:`servocell.sweep.load_sweep` joins it to the file's folder), or
        absolute; a sweep given as a mapping (``parse_sweep``), relative to the
        working directory.
    stage : str
        The one stage each sample runs (one of ``servocell.cell.STAGES``).
    seed_per_sample : bool
        True: each sample's ``seed`` (its image noise, disturbances) is drawn from the
        sample's own stream after its parameters; False: every sample keeps the base
        cell's seed (common random numbers). A swept ``seed`` wins either way.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)

    cell: str = Field(min_length=1)
    stage: str
    seed_per_sample: bool = True


#: The command whose ``--allow-xacro`` a sweep's refused xacro robot names.
SWEEP_COMMAND = "servocell sweep SWEEP.toml"


@dataclass(frozen=True)
class CellField:
    """A numeric cell-file field (or one element of a vector field) a sweep varies.

    Attributes
    ----------
    path : str
        Dotted file path, with element indices (``tool_robot.base_xyz_m.0``).
    key : tuple of str
        The file key: ``(section, name)``, or ``("seed",)``.
    index : tuple of int
        Element indices inside the field's value (empty for a scalar).
    integer : bool
        The field holds whole numbers.
    spec : ParameterSpec
        Unit and range (file units); ``nominal`` is the base cell's value.
    """

    path: str
    key: tuple[str, ...]
    index: tuple[int, ...]
    integer: bool
    spec: ParameterSpec


@functools.lru_cache(maxsize=1)
def _fields() -> dict[str, tuple[tuple[str, ...], dataclasses.Field, Any]]:
    """File path -> (file key, dataclass field, type hint) of every cell-file field."""
    from servocell.cell import model as m
    from servocell.cell.quantity import file_name

    top = {f.name: f for f in dataclasses.fields(m.Cell)}
    out: dict[str, tuple[tuple[str, ...], dataclasses.Field, Any]] = {
        name: ((name,), top[name], typing.get_type_hints(m.Cell, vars(m))[name])
        for name in ("name", "seed", "stages")
    }
    for section, cls in m.SECTIONS.items():
        hints = typing.get_type_hints(cls, vars(m))
        for f in dataclasses.fields(cls):
            out[f"{section}.{file_name(f)}"] = ((section, file_name(f)), f, hints[f.name])
    return out


def _strip_optional(tp: Any) -> Any:
    if typing.get_origin(tp) in (Union, types.UnionType):
        return next(a for a in typing.get_args(tp) if a is not type(None))
    return tp


def _file_value(data: Mapping[str, Any], key: tuple[str, ...], f: dataclasses.Field) -> Any:
    """The value of ``key`` in the file's tables, or the field's default (file units)."""
    from servocell.cell.quantity import from_si
    from servocell.config.file import file_value

    table = data if len(key) == 1 else data.get(key[0], {})
    if isinstance(table, Mapping) and key[-1] in table:
        return table[key[-1]]
    return file_value(from_si(f, f.default))


def _unknown(where: str, path: str) -> InputError:
    close = difflib.get_close_matches(path, list(_fields()), n=5, cutoff=0.5)
    hint = f"; close matches: {', '.join(close)}" if close else ""
    return InputError(
        where, f"a numeric cell field path as `servocell schema` lists it{hint}", path
    )


def cell_field(path: str, base: Mapping[str, Any], where: str | None = None) -> CellField:
    """Resolve a dotted file path (with element indices) against a base cell file.

    Parameters
    ----------
    path : str
        ``section.field`` as in the file, then 0-based indices for an element.
    base : mapping
        The base cell file's tables (the parsed TOML).
    where : str, optional
        The sweep field the path came from, for the error (default ``parameters.<path>``).

    Raises
    ------
    InputError
        An unknown path (naming close matches), a field that is not a number, an
        index out of range, a vector given without an index.
    """
    where = where or f"parameters.{path}"
    parts = path.split(".")
    known = _fields()
    head = next((k for k in range(len(parts), 0, -1) if ".".join(parts[:k]) in known), 0)
    if head == 0:
        raise _unknown(where, path)
    name = ".".join(parts[:head])
    key, f, tp = known[name]
    value = _file_value(base, key, f)
    index: list[int] = []
    tp = _strip_optional(tp)
    for part in parts[head:]:
        if typing.get_origin(tp) is not tuple or not isinstance(value, list):
            raise (
                _unknown(where, path)
                if typing.get_origin(tp) is not tuple
                else InputError(where, f"a field with a value ({name} is unset in the cell)", path)
            )
        if not part.isdigit() or int(part) >= len(value):
            raise InputError(where, f"an index 0..{len(value) - 1} of {name}", path)
        index.append(int(part))
        value = value[int(part)]
        tp = _strip_optional(typing.get_args(tp)[0])
    if typing.get_origin(tp) is tuple:
        n = len(value) if isinstance(value, list) else "n"
        raise InputError(
            where, f"one element of the vector {name} ({name}.0 .. {name}.{n}-1)", path
        )
    if tp not in (float, int) or tp is bool:
        raise InputError(where, f"a numeric field ({name} is not a number)", path)
    q = f.metadata["quantity"]
    lo = q["ge"] if q["ge"] is not None else q["gt"]
    hi = q["le"] if q["le"] is not None else q["lt"]
    if name == "seed":
        lo, hi = 0, _SEED_MAX
    nominal = math.nan if value is None else float(value)
    spec = ParameterSpec(
        nominal,
        q["file_unit"] or q["unit"] or "-",
        -math.inf if lo is None else float(lo),
        math.inf if hi is None else float(hi),
        open_low=q["ge"] is None and q["gt"] is not None,
        open_high=q["le"] is None and q["lt"] is not None,
        integer=tp is int,
        description=q["doc"],
    )
    return CellField(path, key, tuple(index), tp is int, spec)


def _write(data: dict[str, Any], fld: CellField, value: float, base: Mapping[str, Any]) -> None:
    """Write ``value`` at ``fld`` into the file tables ``data`` (in place)."""
    v: Any = round(value) if fld.integer else float(value)
    table = data if len(fld.key) == 1 else data.setdefault(fld.key[0], {})
    if not fld.index:
        table[fld.key[-1]] = v
        return
    _, f, _ = _fields()[".".join(fld.key)]
    current = copy.deepcopy(table.get(fld.key[-1], _file_value(base, fld.key, f)))
    inner = current
    for i in fld.index[:-1]:
        inner = inner[i]
    inner[fld.index[-1]] = v
    table[fld.key[-1]] = current


@dataclass
class _Context:
    """What a bound ``cell`` sweep shares between its chunks (in one process)."""

    settings: CellSweepSettings
    base: dict[str, Any]
    fields: dict[str, CellField]
    nominal: dict[str, float]
    metrics: list[str] | None
    # the runner's opt-in, and the URDF texts of the base cell's xacro robots (their
    # expansion_key -> text), expanded once when the sweep was bound
    allow_xacro: bool
    xacro: dict[str, str]
    names: list[str] = dataclasses.field(default_factory=list)  # found by the first sample
    # a chosen metric the stage does not have: every later sample in this process
    # fails with it at once (all of them would)
    metric_error: InputError | None = None
    checked: bool = False


def _read_base(settings: CellSweepSettings, allow_xacro: bool) -> tuple[dict, dict[str, str]]:
    """The base cell's tables, checked, and the URDF texts of its xacro robots."""
    from servocell.cell import STAGES
    from servocell.io import read_toml
    from servocell.preflight import preflight
    from servocell.robots.xacro_sandbox import given_expansions

    if settings.stage not in STAGES:
        raise InputError("settings.stage", f"one of {', '.join(STAGES)}", settings.stage)
    from servocell.config.file import resolve_paths

    base = read_toml(settings.cell, "settings.cell", readable="a readable TOML cell file")
    # the base cell's own paths are relative to the base cell file
    base = resolve_paths(base, Path(settings.cell).resolve().parent)
    # the base cell itself must be valid: its fields first, then (a xacro robot
    # expanded once, allowed) what needs the models
    cell = _parsed(_sample_data(base, settings.stage, {}, {}, None), allow_xacro)
    xacro = _expand_robots(cell)
    with given_expansions(xacro):
        preflight(cell)
    return base, xacro


def _expand_robots(cell) -> dict[str, str]:
    """The URDF text of each ``*.xacro`` robot model of ``cell``, by its expansion key.

    Only reached for a cell :func:`_parsed` accepted, so a xacro model here is one the
    runner allowed. In a worker the parent's texts are given
    (:func:`~servocell.robots.xacro_sandbox.given_expansions`): nothing runs again.
    """
    from servocell.robots.xacro_sandbox import expand_xacro, expansion_key

    out: dict[str, str] = {}
    for section in ("camera_robot", "tool_robot"):
        path = Path(getattr(cell, section).model)
        if path.suffix == ".xacro" and expansion_key(path) not in out:
            try:
                out[expansion_key(path)] = expand_xacro(path, f"{section}.model")
            except InputError as err:  # a cell field: the file's ConfigError
                from servocell.config import ConfigError

                raise ConfigError(err.field, err.expected, err.got) from None
    return out


def _sample_data(base, stage, fields: Mapping[str, CellField], values, seed) -> dict[str, Any]:
    """The file tables of one sample: ``base`` with ``values`` written in, one stage."""
    data = copy.deepcopy(dict(base))
    data["stages"] = [stage]
    for path, v in values.items():
        _write(data, fields[path], v, base)
    if seed is not None:
        data["seed"] = seed
    return data


def _parsed(data: dict[str, Any], allow_xacro: bool):
    """``data`` validated as a cell file (a refused xacro robot names the sweep's flag)."""
    from servocell.config import parse_cell

    return parse_cell(data, allow_xacro=allow_xacro, command=SWEEP_COMMAND)


def _cell_of(ctx: _Context, values: Mapping[str, float], seed):
    """The cell of one sample: the base with ``values`` written in, one stage, validated."""
    from servocell.preflight import preflight
    from servocell.robots.xacro_sandbox import given_expansions

    data = _sample_data(ctx.base, ctx.settings.stage, ctx.fields, values, seed)
    cell = _parsed(data, ctx.allow_xacro)
    with given_expansions(ctx.xacro):
        preflight(cell)
    return cell


def _run_base(ctx: _Context) -> dict[str, float]:
    """One run of the base cell (the metric paths a sample has), its metrics flattened."""
    from servocell.robots.xacro_sandbox import given_expansions

    with given_expansions(ctx.xacro):
        return run_sample(_cell_of(ctx, {}, None))


def flatten_metrics(metrics: Any, prefix: str = "") -> dict[str, float]:
    """A stage's metrics as numbers by dotted path (``runs.0.overshoot_pct``).

    Dicts and lists are walked (list items by their 0-based index); booleans become
    1.0 / 0.0, ``None`` NaN; text and other values are left out.
    """
    out: dict[str, float] = {}
    if isinstance(metrics, Mapping):
        items = [(str(k), v) for k, v in metrics.items()]
    elif isinstance(metrics, (list, tuple)):
        items = [(str(i), v) for i, v in enumerate(metrics)]
    else:
        if metrics is None:
            out[prefix] = math.nan
        elif isinstance(metrics, (bool, np.bool_, int, float, np.integer, np.floating)):
            out[prefix] = float(metrics)
        return out
    for k, v in items:
        out.update(flatten_metrics(v, f"{prefix}.{k}" if prefix else k))
    return out


def run_sample(cell) -> dict[str, float]:
    """Run a one-stage cell through userrun's runner; its metrics flattened.

    Parameters
    ----------
    cell : servocell.cell.Cell
        A cell with one stage (as :func:`sample_cells` gives).
    """
    import matplotlib.pyplot as plt

    from servocell.userrun import scenarios_for

    (scenario,) = scenarios_for(cell, figures=False)
    result = scenario.run(scenario.params)
    for fig in result.figures.values():  # a sweep keeps numbers, not a figure per sample
        plt.close(fig)
    return flatten_metrics(result.metrics)


def _values_and_seeds(ctx: _Context, params: Mapping[str, np.ndarray], rngs) -> list:
    out = []
    for b, rng in enumerate(rngs):
        values = {**ctx.nominal, **{k: float(v[b]) for k, v in params.items()}}
        seed = None
        if ctx.settings.seed_per_sample and "seed" not in values:
            seed = int(rng.integers(0, _SEED_MAX))
        out.append((values, seed))
    return out


def _check_metrics(ctx: _Context, row: Mapping[str, float]) -> None:
    """The chosen metric paths against one run's (the stage's) numbers."""
    for i, m in enumerate(ctx.metrics or []):
        if m not in row:
            close = difflib.get_close_matches(m, list(row), n=5, cutoff=0.5)
            hint = f"; close matches: {', '.join(close)}" if close else ""
            ctx.metric_error = InputError(
                f"metrics[{i}]", f"metric paths of the {ctx.settings.stage} stage{hint}", m
            )
            raise ctx.metric_error


def _evaluate(ctx: _Context, settings, params, rngs) -> dict[str, np.ndarray]:
    from servocell.robots.xacro_sandbox import given_expansions

    # every sample's cell first: a refused one fails the chunk before anything runs,
    # so the halves the runner retries run each good sample once
    cells = [_cell_of(ctx, values, seed) for values, seed in _values_and_seeds(ctx, params, rngs)]
    rows = []
    for cell in cells:
        if ctx.metric_error is not None:  # known bad: fail without running the sample
            raise ctx.metric_error
        with given_expansions(ctx.xacro):  # the robot's text, expanded when bound
            rows.append(run_sample(cell))
        if not ctx.checked:
            ctx.names = ctx.names or list(rows[0])
            _check_metrics(ctx, rows[0])
            ctx.checked = True
    names = ctx.metrics if ctx.metrics is not None else ctx.names
    out = {m: np.array([r.get(m, math.nan) for r in rows]) for m in names}
    stable = [[v for k, v in r.items() if k.rsplit(".", 1)[-1] == "stable"] for r in rows]
    out["failed"] = np.array([any(v != 1.0 for v in st) for st in stable], dtype=bool)
    return out


@dataclass(frozen=True)
class CellSweepScenario(SweepScenario):
    """The ``cell`` sweep scenario: its parameters and metrics come from the sweep file."""

    context: Any = None

    def bind(self, cfg, *, allow_xacro: bool | None = None) -> CellSweepScenario:
        """The scenario for ``cfg``: its fields resolved against the base cell (cached).

        Parameters
        ----------
        cfg : SweepConfig
        allow_xacro : bool, optional
            Accept a base cell whose robot is a ``*.xacro`` file, expanded here once
            (it runs code from the file, confined): the runner's choice
            (``servocell sweep --allow-xacro``), never the sweep file's. Default: as
            this scenario was bound (``False`` for the unbound one).
        """
        if allow_xacro is None:
            allow_xacro = self.context is not None and self.context.allow_xacro
        return _bound(self, cfg.model_dump_json(), bool(allow_xacro))

    def expanded_xacro(self) -> dict[str, str]:
        """The URDF texts of the base cell's xacro robots, expanded when bound (by
        :func:`~servocell.robots.xacro_sandbox.expansion_key`); what a worker is
        handed so that it never expands them again."""
        return {} if self.context is None else dict(self.context.xacro)

    def check(self, cfg) -> None:
        """Validate ``cfg``: the base cell, the field paths and ranges, metrics, settings."""
        bound = self.bind(cfg)
        SweepScenario.check(bound, cfg)

    def preflight(self, cfg) -> None:
        """Chosen metric paths: checked against one run of the base cell, before any sample.

        The paths a stage reports depend on the cell (how many runs, which of them),
        so they are not declared; the base cell's run is what a sample runs, with the
        base values (the cost estimate counts it). A path it lacks is refused here
        (``metrics[i]``, with close matches) rather than failing every sample.
        """
        ctx = self.bind(cfg).context
        if ctx.metrics is None or ctx.checked:
            return
        try:
            row = _run_base(ctx)
        except Exception:  # the base cell does not run: the samples report why
            return
        ctx.names = ctx.names or list(row)
        try:
            _check_metrics(ctx, row)
        finally:
            ctx.metric_error = None  # the sweep does not run: nothing is left to fail
        ctx.checked = True

    def metric_names(self, cfg) -> list[str]:
        """The chosen ``metrics``, or every number of the stage."""
        ctx = self.context
        if ctx is None:
            return list(cfg.metrics or [])
        if ctx.metrics is not None:
            return list(ctx.metrics)
        if not ctx.names:  # no sample ran in this process: one run of the base cell
            try:
                ctx.names = list(_run_base(ctx))
            except Exception:  # reported by the samples themselves
                return []
        return list(ctx.names)

    def digest(self, cfg) -> str:
        """The sweep's digest with the base cell's tables: an edited cell file is
        another sweep (``--resume`` refuses to mix their samples)."""
        base = self.bind(cfg).context.base
        text = cfg.digest() + json.dumps(base, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()


def _bind_cfg(scenario: CellSweepScenario, cfg, allow_xacro: bool) -> CellSweepScenario:
    settings = scenario.parse_settings(cfg.settings)
    base, xacro = _read_base(settings, allow_xacro)
    fields = {}
    for where, paths in (("nominal", cfg.nominal), ("parameters", cfg.parameters)):
        for path in paths:
            fields[path] = cell_field(path, base, f"{where}.{path}")
    ctx = _Context(settings, base, fields, dict(cfg.nominal), cfg.metrics, allow_xacro, xacro)
    metrics = {m: f"{settings.stage} metric {m}" for m in cfg.metrics or []}
    return dataclasses.replace(
        scenario,
        parameters={k: f.spec for k, f in fields.items()},
        metrics=metrics,
        evaluate=functools.partial(_evaluate, ctx),
        cost=functools.partial(_cost, ctx),
        context=ctx,
    )


_BOUND: dict[str, CellSweepScenario] = {}


def _bound(scenario: CellSweepScenario, cfg_json: str, allow_xacro: bool) -> CellSweepScenario:
    from servocell.sweep.config import SweepConfig

    cfg = SweepConfig.model_validate_json(cfg_json)
    # keyed on the cell file's bytes too: an edited cell file is read again; and on
    # the runner's opt-in, which a sweep bound without it must not inherit
    key = cfg_json + str(allow_xacro)
    try:
        key += hashlib.sha256(Path(str(cfg.settings.get("cell"))).read_bytes()).hexdigest()
    except OSError:
        pass  # unreadable: _bind_cfg raises the field's error
    if key not in _BOUND:
        if len(_BOUND) > 8:
            _BOUND.clear()
        _BOUND[key] = _bind_cfg(scenario, cfg, allow_xacro)
    return _BOUND[key]


def sample_cells(cfg, indices: Sequence[int], *, allow_xacro: bool = False) -> list:
    """The cells of samples ``indices`` of a ``cell`` sweep (what each sample runs).

    ``allow_xacro``: as for :meth:`CellSweepScenario.bind`.

    Returns
    -------
    list
        A :class:`~servocell.cell.Cell` per sample, or the ``InputError`` that
        refused it.
    """
    from servocell.sweep.samplers import draw_parameters

    bound = CELL.bind(cfg, allow_xacro=allow_xacro)
    ctx = bound.context
    params, rngs = draw_parameters(cfg, bound.parameters, indices)
    swept = {k: v for k, v in params.items() if k in cfg.parameters}
    out = []
    for values, seed in _values_and_seeds(ctx, swept, rngs):
        try:
            out.append(_cell_of(ctx, values, seed))
        except InputError as err:
            out.append(err)
    return out


def _cost(ctx: _Context, cfg, chunk_size: int):
    from servocell.cost import Cost
    from servocell.userrun import run_cost

    n = min(cfg.runs, COST_SAMPLES)
    cells = sample_cells(cfg, range(n), allow_xacro=ctx.allow_xacro)
    # a sample's run draws no figures (scenarios_for(figures=False))
    costs = [run_cost(c, figures=False) for c in cells if not isinstance(c, InputError)]
    if not costs:  # every priced sample refused: price the base cell
        costs = [run_cost(_cell_of(ctx, {}, None), figures=False)]
    scale = cfg.runs / len(costs)
    # the base cell's run: the metric names (no ``metrics``) or the paths' check
    probe = costs[0].seconds
    batch = min(chunk_size, cfg.runs)
    return Cost(
        steps=scale * sum(c.steps for c in costs),
        seconds=scale * sum(c.seconds for c in costs) + probe,
        memory_bytes=max(c.memory_bytes for c in costs),
        drivers=f"{cfg.runs_text()} x one {ctx.settings.stage} run of the cell "
        f"({costs[0].drivers} steps; chunks of {batch})",
        memory_field="the cell's horizons",
    )


CELL = register_sweep(
    CellSweepScenario(
        name="cell",
        description="Any field of a cell file varied by its dotted path, one stage per sample",
        parameters={},
        metrics={},
        bool_metrics=frozenset(),
        default_metrics=(),
        settings=CellSweepSettings,
        evaluate=lambda settings, params, rngs: {},  # replaced when bound to a sweep
    )
)
