"""Input checks shared by the public functions (never ``assert``)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from servocell.errors import InputError


def as_array(
    name: str,
    value: Any,
    shape: Sequence[int | None] | None = None,
    *,
    finite: bool = True,
) -> np.ndarray:
    """Return ``value`` as a float ndarray, checking its shape.

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    value : array_like
        The value to convert.
    shape : sequence of int or None, optional
        Expected shape; ``None`` entries match any length. A leading ``...``
        is not supported: give the full shape.
    finite : bool
        Reject NaN and infinite entries.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(name, "a numeric array", value) from None
    if shape is not None:
        ok = arr.ndim == len(shape) and all(
            s is None or s == n for s, n in zip(shape, arr.shape, strict=True)
        )
        if not ok:
            want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
            if len(shape) == 1:
                want = want[:-1] + ",)"
            raise InputError(name, f"an array of shape {want}", f"shape {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise InputError(name, "finite values", value)
    return arr


def _number(name: str, value: Any, expected: str) -> float:
    """``value`` as a float; what is no number is refused as not ``expected``."""
    try:
        return float(value)
    except (TypeError, ValueError):
        raise InputError(name, expected, value) from None


def positive(name: str, value: Any) -> float:
    """Return ``value`` as a float, checking it is finite and > 0."""
    x = _number(name, value, "a positive number")
    if not np.isfinite(x) or x <= 0.0:
        raise InputError(name, "a positive number", value)
    return x


def non_negative(name: str, value: Any) -> float:
    """Return ``value`` as a float, checking it is finite and >= 0."""
    x = _number(name, value, "a non-negative number")
    if not np.isfinite(x) or x < 0.0:
        raise InputError(name, "a non-negative number", value)
    return x


def finite_float(name: str, value: Any) -> float:
    """Return ``value`` as a finite float."""
    x = _number(name, value, "a finite number")
    if not np.isfinite(x):
        raise InputError(name, "a finite number", value)
    return x


def whole(name: str, value: Any, low: int = 0, expected: str | None = None) -> int:
    """Return ``value`` as an int >= ``low``, refusing bools, floats and strings.

    ``expected`` words the error (default ``"an int >= low"``).
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise InputError(name, expected or f"an int >= {low}", value)
    return int(value)


def whole_frames(name: str, value: Any) -> int:
    """Return ``value`` as an int >= 0 (a count of frames: a latency), refusing bools."""
    return whole(name, value, 0, "a whole number of frames >= 0")


def joint_angles_within(
    section: str,
    angles_deg: dict[str, Sequence[float]],
    qlim_deg: np.ndarray,
    robot: str,
    error: type[InputError] = InputError,
) -> None:
    """Refuse joint angles (deg) outside a robot's limits, naming ``section.<name>``.

    Parameters
    ----------
    section : str
        Prefix of the field names (``"joint_loop"``, ``"settings"``).
    angles_deg : dict of str to sequence of float
        Field name -> joint angles, deg.
    qlim_deg : (n, 2) ndarray
        Lower and upper limit of each joint, deg.
    robot : str
        The robot's name, for the message.
    error : type
        The error raised (:class:`InputError` or a subclass).
    """
    for name, q in angles_deg.items():
        for i, (v, (lo, hi)) in enumerate(zip(q, qlim_deg, strict=True)):
            if not lo <= v <= hi:
                raise error(
                    f"{section}.{name}",
                    f"angles inside the {robot} joint limits (joint {i + 1}: "
                    f"[{lo:.6g}, {hi:.6g}] deg)",
                    list(q),
                )
