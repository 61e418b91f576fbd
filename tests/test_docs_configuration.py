"""docs/configuration.md: its generated tables are current and its numbers are the code's."""

import importlib.util
import re
from pathlib import Path

import pytest

from servocell.cell import Cell
from servocell.config import parse_cell
from servocell.config.fields import fields
from servocell.scenarios.cell_stages import sampled_step

DOCS = Path(__file__).resolve().parents[1] / "docs"
PAGE = DOCS / "configuration.md"


def _generator():
    spec = importlib.util.spec_from_file_location("_make_fields", DOCS / "_make_fields.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_generated_tables_are_current():
    text = PAGE.read_text(encoding="utf-8")
    assert _generator().render(text) == text, "run: python docs/_make_fields.py"


def test_every_key_of_the_schema_has_a_row():
    text = PAGE.read_text(encoding="utf-8")
    for f in fields():
        section, _, key = f.path.rpartition(".")
        block = text.split(f"### `[{section}]`" if section else "### Top level")[1]
        block = block.split("\n### ")[0]
        assert re.search(rf"^\| `{re.escape(key)}` \|", block, re.M), f.path


def test_the_documented_defaults_are_the_cells():
    """A file with every default written out (as the schema lists them) is the default Cell."""
    data: dict = {}
    for f in fields():
        if f.default is None:
            continue
        section, _, key = f.path.rpartition(".")
        (data.setdefault(section, {}) if section else data)[key] = f.default
    assert parse_cell(data) == Cell()


def _frame_rate_rows(text):
    block = text.split("## Any frame rate")[1].split("\n## ")[0]
    for line in block.splitlines():
        m = re.match(r"\| ([\d, ]+) \| ([\d.]+) ms \| ([\d.]+) ms", line)
        if m:
            for rate in m.group(1).split(","):
                yield float(rate), float(m.group(2)), float(m.group(3))


def test_the_frame_rate_table_is_what_the_stages_use():
    rows = list(_frame_rate_rows(PAGE.read_text(encoding="utf-8")))
    assert len(rows) == 5
    for rate, out_ms, dt_ms in rows:
        dt, out = sampled_step(rate, 5e-4)
        assert out * 1e3 == pytest.approx(out_ms, abs=5e-5), rate
        assert dt * 1e3 == pytest.approx(dt_ms, abs=5e-5), rate
        # every frame on an output sample, every output sample on a step
        assert (1 / rate) / out == pytest.approx(round((1 / rate) / out), abs=1e-9)
        assert out / dt == pytest.approx(round(out / dt), abs=1e-9) and dt <= 5e-4
