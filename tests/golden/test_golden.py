"""Every registered scenario still gives the golden results of ``make run``."""

import pytest

from golden.golden import differences, load, strip_wall_clock
from servocell import (
    reproduce,  # noqa: F401  registers the example sweep
    scenarios,
)
from servocell.io import to_jsonable

GOLDEN = load()


def test_every_registered_scenario_has_golden_results():
    assert sorted(GOLDEN) == sorted(scenarios.ids())


@pytest.mark.parametrize("scenario_id", sorted(GOLDEN))
def test_scenario_reproduces_its_golden_metrics(scenario_id, scenario_result):
    got = strip_wall_clock(to_jsonable(scenario_result(scenario_id).metrics, scenario_id))
    diff = differences(GOLDEN[scenario_id], got, scenario_id)
    assert not diff, f"{len(diff)} golden differences:\n" + "\n".join(diff[:40])


def test_the_comparison_can_fail():
    golden = {"a": 1.0, "b": [True, 2], "c": None}
    assert not differences(golden, {"a": 1.0 + 1e-12, "b": [True, 2], "c": None})
    assert differences(golden, {"a": 1.0 + 1e-8, "b": [True, 2], "c": None})
    assert differences(golden, {"a": 1.0, "b": [1, 2], "c": None})  # True is not 1
    assert differences(golden, {"a": 1.0, "b": [True, 3], "c": None})
    assert differences(golden, {"a": 1.0, "b": [True, 2], "c": 0.0})
    assert differences(golden, {"a": 1.0, "b": [True, 2]})
