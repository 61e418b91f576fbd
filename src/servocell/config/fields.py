"""Every field of a cell file, listed (``servocell schema``).

:func:`fields` walks the cell's dataclasses, so the list is complete by
construction: one :class:`FieldInfo` per file key, with its dotted path, unit,
range, default and one-line description. :func:`render` prints them as a text
table, one section at a time; ``servocell schema --json`` prints the JSON schema
of :data:`~servocell.config.file.CellConfig` instead.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass
from typing import Any

from servocell.cell import model as m
from servocell.cell.quantity import file_name, from_si
from servocell.config.file import file_value

__all__ = ["FieldInfo", "fields", "render"]


@dataclass(frozen=True)
class FieldInfo:
    """One key of the file.

    Attributes
    ----------
    path : str
        Dotted file path (``camera.frame_rate_hz``).
    cell_path : str
        Dotted path of the :class:`~servocell.cell.Cell` field (SI name).
    unit : str
        Unit in the file (``""`` if none).
    range : str
        Allowed values (``"0.1 .. 2000"``, ``"> 0"``, a list of choices, lengths).
    default : object
        Default in the file's unit (``None``: unset, see the description).
    doc : str
        One-line description.
    """

    path: str
    cell_path: str
    unit: str
    range: str
    default: Any
    doc: str


def _bound(q: dict[str, Any], inclusive: str, strict: str) -> tuple[str, float] | None:
    if q[inclusive] is not None:
        return ("=", q[inclusive])
    if q[strict] is not None:
        return ("", q[strict])
    return None


def _range(q: dict[str, Any], tp: Any) -> str:
    parts = []
    lo, hi = _bound(q, "ge", "gt"), _bound(q, "le", "lt")
    if lo and hi and lo[0] == hi[0] == "=":
        parts.append(f"{lo[1]:g} .. {hi[1]:g}")
    else:
        parts += [f">{lo[0]} {lo[1]:g}"] if lo else []
        parts += [f"<{hi[0]} {hi[1]:g}"] if hi else []
    choices = _literals(tp)
    if choices:
        parts.append(" | ".join(choices))
    if q["length"] is not None:
        parts.append(f"length {q['length']}")
    if q["min_items"] is not None or q["max_items"] is not None:
        parts.append(f"{q['min_items'] or 0}..{q['max_items'] or 'any'} items")
    return ", ".join(parts)


def _literals(tp: Any) -> list[str]:
    if typing.get_origin(tp) is typing.Literal:
        return [str(a) for a in typing.get_args(tp)]
    out: list[str] = []
    for a in typing.get_args(tp):
        out += _literals(a)
    return out


def fields() -> list[FieldInfo]:
    """Every key of a cell file, in file order (top-level keys first)."""
    out = []
    top = {f.name: f for f in dataclasses.fields(m.Cell)}
    for name in ("name", "seed", "stages"):
        f = top[name]
        q = f.metadata["quantity"]
        rng = (
            " | ".join(m.STAGES)
            if name == "stages"
            else "letters, digits, _ -; 1..40"
            if name == "name"
            else "0 .. 2^63 - 1"
        )
        out.append(FieldInfo(name, name, q["unit"], rng, file_value(f.default), q["doc"]))
    for section, cls in m.SECTIONS.items():
        hints = typing.get_type_hints(cls, vars(m))
        for f in dataclasses.fields(cls):
            q = f.metadata["quantity"]
            out.append(
                FieldInfo(
                    f"{section}.{file_name(f)}",
                    f"{section}.{f.name}",
                    q["file_unit"] or q["unit"],
                    _range(q, hints[f.name]),
                    file_value(from_si(f, f.default)),
                    q["doc"],
                )
            )
    return out


def _value(v: Any) -> str:
    if v is None:
        return "unset"
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    return f"{v:g}" if isinstance(v, float) else str(v)


def render() -> str:
    """The fields as text: a block per section with key, unit, range, default, meaning."""
    lines = [
        "A cell file (TOML) has these keys; every one is optional except `stages`.",
        "Units are in the key's suffix; `servocell schema --json` gives the JSON schema.",
    ]
    section = None
    for info in fields():
        head = info.path.split(".")[0] if "." in info.path else ""
        if head != section:
            section = head
            doc = (m.SECTIONS[head].__doc__ or "").strip().splitlines()[0] if head else ""
            lines += ["", f"[{head}]  {doc}" if head else "(top level)"]
        key = info.path.split(".")[-1]
        unit = f" [{info.unit}]" if info.unit else ""
        lines.append(f"  {key}{unit} = {_value(info.default)}")
        lines.append(f"      {info.doc}" + (f"; {info.range}" if info.range else ""))
    return "\n".join(lines) + "\n"
