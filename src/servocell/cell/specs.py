"""What a stage spec is: a frozen dataclass of one stage's inputs, each field traced to the cell.

A stage of a :class:`~servocell.cell.model.Cell` runs on a *spec*: a frozen dataclass
(:class:`StageSpec`) whose fields keep the cell's names and SI units. Each field is
declared with :func:`from_cell` (the dotted ``Cell`` field paths it is built from)
or :func:`method` (a constant or rule of the stage's method, with the reason), or
both (a value derived from cell fields by a rule of the method). The specs
themselves are :mod:`servocell.cell.stage_specs`; ``tests/cell/test_specs.py``
checks that every path resolves on ``Cell`` and that a field taken from one path
holds that field's value unchanged.

A spec is built from a cell (``Spec.from_cell(cell)``), from the flat mapping the
paper's registered scenarios and the manifest use (:meth:`StageSpec.from_mapping`:
the keys are the field names, or a file unit's name of one, ``q_start_deg`` for
``q_start_rad``), changed with :meth:`StageSpec.replace`, and recorded as a flat
JSON-able mapping (:meth:`StageSpec.as_record`, what ``manifest.json`` and the
report show).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar, TypeVar

from servocell.cell.model import Cell
from servocell.cell.quantity import FILE_UNITS
from servocell.errors import InputError
from servocell.names import renamed_hint

__all__ = ["StageSpec", "cell_paths", "cell_value", "from_cell", "method", "method_reason"]

S = TypeVar("S", bound="StageSpec")

_MISSING: Any = dataclasses.MISSING


def from_cell(*paths: str, why: str | None = None, default: Any = _MISSING) -> Any:
    """A spec field built from the cell fields ``paths`` (dotted, e.g. ``camera.frame_noise_m``).

    ``why``: the rule of the stage's method that derives it, when it is not the one
    field's value as it stands (a horizon rounded to the frame grid, a sum of two).
    Such a field has no default unless given one (``default``: the value when the
    rule reads none of the fields, ``None`` for a robot only an option turns): the
    default of one taken as it stands is the default cell's
    (:meth:`StageSpec.from_mapping`), so defaults live in the cell model.
    """
    if not paths:
        raise ValueError("from_cell: give at least one cell field path")
    if default is not _MISSING and why is None:
        raise ValueError("from_cell: a default only for a field a rule derives (give why)")
    return dataclasses.field(default=default, metadata={"cell_paths": paths, "method": why})


def method(why: str, default: Any = _MISSING) -> Any:
    """A spec field that is a constant of the stage's method (an integration step, a setting)."""
    if not why.strip():
        raise ValueError("method: give the reason in one line")
    return dataclasses.field(default=default, metadata={"cell_paths": (), "method": why})


def cell_paths(f: dataclasses.Field) -> tuple[str, ...]:
    """The cell field paths a spec field is built from (``()`` for a method constant)."""
    return tuple(f.metadata.get("cell_paths", ()))


def method_reason(f: dataclasses.Field) -> str | None:
    """The method rule or constant behind a spec field, or ``None`` (the cell's value as is)."""
    return f.metadata.get("method")


def cell_value(cell: Any, path: str) -> Any:
    """The value of the dotted field ``path`` of ``cell`` (``AttributeError`` if none)."""
    value = cell
    for part in path.split("."):
        value = getattr(value, part)
    return value


def _as_is(f: dataclasses.Field) -> bool:
    """A spec field that is one cell field's value as it stands (no rule of the method)."""
    return len(cell_paths(f)) == 1 and method_reason(f) is None


def _default(f: dataclasses.Field) -> Any:
    """A spec field's default: its own (a method constant) or the default cell's value."""
    if f.default is not _MISSING:
        return f.default
    return cell_value(Cell(), cell_paths(f)[0]) if _as_is(f) else _MISSING


def _frozen(value: Any) -> Any:
    """Lists (a mapping's, JSON's) as tuples, nested: a spec holds only immutable values."""
    if isinstance(value, (list, tuple)):
        return tuple(_frozen(v) for v in value)
    return value


def _plain(value: Any) -> Any:
    """Tuples as lists, nested (the JSON form of the record)."""
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def _typed(value: Any, hint: Any) -> Any:
    """A whole number given for a ``float`` field as a float (what the run functions took).

    Anything else is kept as given: the stage's own checks name the field.
    """
    if hint in ("float", float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def _to_si(value: Any, factor: float) -> Any:
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, (list, tuple)):
        return tuple(_to_si(v, factor) for v in value)
    # the same product the run functions took (np.deg2rad is x * (pi / 180)): same bits
    return value * factor


@dataclasses.dataclass(frozen=True)
class StageSpec:
    """Base of the stage specs: build from a mapping, replace, record.

    Subclasses are frozen dataclasses whose fields are declared with
    :func:`from_cell` or :func:`method`, and give ``from_cell(cell)``.
    """

    #: Old keys of the flat mappings -> the field's name (or its file-unit name).
    ALIASES: ClassVar[Mapping[str, str]] = {}
    #: The stage (a key of :data:`servocell.cell.model.STAGES`).
    STAGE: ClassVar[str] = ""

    @classmethod
    def from_cell(cls: type[S], cell: Cell) -> S:
        """The stage's spec for ``cell``.

        A field taken from one cell field as it stands gets that field's value; the
        fields a rule of the method derives come from :meth:`derived`; method
        constants keep their defaults.
        """
        fields = [f for f in dataclasses.fields(cls) if _as_is(f)]
        values = {f.name: cell_value(cell, cell_paths(f)[0]) for f in fields}
        return cls(**values, **cls.derived(cell))

    @classmethod
    def derived(cls, cell: Cell) -> dict[str, Any]:
        """The fields a rule of the stage's method derives from ``cell`` (none here)."""
        return {}

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """The spec's field names, in declaration order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_mapping(cls: type[S], m: Mapping[str, Any]) -> S:
        """The spec from a flat mapping (a registered scenario's parameters, a record).

        A key is a field's name, or its name in a file unit (``_deg`` for ``_rad``,
        ``_mm`` for ``_m``: the value is converted to SI, element by element), or an
        old key of :attr:`ALIASES`. A field left out takes its default: a method
        constant's own, or the default cell's value of the field it comes from (a
        field derived by a rule of the method has none and must be given).

        Raises
        ------
        InputError
            A key that is none of these (naming it and the expected keys), or a
            field without a default that is missing.
        """
        names = set(cls.field_names())
        hints = {f.name: f.type for f in dataclasses.fields(cls)}
        values: dict[str, Any] = {}
        for key, value in m.items():
            name, factor = cls._field_of(cls.ALIASES.get(key, key), names)
            if name is None:
                raise InputError(
                    f"{cls.__name__} key {key!r}{renamed_hint(key)}",
                    f"one of {sorted(names)}",
                    key,
                )
            if name in values:
                raise InputError(f"{cls.__name__}.{name}", "one key for the field", key)
            value = _frozen(value) if factor is None else _to_si(value, factor)
            values[name] = _typed(value, hints[name])
        missing = []
        for f in dataclasses.fields(cls):
            if f.name not in values:
                values[f.name] = _default(f)
                if values[f.name] is _MISSING:
                    missing.append(f.name)
        if missing:
            raise InputError(f"{cls.__name__}", f"the keys {missing}", sorted(m))
        return cls(**values)

    @staticmethod
    def _field_of(key: str, names: set[str]) -> tuple[str | None, float | None]:
        """The field ``key`` names and the factor from its unit to SI (``None``: as is)."""
        if key in names:
            return key, None
        for unit, (factor, si) in FILE_UNITS.items():
            if key.endswith("_" + unit):
                name = key[: -len(unit)] + si
                if name in names:
                    return name, factor
        return None, None

    def replace(self: S, **changes: Any) -> S:
        """A copy with fields changed (by their names, SI values): a sweep's override.

        Raises
        ------
        InputError
            A name that is not a field of the spec.
        """
        names = set(self.field_names())
        unknown = sorted(set(changes) - names)
        if unknown:
            raise InputError(
                f"{type(self).__name__} fields", f"names among {sorted(names)}", unknown
            )
        return dataclasses.replace(self, **{k: _frozen(v) for k, v in changes.items()})

    def as_record(self) -> dict[str, Any]:
        """The spec as a flat JSON-able mapping (field name -> value, tuples as lists).

        What ``manifest.json`` records and the report shows;
        ``from_mapping(spec.as_record()) == spec``.
        """
        return {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}
