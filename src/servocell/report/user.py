"""The report of a user cell (``servocell run CONFIG.toml --out DIR``).

One section per stage that ran: its verdict against its goals (where it has
any), its warnings, figures, every parameter with its unit, and its metrics;
before them a summary of all stages, the cell's layout (when a 6-DOF stage drew
it), every parameter of the cell with its unit (:mod:`servocell.report.cell_params`)
and the configuration file as copied into the folder. No paper section
and no claims ledger: the page is about the user's cell. Reads only the folder.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
from collections.abc import Mapping, Sequence
from html import escape
from pathlib import Path
from typing import Any, NamedTuple

from servocell import __version__
from servocell.errors import InputError
from servocell.folder import FolderFileRefused, read_folder_file, read_folder_json, skipped
from servocell.io import MAX_TOML_BYTES, parse_toml
from servocell.manifest import CONFIG_COPY
from servocell.report.cell_params import SECTION_ID as _PARAMS_ID
from servocell.report.cell_params import cell_parameters_html
from servocell.report.checks import Finding, Verdict, folder_findings, stage_of, summary_lines
from servocell.report.figures import Figure, figures_html, scenario_figures
from servocell.report.format import flatten
from servocell.report.replay_section import CAMERA_FIGURE_PREFIX, REPLAY_CSS, replay_section
from servocell.report.section import (
    elapsed_meta,
    elapsed_of,
    id_cell,
    scenario_section_html,
    seconds_cell,
)
from servocell.report.tables import value_cell as _cell
from servocell.report.truths import (
    UNREAD_ID,
    failure_of,
    failure_text,
    fields_html,
    newly_read_defaults,
    robots_html,
    set_paths,
    stage_fields,
    unread_fields,
    unread_messages,
)
from servocell.report.units import unit_of

#: the figure name (``<id>-layout.png``) of the cell's 3-D layout
LAYOUT_NAME = "layout"

USER_CSS = """
ul.warnings { padding-left: 1.2rem; }
ul.warnings li { color: #8a5a00; margin: .2rem 0; }
td.met { color: #1a7f37; font-weight: 600; }
td.unmet { color: #a4262c; font-weight: 600; }
td.set { font-weight: 600; }
p.failed { color: #a4262c; font-weight: 600; }
pre.config { background: var(--bg-alt); padding: .6rem .8rem; overflow-x: auto;
  font-size: .85rem; border: 1px solid var(--line); }
"""


def _in_figures(fig: Figure) -> bool:
    """Shown in the stage's figures: not the layout, nor the camera images the replay shows."""
    return fig.name != LAYOUT_NAME and not fig.name.startswith(CAMERA_FIGURE_PREFIX)


def _anchor(sid: str) -> str:
    return "stage-" + "".join(c if c.isalnum() or c in "-_" else "_" for c in sid)


def params_table(params: Mapping[str, Any]) -> str:
    """Parameters as rows of name, value and unit (the unit from the name's suffix)."""
    rows = []
    for key, value in flatten(params).items():
        unit = unit_of(key)
        unit_cell = f"<td>{escape(unit)}</td>" if unit else '<td class="null">\u2014</td>'
        rows.append(
            f'<tr><th class="key">{escape(key)}</th>{_cell(value, exact=True)}{unit_cell}</tr>'
        )
    return (
        '<div class="scroll"><table class="kv"><thead><tr><th>parameter</th><th>value</th>'
        f"<th>unit</th></tr></thead><tbody>{''.join(rows)}</tbody></table></div>"
    )


def _verdicts_html(verdicts: Sequence[Verdict]) -> str:
    if not verdicts:
        return '<p class="muted">This stage has no goals to check against.</p>'
    rows = "".join(
        f"<tr><td>{escape(v.goal)}</td>"
        f'<td class="{"met" if v.met else "unmet"}">{"met" if v.met else "not met"}</td>'
        f"<td>{escape(v.measured)}</td></tr>"
        for v in verdicts
    )
    return (
        '<div class="scroll"><table class="data"><thead><tr><th>goal</th><th>verdict</th>'
        f"<th>reached</th></tr></thead><tbody>{rows}</tbody></table></div>"
    )


def _warnings_html(
    warnings: Sequence[Finding], *, with_stage: bool = False, unread: Sequence[str] = ()
) -> str:
    """The warnings as a list; ``unread``: the lines on fields no stage read (linked)."""
    if not warnings and not unread:
        return '<p class="muted">No warnings.</p>'
    extra = "".join(f'<li><a href="#{UNREAD_ID}">fields</a>: {escape(u)}</li>' for u in unread)
    items = extra + "".join(
        "<li>"
        + (
            f'<a href="#{escape(_anchor(w.stage))}"><code>{escape(w.stage)}</code></a>: '
            if with_stage
            else ""
        )
        + f"{escape(w.message)}</li>"
        for w in warnings
    )
    return f'<ul class="warnings">{items}</ul>'


def _unread_html(unread: Sequence[str] | None, copy_name: str) -> str:
    """The fields the file sets that no stage read (or that it cannot be told)."""
    head = (
        f'<h3 id="{UNREAD_ID}">Fields set by <code>{escape(copy_name)}</code> and read by no '
        "stage</h3>"
    )
    if unread is None:
        return (
            f'{head}<p class="missing">Cannot be told: the copy of the file, or a stage\'s '
            "record of the fields it read, is missing from this folder.</p>"
        )
    if not unread:
        return f'{head}<p class="muted">None: every field the file sets was read.</p>'
    return head + "<p>" + ", ".join(f"<code>{escape(p)}</code>" for p in unread) + "</p>"


def _defaults_html(notes: Sequence[str]) -> str:
    """The camera defaults the file leaves unset that now reach a stage (issue 27)."""
    if not notes:
        return ""
    items = "".join(f"<li>{escape(n)}</li>" for n in notes)
    return f'<h3>Defaults that now take effect</h3><ul class="notes">{items}</ul>'


def _verdict_word(verdicts: Sequence[Verdict]) -> tuple[str, str]:
    if not verdicts:
        return "no goals", "null"
    if all(v.met for v in verdicts):
        return "met", "met"
    return f"not met ({sum(not v.met for v in verdicts)} of {len(verdicts)})", "unmet"


class _ConfigCopy(NamedTuple):
    """The folder's copy of its configuration file, as the report may show it.

    ``data`` is ``None`` when the copy is missing or ``refused``
    (:mod:`servocell.folder`); ``note`` (HTML) then says which.
    """

    record: Mapping[str, Any] | None
    name: str
    data: bytes | None
    note: str
    refused: bool = False


def _config_copy(out_dir: Path, manifest: Mapping[str, Any]) -> _ConfigCopy:
    """Read the copy the manifest names (default ``config.toml``): the folder's own file only."""
    record = manifest.get("config") if isinstance(manifest.get("config"), Mapping) else None
    name = record.get("copy", CONFIG_COPY) if record else CONFIG_COPY
    source = "manifest.json" if record and "copy" in record else "folder"
    try:
        data = read_folder_file(out_dir, name, max_bytes=MAX_TOML_BYTES)
    except FolderFileRefused as err:
        note = skipped("configuration copy", err, source)
        return _ConfigCopy(record, str(name), None, note, refused=True)
    except FileNotFoundError:
        return _ConfigCopy(
            record,
            str(name),
            None,
            f'<p class="missing">No copy of the configuration file (<code>{escape(str(name))}'
            "</code>) in this folder.</p>",
        )
    return _ConfigCopy(record, name, data, "")


def _config_section(copy: _ConfigCopy) -> str:
    parts = ['<section id="configuration"><h2>Configuration</h2>']
    if copy.data is None:
        return "".join([*parts, copy.note, "</section>"])
    digest = hashlib.sha256(copy.data).hexdigest()
    record = copy.record
    if record is not None:
        same = digest == record.get("sha256")
        parts.append(
            f'<p class="meta">From <code>{escape(str(record.get("path", "")))}</code>, copied '
            f"as <code>{escape(copy.name)}</code> (sha256 {escape(digest[:16])}\u2026"
            + (
                ", as recorded in the manifest)"
                if same
                else '): <span class="missing">differs from the sha256 the manifest '
                "recorded: the copy was changed after the run</span>"
            )
            + "</p>"
        )
    text = copy.data.decode("utf-8", errors="replace")
    parts.append(f'<pre class="config">{escape(text)}</pre></section>')
    return "".join(parts)


def _given(copy: _ConfigCopy) -> dict[str, Any] | None:
    """The copy's TOML tables as written (what the file sets), or ``None``."""
    if copy.data is None:
        return None
    try:
        return parse_toml(copy.data.decode("utf-8").removeprefix("\ufeff"), "CONFIG", copy.name)
    except (InputError, UnicodeDecodeError):
        return None


def _cell_name(out_dir: Path, entries: Mapping[str, Mapping[str, Any]], copy: _ConfigCopy) -> str:
    name = (_given(copy) or {}).get("name")
    if isinstance(name, str) and name:
        return name
    for entry in entries.values():
        title, sep, _ = str(entry.get("title", "")).partition(": ")
        if sep:
            return title
    return out_dir.name


def _records(out_dir: Path, manifest: Mapping[str, Any], data: Mapping[str, Any]):
    """The stage ids (manifest order, then metrics'), and each one's fields record."""
    entries = manifest.get("scenarios")
    ids = list(entries) if isinstance(entries, Mapping) else []
    ids += [k for k in data if k not in ids]
    return ids, {sid: stage_fields(out_dir, sid) for sid in ids}


def truth_lines(out_dir: Path, manifest: Mapping[str, Any], data: Mapping[str, Any]) -> list[str]:
    """The command line's warnings beyond the metrics: each field set that no stage read.

    (A failed stage is the command's error, printed by ``servocell run`` itself.)
    """
    _, records = _records(out_dir, manifest, data)
    copy = _config_copy(out_dir, manifest)
    unread = unread_fields(_given(copy), records)
    return [f"warning: {u}" for u in unread_messages(unread, copy.name)]


def build_user_report(
    out_dir: Path, manifest: Mapping[str, Any], data: Mapping[str, Any], css: str
) -> str:
    """The page of a user-cell folder (``manifest`` and ``data`` already read)."""
    entries_raw = manifest.get("scenarios")
    entries = {
        str(k): v
        for k, v in (entries_raw.items() if isinstance(entries_raw, Mapping) else [])
        if isinstance(v, Mapping)
    }
    ids = list(entries) + [k for k in data if k not in entries]
    findings = folder_findings(manifest, data)
    figures = scenario_figures(out_dir, entries, ids)

    def figures_of(sid: str) -> list[Figure]:
        return figures.get(sid, [])

    layout = next(((sid, f) for sid in ids for f in figures_of(sid) if f[0] == LAYOUT_NAME), None)
    replay_html = replay_section(out_dir, ids, figures)
    copy = _config_copy(out_dir, manifest)
    name = _cell_name(out_dir, entries, copy)
    given = _given(copy)
    records = {sid: stage_fields(out_dir, sid) for sid in ids}  # ids: entries, then metrics
    unread = unread_messages(unread_fields(given, records), copy.name)
    failures = {sid: f for sid in ids if (f := failure_of(data.get(sid))) is not None}

    # summary table and all warnings
    rows, all_warnings, total = [], [], 0.0
    for sid in ids:
        verdicts, warnings = findings.get(sid, ([], []))
        all_warnings += warnings
        metrics = data.get(sid)
        elapsed = elapsed_of(metrics)
        if elapsed is not None:
            total += elapsed
        word, cls = _verdict_word(verdicts)
        status = "run" if metrics is not None else "no metrics (did not finish)"
        if sid in failures:
            status, word, cls = "FAILED", "failed", "unmet"
        stage = stage_of(sid, entries.get(sid)) or "\u2014"
        rows.append(
            f"<tr>{id_cell(_anchor(sid), sid)}"
            f"<td>{escape(stage)}</td>"
            f"<td>{escape(status)}</td>"
            f'<td class="{cls}">{escape(word)}</td>'
            f'<td class="num">{len(warnings)}</td>'
            f'<td class="num">{len(figures_of(sid))}</td>'
            f"{seconds_cell(elapsed)}</tr>"
        )
    summary = (
        '<nav class="toc" id="contents"><h2>Stages</h2><div class="scroll"><table class="data">'
        "<thead><tr><th>id</th><th>stage</th><th>status</th><th>goals</th><th>warnings</th>"
        "<th>figures</th><th>seconds</th></tr></thead>"
        f"<tbody>{''.join(rows)}</tbody></table></div>"
        f'<p><a href="#{_PARAMS_ID}">cell parameters</a> \u00b7 '
        '<a href="#configuration">configuration</a>'
        + (' \u00b7 <a href="#layout">cell layout</a>' if layout else "")
        + (' \u00b7 <a href="#replay">3-D replay</a>' if replay_html else "")
        + "</p>"
        "<h3>Warnings</h3>"
        f"{_warnings_html(all_warnings, with_stage=True, unread=unread)}"
        f"{_unread_html(unread_fields(given, records), copy.name)}"
        f"{_defaults_html(newly_read_defaults(given, records))}</nav>"
    )

    layout_html = ""
    if layout is not None:
        layout_html = (
            '<section id="layout"><h2>Cell layout</h2><p class="meta">Both robots at their '
            "start pose (forward kinematics), the camera frame and its view, the reference "
            f"and tool markers and the target; drawn by <code>{escape(layout[0])}</code>.</p>"
            f"{figures_html(layout[0], [layout[1]])}</section>"
        )

    sections = []
    for sid in ids:
        entry = entries.get(sid)
        metrics = data.get(sid)
        verdicts, warnings = findings.get(sid, ([], []))
        title = str(entry.get("title", "")) if entry is not None else "(no manifest entry)"
        meta = []
        if entry is not None and entry.get("paper"):
            meta.append(f"Paper: {escape(str(entry['paper']))}")
        meta += elapsed_meta(metrics)
        body = []
        if sid in failures:
            body.append(
                f'<p class="failed">This stage failed while running: '
                f"{escape(failure_text(failures[sid]))}</p>"
            )
        body.append(robots_html(records.get(sid)))
        body += ["<h3>Verdict</h3>", _verdicts_html(verdicts)]
        body += ["<h3>Warnings</h3>", _warnings_html(warnings)]
        body.append("<h3>Figures</h3>")
        body.append(figures_html(sid, [f for f in figures_of(sid) if _in_figures(f)]))
        body.append("<h3>Parameters</h3>")
        params = entry.get("params") if entry is not None else None
        if isinstance(params, Mapping) and params:
            body.append(
                '<p class="meta">Every parameter the stage ran with (the file\'s values and '
                "the stage's defaults); units from the name's suffix.</p>"
            )
            body.append(params_table(params))
        else:
            body.append('<p class="missing">Not recorded in the manifest.</p>')
        body.append(fields_html(records.get(sid), set_paths(given or {})))
        sections.append(
            scenario_section_html(_anchor(sid), sid, title, meta, metrics, "stage", body)
        )

    now = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    n_run = sum(1 for sid in ids if sid in data and sid not in failures)
    n_warn = len(all_warnings) + len(unread)
    failed_html = "".join(
        f'<p class="failed">Stage <a href="#{escape(_anchor(sid))}"><code>{escape(sid)}</code>'
        f"</a> failed: {escape(failure_text(f))}</p>"
        for sid, f in failures.items()
    )
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        '<link rel="icon" href="data:,">'
        f"<title>{escape(name)}: servocell cell report</title>"
        f"<style>{css}{USER_CSS}{REPLAY_CSS if replay_html else ''}</style></head><body><main>\n"
        f"<header><h1>Cell <code>{escape(name)}</code></h1>"
        f'<p class="meta">servocell {escape(__version__)} \u00b7 folder '
        f"<code>{escape(str(out_dir))}</code> \u00b7 built {escape(now)} \u00b7 "
        f"{n_run} of {len(ids)} stage{'s' if len(ids) != 1 else ''} run"
        + (f", {len(failures)} failed" if failures else "")
        + f", {total:.1f} s in all"
        f" \u00b7 {n_warn} warning{'s' if n_warn != 1 else ''}</p>{failed_html}"
        "<p>A user cell run by <code>servocell run</code>: the stages of the configuration "
        "below, simulated with the user's parameters; the metrics are those of "
        "<code>metrics.json</code> in this folder.</p></header>\n"
        f"{summary}\n{layout_html}\n{replay_html}\n{cell_parameters_html(out_dir)}\n"
        f"{_config_section(copy)}\n" + "\n".join(sections) + "\n</main>"
        '<a class="to-contents" href="#contents">\u2191 contents</a></body></html>\n'
    )


def folder_summary_lines(out_dir: Path | str) -> list[str]:
    """:func:`summary_lines` of the stages in an output folder (its metrics and manifest)."""
    from servocell.manifest import read_manifest

    data = read_folder_json(out_dir, "metrics.json") or {}
    manifest = read_manifest(out_dir)
    return summary_lines(folder_findings(manifest, data)) + truth_lines(
        Path(out_dir), manifest or {}, data
    )
