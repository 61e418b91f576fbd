"""DrawAhead: the blocks and the generator's final state are those of serial draws."""

from __future__ import annotations

import numpy as np
import pytest

from servocell.errors import InputError
from servocell.imaging import DrawAhead


def _serial(seed: int, shapes: list[tuple[int, ...]]):
    rng = np.random.default_rng(seed)
    blocks = [rng.standard_normal(s, dtype=np.float32) for s in shapes]
    return blocks, rng


@pytest.mark.parametrize("taken", [1, 2, 5])
def test_blocks_and_final_state_are_the_serial_draws(taken):
    shapes = [(40, 50)] * taken
    want, rng_serial = _serial(7, shapes)
    rng = np.random.default_rng(7)
    with DrawAhead(rng, depth=2, min_ahead=0) as ahead:
        got = [ahead.take(s) for s in shapes]
    for a, b in zip(want, got, strict=True):
        assert a.dtype == b.dtype == np.float32
        np.testing.assert_array_equal(a, b)
    # the blocks drawn ahead and never taken are undone: the next draw is the serial one
    assert rng.bit_generator.state == rng_serial.bit_generator.state
    np.testing.assert_array_equal(rng.standard_normal(9), rng_serial.standard_normal(9))


def test_a_new_shape_restarts_the_stream_where_the_serial_one_is():
    shapes = [(30, 20), (30, 20), (7, 11), (30, 20)]
    want, rng_serial = _serial(11, shapes)
    rng = np.random.default_rng(11)
    with DrawAhead(rng, depth=3, min_ahead=0) as ahead:
        got = [ahead.take(s) for s in shapes]
    for a, b in zip(want, got, strict=True):
        np.testing.assert_array_equal(a, b)
    assert rng.bit_generator.state == rng_serial.bit_generator.state


def test_closing_before_any_take_leaves_the_generator_alone():
    rng = np.random.default_rng(3)
    before = rng.bit_generator.state
    DrawAhead(rng).close()
    assert rng.bit_generator.state == before


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"rng": np.random.RandomState(0)}, "rng"),
        ({"rng": np.random.default_rng(0), "depth": 0}, "depth"),
        ({"rng": np.random.default_rng(0), "depth": 1.5}, "depth"),
        ({"rng": np.random.default_rng(0), "depth": True}, "depth"),
    ],
)
def test_bad_arguments_name_the_field(kwargs, field):
    with pytest.raises(InputError, match=f"^{field}: "):
        DrawAhead(**kwargs)


def test_small_blocks_are_drawn_in_take_and_the_stream_stays_serial():
    # small blocks (a picture's region) are drawn in take itself, large ones ahead in
    # the thread; mixed, the blocks and the final state are still the serial draws
    shapes = [(600, 500), (30, 20), (600, 500), (600, 500), (7, 11)]
    want, rng_serial = _serial(13, shapes)
    rng = np.random.default_rng(13)
    with DrawAhead(rng, depth=2, min_ahead=1000) as ahead:
        got = [ahead.take(s) for s in shapes]
        assert ahead._pool is None  # the last block was small: nothing drawn ahead
    for a, b in zip(want, got, strict=True):
        np.testing.assert_array_equal(a, b)
    assert rng.bit_generator.state == rng_serial.bit_generator.state


def test_min_ahead_is_checked():
    with pytest.raises(InputError, match="min_ahead"):
        DrawAhead(np.random.default_rng(0), min_ahead=-1)
