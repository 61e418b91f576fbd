"""The xacro expression evaluator: Python's values for the subset, refusals outside it."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from servocell.robots.xacro_expressions import Evaluator, Refused


class NameSpace(dict):
    """Stands in for xacro's NameSpace: attributes are its keys."""

    def __getattr__(self, name):
        return self[name]


def _evaluator():
    return Evaluator((NameSpace,), [])


SYMBOLS = {
    "L": 0.5,
    "n": 3,
    "prefix": "arm_",
    "dims": [0.1, 0.2, 0.3],
    "cfg": {"mass": 2.5, "name": "link"},
    "pi": math.pi,
    "radians": math.radians,
    "sin": math.sin,
    "len": len,
    "str": str,
    "int": int,
    "math": NameSpace(pi=math.pi, cos=math.cos, sqrt=math.sqrt),
    "python": NameSpace(type=type, vars=vars, sum=sum, range=range, sorted=sorted),
}


@pytest.mark.parametrize(
    "text",
    [
        "L * 2 + n / 4 - 1", "-L ** 2", "n // 2 % 2", "pi / 2", "radians(90)",
        "math.cos(math.pi)", "math.sqrt(L)", "prefix + 'link' + str(n)",
        "dims[1] * 2", "dims[-1]", "dims[::2]", "cfg['mass']", "cfg.get('name')",
        "L if n > 2 else -L", "n > 2 and L < 1", "not n", "1 < n <= 3",
        "'arm' in prefix", "[d * 2 for d in dims if d > 0.15]", "{k: 1 for k in 'ab'}",
        "python.sum(python.range(10))", "python.sorted(dims, reverse=True)",
        "prefix.upper().strip('_')", "len(dims)", "int(L * 10)", "(1, 2)[0]",
        "f'{prefix}{n:03d}'", "'x'.join(['a', 'b'])", "True or 1 / 0",
    ],
)  # fmt: skip
def test_values_are_pythons(text):
    assert _evaluator().evaluate(text, SYMBOLS) == eval(text, dict(SYMBOLS))


@pytest.mark.parametrize(
    "text",
    [
        "python.type(1)", "python.vars", "().__class__", "L.__class__", "__import__('os')",
        "(lambda: 1)()", "'{0.__class__}'.format(1)", "cfg['__x']", "_secret",
        "python.sum(map(python.type, [1]))", "python.sorted([1], key=python.type)",
        "[x for x in ().__class__.__mro__]", "9**9**9", "'a' * 10**10", "[0] * 10**9",
        "python.range(10**12)", "[1 for i in python.range(3000) for j in python.range(3000)]",
        "dims.__len__()", "prefix.format(1)", "{**cfg}", "f'{cfg}'", "(x := 1)",
        # the red team's escapes: a namespace's methods, functions as values or items,
        # a starred list of functions, a dunder key through get, key= callables
        "list(python.values())", "dict(python)", "[python.sum]", "python.sum(*[len])",
        "python.sorted([1], key=len)", "max([1, 2], key=len)", "cfg.get('__class__')",
        "python.sum([str])", "(len if n else str)", "{'f': len}", "[f for f in [len]]",
    ],
)  # fmt: skip
def test_what_reaches_code_or_exhausts_the_machine_is_refused(text):
    # a namespace's own methods are not its entries: that lookup is a NameError
    with pytest.raises((Refused, NameError)):
        _evaluator().evaluate(text, SYMBOLS)


def test_an_unknown_name_is_a_name_error_as_in_python():
    with pytest.raises(NameError, match="'nope'"):
        _evaluator().evaluate("nope + 1", SYMBOLS)


_numbers = st.one_of(st.integers(-50, 50), st.floats(-1e3, 1e3, allow_nan=False))
_ops = st.sampled_from(["+", "-", "*", "/", "//", "%", "**", "<", "==", "and", "or"])


@st.composite
def _arithmetic(draw, depth=3):
    if depth == 0 or draw(st.booleans()):
        return repr(draw(_numbers))
    left, right = draw(_arithmetic(depth - 1)), draw(_arithmetic(depth - 1))
    op = draw(_ops)
    if op == "**":
        right = repr(draw(st.integers(-3, 3)))
    return f"({left} {op} {right})"


@settings(max_examples=300, deadline=None)
@given(_arithmetic())
def test_any_arithmetic_expression_evaluates_as_python_does(text):
    try:
        expected = eval(text, {})
    except (ZeroDivisionError, OverflowError, ValueError, TypeError) as exc:
        with pytest.raises(type(exc)):
            _evaluator().evaluate(text, {})
        return
    got = _evaluator().evaluate(text, {})
    assert got == expected or (got != got and expected != expected)
