"""The sweep's figures (servocell.sweep.analysis)."""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes

from servocell.io import figure_png
from servocell.sweep import parse_sweep
from servocell.sweep.analysis import plot_distributions
from sweep.conftest import SMALL


def _inputs():
    rng = np.random.default_rng(7)
    n = 500
    columns = {
        "final_error_m": rng.normal(0.0, 2e-6, n),
        "settling_time_s": np.where(rng.random(n) < 0.05, np.nan, rng.gamma(4.0, 0.1, n)),
        "overshoot_pct": np.abs(rng.normal(0.0, 3.0, n)),
    }
    summary = {"completed": n, "failure_rate": {"value": 0.05, "ci95": [0.03, 0.07]}}
    return parse_sweep(dict(SMALL), default_name="sweep"), columns, summary


def test_histograms_are_pixel_for_pixel_matplotlibs_hist_bars(monkeypatch):
    """The histograms, drawn as one filled outline per panel, give the PNG bytes of
    matplotlib's ``hist`` (one bar per bin) on the same counts and edges."""
    import matplotlib.pyplot as plt

    cfg, columns, summary = _inputs()
    fig = plot_distributions(cfg, columns, summary)
    got = figure_png(fig)
    drawn = [p for a in fig.axes for p in a.patches if type(p).__name__ == "StepPatch"]
    assert len(drawn) == 3  # one patch per histogram, not one per bin
    plt.close(fig)

    def as_hist_bars(self, values, edges, *, fill, color):
        assert fill
        return self.hist(edges[:-1], bins=edges, weights=values, color=color)

    monkeypatch.setattr(Axes, "stairs", as_hist_bars)
    fig = plot_distributions(cfg, columns, summary)
    bars = sum(len(a.patches) for a in fig.axes)
    assert bars > 3 * 20
    assert figure_png(fig) == got
    plt.close(fig)
