"""``DIR/manifest.json``: what an output folder holds, so that it describes itself.

Every run (``servocell reproduce``, ``servocell run``, ``servocell sweep``) writes
it beside ``metrics.json``; the report reads the folder only (this file, the
metrics and the figures), never the scenario registry. Layout::

    {
      "format": 1,
      "servocell_version": "...",          # of the last write
      "kind": "reproduction" | "user-cell" | "sweep",   # what the folder is (last writer)
      "config": {"file": "cell.toml", "path": "...", "sha256": "...",
                 "copy": "config.toml"},   # a user run: the file, copied byte for byte
      "scenarios": {
        "<id>": {
          "title": "...", "paper": "...",  # paper section, "" for our own
          "source": "registry" | "config" | "api",
          "params": {...},                 # every parameter of the run
          "seeds": {"seed": 1},            # the parameters that seed randomness
          "figures": ["<id>.png", "<id>-<name>.png"],
          "config": {"file": "cell.toml", "sha256": "..."},   # when a file was given
          "servocell_version": "...", "written_utc": "..."
        }
      },
      "sweep": {...}                       # a sweep folder: the validated sweep
    }

The engine and the seconds of each scenario are in ``metrics.json``. Scenario
entries are merged in one at a time, atomically (like ``metrics.json``), so an
interrupted run keeps the entries of the scenarios that finished.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from servocell import __version__
from servocell.folder import read_folder_json
from servocell.io import atomic_write_json, read_json_object

MANIFEST_NAME = "manifest.json"
FORMAT = 1
#: the kinds of output folder, by the command that writes them
KINDS = ("reproduction", "user-cell", "sweep")
#: ``servocell run`` copies its configuration file here (the same bytes)
CONFIG_COPY = "config.toml"
#: A user run's record of every cell parameter (:mod:`servocell.config.record`), and
#: the ``format`` it says it is: the report renders it without parsing the copy.
CELL_PARAMETERS_FILE = "cell-parameters.json"
CELL_PARAMETERS_FORMAT = "servocell-cell-parameters"


def file_sha256(path: Path | str) -> str:
    """Hex SHA-256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def config_record(path: Path | str) -> dict[str, str]:
    """``{"file": <name>, "path": <as given>, "sha256": <hex>}`` of a configuration file."""
    path = Path(path)
    return {"file": path.name, "path": str(path), "sha256": file_sha256(path)}


def plain(value: Any) -> Any:
    """A parameter value as JSON: non-finite floats as text (``"inf"``), others by ``repr``.

    Parameters are inputs, not results: an infinite bound is legitimate there,
    and the file still holds no NaN or infinity token.
    """
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        return plain(value.tolist())
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return value if math.isfinite(value) else str(value)
    return repr(value)


def seeds_of(params: Mapping[str, Any]) -> dict[str, Any]:
    """The parameters named ``seed`` or ``*_seed`` (top level)."""
    return {k: plain(v) for k, v in params.items() if k == "seed" or k.endswith("_seed")}


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def scenario_entry(
    *,
    title: str,
    paper: str,
    params: Mapping[str, Any],
    figures: Sequence[str],
    source: str,
    config: Mapping[str, str] | None = None,
) -> dict[str, Any]:
    """One scenario's entry (see the module docstring for the keys).

    Parameters
    ----------
    title, paper : str
        As registered (``paper`` is ``""`` for a scenario of our own).
    params : mapping
        The parameters the scenario ran with.
    figures : sequence of str
        File names of its figures, relative to the folder.
    source : {"registry", "config", "api"}
        A registered paper scenario, a stage of a user configuration, or a
        scenario built in Python and run with ``run_scenarios``.
    config : mapping, optional
        :func:`config_record` of the configuration file.
    """
    entry: dict[str, Any] = {
        "title": title,
        "paper": paper,
        "source": source,
        "params": plain(dict(params)),
        "seeds": seeds_of(params),
        "figures": list(figures),
    }
    if config is not None:
        entry["config"] = dict(config)
    entry["servocell_version"] = __version__
    entry["written_utc"] = _now()
    return entry


def read_manifest(out_dir: Path | str) -> dict[str, Any] | None:
    """The manifest of ``out_dir``, or ``None`` when the folder has none (an older version).

    Read as the folder's own regular file, size-capped
    (:func:`servocell.folder.read_folder_json`): the folder may be someone else's.

    Raises
    ------
    OutputFileError
        If the file exists but is not a JSON object.
    FolderFileRefused
        If it is not a regular file of the folder (a link out, a loop, a FIFO, a folder).
    """
    return read_folder_json(out_dir, MANIFEST_NAME)


def _write(out_dir: Path, data: dict[str, Any]) -> None:
    data["format"] = FORMAT
    data["servocell_version"] = __version__
    ordered = {"format": data.pop("format"), "servocell_version": data.pop("servocell_version")}
    atomic_write_json(out_dir / MANIFEST_NAME, {**ordered, **data})


def record_scenario(out_dir: Path | str, scenario_id: str, entry: Mapping[str, Any]) -> None:
    """Merge one scenario's entry into ``out_dir/manifest.json`` (created if missing)."""
    out_dir = Path(out_dir)
    data = read_json_object(out_dir / MANIFEST_NAME)
    scenarios = data.get("scenarios")
    if not isinstance(scenarios, dict):
        scenarios = {}
    scenarios[scenario_id] = dict(entry)
    data["scenarios"] = scenarios
    _write(out_dir, data)


def forget_entry(out_dir: Path | str, scenario_id: str) -> None:
    """Remove one scenario's entry from ``out_dir/manifest.json`` (when it has one)."""
    out_dir = Path(out_dir)
    data = read_json_object(out_dir / MANIFEST_NAME)
    scenarios = data.get("scenarios")
    if isinstance(scenarios, dict) and scenarios.pop(scenario_id, None) is not None:
        _write(out_dir, data)


def reorder_scenarios(
    out_dir: Path | str, order: Callable[[dict[str, Any]], dict[str, Any]]
) -> None:
    """Rewrite ``out_dir/manifest.json`` with its scenario entries as ``order`` returns them.

    ``order`` gets the entries by id and returns the same entries in the new order.
    """
    out_dir = Path(out_dir)
    data = read_json_object(out_dir / MANIFEST_NAME)
    scenarios = data.get("scenarios")
    if not isinstance(scenarios, dict):
        return
    data["scenarios"] = order(scenarios)
    _write(out_dir, data)


def record_sweep(out_dir: Path | str, sweep: Mapping[str, Any]) -> None:
    """Set the ``sweep`` entry of ``out_dir/manifest.json`` (created if missing), kind sweep."""
    out_dir = Path(out_dir)
    data = read_json_object(out_dir / MANIFEST_NAME)
    data["kind"] = "sweep"
    data["sweep"] = {**plain(dict(sweep)), "written_utc": _now()}
    _write(out_dir, data)


def record_folder(out_dir: Path | str, kind: str, config: Mapping[str, str] | None = None) -> None:
    """Set what ``out_dir`` is (``kind``, one of :data:`KINDS`) and its configuration file.

    ``config`` (a :func:`config_record`, with ``copy`` naming the copy in the
    folder) replaces the folder's; ``None`` removes it (a reproduction has no file).
    """
    if kind not in KINDS:
        raise ValueError(f"kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    out_dir = Path(out_dir)
    data = read_json_object(out_dir / MANIFEST_NAME)
    data["kind"] = kind
    data.pop("config", None)
    if config is not None:
        data["config"] = dict(config)
    _write(out_dir, data)


def copy_config(out_dir: Path | str, config: Path | str) -> dict[str, str]:
    """Copy the configuration file's bytes to ``out_dir/config.toml``; its record with ``copy``."""
    from servocell.io import atomic_write_bytes

    data = Path(config).read_bytes()
    atomic_write_bytes(Path(out_dir) / CONFIG_COPY, data)
    path = Path(config)
    return {
        "file": path.name,
        "path": str(path),
        "sha256": hashlib.sha256(data).hexdigest(),
        "copy": CONFIG_COPY,
    }
