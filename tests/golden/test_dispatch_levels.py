"""Golden results hold at a second CPU dispatch level (issue 25).

``test_golden.py`` runs the scenarios at this machine's own level; here a child process
runs them again with numpy, OpenBLAS and glibc told to use the level below
(:func:`dispatch.level_below_native`: AVX2 on an AVX-512 machine), and each key must
stay within the golden tolerance, :data:`golden.KEY_TOLERANCES` included.
"""

import pytest

from golden.dispatch import LEVELS, level_below_native, metrics_at, probe_at
from golden.golden import KEY_TOLERANCES, _pattern, absolute_tolerance, differences, load

GOLDEN_METRICS = load()


def test_the_level_variables_take_effect():
    level = level_below_native()
    numpy_off, coretype, _ = LEVELS[level]
    seen = probe_at(level)
    assert seen["openblas_core"] == coretype
    assert not set(seen["numpy_targets"]) & set(numpy_off)


@pytest.mark.parametrize("ids", [sorted(GOLDEN_METRICS)], ids=["all"])
def test_golden_results_hold_at_the_level_below_this_cpu(ids):
    got = metrics_at(level_below_native(), ids)
    diff = [line for sid in ids for line in differences(GOLDEN_METRICS[sid], got[sid], sid)]
    assert not diff, f"{len(diff)} golden differences:\n" + "\n".join(diff[:40])


def _paths(value, path):
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _paths(v, f"{path}.{k}")
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _paths(v, f"{path}[{i}]")
    else:
        yield path


def test_each_key_tolerance_is_at_most_ten_times_its_measured_spread_and_used():
    every_path = [p for sid, m in GOLDEN_METRICS.items() for p in _paths(m, sid)]
    for scenario, key, atol, spread, reason in KEY_TOLERANCES:
        assert spread < atol <= 10 * spread, (scenario, key)
        assert reason
        pattern = _pattern(scenario, key)
        assert any(pattern.match(p) for p in every_path), f"{scenario}.{key} matches no key"


def test_a_key_tolerance_does_not_spill_onto_other_keys():
    assert absolute_tolerance("iso9283.table[2].AP_p_mm") == 2e-9
    assert absolute_tolerance("iso9283.table.AP_p_mm") == 1e-12  # not a list index
    assert absolute_tolerance("pipeline.iso9283.table[2].AP_p_mm") == 1e-12
    assert absolute_tolerance("fig11.final_error_mm") == 1e-12
    # beyond its own tolerance a key still differs
    assert differences(
        {"table": [{"AP_p_mm": 0.01}]}, {"table": [{"AP_p_mm": 0.01 + 3e-9}]}, "iso9283"
    )
    assert not differences(
        {"table": [{"AP_p_mm": 0.01}]}, {"table": [{"AP_p_mm": 0.01 + 1e-9}]}, "iso9283"
    )
