"""Run registered scenarios and write their figures and metrics into a folder."""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from servocell import scenarios
from servocell.config.record import write_parameter_record
from servocell.cores import usable_cores
from servocell.errors import InputError, ServocellError
from servocell.io import (
    OutputFileError,
    atomic_write_bytes,
    atomic_write_json,
    figure_png,
    merge_json,
    read_json_object,
    to_jsonable,
)
from servocell.manifest import (
    CONFIG_COPY,
    MANIFEST_NAME,
    copy_config,
    forget_entry,
    record_folder,
    record_scenario,
    reorder_scenarios,
    scenario_entry,
)
from servocell.report import write_report
from servocell.scenarios.registry import Scenario
from servocell.sim import codegen, engines
from servocell.sweep import example as sweep_example  # noqa: F401  registers the example sweep
from servocell.workers import stop_pool, survives_pickling, worker_init

#: Each scenario's last seconds, kept beside the compiled builds so that a run into a
#: new folder still starts the longest first. A scheduling hint only, never a result.
TIMINGS_NAME = "scenario-seconds.json"


def timings_path() -> Path:
    """The scheduling hint's file: ``<build cache>/scenario-seconds.json``."""
    return codegen.cache_dir() / TIMINGS_NAME


def last_seconds(out: Path) -> dict[str, float]:
    """Each scenario's last ``elapsed_s``: the folder's ``metrics.json``, else the hint.

    The hint is :func:`timings_path`, written after every scenario; an unreadable
    hint counts as none (it only orders the work).
    """
    try:
        hint = read_json_object(timings_path())
    except (OSError, OutputFileError):
        hint = {}
    seconds = {k: float(v) for k, v in hint.items() if isinstance(v, int | float)}
    for k, entry in read_json_object(out / "metrics.json").items():
        value = entry.get("elapsed_s") if isinstance(entry, dict) else None
        if isinstance(value, int | float):
            seconds[k] = float(value)
    return seconds


def _remember_seconds(scenario_id: str, elapsed: float) -> None:
    """Record the hint; a cache folder that cannot be written only loses the hint."""
    try:
        merge_json(timings_path(), scenario_id, round(elapsed, 3))
    except (OSError, OutputFileError):
        pass


def figure_path(out: Path, scenario_id: str, name: str) -> Path:
    """``<out>/<id>.png`` for the main figure, ``<out>/<id>-<name>.png`` otherwise."""
    return out / (f"{scenario_id}.png" if not name else f"{scenario_id}-{name}.png")


@dataclass(frozen=True)
class _Finished:
    """One finished scenario, ready to write: metrics (JSON-ready), PNGs, seconds, data files."""

    metrics: dict[str, Any]
    pngs: dict[str, bytes]
    elapsed: float
    files: dict[str, bytes] = field(default_factory=dict)


def _run_one(sc: Scenario) -> _Finished:
    """Run ``sc`` and render its figures (in this process)."""
    start = time.perf_counter()
    with engines.recording() as used:
        result = sc()
    elapsed = time.perf_counter() - start
    # validate before writing anything of this scenario: NaN never reaches a file
    metrics = to_jsonable(
        {**result.metrics, "elapsed_s": elapsed, "engine": engines.describe(used)}, sc.id
    )
    try:
        pngs = {name: figure_png(fig) for name, fig in result.figures.items()}
    finally:
        for fig in result.figures.values():
            plt.close(fig)
    return _Finished(metrics, pngs, elapsed, dict(result.files))


def resolve_jobs(jobs: int | str, n_scenarios: int) -> int:
    """Worker processes for ``n_scenarios``: ``jobs``, or one per usable core (``"auto"``,
    :func:`servocell.cores.usable_cores`).

    Never more than the scenarios; 1 (this process) where processes cannot be forked
    (the workers inherit the scenarios, which need not be picklable), and ``"auto"``
    forks on Linux only.

    Raises
    ------
    InputError
        ``jobs`` is neither a positive integer nor ``"auto"``.
    """
    if jobs == "auto":
        n = usable_cores()
    elif isinstance(jobs, int) and not isinstance(jobs, bool) and jobs >= 1:
        n = jobs
    else:
        raise InputError("jobs", "a positive integer or 'auto'", jobs)
    if "fork" not in mp.get_all_start_methods():
        return 1
    if jobs == "auto" and not sys.platform.startswith("linux"):
        return 1  # macOS lists fork but calls it unsafe with system frameworks loaded
    return max(1, min(int(n or 1), n_scenarios))


#: The scenarios a forked worker runs, by index (set before the pool forks).
_WORKER_SCENARIOS: Sequence[Scenario] = ()


def _run_indexed(i: int) -> _Finished:
    try:
        return _run_one(_WORKER_SCENARIOS[i])
    except SystemExit as exc:
        # stop_pool's SIGTERM, the task unwound (its clean-up ran): end the worker
        # now rather than back in the pool's loop
        os._exit(exc.code if isinstance(exc.code, int) else 1)
    except ServocellError as exc:
        if survives_pickling(exc):
            raise
        # its text reaches the parent, which reports it as any user-facing error
        raise ServocellError(f"{_WORKER_SCENARIOS[i].id}: {exc}") from None


def _run_parallel(
    chosen: Sequence[Scenario],
    n_jobs: int,
    out: Path,
    on_start: Callable[[str], None] | None,
    finished: Callable[[Scenario, _Finished], None],
) -> None:
    """Run ``chosen`` on ``n_jobs`` forked workers, longest first, ``finished`` as each ends.

    At most ``n_jobs`` are in flight, so ``on_start`` is called when a scenario
    starts, not when it is queued. The longest (by :func:`last_seconds`) start
    first, so the last to finish is a short one.
    """
    global _WORKER_SCENARIOS
    last = last_seconds(out)
    # stable: without timings, the given order
    queue = sorted(range(len(chosen)), key=lambda i: -last.get(chosen[i].id, 0.0))
    _WORKER_SCENARIOS = chosen
    pool = cf.ProcessPoolExecutor(
        max_workers=n_jobs,
        mp_context=mp.get_context("fork"),
        initializer=worker_init,
        # each worker's threads (compiled batches, Monte Carlo) get its share
        initargs=(True, max(1, usable_cores() // n_jobs)),
    )
    running: dict[cf.Future, int] = {}
    try:
        while queue or running:
            while queue and len(running) < n_jobs:
                i = queue.pop(0)
                if on_start:
                    on_start(chosen[i].id)
                running[pool.submit(_run_indexed, i)] = i
            done, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
            for fut in sorted(done, key=running.get):
                i = running[fut]
                try:
                    result = fut.result()
                except BrokenProcessPool:
                    ids = ", ".join(chosen[k].id for k in sorted(running.values()))
                    raise ServocellError(
                        f"a worker process died while running {ids} (out of memory, or "
                        "killed); run them with --jobs 1 (less memory at once) to see"
                    ) from None
                del running[fut]
                finished(chosen[i], result)
    except BaseException:  # Ctrl-C or a scenario's error: the others stop too
        stop_pool(pool)
        raise
    finally:
        _WORKER_SCENARIOS = ()
    pool.shutdown()


def restore_order(
    out: Path, ids: Sequence[str], metrics_before: list[str], manifest_before: list[str]
) -> None:
    """List ``ids`` in ``metrics.json`` and the manifest as a serial run would have.

    A serial run keeps the keys a folder had (in their place) and appends the new
    ones in the order run; parallel workers finish in another order.
    """

    def ordered(data: dict, before: list[str]) -> dict:
        keys = [k for k in before if k in data]
        keys += [k for k in ids if k in data and k not in keys]
        keys += [k for k in data if k not in keys]
        return {k: data[k] for k in keys}

    if not (out / "metrics.json").exists():  # nothing finished: nothing to order
        return
    metrics = read_json_object(out / "metrics.json")
    atomic_write_json(out / "metrics.json", ordered(metrics, metrics_before))
    reorder_scenarios(out, lambda entries: ordered(entries, manifest_before))


def forget_scenario(out: Path, scenario_id: str) -> None:
    """Remove ``scenario_id`` from ``metrics.json`` and the manifest, as far as possible.

    After its files failed to be written: the scenario did not finish in this folder.
    A removal that fails too (the disk is still full) is left as it is: the error
    that brought us here is the one to report.
    """
    try:
        metrics = read_json_object(out / "metrics.json")
        if metrics.pop(scenario_id, None) is not None:
            atomic_write_json(out / "metrics.json", metrics)
        forget_entry(out, scenario_id)
    except (OSError, OutputFileError):
        pass


def _source(sc: Scenario, cfg_record: dict | None) -> str:
    """``"config"`` (a stage of a user file), ``"registry"`` (a paper scenario) or ``"api"``."""
    if cfg_record is not None:
        return "config"
    registered = sc.id in scenarios.ids() and scenarios.get(sc.id) is sc
    return "registry" if registered else "api"


def reproduce(
    ids: Sequence[str] | None,
    out: Path | str,
    *,
    on_start: Callable[[str], None] | None = None,
    on_done: Callable[[str, float], None] | None = None,
    report: bool = True,
    jobs: int | str = 1,
) -> dict[str, Any]:
    """Run scenarios; write ``out/<id>*.png``, metrics.json, manifest.json and the report.

    Every id is checked before anything runs, so a typo writes nothing. Each
    scenario's figures are written atomically once it has finished, and then its
    entry in ``manifest.json`` (title, paper section, parameters, seeds, figure
    names; see ``servocell.manifest``) and last in ``metrics.json`` is merged in, so
    an interrupted run (``KeyboardInterrupt``) or a full disk
    (:class:`servocell.io.OutputWriteError`) keeps the finished ones and records
    nothing of the one being written (a re-run's old entries are removed). Once all
    have finished, ``out/report.html`` is rebuilt from the whole folder
    (``servocell.report.write_report``).

    Parameters
    ----------
    ids : sequence of str or None
        Scenario ids; ``None`` or empty runs them all, in registry order.
    out : path
        Output folder (created).
    on_start, on_done : callable, optional
        Called with the id before each scenario runs, and with the id and its
        seconds after its files are written (a progress display hooks in here).
    report : bool
        Write ``out/report.html`` at the end (default).
    jobs : int or "auto"
        Scenarios run at once, each in a worker process (see ``run_scenarios``).

    Returns
    -------
    dict
        The metrics written, by id.
    """
    chosen = [scenarios.get(i) for i in ids] if ids else scenarios.all_scenarios()
    return run_scenarios(chosen, out, on_start=on_start, on_done=on_done, report=report, jobs=jobs)


def run_scenarios(
    chosen: Sequence[Scenario],
    out: Path | str,
    *,
    on_start: Callable[[str], None] | None = None,
    on_done: Callable[[str, float], None] | None = None,
    report: bool = True,
    config: Path | str | None = None,
    jobs: int | str = 1,
) -> dict[str, Any]:
    """Run the given scenarios (registered or not) and write their outputs (see ``reproduce``).

    ``jobs`` runs that many scenarios at once, each in its own worker process
    (``"auto"``: one per usable core; see :func:`resolve_jobs`). The numbers and
    figures do not depend on it (every scenario draws from its own seeds; only the
    wall-clock keys differ); each scenario's files are written when it finishes,
    and once all have, ``metrics.json`` and the manifest list them in the order
    given, as a serial run would.

    ``config`` is the configuration file the scenarios come from (``servocell
    run``): it is copied (bytes) to ``out/config.toml``, the manifest records its
    name and SHA-256, says the folder is a ``user-cell`` one and marks the
    scenarios as ``source: "config"``; without it they are ``"registry"`` (registered paper
    scenarios) or ``"api"`` (built in Python and passed here).
    """
    n_jobs = resolve_jobs(jobs, len(chosen))  # a bad value writes nothing
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    # a corrupt file fails before anything runs
    read_json_object(out / "metrics.json")
    read_json_object(out / MANIFEST_NAME)
    # the file the stages come from, as it was when they ran (the copy's hash is the
    # recorded one), and what the folder is, before the first stage runs
    cfg_record = copy_config(out, config) if config is not None else None
    if config is not None:  # every parameter, for the report (which parses no cell file)
        write_parameter_record(out, (out / CONFIG_COPY).read_bytes(), CONFIG_COPY, config)
    record_folder(out, "user-cell" if cfg_record is not None else "reproduction", cfg_record)
    written: dict[str, Any] = {}

    def finished(sc: Scenario, done: _Finished) -> None:
        entry = scenario_entry(
            title=sc.title,
            paper=sc.paper,
            params=sc.params,
            figures=[figure_path(out, sc.id, name).name for name in done.pngs],
            source=_source(sc, cfg_record),
            config=cfg_record,
        )
        if isinstance(done.metrics.get("failed"), dict):  # a user stage kept its failure
            entry["failed"] = done.metrics["failed"]
        # its files first, the records that say it finished last: a write that fails
        # (a full disk) or a run killed in between leaves figures without an entry,
        # never an entry whose figures are missing
        try:
            for name, png in done.pngs.items():
                atomic_write_bytes(figure_path(out, sc.id, name), png)
            for name, data in done.files.items():
                atomic_write_bytes(out / f"{sc.id}-{name}", data)
            record_scenario(out, sc.id, entry)
            merge_json(out / "metrics.json", sc.id, done.metrics)
        except BaseException:  # a full disk, or Ctrl-C between two files
            forget_scenario(out, sc.id)  # a re-run's old records would claim these figures
            raise
        written[sc.id] = done.metrics
        _remember_seconds(sc.id, done.elapsed)
        if on_done:
            on_done(sc.id, done.elapsed)

    if n_jobs == 1:
        for sc in chosen:
            if on_start:
                on_start(sc.id)
            finished(sc, _run_one(sc))
    else:
        before = (
            list(read_json_object(out / "metrics.json")),
            list(read_json_object(out / MANIFEST_NAME).get("scenarios") or {}),
        )
        try:
            _run_parallel(chosen, n_jobs, out, on_start, finished)
        finally:  # also after an error or Ctrl-C: the finished ones in the given order
            restore_order(out, [sc.id for sc in chosen], *before)
    if report:
        write_report(out)
    return written
