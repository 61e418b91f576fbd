"""Suite-wide fixtures."""

import matplotlib

matplotlib.use("Agg")  # headless machine: never open a window

import matplotlib.pyplot as plt
import pytest


@pytest.fixture(autouse=True)
def _close_figures():
    """Scenario results carry matplotlib figures; free them after every test."""
    yield
    plt.close("all")
