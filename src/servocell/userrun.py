"""Run a user's cell (``servocell run CELL.toml --out DIR``).

Each stage of the :class:`~servocell.cell.Cell` becomes an unregistered
:class:`~servocell.scenarios.registry.Scenario` built from the same run functions
as the paper's scenarios, on what :func:`servocell.scenarios.cell_stages.stage_spec`
builds from the cell (the 6-DOF stages on :func:`servocell.pipeline.scene.cell_scene`), so
the outputs (figures, ``metrics.json`` under ``<name>-<stage>``, the report) have the
same shape. Every stage runs on its typed spec (:data:`servocell.cell.stage_specs.STAGE_SPECS`):
it records the spec's :meth:`~servocell.cell.specs.StageSpec.as_record` as its
parameters and runs on the spec rebuilt from them.
:func:`preflight` runs every check that needs the models before any stage runs or
anything is written, the reach of every pose a 6-DOF stage solves for included.

A stage that fails while running (an error the checks could not foresee) becomes
that stage's result, ``metrics["failed"]`` (:func:`failure_record`): the other stages,
their figures and the report are kept, and ``servocell run`` exits
:data:`STAGE_FAILED_EXIT`. Each stage also writes ``<id>-fields.json``
(:func:`fields_record`): the cell fields it read and its robots' names, for the report.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Iterable, Mapping
from types import MappingProxyType
from typing import Any

from servocell.cell import Cell
from servocell.cell.stage_specs import STAGE_SPECS
from servocell.cost import DEFAULT_MAX_HOURS, Cost, check_cost
from servocell.errors import InputError, ServocellError
from servocell.pipeline.scene import cell_scene
from servocell.preflight import SISO_STAGES, SIX_DOF_STAGES, load_robot, preflight
from servocell.scenarios import (
    camera_adjustment,
    iso9283,
    joint_loop_robot,
    pipeline,
    tool_manipulation,
)
from servocell.scenarios.cell_stages import UNUSED, stage_params, stage_spec
from servocell.scenarios.registry import Scenario

#: The exit code of ``servocell run`` when a stage failed and the others were kept
#: (2: bad input refused before anything ran; 1: the environment, a full disk).
STAGE_FAILED_EXIT = 3
#: Each stage's record of the cell fields it read, written as ``<id>-fields.json``.
FIELDS_FILE = "fields.json"

#: The end of a stage's horizon whose error RMS the report holds against the goal.
TAIL_FRACTION = 0.2
#: The robot sections a stage reads, when it reads their model.
_ROBOTS = ("camera_robot", "tool_robot")


def _unused(stage: str, cell: Cell) -> dict[str, str]:
    """``UNUSED[stage]``, less what a SISO stage over the real joint reads of its robot."""
    out = dict(UNUSED[stage])
    if stage in SISO_STAGES and getattr(cell, stage).inner_loop == "joint":
        robot = "camera_robot" if stage == "camera_adjustment" else "tool_robot"
        # the specs' inner_* fields: the robot's model, flange, payload, limits (and the
        # camera robot's home) and the link mass error
        out.pop(robot, None)
        out.pop("disturbances", None)
        for f in dataclasses.fields(type(getattr(cell, robot))):
            if f.name not in ("model", "payload_kg", "joint_limits_rad", "home_rad"):
                out[f"{robot}.{f.name}"] = "the SISO joint loop turns one joint of the arm"
        for f in dataclasses.fields(type(cell.disturbances)):
            if f.name != "link_mass_error":
                out[f"disturbances.{f.name}"] = UNUSED[stage]["disturbances"]
    return out


def _robot_name(cell: Cell, which: str) -> str:
    """The name of the cell's ``which`` (``"camera"``, ``"tool"``) robot, as it loads."""
    return str(load_robot(cell, which).name)


def fields_record(
    cell: Cell, stage: str, robot_name: Callable[[str], str] | None = None
) -> dict[str, Any]:
    """What ``stage`` reads of the cell, for the report (``<id>-fields.json``).

    Keys: ``stage``; ``read`` (the file paths of the fields the stage reads, schema
    order); ``unused`` (file path to the reason, from
    :data:`servocell.scenarios.cell_stages.UNUSED`);
    ``robots`` (per robot section the stage reads: the robot's ``name``, its URDF's
    ``<robot name=...>`` or its table's name, and its ``source``, the model as the
    cell names it). ``robot_name("camera" | "tool")``: the loaded robot's name (default:
    loads it; :func:`scenarios_for` loads each robot once for all its stages).
    """
    from servocell.config.fields import fields

    if robot_name is None:
        robot_name = functools.partial(_robot_name, cell)

    unused = _unused(stage, cell)
    read, skipped = [], {}
    for f in fields():
        section = f.cell_path.partition(".")[0]
        why = unused.get(f.cell_path, unused.get(section) if "." in f.cell_path else None)
        if why is None:
            read.append(f.path)
        else:
            skipped[f.path] = why
    robots = {}
    for which in _ROBOTS:
        if f"{which}.model" in read:
            robots[which] = {
                "name": robot_name(which.removesuffix("_robot")),
                "source": str(getattr(cell, which).model),
            }
    return {
        "stage": stage,
        "read": read,
        "unused": skipped,
        "robots": robots,
    }


def failure_record(exc: BaseException, stage: str) -> dict[str, Any]:
    """A stage's failure as data: the exception's type and message (never a traceback).

    A servocell error (bad input the up-front checks could not see, a pose the
    stage cannot reach) keeps its field; any other exception is unexpected and says so.
    """
    expected = isinstance(exc, ServocellError)
    message = str(exc) if expected else f"unexpected {type(exc).__name__}: {exc}"
    return {
        "stage": stage,
        "type": type(exc).__name__,
        "message": message or type(exc).__name__,
        "field": getattr(exc, "field", None) if isinstance(exc, InputError) else None,
        "unexpected": not expected,
    }


def _kept_on_failure(run: Callable, sid: str, stage: str, record: Mapping[str, Any]):
    """``run`` whose exception becomes the stage's result (``metrics["failed"]``).

    So the other stages' results, figures and the report are kept (issue 27, item 5).
    Metrics that cannot be stored (NaN) are such a failure too, found here rather
    than when the folder is written. ``KeyboardInterrupt`` (not an ``Exception``)
    still ends the run. Every result carries ``record`` as ``<id>-fields.json``.
    """
    import json

    import matplotlib.pyplot as plt

    from servocell.io import to_jsonable
    from servocell.scenarios.registry import ScenarioResult

    def guarded(p: Mapping[str, Any]):
        before = set(plt.get_fignums())
        try:
            result = run(p)
            to_jsonable(result.metrics, sid)
        except Exception as exc:  # any failure is the stage's: recorded, the run goes on
            for num in set(plt.get_fignums()) - before:  # the failed stage's figures
                plt.close(num)
            result = ScenarioResult({"failed": failure_record(exc, stage)})
        result.files[FIELDS_FILE] = json.dumps(record, indent=1).encode()
        return result

    return guarded


def failed_stages(metrics: Mapping[str, Any], ids: Iterable[str]) -> dict[str, str]:
    """The failure message of each of ``ids`` whose metrics record a failure."""
    out = {}
    for sid in ids:
        entry = metrics.get(sid)
        failed = entry.get("failed") if isinstance(entry, Mapping) else None
        if isinstance(failed, Mapping):
            out[sid] = str(failed.get("message", "failed"))
    return out


def _runner(stage: str, sid: str, cell: Cell, scene: Callable[[], Any], figures: bool = True):
    spec_type = STAGE_SPECS[stage]

    def run(params: Mapping[str, Any]):
        spec = spec_type.from_mapping(params)  # the recorded parameters are the spec's record
        if stage == "pipeline":
            return pipeline.run_on(
                spec,
                scene(),
                cell_name=cell.name,
                tail_fraction=TAIL_FRACTION,
                replay=figures,
                figures=figures,
            )
        if stage == "iso9283":
            return iso9283.run_on(spec, scene(), cell_name=cell.name, replay=figures)
        if stage == "vs_6dof":
            from servocell.scenarios import vs_6dof

            return vs_6dof.compare_laws(spec, scene=scene(), replay=figures)
        if stage == "camera_adjustment":
            return camera_adjustment.run_case(spec, sid)
        if stage == "tool_manipulation":
            return tool_manipulation.run_tool(spec, sid)
        return joint_loop_robot.run_joint_loop(spec)

    if figures and stage == next((s for s in cell.stages if s in SIX_DOF_STAGES), None):
        from servocell.pipeline.layout_figure import with_layout  # the first 6-DOF stage draws it

        return with_layout(run, scene)
    return run


def scenarios_for(cell: Cell, *, figures: bool = True) -> list[Scenario]:
    """The stages of a cell as scenarios with ids ``<name>-<stage>``.

    ``figures=False`` (a sweep, which keeps numbers only): the 6-DOF stages draw no
    figures, no layout and no 3-D replay (the pipeline's are three quarters of its
    run); the metrics are the same. The SISO stages draw theirs either way.
    """
    # one 6-DOF scene (robots loaded once) for every stage that needs it, built on first use
    scene = functools.cache(lambda: cell_scene(cell))
    names = functools.cache(functools.partial(_robot_name, cell))  # each robot loaded once
    out = []
    for stage in cell.stages:
        sid = f"{cell.name}-{stage.replace('_', '-')}"
        params = MappingProxyType(stage_params(cell, stage))
        run = _kept_on_failure(
            _runner(stage, sid, cell, scene, figures),
            sid,
            stage,
            fields_record(cell, stage, names),
        )
        out.append(Scenario(sid, f"{cell.name}: {stage.replace('_', ' ')}", params, run))
    return out


def checked_scenarios(cell: Cell, max_hours: float = DEFAULT_MAX_HOURS) -> list[Scenario]:
    """:func:`scenarios_for` after :func:`preflight` and the cost cap (nothing is run).

    Raises
    ------
    ConfigError
        A field the stages cannot run with.
    InputError
        ``--max-hours`` (or the memory): the estimate of :func:`run_cost` is over the cap.
    """
    preflight(cell)
    check_cost(run_cost(cell), max_hours)
    return scenarios_for(cell)


# CPU seconds per integration step of one simulation of B runs, c0 + c1 B, from the
# default stages timed warm (builds cached) on a shared 2-core machine at load 1.3-1.9,
# after the simulator took its inputs once per grid (2026-12-25): joint loop 0.53 s for
# 39,200 steps; camera adjustment 0.34 s for 20,000 steps of 9-41 runs; tool 0.50 s for
# 10,000 of 9-12 runs; pipeline 0.27 s for 6,000 (stage 1's pictures included; its
# figures and replay apart, in _FIGURES_S). A first run also pays each new diagram's C
# build (30-60 s with an empty cache), which the estimate leaves out.
# What a simulation costs besides its steps (its diagram built, its compiled build
# loaded, its metrics and figure): about 0.05 s each, measured as the warm run of the
# camera adjustment minus its steps' share (3 simulations: 0.26 s against 0.094 s for
# a 1 s horizon of 4 runs, 0.34 s against 0.22 s for the default stage)
_SIMULATION_SETUP_S = 0.05

_STEP_COST = {
    "joint_loop": (1.5e-5, 0.0),
    "camera_adjustment": (1.1e-5, 2e-7),
    "tool_manipulation": (4.4e-5, 5e-7),
    # pipeline: 0.27 s CPU for its 6,000 steps with no figures (a sweep's run, warm)
    "pipeline": (5e-5, 0.0),
    # vs-6dof: two numpy simulations of 24 runs (5.8 s for 2 x 2500 steps with no figures)
    "vs_6dof": (1.8e-4, 4.3e-5),
    # iso9283: 300 stage-3 runs of 1,500 steps in 1.6 s, 30 in 0.23 s (compiled, warm)
    "iso9283": (1.5e-4, 4e-6),
}


# A SISO stage over the real joint (inner_loop = "joint"): the 6-DOF robot's dynamics in
# every run, compiled. Warm, per step of B runs 9e-6 + 2e-6 B s more than T_in (41 runs
# of 6,000 steps: 0.53 s vs 0.03 s, one process, alternating); each of the stage's
# diagrams is a C build the first time (cold cache: 11-50 s more for a whole stage,
# measured on the shared 2-core machine)
_JOINT_RUN_STEP_S = 2.5e-6

# CPU seconds a `servocell run` adds for a 6-DOF stage's figures, layout and 3-D replay,
# which a sweep's run draws none of (paper cell, warm, 2026-12-25 on the shared machine:
# pipeline 1.37 s with them against 0.27 s without; vs-6dof 10.0 s against 5.8 s;
# iso9283 10.0 s either way)
_FIGURES_S = {"pipeline": 1.2, "vs_6dof": 4.5}
_JOINT_BUILD_S = 30.0


def _simulations(cell: Cell, stage: str) -> list[tuple[float, int]]:
    """(integration steps, batch) of each simulation a stage runs."""
    if stage == "joint_loop":
        j = stage_spec(cell, stage)
        horizons = [j.horizon_s, j.horizon_s, j.quintic_horizon_s]
        horizons += [j.saturated_horizon_s] * 2
        return [(h / j.dt_s, 1) for h in horizons]
    if stage == "camera_adjustment":
        c = stage_spec(cell, stage)
        dt, n = c.dt_s, len(c.zetas) + len(c.zeta_sweep)
        noise = len(c.noise_study_frames) * len(c.noise_zetas)
        return [(c.horizon_s / dt, n)] * 2 + [(c.noise_horizon_s / dt, noise)]
    if stage == "tool_manipulation":
        t = stage_spec(cell, stage)
        runs = len(t.zetas) * len(t.controllers)
        noise = len(t.noise_study_frames) * len(t.controllers)
        return [(t.horizon_s / t.dt_s, runs), (t.noise_horizon_s / t.dt_s, noise)]
    if stage == "vs_6dof":
        v = stage_spec(cell, stage)
        return [(v.horizon_s / v.dt_s, 24)] * 2
    rate = cell.camera.frame_rate_hz
    dt = (1.0 / rate) / max(1, math.ceil((1.0 / rate) / 1e-3 - 1e-9))  # cascade.time_grid
    spec = stage_spec(cell, stage)
    if stage == "iso9283":
        runs = spec.cells * spec.cycles
        # stage 2 for all cells, then one stage-3 batch per pose (move about 0.5 s)
        return [(spec.stage2_horizon_s / dt, spec.cells)] + [
            ((spec.stage3_settle_s + 0.6) / dt, runs)
        ] * 5
    return [(spec.stage2_horizon_s / dt, 1), ((spec.stage3_settle_s + 2.0) / dt, 1)]


def run_cost(cell: Cell, *, figures: bool = True) -> Cost:
    """Estimated CPU time and largest recording of a configuration's stages.

    Steps x runs of every simulation at a per-step cost calibrated on the default
    stages (:data:`_STEP_COST`), plus the 6-DOF stages' figures when ``figures``
    (:data:`_FIGURES_S`; a sweep's runs, :func:`scenarios_for` with ``figures=False``,
    draw none); memory: each simulation's output points (1 ms apart) x runs x 64 bytes.
    """
    steps = seconds = memory = 0.0
    parts = []
    for stage in cell.stages:
        c0, c1 = _STEP_COST[stage]
        sims = _simulations(cell, stage)
        n = sum(k * b for k, b in sims)
        steps += n
        seconds += sum(k * (c0 + c1 * b) + _SIMULATION_SETUP_S for k, b in sims)
        if figures:
            seconds += _FIGURES_S.get(stage, 0.0)
        if stage in SISO_STAGES and getattr(cell, stage).inner_loop == "joint":
            seconds += n * _JOINT_RUN_STEP_S + _JOINT_BUILD_S
        memory = max([memory] + [k * b * 64.0 for k, b in sims])
        parts.append(f"{stage} {n:.3g}")
    return Cost(steps, seconds, memory, ", ".join(parts), "stages")
