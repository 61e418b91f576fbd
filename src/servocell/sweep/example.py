"""The example uncertainty sweep, as a scenario, so ``make run`` puts it in the report.

It runs ``examples/camera_adjustment_sweep.toml`` (Monte Carlo over the SISO
camera-adjustment loop: uncertain bearing, joint disturbance, focal length and
damping) through :func:`servocell.sweep.run_sweep` into a scratch folder, and
reports its ``summary.json`` and figures. ``servocell sweep`` runs the same file
at any size, on local workers or a Dask cluster.
"""

from __future__ import annotations

import tempfile
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from servocell.scenarios.registry import ScenarioResult, register
from servocell.sweep import load_results, parse_sweep, run_sweep
from servocell.sweep.analysis import plot_distributions, plot_sensitivity

EXAMPLE = Path(__file__).resolve().parents[3] / "examples" / "camera_adjustment_sweep.toml"


def _example() -> dict[str, Any]:
    # the file is the single source of the sweep's definition; a missing file (an
    # install without the repository) leaves the scenario without parameters
    return tomllib.loads(EXAMPLE.read_text()) if EXAMPLE.exists() else {}


@register(
    "sweep-camera-adjustment",
    "Monte Carlo over the camera-adjustment loop (examples/camera_adjustment_sweep.toml)",
    {"sweep": _example(), "workers": 2},
    paper="Section 6 under uncertainty (our addition)",
)
def run(params: Mapping[str, Any]) -> ScenarioResult:
    """Run the example sweep and return its summary and figures."""
    cfg = parse_sweep(dict(params["sweep"]), default_name="sweep")
    with tempfile.TemporaryDirectory(prefix="servocell-sweep-") as tmp:
        report = run_sweep(cfg, tmp, workers=int(params["workers"]), figures=False)
        columns = load_results(tmp)
    figures = {"": plot_distributions(cfg, columns, report.summary)}
    sens = plot_sensitivity(cfg, report.summary)
    if sens is not None:
        figures["sensitivity"] = sens
    metrics = {**report.summary, "failed_chunks": len(report.failed_chunks)}
    return ScenarioResult(metrics, figures)
