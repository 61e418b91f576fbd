"""Shared figure helpers (Agg backend: the machine is headless)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from servocell.io import use_shared_mathtext

#: One colour per joint / run, in order.
COLORS = plt.rcParams["axes.prop_cycle"].by_key()["color"]
#: Markers and line styles of the passes through :data:`COLORS` (:func:`line_format`).
_PASSES = ("o-", "s--", "^:", "d-.")


def line_format(i: int) -> tuple[str, str]:
    """``(format, colour)`` of the i-th line of a figure, every one distinct.

    The first ``len(COLORS)`` lines are ``"o-"`` in the colour cycle (as the
    figures always drew them); later ones go round the colours again with another
    marker and line style, so up to 4 x 10 lines stay distinct (a noise study
    compares up to 20 frame counts).
    """
    fmt = _PASSES[(i // len(COLORS)) % len(_PASSES)]
    return fmt, COLORS[i % len(COLORS)]


def figure(rows: int, cols: int = 1, *, width: float = 7.5, height: float = 2.6):
    """A new figure with a grid of axes; returns ``(fig, axes)`` with axes flattened."""
    fig, axes = plt.subplots(rows, cols, figsize=(width, height * rows), squeeze=False)
    use_shared_mathtext(fig)  # its tight_layout parses no $10^k$ label a figure before did
    return fig, axes.ravel()
