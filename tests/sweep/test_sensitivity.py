"""A sweep's sensitivity: designed sweeps (sobol, morris) against SALib run directly on the
stored samples, Monte Carlo indices, constant metrics; the Wilson interval on known values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from servocell.errors import InputError
from servocell.sweep import get_scenario, load_results, parse_sweep, run_sweep
from servocell.sweep.proportions import Z95, wilson_interval
from servocell.sweep.sensitivity import standardized_regression_coefficients, sweep_sensitivity
from sweep.conftest import SMALL

# three uniform parameters (their design is SALib's sample scaled to the bounds)
DESIGNED = {
    "name": "designed",
    "scenario": "camera-adjustment",
    "seed": 11,
    "metrics": ["final_error_m", "overshoot_pct", "stable"],
    "settings": {"horizon_s": 0.6, "dt_s": 1e-3, "output_dt_s": 2e-3},
    "parameters": {
        "phi_deg": {"distribution": "uniform", "low": -40.0, "high": 40.0},
        "zeta": {"distribution": "uniform", "low": 0.6, "high": 1.4},
        "d_deg": {"distribution": "uniform", "low": -10.0, "high": 10.0},
    },
}
NAMES = ["d_deg", "phi_deg", "zeta"]  # the columns: alphabetical


def _problem(cfg):
    bounds = [[cfg.parameters[p].low, cfg.parameters[p].high] for p in NAMES]
    return {"num_vars": 3, "names": NAMES, "bounds": bounds}


def _run(tmp_path, **extra):
    cfg = parse_sweep({**DESIGNED, **extra})
    plans: list[str] = []
    report = run_sweep(cfg, tmp_path, workers=1, figures=False, on_plan=plans.append)
    return cfg, report.summary, load_results(tmp_path), plans


def test_sobol_sweep_against_salib_on_its_own_samples(tmp_path):
    from SALib.analyze import sobol as salib_sobol
    from SALib.sample import sobol as salib_sample

    cfg, summary, res, plans = _run(tmp_path, method="sobol", samples=16)
    assert cfg.runs == 16 * 5 and summary["completed"] == 80 and summary["runs"] == 80
    assert plans == [plans[0]] and "80 runs (sobol, samples = 16 x 5)" in plans[0]
    assert "estimated" in plans[0]
    # the stored parameters are SALib's Saltelli sample of the bounds, row for row
    X = salib_sample.sample(_problem(cfg), 16, calc_second_order=False, seed=cfg.seed)
    got = np.column_stack([res[p] for p in NAMES])
    np.testing.assert_allclose(got, X, rtol=1e-12, atol=1e-12)
    # and the indices are SALib's on the stored metric, in sample order
    y = res["final_error_m"][np.argsort(res["sample"])]
    ref = salib_sobol.analyze(
        _problem(cfg), y, calc_second_order=False, num_resamples=1000, seed=cfg.seed
    )
    s = summary["sensitivity"]["final_error_m"]
    assert s["design"] == "sobol" and s["base_samples"] == 16 and s["left_out"] == 0
    for i, p in enumerate(NAMES):
        assert s["first"][p] == pytest.approx(ref["S1"][i], abs=1e-12)
        assert s["total"][p] == pytest.approx(ref["ST"][i], abs=1e-12)
        assert s["first_conf"][p] == pytest.approx(ref["S1_conf"][i], abs=1e-12)
        assert s["total_conf"][p] == pytest.approx(ref["ST_conf"][i], abs=1e-12)
    assert s["ranking"] == [NAMES[i] for i in np.argsort(-ref["ST"], kind="stable")]
    for i, p in enumerate(NAMES):  # an interval wider than the value is said so
        assert (f"first {p}" in s["unreliable"]) == (2 * ref["S1_conf"][i] > abs(ref["S1"][i]))
    assert "stable" not in summary["sensitivity"]  # a flag has no variance share


def test_a_sobol_sweep_is_the_same_for_any_chunks_and_workers(tmp_path):
    cfg = parse_sweep({**DESIGNED, "method": "sobol", "samples": 8})
    run_sweep(cfg, tmp_path / "a", workers=1, figures=False)
    run_sweep(cfg, tmp_path / "b", workers=2, chunk_size=7, figures=False)
    a, b = load_results(tmp_path / "a"), load_results(tmp_path / "b")
    for name in ("sample", *NAMES, "final_error_m", "overshoot_pct"):
        np.testing.assert_array_equal(a[name], b[name])
    assert (tmp_path / "a" / "summary.json").read_bytes() == (
        tmp_path / "b" / "summary.json"
    ).read_bytes()


def test_morris_sweep_against_salib_on_its_own_samples(tmp_path):
    from SALib.analyze import morris as salib_morris
    from SALib.sample import morris as salib_sample

    cfg, summary, res, plans = _run(tmp_path, method="morris", samples=6)
    assert cfg.runs == 6 * 4 and "24 runs (morris, samples = 6 x 4)" in plans[0]
    X = salib_sample.sample(_problem(cfg), 6, num_levels=4, seed=cfg.seed)
    order = np.argsort(res["sample"])
    got = np.column_stack([res[p][order] for p in NAMES])
    np.testing.assert_allclose(got, X, rtol=1e-12, atol=1e-12)
    y = res["overshoot_pct"][order]
    ref = salib_morris.analyze(
        _problem(cfg), X, y, num_resamples=1000, num_levels=4, seed=cfg.seed
    )
    s = summary["sensitivity"]["overshoot_pct"]
    assert s["design"] == "morris" and s["trajectories"] == 6
    for i, p in enumerate(NAMES):
        assert s["mu_star"][p] == pytest.approx(ref["mu_star"][i], rel=1e-9, abs=1e-12)
        assert s["sigma"][p] == pytest.approx(ref["sigma"][i], rel=1e-9, abs=1e-12)
        assert s["mu_star_conf"][p] == pytest.approx(ref["mu_star_conf"][i], rel=1e-9)


def _columns(n: int = 200):
    rng = np.random.default_rng(7)
    cols = {
        "sample": np.arange(n),
        "phi_deg": rng.uniform(-55, 55, n),
        "d_deg": rng.normal(0, 15, n),
        "fu_m": rng.normal(2.8e-3, 1e-4, n),
        "zeta": rng.choice([0.5, 1.0, 2.0], n),
    }
    cols["final_error_m"] = np.full(n, 9.509e-7)  # the same in every sample
    cols["overshoot_pct"] = 3.0 * cols["phi_deg"] + rng.normal(0, 1.0, n)
    cols["settling_time_s"] = np.where(np.arange(n) < 3, np.nan, cols["zeta"])
    return cols


def test_monte_carlo_constant_metric_is_constant_never_one_or_zero(small_cfg):
    scenario = get_scenario(small_cfg.scenario)
    sens = sweep_sensitivity(small_cfg, scenario, _columns())
    c = sens["final_error_m"]
    assert c["constant"] is True and c["value"] == 9.509e-7 and c["ranking"] == []
    assert all(v is None for v in c["first"].values())
    assert all(v is None for v in c["src"].values()) and c["r2"] is None
    # a linear effect of phi: first-order index from SALib's RBD-FAST near 1, SRC^2 too
    o = sens["overshoot_pct"]
    assert o["constant"] is False and o["ranking"][0] == "phi_deg"
    assert o["first"]["phi_deg"] > 0.9 and o["src"]["phi_deg"] ** 2 > 0.95
    assert "first phi_deg" not in o["unreliable"]
    assert sens["settling_time_s"]["n"] == 197  # NaN runs left out


def test_designed_sweep_leaves_out_a_base_sample_with_a_nan_run():
    cfg = parse_sweep({**DESIGNED, "method": "sobol", "samples": 4})
    rng = np.random.default_rng(1)
    cols = {"sample": np.arange(cfg.runs), **{p: rng.random(cfg.runs) for p in NAMES}}
    cols["final_error_m"] = rng.random(cfg.runs)
    cols["final_error_m"][7] = np.nan  # base sample 1 (rows 5..9)
    cols["overshoot_pct"] = rng.random(cfg.runs)
    sens = sweep_sensitivity(cfg, get_scenario(cfg.scenario), cols)
    assert sens["final_error_m"]["base_samples"] == 3 and sens["final_error_m"]["left_out"] == 1
    assert sens["overshoot_pct"]["base_samples"] == 4


@pytest.mark.parametrize(
    ("extra", "field", "words"),
    [
        ({"method": "sobl"}, "method", "'monte-carlo', 'sobol' or 'morris'"),
        ({"method": "sobol", "samples": 60}, "samples", "a power of 2"),
        ({"method": "morris", "samples": 1}, "samples", "at least 2 trajectories"),
        ({"levels": 4}, "levels", "method = 'morris'"),
        ({"method": "morris", "levels": 3}, "levels", "multiple of 2"),
        ({"method": "sobol", "samples": 8, "parameters": {}}, "parameters", "at least one"),
    ],
)
def test_designed_sweep_file_errors(extra, field, words):
    with pytest.raises(InputError) as err:
        parse_sweep({**SMALL, **extra})
    assert err.value.field == field and words in str(err.value)


def test_a_cycled_samples_distribution_is_refused_in_a_design():
    params = {**SMALL["parameters"], "zeta": {"distribution": "samples", "values": [1.0, 2.0],
                                              "pick": "cycle"}}  # fmt: skip
    with pytest.raises(InputError) as err:
        parse_sweep({**SMALL, "method": "sobol", "samples": 8, "parameters": params})
    assert err.value.field == "parameters.zeta.pick"


def test_a_monte_carlo_sweep_keeps_its_digest():
    # the digest of a sweep from before sweeps had a method (what --resume compares)
    assert parse_sweep(SMALL).digest() == parse_sweep({**SMALL, "method": "monte-carlo"}).digest()
    assert (
        parse_sweep(SMALL).digest()
        != parse_sweep({**SMALL, "method": "sobol", "samples": 64}).digest()
    )


def test_src_on_a_linear_model_and_a_constant_one():
    rng = np.random.default_rng(3)
    X = rng.normal(size=(5000, 3)) * [1.0, 2.0, 0.5]
    y = 3.0 * X[:, 0] - 1.0 * X[:, 1] + 0.0 * X[:, 2]
    src, r2 = standardized_regression_coefficients(X, y)
    # SRC_i = b_i sigma_i / sigma_y, sum of squares = 1 for an exact linear model
    sy = math.sqrt(9.0 + 4.0)
    np.testing.assert_allclose(src, [3.0 / sy, -2.0 / sy, 0.0], atol=0.02)
    assert r2 == pytest.approx(1.0)
    assert standardized_regression_coefficients(X, np.full(5000, 2.0)) is None


@pytest.mark.parametrize(
    ("k", "n", "low", "high"),
    [
        (0, 10, 0.0, 0.2775),  # the rule-of-three regime, upper 0.2775
        (5, 10, 0.2366, 0.7634),
        (10, 10, 0.7225, 1.0),
        (1, 100, 0.0018, 0.0545),
    ],
)
def test_wilson_interval_known_values(k, n, low, high):
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(low, abs=1e-4)
    assert hi == pytest.approx(high, abs=1e-4)


def test_wilson_interval_ends_solve_the_score_equation():
    for k, n in ((3, 17), (40, 1000), (999, 1000)):
        p_hat = k / n
        for p in wilson_interval(k, n):
            assert abs(p_hat - p) == pytest.approx(Z95 * math.sqrt(p * (1 - p) / n), rel=1e-9)
    assert wilson_interval(0, 0) == (0.0, 1.0)
