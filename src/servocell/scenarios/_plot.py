"""Shared figure helpers (Agg backend: the machine is headless)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from servocell.io import use_shared_mathtext

#: One colour per joint / run, in order.
COLORS = plt.rcParams["axes.prop_cycle"].by_key()["color"]


def figure(rows: int, cols: int = 1, *, width: float = 7.5, height: float = 2.6):
    """A new figure with a grid of axes; returns ``(fig, axes)`` with axes flattened."""
    fig, axes = plt.subplots(rows, cols, figsize=(width, height * rows), squeeze=False)
    use_shared_mathtext(fig)  # its tight_layout parses no $10^k$ label a figure before did
    return fig, axes.ravel()
