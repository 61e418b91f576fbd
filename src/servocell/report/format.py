"""Values as short text, for the report's tables (no HTML here)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

#: inline lists longer than this are elided in the middle (the data stays in metrics.json)
MAX_INLINE_ITEMS = 64


def format_number(value: Any) -> str:
    """A number (or scalar) as short text: 4 significant digits for floats.

    Integers are printed in full (seeds, counts); ``None`` is an em dash (a
    figure that does not exist, e.g. the settling time of a run that never
    settled); booleans are ``true``/``false`` as in the JSON file.
    """
    if value is None:
        return "\u2014"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        if value == 0:
            return "0"
        text = f"{value:.4g}"
        if "e" in text:
            mantissa, exponent = text.split("e")
            text = f"{mantissa}e{int(exponent)}"
        return text
    return str(value)


def format_exact(value: Any) -> str:
    """A value as written: floats to their shortest round-trip text, nothing rounded.

    For the inputs the user wrote (a cell's fields, a stage's parameters): a
    principal point of 1223.5 px stays ``1223.5`` where :func:`format_number` would
    show ``1224``. Containers as :func:`format_value`; other scalars as there.
    """
    if isinstance(value, float) and math.isfinite(value):
        if value == 0:
            return "0"
        text = repr(value)
        if "e" in text:  # 1e-06 -> 1e-6, as format_number writes exponents
            mantissa, exponent = text.split("e")
            text = f"{mantissa}e{int(exponent)}"
        return text.removesuffix(".0") if "e" not in text else text
    if is_scalar(value):
        return format_number(value)
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{k}: {format_exact(v)}" for k, v in value.items()) + "}"
    if isinstance(value, Sequence):
        return "[" + ", ".join(format_exact(v) for v in value) + "]"
    return str(value)


def is_scalar(value: Any) -> bool:
    """True for the JSON scalars (``None``, bool, int, float, str)."""
    return value is None or isinstance(value, (bool, int, float, str))


def format_value(value: Any) -> str:
    """Plain text for any JSON value: scalars formatted, containers shown compactly."""
    if is_scalar(value):
        return format_number(value)
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{k}: {format_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, Sequence):
        items = list(value)
        if len(items) > MAX_INLINE_ITEMS:
            head = ", ".join(format_value(v) for v in items[: MAX_INLINE_ITEMS - 4])
            tail = ", ".join(format_value(v) for v in items[-2:])
            return f"[{head}, \u2026, {tail}] ({len(items)} values)"
        return "[" + ", ".join(format_value(v) for v in items) + "]"
    return str(value)


def flatten(mapping: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested dicts as one level with dotted keys (lists are kept as values)."""
    flat: dict[str, Any] = {}
    for key, value in mapping.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            flat.update(flatten(value, f"{name}."))
        else:
            flat[name] = value
    return flat
