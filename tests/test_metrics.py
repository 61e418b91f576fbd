"""Step-response figures against analytic responses."""

import control as ct
import numpy as np
import pytest

from servocell.errors import InputError
from servocell.metrics import run_step_figures, step_metrics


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


def _reference(t, y, target, band=0.02):
    """The definitions sample by sample, in plain Python: an independent check."""
    if not all(np.isfinite(v) for v in y):
        return dict.fromkeys(_FIG, None) | {"settled": False, "stable": False}
    distance = target - y[0]
    final = float(y[-1] - target)
    if distance == 0.0:
        return {
            "overshoot_pct": 0.0,
            "rise_time_s": 0.0,
            "settling_time_s": 0.0,
            "final_error": final,
            "settled": True,
            "stable": True,
        }
    p = [(v - y[0]) / distance for v in y]

    def cross(x, i, level):  # linear between samples i and i + 1
        w = 0.0 if x[i + 1] == x[i] else min(1.0, max(0.0, (level - x[i]) / (x[i + 1] - x[i])))
        return t[i] + w * (t[i + 1] - t[i]) - t[0]

    rise = None
    for i, v in enumerate(p):
        if v >= 0.9:
            rise = 0.0 if i == 0 else cross(p, i - 1, 0.9)
            break
    dev = [abs(v - 1.0) for v in p]
    out = [i for i, d in enumerate(dev) if d > band]
    if not out:
        settling = 0.0
    elif out[-1] == len(t) - 1:
        settling = None
    else:
        settling = cross(dev, out[-1], band)
    return {
        "overshoot_pct": max(0.0, max(p) - 1.0) * 100.0,
        "rise_time_s": rise,
        "settling_time_s": settling,
        "final_error": final,
        "settled": settling is not None,
        "stable": True,
    }


_FIG = ("overshoot_pct", "rise_time_s", "settling_time_s", "final_error")


def _random_responses(rng, t, n):
    """Second-order steps (some too slow to settle), plus flat, zero-distance, unstable rows."""
    y0 = rng.uniform(-2, 2, n)
    target = rng.uniform(-2, 2, n)
    zeta = rng.uniform(0.1, 1.5, n)
    wn = rng.uniform(0.5, 30.0, n)  # wn < ~2 rad/s: not settled in 2 s
    y = np.empty((n, t.size))
    for b in range(n):
        z, w = zeta[b], wn[b]
        if z < 1:
            wd = w * np.sqrt(1 - z**2)
            s = 1 - np.exp(-z * w * t) * (np.cos(wd * t) + z / np.sqrt(1 - z**2) * np.sin(wd * t))
        else:
            s = 1 - np.exp(-w * t) * (1 + w * t)  # critically damped shape
        y[b] = y0[b] + (target[b] - y0[b]) * (s + rng.normal(0, 1e-3, t.size) * (b % 3 == 0))
    extra = np.vstack(
        [
            np.full(t.size, 0.7),  # zero distance, flat
            0.7 + 0.3 * np.sin(5 * t),  # zero distance, moving (figures are 0 by definition)
            np.where(t > 1.0, np.inf, 1.0),  # unstable
            np.full(t.size, np.nan),  # unstable from the start
            -0.5 * t,  # moving away: never risen, not settled
        ]
    )
    return np.vstack([y, extra]), np.concatenate([target, [0.7, 0.7, 2.0, 1.0, 1.0]])


def test_batched_single_and_reference_agree_on_random_responses():
    rng = np.random.default_rng(14)
    t = np.sort(np.concatenate([[0.0, 2.0], rng.uniform(0.0, 2.0, 398)]))  # uneven samples
    y, target = _random_responses(rng, t, 40)
    m = step_metrics(t, y, target)
    assert m["settled"].dtype == bool and m["stable"].dtype == bool
    seen = {"not_settled": 0, "unstable": 0, "never_risen": 0}
    for b in range(y.shape[0]):
        single = step_metrics(t, y[b], target[b])
        ref = _reference(t, y[b], target[b])
        for key in _FIG:
            v = m[key][b]
            if ref[key] is None:
                assert np.isnan(v) and single[key] is None, (b, key)
            else:
                assert v == single[key], (b, key)  # the single run is the batch of one row
                assert v == pytest.approx(ref[key], rel=1e-12, abs=1e-12), (b, key)
        for key in ("settled", "stable"):
            assert bool(m[key][b]) == single[key] == ref[key], (b, key)
        seen["not_settled"] += ref["stable"] and not ref["settled"]
        seen["unstable"] += not ref["stable"]
        seen["never_risen"] += ref["stable"] and ref["rise_time_s"] is None
    # the sample covers the cases it is meant to
    assert seen["not_settled"] >= 3 and seen["unstable"] == 2 and seen["never_risen"] >= 1
    assert np.sum(m["settled"]) >= 20


def test_one_target_for_a_batch_and_a_single_sample():
    t = np.linspace(0.0, 1.0, 101)
    y = np.vstack([1.0 - np.exp(-t / 0.1), 1.0 - np.exp(-t / 0.2)])
    both = step_metrics(t, y, 1.0)
    np.testing.assert_array_equal(
        both["rise_time_s"], step_metrics(t, y, [1.0, 1.0])["rise_time_s"]
    )
    assert both["rise_time_s"][1] == pytest.approx(2 * both["rise_time_s"][0], rel=1e-3)
    one = step_metrics([0.0], [0.0], 1.0)
    assert one["rise_time_s"] is None and one["settled"] is False and one["stable"]


def test_bad_input_is_an_input_error():
    t = np.linspace(0.0, 1.0, 11)
    with pytest.raises(InputError, match="y: expected an array of shape"):
        step_metrics(t, np.zeros((2, 10)), 0.0)
    with pytest.raises(InputError, match=r"target: expected a number or an array of shape \(2,\)"):
        step_metrics(t, np.zeros((2, 11)), [0.0, 1.0, 2.0])
    with pytest.raises(InputError, match="band"):
        step_metrics(t, np.zeros(11), 0.0, band=0.0)
    with pytest.raises(InputError, match="t: expected at least one sample"):
        step_metrics([], [], 0.0)


# python-control's step_info names for the figures step_metrics also gives
_STEP_INFO = {
    "RiseTime": "rise_time_s",
    "SettlingTime": "settling_time_s",
    "SettlingMin": "settling_min",
    "SettlingMax": "settling_max",
    "Overshoot": "overshoot_pct",
    "Undershoot": "undershoot_pct",
    "Peak": "peak",
    "PeakTime": "peak_time_s",
    "SteadyStateValue": "steady_state",
}
_SYSTEMS = {
    "underdamped": ct.tf([100.0], [1.0, 4.0, 100.0]),
    "third_order": ct.tf([6.0], [1.0, 6.0, 11.0, 6.0]),
    "non_minimum_phase": ct.tf([-1.0, 1.0], [1.0, 1.0, 1.0]),
    "with_a_zero": ct.tf([2.0, 5.0], [1.0, 2.0, 5.0]),
    "negative_gain": ct.tf([-3.0], [0.5, 1.0]),
}


@pytest.mark.parametrize("name", sorted(_SYSTEMS))
def test_python_control_conventions_equal_step_info(name):
    t = np.linspace(0.0, 12.0, 6001)
    _, y = ct.step_response(_SYSTEMS[name], t)
    ref = ct.step_info(y, t)
    m = step_metrics(t, y, rise_limits=(0.1, 0.9), interpolate=False)
    for theirs, ours in _STEP_INFO.items():
        expected = ref[theirs]
        if theirs == "Peak":
            expected = np.copysign(expected, ref["SteadyStateValue"])  # ours is signed
        assert m[ours] == pytest.approx(expected, rel=1e-12, abs=1e-12), theirs
    # the same with a given target (step_info's final_output) and as one row of a batch
    given = ct.step_info(y, t, yfinal=float(ref["SteadyStateValue"]) * 1.001)
    batch = step_metrics(
        t,
        np.vstack([y, y]),
        ref["SteadyStateValue"] * 1.001,
        rise_limits=(0.1, 0.9),
        interpolate=False,
    )
    for theirs, ours in _STEP_INFO.items():
        expected = given[theirs]
        if theirs == "Peak":
            expected = np.copysign(expected, given["SteadyStateValue"])
        assert batch[ours][1] == pytest.approx(expected, rel=1e-12, abs=1e-12), theirs


@pytest.mark.parametrize("name", sorted(_SYSTEMS))
def test_default_conventions_share_step_infos_other_figures(name):
    # interpolated 0-90 % rise and settling times differ by definition; the rest agree,
    # and the interpolated settling time lies within the sample before step_info's
    t = np.linspace(0.0, 12.0, 6001)
    _, y = ct.step_response(_SYSTEMS[name], t)
    ref = ct.step_info(y, t)
    m = step_metrics(t, y)
    for theirs in ("Overshoot", "Undershoot", "PeakTime", "SettlingMin", "SettlingMax"):
        assert m[_STEP_INFO[theirs]] == pytest.approx(ref[theirs], rel=1e-12, abs=1e-12)
    dt = t[1] - t[0]
    assert ref["SettlingTime"] - dt <= m["settling_time_s"] <= ref["SettlingTime"]
    ten = step_metrics(t, y, rise_limits=(0.1, 0.9))["rise_time_s"]
    assert abs(ten - ref["RiseTime"]) <= 2 * dt


def test_rise_limits_are_checked():
    t = np.linspace(0.0, 1.0, 11)
    for bad in ((0.9, 0.1), (0.1, 1.5), "ab", (0.1,)):
        with pytest.raises(InputError) as err:
            step_metrics(t, t, rise_limits=bad)
        assert err.value.field == "rise_limits"


def test_run_step_figures_are_the_step_figures_of_a_stable_run_and_none_otherwise():
    tau = 0.1
    t = np.linspace(0.0, 2.0, 20001)
    y = 1.0 - np.exp(-t / tau)
    figures, final_error, stable = run_step_figures(t, y, 1.0, True)
    assert list(figures) == ["overshoot_pct", "settling_time_s", "settled", "rise_time_s"]
    assert stable and figures["settled"] and figures["overshoot_pct"] == 0.0
    assert figures["rise_time_s"] == pytest.approx(tau * np.log(10.0), abs=1e-6)
    assert figures["settling_time_s"] == pytest.approx(tau * np.log(50.0), abs=1e-6)
    assert final_error == pytest.approx(-np.exp(-2.0 / tau), abs=1e-15)
    # the simulator's verdict, or a non-finite output, makes every figure None
    for run_stable, out in ((False, y), (True, np.where(t > 1.0, np.inf, y))):
        figures, final_error, stable = run_step_figures(t, out, 1.0, run_stable)
        assert not stable and final_error is None and not figures["settled"]
        assert [figures[k] for k in ("overshoot_pct", "settling_time_s", "rise_time_s")] == [
            None
        ] * 3
