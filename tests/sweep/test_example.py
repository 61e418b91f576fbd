"""The example sweep as a report scenario: complete, reproducible, defined by its file."""

import tomllib

from servocell import (
    reproduce,  # noqa: F401  registers the sweep example
    scenarios,
)
from servocell.sweep.example import EXAMPLE


def test_example_sweep_runs_every_sample_and_is_reproducible():
    sc = scenarios.get("sweep-camera-adjustment")
    assert sc.params["sweep"] == tomllib.loads(EXAMPLE.read_text())
    first, second = sc(), sc(workers=1)
    n = sc.params["sweep"]["samples"]
    assert first.metrics["completed"] == n and first.metrics["failed_chunks"] == 0
    assert first.metrics == second.metrics  # independent of the number of workers
    lo, hi = first.metrics["failure_rate"]["ci95"]
    assert lo <= first.metrics["failure_rate"]["value"] <= hi
    assert "" in first.figures
