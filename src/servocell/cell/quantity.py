"""One field of a cell: its SI name, the unit it has in the file, range and meaning.

A :class:`~servocell.cell.model.Cell` section is a frozen dataclass whose fields
hold SI values (m, rad, s, Hz, kg, ...); each field is declared with
:func:`quantity`, which records what the file, the schema and the validator need.
The file name of a field is its SI name with the file's unit: a field ``phi_rad``
declared with ``file_unit="deg"`` is ``phi_deg`` in the file (its value converted
by pi / 180), ``error_m`` with ``file_unit="mm"`` is ``error_mm`` (x 1e-3). Every
other field has the same name and value in the file and in the cell.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

#: File units other than SI and their factor to SI, with the SI suffix they replace.
FILE_UNITS: dict[str, tuple[float, str]] = {
    "deg": (math.pi / 180.0, "rad"),
    "mm": (1e-3, "m"),
}


#: Radians per degree (the cell's defaults are written in degrees).
DEG = math.pi / 180.0

#: A point or an xyz / roll-pitch-yaw triple (m or rad).
Vec3 = tuple[float, float, float]
#: The six joint angles of a robot, rad.
Joints = tuple[float, float, float, float, float, float]


def radians(*degrees: float) -> tuple[float, ...]:
    """The angles ``degrees`` in radians (for defaults written in degrees)."""
    return tuple(v * DEG for v in degrees)


def quantity(
    default: Any,
    doc: str,
    unit: str = "",
    *,
    file_unit: str | None = None,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    length: int | None = None,
    min_items: int | None = None,
    max_items: int | None = None,
) -> Any:
    """A dataclass field with the metadata of a cell quantity.

    Parameters
    ----------
    default : object
        Default value in SI units (tuples for sequences; ``None`` when optional).
    doc : str
        One line: what the quantity is (and what ``None`` means, if allowed).
    unit : str
        SI unit of the cell value (``"m"``, ``"rad"``, ``"s"``, ``""`` if none).
    file_unit : {"deg", "mm"}, optional
        Unit in the file when it is not the SI one.
    ge, gt, le, lt : float, optional
        Range of each number, in the *file's* unit (what a user writes).
    length : int, optional
        Exact length of a sequence (of each row, for a sequence of rows).
    min_items, max_items : int, optional
        Number of items (rows) of a variable-length sequence.
    """
    if file_unit is not None and file_unit not in FILE_UNITS:
        raise ValueError(f"file_unit: expected one of {sorted(FILE_UNITS)}, got {file_unit!r}")
    meta = {
        "doc": doc,
        "unit": unit,
        "file_unit": file_unit,
        "ge": ge,
        "gt": gt,
        "le": le,
        "lt": lt,
        "length": length,
        "min_items": min_items,
        "max_items": max_items,
    }
    return dataclasses.field(default=default, metadata={"quantity": meta})


def file_name(f: dataclasses.Field) -> str:
    """The name of a cell field in the file (its unit suffix as written there)."""
    unit = f.metadata["quantity"]["file_unit"]
    if unit is None:
        return f.name
    si = "_" + FILE_UNITS[unit][1]
    if not f.name.endswith(si):
        raise ValueError(f"{f.name}: a field in {unit} in the file must end in {si}")
    return f.name[: -len(si)] + "_" + unit


def to_si(f: dataclasses.Field, value: Any) -> Any:
    """A file value converted to the cell's SI unit (numbers in nested tuples too)."""
    unit = f.metadata["quantity"]["file_unit"]
    if unit is None or value is None:
        return value
    return _scale(value, FILE_UNITS[unit][0])


def from_si(f: dataclasses.Field, value: Any) -> Any:
    """A cell value in the file's unit (the inverse of :func:`to_si`)."""
    unit = f.metadata["quantity"]["file_unit"]
    if unit is None or value is None:
        return value
    return _scale(value, 1.0 / FILE_UNITS[unit][0])


def significant(x: float) -> float:
    """``x`` to 12 significant digits: 20.0, not 20.000000000000004 back from radians."""
    return float(f"{x:.12g}")


def _scale(value: Any, k: float) -> Any:
    if isinstance(value, (list, tuple)):
        return tuple(_scale(v, k) for v in value)
    return value * k


@dataclasses.dataclass(frozen=True)
class Range:
    """The range of a number: ``lo <= x <= hi`` (``<`` where the bound is open).

    Built from a field's declaration (:func:`declared_range`), so a value read from a
    file is held to the range of the same value written inline; ``source`` says
    where the numbers come from, for the message.
    """

    lo: float
    hi: float
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""
    source: str = ""

    def __contains__(self, x: float) -> bool:
        # NaN compares false everywhere, so it is outside every range
        above = x > self.lo if self.lo_open else x >= self.lo
        below = x < self.hi if self.hi_open else x <= self.hi
        return bool(above and below)

    def describe(self) -> str:
        """``"within [0.1, 1e+07] px (from camera.fu_m / camera.pixel_pitch_m)"``."""
        left, right = "(" if self.lo_open else "[", ")" if self.hi_open else "]"
        unit = f" {self.unit}" if self.unit else ""
        source = f" ({self.source})" if self.source else ""
        return f"within {left}{self.lo:g}, {self.hi:g}{right}{unit}{source}"


def declared_range(cls: type, name: str, section: str) -> Range:
    """The range a cell field declares (file units), as a :class:`Range`.

    Parameters
    ----------
    cls : dataclass type
        The section class (``servocell.cell.model.Camera``).
    name : str
        The field's (SI) name (``"fu_m"``).
    section : str
        The section's name in the file (``"camera"``), for the message.
    """
    f = next(f for f in dataclasses.fields(cls) if f.name == name)
    q = f.metadata["quantity"]
    lo, hi = (
        q["gt"] if q["gt"] is not None else q["ge"],
        q["lt"] if q["lt"] is not None else q["le"],
    )
    if lo is None or hi is None:
        raise ValueError(f"{section}.{name} declares no closed range")
    return Range(
        float(lo),
        float(hi),
        lo_open=q["gt"] is not None,
        hi_open=q["lt"] is not None,
        unit=q["file_unit"] or q["unit"],
        source=f"the range of {section}.{file_name(f)}",
    )
