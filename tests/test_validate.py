"""The scalar checks of ``servocell._validate``: the value back as a float, or an error
naming the field, what was expected and what was given."""

from __future__ import annotations

import math

import pytest

from servocell._validate import finite_float, non_negative, positive
from servocell.errors import InputError


@pytest.mark.parametrize(
    ("check", "good", "bad", "expected"),
    [
        (positive, [1e-300, 2, "3.5"], [0.0, -1.0, math.inf, math.nan, "x", None], "positive"),
        (non_negative, [0.0, 2, "3.5"], [-1e-300, math.inf, math.nan, "x", None], "non-negative"),
        (finite_float, [-2.0, 0, "3.5"], [math.inf, -math.inf, math.nan, "x", None], "finite"),
    ],
)
def test_scalar_checks(check, good, bad, expected):
    for value in good:
        got = check("f", value)
        assert type(got) is float and got == float(value)
    for value in bad:
        with pytest.raises(InputError, match=rf"^f: expected a {expected} number") as err:
            check("f", value)
        assert err.value.__cause__ is None  # float()'s own error is not chained


def test_whole_takes_ints_at_or_above_its_low_end_and_names_what_it_expected():
    import numpy as np

    from servocell._validate import whole

    assert whole("n", 2, 2) == 2 and type(whole("n", np.int32(5), 2)) is int
    for bad in (1, 2.0, True, "3", None):
        with pytest.raises(InputError) as err:
            whole("n", bad, 2)
        assert err.value.field == "n" and "an int >= 2" in str(err.value)
    with pytest.raises(InputError, match="a positive int"):
        whole("count", 0, 1, "a positive int")
