"""The batched RBD-FAST bootstrap against SALib's own loop."""

import numpy as np
import pytest
from SALib.analyze import rbd_fast as salib_rbd_fast

from servocell.rbd_fast import bootstrap_half_widths, first_order


def _problem(k):
    return {"num_vars": k, "names": [f"x{i}" for i in range(k)], "bounds": [[0, 1]] * k}


def _ranks(x):
    return np.argsort(np.argsort(x, axis=0, kind="stable"), axis=0, kind="stable").astype(float)


@pytest.mark.parametrize(("t", "harmonics"), [(2000, 10), (2001, 7), (40, 9)])
def test_half_widths_and_indices_equal_salib_per_output(t, harmonics):
    """Even and odd sample counts, and a small one that takes SALib's loop (M near n/4)."""
    rng = np.random.default_rng(t)
    x = rng.uniform(-np.pi, np.pi, size=(t, 3))
    y = np.column_stack(
        [
            np.sin(x[:, 0]) + 7 * np.sin(x[:, 1]) ** 2 + 0.1 * x[:, 2] ** 4 * np.sin(x[:, 0]),
            x[:, 2] + 0.3 * rng.normal(size=t),
            np.round(x[:, 0], 1),  # ties in an output do not matter
        ]
    )
    ranks = _ranks(x)
    conf = bootstrap_half_widths(ranks, y, harmonics, 200, seed=11)
    s1 = first_order(ranks, y, harmonics)
    for j in range(y.shape[1]):
        ref = salib_rbd_fast.analyze(
            _problem(3), ranks, y[:, j], M=harmonics, num_resamples=200, seed=11
        )
        np.testing.assert_allclose(s1[j], ref["S1"], rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(conf[j], ref["S1_conf"], rtol=1e-10)


def test_a_factor_drawn_from_few_values_ties_in_its_ranks_only_by_sample():
    rng = np.random.default_rng(5)
    x = np.column_stack([rng.integers(0, 4, size=1000), rng.uniform(size=1000)])
    y = (x[:, 0] + x[:, 1])[:, None]
    ranks = _ranks(x)
    ref = salib_rbd_fast.analyze(_problem(2), ranks, y[:, 0], M=10, num_resamples=100, seed=3)
    np.testing.assert_allclose(
        bootstrap_half_widths(ranks, y, 10, 100, seed=3)[0], ref["S1_conf"], rtol=1e-10
    )


def test_blocks_of_resamples_ragged_at_the_end(monkeypatch):
    """Seven resamples a block, 200 resamples: the last block is ragged."""
    import servocell.rbd_fast as rbd

    rng = np.random.default_rng(8)
    x = rng.uniform(size=(2000, 2))
    y = np.column_stack([x[:, 0] ** 2 + x[:, 1], np.cos(3 * x[:, 1])])
    ranks = _ranks(x)
    whole = bootstrap_half_widths(ranks, y, 10, 200, seed=2)
    monkeypatch.setattr(rbd, "BLOCK_BYTES", 7 * 1000 * (8 * 2 + 20))
    np.testing.assert_allclose(bootstrap_half_widths(ranks, y, 10, 200, seed=2), whole, rtol=1e-12)
    ref = salib_rbd_fast.analyze(_problem(2), ranks, y[:, 1], M=10, num_resamples=200, seed=2)
    np.testing.assert_allclose(whole[1], ref["S1_conf"], rtol=1e-10)
