"""Run registered scenarios and write their figures and metrics into a folder."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from servocell import scenarios
from servocell.io import (
    atomic_write_bytes,
    figure_png,
    merge_json,
    read_json_object,
    to_jsonable,
)
from servocell.manifest import (
    MANIFEST_NAME,
    copy_config,
    record_folder,
    record_scenario,
    scenario_entry,
)
from servocell.report import write_report
from servocell.scenarios.registry import Scenario
from servocell.sim import engines


def figure_path(out: Path, scenario_id: str, name: str) -> Path:
    """``<out>/<id>.png`` for the main figure, ``<out>/<id>-<name>.png`` otherwise."""
    return out / (f"{scenario_id}.png" if not name else f"{scenario_id}-{name}.png")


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
) -> dict[str, Any]:
    """Run scenarios; write ``out/<id>*.png``, metrics.json, manifest.json and the report.

    Every id is checked before anything runs, so a typo writes nothing. Each
    scenario's files are written atomically once it has finished, and its entry in
    ``metrics.json`` and in ``manifest.json`` (title, paper section, parameters,
    seeds, figure names; see ``servocell.manifest``) is merged in, so an
    interrupted run (``KeyboardInterrupt``)
    keeps the finished ones and writes nothing of the interrupted one. Once all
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

    Returns
    -------
    dict
        The metrics written, by id.
    """
    chosen = [scenarios.get(i) for i in ids] if ids else scenarios.all_scenarios()
    return run_scenarios(chosen, out, on_start=on_start, on_done=on_done, report=report)


def run_scenarios(
    chosen: Sequence[Scenario],
    out: Path | str,
    *,
    on_start: Callable[[str], None] | None = None,
    on_done: Callable[[str, float], None] | None = None,
    report: bool = True,
    config: Path | str | None = None,
) -> dict[str, Any]:
    """Run the given scenarios (registered or not) and write their outputs (see ``reproduce``).

    ``config`` is the configuration file the scenarios come from (``servocell
    run``): it is copied (bytes) to ``out/config.toml``, the manifest records its
    name and SHA-256, says the folder is a ``user-cell`` one and marks the
    scenarios as ``source: "config"``; without it they are ``"registry"`` (registered paper
    scenarios) or ``"api"`` (built in Python and passed here).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    # a corrupt file fails before anything runs
    read_json_object(out / "metrics.json")
    read_json_object(out / MANIFEST_NAME)
    # the file the stages come from, as it was when they ran (the copy's hash is the
    # recorded one), and what the folder is, before the first stage runs
    cfg_record = copy_config(out, config) if config is not None else None
    record_folder(out, "user-cell" if cfg_record is not None else "reproduction", cfg_record)
    written: dict[str, Any] = {}
    for sc in chosen:
        if on_start:
            on_start(sc.id)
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
        # the entry first, then its figures: a run killed in between leaves an entry
        # whose figures are missing, never a figure without its entry
        merge_json(out / "metrics.json", sc.id, metrics)
        entry = scenario_entry(
            title=sc.title,
            paper=sc.paper,
            params=sc.params,
            figures=[figure_path(out, sc.id, name).name for name in result.figures],
            source=_source(sc, cfg_record),
            config=cfg_record,
        )
        record_scenario(out, sc.id, entry)
        for name, png in pngs.items():
            atomic_write_bytes(figure_path(out, sc.id, name), png)
        written[sc.id] = metrics
        if on_done:
            on_done(sc.id, elapsed)
    if report:
        write_report(out)
    return written
