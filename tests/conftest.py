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


_SCENARIO_RESULTS: dict = {}


@pytest.fixture(scope="session")
def scenario_result():
    """Run a registered scenario with its default parameters once per test session.

    Tests that only read a scenario's default results share one run (the golden
    comparison and the claims tests read the same numbers).
    """
    from servocell import scenarios

    def run(scenario_id: str):
        if scenario_id not in _SCENARIO_RESULTS:
            _SCENARIO_RESULTS[scenario_id] = scenarios.get(scenario_id)()
        return _SCENARIO_RESULTS[scenario_id]

    return run


@pytest.fixture(autouse=True, scope="session")
def _fresh_compile_cache(tmp_path_factory):
    """Compiled diagrams build into a fresh temporary cache, never the user's."""
    import os

    old = os.environ.get("SERVOCELL_CACHE")
    os.environ["SERVOCELL_CACHE"] = str(tmp_path_factory.mktemp("servocell-cache"))
    yield
    if old is None:
        os.environ.pop("SERVOCELL_CACHE", None)
    else:
        os.environ["SERVOCELL_CACHE"] = old


@pytest.fixture(scope="module")
def interpreter_without_layout():
    """For a module: no C compiler (compiled diagrams fall back to CasADi's interpreter,
    the same results without the 2-6 s builds) and figures skip their layout pass (for
    modules that check metrics only). Use with ``pytest.mark.usefixtures``."""
    import matplotlib.figure

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CC", "/nonexistent/cc")
        mp.setattr(matplotlib.figure.Figure, "tight_layout", lambda self, *a, **k: None)
        yield
