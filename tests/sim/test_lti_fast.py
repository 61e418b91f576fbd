"""LTIBlock's precomputed hot path against the plain per-run matrix products."""

import control as ct
import numpy as np
import pytest

from servocell.sim.lti import LTIBlock


def _plain(block: LTIBlock, x, u):
    batch = x.shape[0]
    A = np.broadcast_to(block.A, (batch, block.n, block.n))
    Bm = np.broadcast_to(block.B, (batch, block.n))
    C = np.broadcast_to(block.C, (batch, block.n))
    D = np.broadcast_to(block.D, (batch,))
    return np.einsum("bij,bj->bi", A, x) + Bm * u[:, None], np.einsum("bi,bi->b", C, x) + D * u


def _blocks():
    rng = np.random.default_rng(3)
    designs = [ct.tf([k, 2.0 * k, 1.0], [1.0, z, 3.0, 1.0]) for k, z in [(1, 2), (2, 5), (0.5, 9)]]
    yield "shared", LTIBlock.from_tf(ct.tf([3.0, 1.0], [1.0, 3.0, 3.0, 1.0])), 5
    yield "per-run observable form", LTIBlock.from_tf(designs), 3
    # dense per-run matrices: every column varies, B and C per run
    A, Bm, C = rng.normal(size=(4, 3, 3)), rng.normal(size=(4, 3)), rng.normal(size=(4, 3))
    yield "dense per-run", LTIBlock(A, Bm, C, rng.normal(size=4)), 4
    # some columns shared, some not
    A = np.tile(rng.normal(size=(3, 3)), (4, 1, 1))
    A[:, :, 1] = rng.normal(size=(4, 3))
    yield "mixed columns", LTIBlock(A, Bm, np.tile(C[:1], (4, 1)), np.zeros(4)), 4
    yield "first order", LTIBlock.from_tf(ct.tf([2.0], [1.0, 4.0])), 6


@pytest.mark.parametrize("order", ["C", "F", "half"])
@pytest.mark.parametrize("name,block,batch", list(_blocks()), ids=[b[0] for b in _blocks()])
def test_fast_path_matches_plain_products(name, block, batch, order):
    rng = np.random.default_rng(11)
    full = rng.normal(size=(batch, 2 * block.n))
    x = {"C": full[:, : block.n].copy(), "F": np.asfortranarray(full[:, : block.n])}.get(
        order,
        full[:, block.n :],  # a strided half of a wider state, as loops pass
    )
    u = rng.normal(size=batch)
    dx_ref, y_ref = _plain(block, x, u)
    dx, y = block.derivatives(x, u), block.output(x, u)
    assert dx.shape == (batch, block.n) and y.shape == (batch,)
    np.testing.assert_allclose(dx, dx_ref, rtol=1e-13, atol=1e-13 * np.max(np.abs(dx_ref)))
    np.testing.assert_allclose(y, y_ref, rtol=1e-13, atol=1e-13 * np.max(np.abs(y_ref)))


def test_observable_form_batch_is_bitwise_unchanged():
    """Rows of an observable form have at most two nonzero A terms: same rounding."""
    designs = [ct.tf([1.0, 3.0], [1.0, z, 5.0, 2.0]) for z in (1.0, 2.5, 7.0)]
    block = LTIBlock.from_tf(designs)
    x = np.random.default_rng(5).normal(size=(3, 3))
    u = np.array([0.3, -1.0, 2.0])
    dx_ref, y_ref = _plain(block, x, u)
    assert np.array_equal(block.derivatives(x, u), dx_ref)
    assert np.array_equal(block.output(x, u), y_ref)
