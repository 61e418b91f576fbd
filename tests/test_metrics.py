"""Step-response figures against analytic responses."""

import numpy as np
import pytest

from servocell.metrics import step_metrics


def test_first_order_step_matches_analytic_times():
    tau = 0.1
    t = np.linspace(0.0, 2.0, 20001)
    y = 1.0 - np.exp(-t / tau)
    m = step_metrics(t, y, 1.0)
    assert m["overshoot_pct"] == 0.0
    assert m["rise_time_s"] == pytest.approx(tau * np.log(10.0), abs=1e-6)
    assert m["settling_time_s"] == pytest.approx(tau * np.log(50.0), abs=1e-6)
    assert m["settled"] and m["stable"]


def test_second_order_overshoot_matches_analytic():
    zeta, wn = 0.3, 10.0
    t = np.linspace(0.0, 5.0, 50001)
    wd = wn * np.sqrt(1 - zeta**2)
    y = 1 - np.exp(-zeta * wn * t) * (
        np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t)
    )
    m = step_metrics(t, 2.0 + 3.0 * y, 5.0)  # offset start, scaled distance
    expected = 100.0 * np.exp(-zeta * np.pi / np.sqrt(1 - zeta**2))
    assert m["overshoot_pct"] == pytest.approx(expected, rel=1e-5)


def test_unsettled_and_diverged_runs():
    t = np.linspace(0.0, 1.0, 101)
    m = step_metrics(t, 0.5 * t, 1.0)
    assert m["settling_time_s"] is None and not m["settled"] and m["stable"]
    y = np.exp(50 * t)
    y[-1] = np.inf
    bad = step_metrics(t, y, 1.0)
    assert bad["stable"] is False and bad["overshoot_pct"] is None


def test_negative_direction_step():
    t = np.linspace(0.0, 1.0, 10001)
    y = -(1.0 - np.exp(-t / 0.05))
    m = step_metrics(t, y, -1.0)
    assert m["overshoot_pct"] == 0.0
    assert m["rise_time_s"] == pytest.approx(0.05 * np.log(10.0), abs=1e-4)
