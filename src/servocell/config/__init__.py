"""User cells from a file: the loader above the models.

:func:`load_cell` / :func:`parse_cell` read and validate a cell file into a
:class:`~servocell.cell.Cell` (:mod:`~servocell.config.file`: strict validation,
errors naming the dotted field, the robot and calibration files a cell names read as
data); :data:`CellConfig` is the pydantic model of the file, generated from the cell's
dataclasses; :func:`schema` its JSON schema; :mod:`~servocell.config.fields` lists
every field (``servocell schema``). ``load_config`` / ``parse_config`` are the
historic names of the loader.
"""

from __future__ import annotations

from typing import Any

from servocell.cell.model import STAGES
from servocell.config.file import CellConfig, ConfigError, check_cell, load_cell, parse_cell

__all__ = [
    "STAGES",
    "CellConfig",
    "ConfigError",
    "check_cell",
    "load_cell",
    "load_config",
    "parse_cell",
    "parse_config",
    "schema",
]

load_config = load_cell
parse_config = parse_cell


def schema() -> dict[str, Any]:
    """The JSON schema of a cell file."""
    return CellConfig.model_json_schema()
