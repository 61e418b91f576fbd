"""Sensitivity estimators on the Ishigami function; the Wilson interval on known values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from servocell.sweep.analysis import Z95, wilson_interval
from servocell.sweep.sensitivity import (
    first_order_indices_given_data,
    ishigami,
    ishigami_indices,
    sobol_indices,
    standardized_regression_coefficients,
)


def _uniform_pi(rng, n):
    return rng.uniform(-np.pi, np.pi, size=(n, 3))


def test_ishigami_analytical_values():
    first, total = ishigami_indices()
    np.testing.assert_allclose(first, [0.3139, 0.4424, 0.0], atol=1e-4)
    np.testing.assert_allclose(total, [0.5576, 0.4424, 0.2437], atol=1e-4)


def test_saltelli_jansen_on_ishigami():
    first, total = sobol_indices(ishigami, _uniform_pi, 2**15, np.random.default_rng(1))
    ref_first, ref_total = ishigami_indices()
    np.testing.assert_allclose(first, ref_first, atol=0.03)
    np.testing.assert_allclose(total, ref_total, atol=0.03)


def test_given_data_first_order_on_ishigami():
    rng = np.random.default_rng(2)
    X = _uniform_pi(rng, 40_000)
    s1 = first_order_indices_given_data(X, ishigami(X))
    np.testing.assert_allclose(s1, ishigami_indices()[0], atol=0.02)
    assert np.argsort(-s1).tolist() == [1, 0, 2]


def test_src_on_a_linear_model():
    rng = np.random.default_rng(3)
    X = rng.normal(size=(5000, 3)) * [1.0, 2.0, 0.5]
    y = 3.0 * X[:, 0] - 1.0 * X[:, 1] + 0.0 * X[:, 2]
    src, r2 = standardized_regression_coefficients(X, y)
    # SRC_i = b_i sigma_i / sigma_y, sum of squares = 1 for an exact linear model
    sy = math.sqrt(9.0 + 4.0)
    np.testing.assert_allclose(src, [3.0 / sy, -2.0 / sy, 0.0], atol=0.02)
    assert r2 == pytest.approx(1.0)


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
