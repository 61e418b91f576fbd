"""User cells from a file (kept as the historic entry point; see :mod:`servocell.cell`).

``load_config`` / ``parse_config`` read and validate a cell file into a
:class:`~servocell.cell.Cell`; :data:`CellConfig` is the pydantic model of the
file, generated from the cell's dataclasses; ``schema()`` its JSON schema.
"""

from __future__ import annotations

from typing import Any

from servocell.cell.file import CellConfig, ConfigError, load_cell, parse_cell
from servocell.cell.model import STAGES

__all__ = ["STAGES", "CellConfig", "ConfigError", "load_config", "parse_config", "schema"]

load_config = load_cell
parse_config = parse_cell


def schema() -> dict[str, Any]:
    """The JSON schema of a cell file."""
    return CellConfig.model_json_schema()
