"""Generate the tables of docs/configuration.md from the cell's schema.

The field table comes from :func:`servocell.config.fields.fields` and the stage
table from :data:`servocell.scenarios.cell_stages.UNUSED`, so the page lists exactly the
keys a file can have and what each stage reads. Each table sits between a pair
of markers (``<!-- BEGIN generated: NAME -->`` ... ``<!-- END generated: NAME -->``)
and is replaced whole.

    python docs/_make_fields.py           # rewrite docs/configuration.md
    python docs/_make_fields.py --check   # exit 1 if the page is out of date

``tests/test_docs_configuration.py`` runs the check.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Any

from servocell.cell.model import SECTIONS, STAGES
from servocell.config.fields import FieldInfo, fields
from servocell.scenarios.cell_stages import UNUSED

PAGE = Path(__file__).resolve().parent / "configuration.md"

#: a list default longer than this is shown as its ends and its length
_LONGEST_LIST = 6


def _number(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def _value(v: Any) -> str:
    if v is None:
        return "unset"
    if isinstance(v, str):
        return f'`"{v}"`'
    if isinstance(v, list):
        items = [_value(x).strip("`") for x in v]
        if len(items) > _LONGEST_LIST:
            items = [*items[:2], "...", items[-1]]
            return f"`[{', '.join(items)}]` ({len(v)} values)"
        return f"`[{', '.join(items)}]`"
    return f"`{_number(v)}`"


def _cell(text: str) -> str:
    # a | inside a table cell ends the cell in Markdown
    return text.replace("|", "\\|")


def _row(f: FieldInfo) -> str:
    key = f.path.split(".")[-1]
    cells = [f"`{key}`", f.unit or "", _cell(f.range), _value(f.default), _cell(f.doc)]
    return "| " + " | ".join(cells) + " |"


def fields_table() -> str:
    """Every key of a cell file: a table per section (key, unit, range, default, meaning)."""
    head = "| key | unit | range | default | meaning |\n|---|---|---|---|---|"
    groups: dict[str, list[FieldInfo]] = {}
    for f in fields():
        section = f.path.split(".")[0] if "." in f.path else ""
        groups.setdefault(section, []).append(f)
    out = []
    for section, rows in groups.items():
        if section:
            doc = (SECTIONS[section].__doc__ or "").strip().splitlines()[0]
            out.append(f"### `[{section}]`\n\n{doc}\n")
        else:
            out.append("### Top level\n")
        out.append(head + "\n" + "\n".join(_row(f) for f in rows) + "\n")
    return "\n".join(out)


def _file_path(cell_path: str, by_cell: dict[str, str]) -> str:
    """A CELL path (``goals.position_m``) as the file writes it (``goals.position_mm``)."""
    if cell_path in SECTIONS:
        return f"[{cell_path}]"
    return by_cell[cell_path]


def stages_table() -> str:
    """Which cell sections each stage reads (a matrix), then each stage's unread fields and why."""
    by_cell = {f.cell_path: f.path for f in fields()}
    n_fields = {s: sum(1 for f in fields() if f.path.startswith(s + ".")) for s in SECTIONS}
    lines = [
        "| section | " + " | ".join(f"`{s}`" for s in STAGES) + " |",
        "|---|" + "---|" * len(STAGES),
    ]
    # a study section is its own stage's (UNUSED lists only the cell's sections)
    for section in (s for s in SECTIONS if s not in STAGES):
        row = []
        for stage in STAGES:
            unused = UNUSED[stage]
            if section in unused:
                row.append("\u2014")
                continue
            k = sum(1 for p in unused if p.startswith(section + "."))
            row.append("all" if k == 0 else f"{n_fields[section] - k} of {n_fields[section]}")
        lines.append(f"| `[{section}]` | " + " | ".join(row) + " |")
    lines.append("")
    for stage in STAGES:
        items = sorted(UNUSED[stage].items(), key=lambda kv: _file_path(kv[0], by_cell))
        lines.append(f"- `{stage}` does not read:")
        for path, why in items:
            lines.append(f"  - `{_file_path(path, by_cell)}`: {why}")
    return "\n".join(lines) + "\n"


GENERATED = {"fields": fields_table, "stages": stages_table}


def render(page: str) -> str:
    """``page`` with every generated block replaced by its current content."""
    for name, make in GENERATED.items():
        pattern = re.compile(
            rf"(<!-- BEGIN generated: {name} [^>]*-->\n).*?(<!-- END generated: {name} -->)",
            re.S,
        )
        if not pattern.search(page):
            raise ValueError(f"{PAGE.name}: no generated block {name!r}")
        block = "\n" + make() + "\n"
        page = pattern.sub(lambda m, block=block: m.group(1) + block + m.group(2), page)
    return page


def main(argv: list[str]) -> int:
    text = PAGE.read_text(encoding="utf-8")
    new = render(text)
    if "--check" in argv:
        if new != text:
            print(f"{PAGE}: out of date; run python docs/_make_fields.py", file=sys.stderr)
            return 1
        return 0
    PAGE.write_text(new, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
