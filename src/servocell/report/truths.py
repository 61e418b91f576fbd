"""What a user cell's report says beyond the metrics, read from the folder alone.

- which cell fields each stage read, and why it left the others (``<id>-fields.json``,
  written by ``servocell run``: :func:`servocell.userrun.fields_record`);
- every field the configuration file sets that no stage of the run read (the file's
  own keys, from the folder's copy, against the union of the stages' ``read``);
- each robot a stage ran, by its name (a URDF's ``<robot name=...>``, a table's
  ``name``) and its source (the model as the cell names it);
- a stage that failed while running (``metrics["failed"]``: its type and message).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from html import escape
from pathlib import Path
from typing import Any

from servocell.folder import FolderFileRefused, read_folder_json
from servocell.io import OutputFileError

__all__ = [
    "FIELDS_SUFFIX",
    "NEWLY_READ_DEFAULTS",
    "failure_of",
    "fields_html",
    "newly_read_defaults",
    "robots_html",
    "set_paths",
    "stage_fields",
    "unread_fields",
]

#: ``<id>-fields.json``: the fields a stage read (:data:`servocell.userrun.FIELDS_FILE`)
FIELDS_SUFFIX = "-fields.json"
#: the id of the report's list of fields set and not read (for links)
UNREAD_ID = "fields-unread"


def stage_fields(out_dir: Path | str, sid: str) -> dict[str, Any] | None:
    """The stage's record of the fields it read, or ``None`` (absent, refused, malformed).

    A record is usable only with a list of strings ``read``; anything else counts as
    none (a folder from an older servocell, or edited): the page then says it cannot tell.
    """
    try:
        record = read_folder_json(out_dir, sid + FIELDS_SUFFIX)
    except (FolderFileRefused, OutputFileError):
        return None
    if not isinstance(record, dict):
        return None
    read = record.get("read")
    if not isinstance(read, list) or not all(isinstance(k, str) for k in read):
        return None
    return record


def set_paths(given: Mapping[str, Any]) -> list[str]:
    """The dotted file paths a configuration file sets, in file order.

    Top-level keys that are not tables (``name``, ``seed``, ``stages``) are their
    own path; a table's keys are ``<table>.<key>``.
    """
    out = []
    for key, value in given.items():
        if isinstance(value, Mapping):
            out += [f"{key}.{k}" for k in value]
        else:
            out.append(str(key))
    return out


def unread_fields(
    given: Mapping[str, Any] | None, records: Mapping[str, Mapping[str, Any] | None]
) -> list[str] | None:
    """The paths ``given`` sets that no stage's record lists as read.

    ``None`` when it cannot be told: no file, or a stage of the run without a record.
    The run's own fields (``name``, ``stages``) are read by the run, not a stage.
    """
    if given is None or not records or any(r is None for r in records.values()):
        return None
    read: set[str] = {"name", "stages"}
    for record in records.values():
        read.update(record["read"])  # type: ignore[index]
    return [p for p in set_paths(given) if p not in read]


def failure_of(metrics: Any) -> Mapping[str, Any] | None:
    """The stage's failure record (``metrics["failed"]``), or ``None`` if it ran."""
    failed = metrics.get("failed") if isinstance(metrics, Mapping) else None
    return failed if isinstance(failed, Mapping) else None


def failure_text(failed: Mapping[str, Any]) -> str:
    """One line: the failure's message (it names the field where there is one)."""
    return str(failed.get("message") or failed.get("type") or "failed")


def robots_html(record: Mapping[str, Any] | None) -> str:
    """``camera robot: <name> (from <source>)`` for each robot the stage ran, or ``""``."""
    robots = record.get("robots") if record is not None else None
    if not isinstance(robots, Mapping) or not robots:
        return ""
    items = []
    for which, robot in robots.items():
        if not isinstance(robot, Mapping):
            continue
        name, source = str(robot.get("name", "")), str(robot.get("source", ""))
        items.append(
            f"{escape(str(which).replace('_', ' '))}: <strong>{escape(name)}</strong> "
            f"(<code>{escape(str(which))}.model</code> = <code>{escape(source)}</code>)"
        )
    return '<p class="meta">Robots: ' + "; ".join(items) + "</p>" if items else ""


def fields_html(record: Mapping[str, Any] | None, given: Sequence[str] = ()) -> str:
    """The section "fields read by this stage": the read paths, then the others with why.

    ``given``: the paths the file sets (shown in bold, so a set field the stage
    left is seen at once).
    """
    head = "<h3>Fields read by this stage</h3>"
    if record is None:
        return (
            head + '<p class="missing">Not recorded in this folder (no readable '
            f"<code>&lt;id&gt;{FIELDS_SUFFIX}</code>).</p>"
        )
    mine = set(given)

    def name(path: str) -> str:
        code = f"<code>{escape(path)}</code>"
        return f"<strong>{code}</strong>" if path in mine else code

    read = [str(p) for p in record["read"]]
    unused = record.get("unused") if isinstance(record.get("unused"), Mapping) else {}
    rows = "".join(
        f"<tr><td>{name(str(p))}</td><td>{escape(str(why))}</td></tr>" for p, why in unused.items()
    )
    return (
        f'{head}<p class="meta">{len(read)} fields (bold: set by the file): '
        + ", ".join(name(p) for p in read)
        + "</p>"
        + (
            f"<details><summary>{len(unused)} fields this stage does not read, and why"
            '</summary><div class="scroll"><table class="data"><thead><tr><th>field</th>'
            f"<th>why</th></tr></thead><tbody>{rows}</tbody></table></div></details>"
            if rows
            else ""
        )
    )


def unread_messages(unread: Sequence[str] | None, copy_name: str) -> list[str]:
    """One warning line per field the file sets that no stage of the run read."""
    if not unread:
        return []
    return [
        f"{copy_name} sets {path}, which no stage of this run read (see each stage's fields read)"
        for path in unread
    ]


#: Cell defaults that stages used to ignore and read since issue 27: field -> those stages.
NEWLY_READ_DEFAULTS: dict[str, tuple[str, ...]] = {
    "camera.distortion": ("pipeline", "iso9283"),
    "camera.read_noise_grey": ("pipeline", "iso9283"),
    "camera.latency_frames": ("camera_adjustment", "tool_manipulation", "pipeline", "iso9283"),
}


def newly_read_defaults(
    given: Mapping[str, Any] | None, records: Mapping[str, Mapping[str, Any] | None]
) -> list[str]:
    """One note per camera default the file leaves unset that now reaches a stage of the run.

    Earlier versions ignored these fields in those stages, so a cell that never set them
    now sees the default camera (lens distortion, read noise, one frame of latency).
    """
    if given is None:
        return []
    written = set(set_paths(given))
    notes = []
    for path, stages in NEWLY_READ_DEFAULTS.items():
        if path in written:
            continue
        reached = sorted(
            {
                str(r.get("stage"))
                for r in records.values()
                if isinstance(r, Mapping)
                and r.get("stage") in stages
                and path in r.get("read", ())
            }
        )
        if reached:
            notes.append(
                f"{path} is not set in the file: its default now reaches {', '.join(reached)} "
                "(earlier versions ignored it there); set it to your camera's value"
            )
    return notes
