"""servocell.sensitivity against analytic indices (Ishigami, linear models)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from servocell.errors import InputError
from servocell.sensitivity import (
    first_order_from_samples,
    is_constant,
    morris,
    sobol,
    sobol_design,
)

PI = math.pi
ISHIGAMI = {"x1": (-PI, PI), "x2": (-PI, PI), "x3": (-PI, PI)}


def ishigami(x: np.ndarray, a: float = 7.0, b: float = 0.1) -> np.ndarray:
    return np.sin(x[:, 0]) + a * np.sin(x[:, 1]) ** 2 + b * x[:, 2] ** 4 * np.sin(x[:, 0])


def ishigami_indices(a: float = 7.0, b: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Analytic first-order and total indices (Ishigami & Homma 1990; Sobol' 1999)."""
    v1 = 0.5 * (1 + b * PI**4 / 5) ** 2
    v2 = a**2 / 8
    v13 = b**2 * PI**8 * (1 / 18 - 1 / 50)
    v = v1 + v2 + v13
    return np.array([v1, v2, 0.0]) / v, np.array([v1 + v13, v2, v13]) / v


def test_ishigami_reference_values():
    first, total = ishigami_indices()
    np.testing.assert_allclose(first, [0.3139, 0.4424, 0.0], atol=1e-4)
    np.testing.assert_allclose(total, [0.5576, 0.4424, 0.2437], atol=1e-4)


@pytest.mark.parametrize("seed", range(5))
def test_sobol_on_ishigami(seed):
    r = sobol(ishigami, ISHIGAMI, 4096, seed=seed)
    ref_first, ref_total = ishigami_indices()
    names = ("x1", "x2", "x3")
    np.testing.assert_allclose([r.first[p] for p in names], ref_first, atol=0.02)
    np.testing.assert_allclose([r.total[p] for p in names], ref_total, atol=0.02)
    assert r.n_runs == 4096 * 5 and r.n == 4096
    assert r.constant is False
    assert r.ranking() == ["x1", "x2", "x3"]
    # x3 has no first-order effect: its estimate sits inside its own interval
    assert "first x3" in r.unreliable
    assert "total x1" not in r.unreliable and "first x2" not in r.unreliable
    for p in names:
        assert 0.0 < r.first_conf[p] < 0.05 and 0.0 < r.total_conf[p] < 0.05


def test_bootstrap_half_widths_cover_and_are_not_absurd():
    # SALib's bootstrap treats the rows as independent draws; the scrambled Sobol'
    # design varies less than that, so the 95 % half-width is conservative: measured
    # 1.2-3.1 times 1.96 standard deviations of 16 independent scramblings (n = 256),
    # and every interval held the analytic value
    runs = [sobol(ishigami, ISHIGAMI, 256, seed=s) for s in range(16)]
    refs = dict(zip(("first", "total"), ishigami_indices(), strict=True))
    for kind, ref in refs.items():
        for i, p in enumerate(("x1", "x2", "x3")):
            est = np.array([getattr(r, kind)[p] for r in runs])
            conf = np.array([getattr(r, f"{kind}_conf")[p] for r in runs])
            assert np.mean(np.abs(est - ref[i]) <= conf) >= 14 / 16, (kind, p)
            ratio = conf.mean() / 1.959964 / est.std(ddof=1)
            assert 0.8 < ratio < 4.0, (kind, p, ratio)


def _linear_reference(a: np.ndarray, var: np.ndarray) -> np.ndarray:
    share = a**2 * var
    return share / share.sum()


def test_sobol_on_a_linear_model_with_uniform_factors():
    a = np.array([1.0, -2.0, 0.5, 3.0])
    lows = np.array([0.0, -1.0, 2.0, 0.0])
    highs = np.array([1.0, 2.0, 6.0, 0.5])
    bounds = {f"x{i}": (lows[i], highs[i]) for i in range(4)}
    r = sobol(lambda x: x @ a, bounds, 4096, seed=3)
    ref = _linear_reference(a, (highs - lows) ** 2 / 12)
    np.testing.assert_allclose([r.first[p] for p in bounds], ref, atol=0.01)
    # additive: no interactions, total = first
    np.testing.assert_allclose([r.total[p] for p in bounds], ref, atol=0.01)


def test_sobol_maps_scipy_distributions_through_their_ppf():
    a = np.array([2.0, 1.0, -1.0])
    bounds = {"n1": stats.norm(1.0, 0.5), "n2": stats.norm(-3.0, 2.0), "u": (0.0, 3.0)}
    design = sobol_design(bounds, 1024, seed=1)
    # the columns follow the given distributions (Kolmogorov-Smirnov on 5120 values)
    assert stats.kstest(design.values[:, 0], stats.norm(1.0, 0.5).cdf).pvalue > 0.01
    assert stats.kstest(design.values[:, 1], stats.norm(-3.0, 2.0).cdf).pvalue > 0.01
    r = sobol(lambda x: x @ a, bounds, 4096, seed=2)
    ref = _linear_reference(a, np.array([0.25, 4.0, 9.0 / 12]))
    np.testing.assert_allclose([r.first[p] for p in bounds], ref, atol=0.01)


def test_a_constant_output_is_constant_never_one_or_zero():
    bounds = {"a": (0.0, 1.0), "b": (0.0, 1.0)}
    r = sobol(lambda x: np.full(x.shape[0], 9.509e-7), bounds, 64)
    assert r.constant is True
    assert all(math.isnan(r.first[p]) and math.isnan(r.total[p]) for p in bounds)
    assert r.unreliable == ()
    # one constant column among two: per output
    r = sobol(lambda x: np.column_stack([x[:, 0], np.ones(len(x))]), bounds, 64)
    assert r.constant.tolist() == [False, True]
    assert r.first["a"][0] > 0.9 and np.isnan(r.first["a"][1])
    assert r.first["a"].shape == (2,)


def test_is_constant_ignores_rounding_only():
    assert is_constant(np.array([1.0, 1.0 + 1e-15, 1.0]))
    assert not is_constant(np.array([1.0, 1.0 + 1e-9, 1.0]))
    assert is_constant(np.zeros(5))


def test_morris_on_a_linear_model_gives_the_slopes_exactly():
    # a linear model's elementary effect per full range is a_i (high - low), every one
    a = np.array([1.0, -2.0, 0.0])
    bounds = {"p": (0.0, 2.0), "q": (1.0, 1.5), "r": (-1.0, 1.0)}
    r = morris(lambda x: x @ a, bounds, 20, seed=4)
    np.testing.assert_allclose([r.mu_star[p] for p in bounds], [2.0, 1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose([r.mu[p] for p in bounds], [2.0, -1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose([r.sigma[p] for p in bounds], 0.0, atol=1e-9)
    assert r.n_runs == 20 * 4 and r.ranking() == ["p", "q", "r"]


def test_morris_constant_output():
    r = morris(lambda x: np.zeros(len(x)), {"p": (0.0, 1.0), "q": (0.0, 1.0)}, 4)
    assert r.constant is True and math.isnan(r.mu_star["p"])


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"n": 1000}, "n"),
        ({"n": 0}, "n"),
        ({"n": 64.0}, "n"),
        ({"bounds": {}}, "bounds"),
        ({"bounds": {"x": (1.0, 1.0)}}, "bounds['x']"),
        ({"bounds": {"x": (2.0, 1.0)}}, "bounds['x']"),
        ({"bounds": {"x": "wide"}}, "bounds['x']"),
        ({"model": lambda x: x[:3, 0]}, "model"),
        ({"model": lambda x: np.full(len(x), np.nan)}, "model"),
    ],
)
def test_bad_inputs_name_the_argument(kwargs, field):
    args = {"model": lambda x: x[:, 0], "bounds": {"x": (0.0, 1.0), "y": (0.0, 1.0)}, "n": 64}
    args.update(kwargs)
    with pytest.raises(InputError) as err:
        sobol(args["model"], args["bounds"], args["n"])
    assert err.value.field == field


def test_morris_bad_inputs():
    with pytest.raises(InputError, match=r"^r:"):
        morris(lambda x: x[:, 0], {"x": (0.0, 1.0)}, 1)
    with pytest.raises(InputError, match=r"^levels:"):
        morris(lambda x: x[:, 0], {"x": (0.0, 1.0)}, 4, levels=3)


def test_first_order_from_independent_samples_on_ishigami():
    rng = np.random.default_rng(2)
    x = rng.uniform(-PI, PI, size=(8000, 3))
    r = first_order_from_samples(("x1", "x2", "x3"), x, ishigami(x))
    np.testing.assert_allclose([r.first[p] for p in r.names], ishigami_indices()[0], atol=0.03)
    assert r.ranking() == ["x2", "x1", "x3"] and r.harmonics == 10
    assert "first x3" in r.unreliable and "first x2" not in r.unreliable


def test_first_order_from_samples_constant_output_and_fixed_factor():
    rng = np.random.default_rng(3)
    x = np.column_stack([rng.uniform(size=200), np.full(200, 2.0)])
    r = first_order_from_samples(("a", "b"), x, np.full(200, 3.0))
    assert r.constant is True and math.isnan(r.first["a"])
    r = first_order_from_samples(("a", "b"), x, 2.0 * x[:, 0])
    assert r.first["b"] == 0.0 and r.first_conf["b"] == 0.0
    assert r.first["a"] > 0.9


def test_morris_takes_a_distribution_at_the_centres_of_equal_probability_bins():
    from servocell.sensitivity import morris_design

    d = morris_design({"n": stats.norm(0.0, 1.0), "u": (2.0, 3.0)}, 10, levels=4, seed=1)
    centres = stats.norm.ppf([0.125, 0.375, 0.625, 0.875])
    assert np.all(np.isclose(d.values[:, [0]], centres).any(axis=1))
    grid = np.array([2.0, 2.0 + 1 / 3, 2.0 + 2 / 3, 3.0])  # a pair keeps SALib's grid ends
    assert np.all(np.isclose(d.values[:, [1]], grid, rtol=1e-12).any(axis=1))


def test_first_order_of_several_outputs_is_each_column_alone():
    rng = np.random.default_rng(4)
    x = rng.uniform(-PI, PI, size=(3000, 3))
    y = np.column_stack([ishigami(x), x[:, 0] + 0.5 * x[:, 2], np.full(3000, 1.0)])
    both = first_order_from_samples(("x1", "x2", "x3"), x, y, seed=9)
    for j in range(3):
        alone = first_order_from_samples(("x1", "x2", "x3"), x, y[:, j], seed=9)
        got = both.output(j)
        assert got.constant == alone.constant and got.unreliable == alone.unreliable
        for p in alone.names:
            np.testing.assert_allclose(got.first[p], alone.first[p], rtol=1e-12)
            np.testing.assert_allclose(got.first_conf[p], alone.first_conf[p], rtol=1e-12)
    assert both.output(2).constant and not both.output(0).constant
