"""The report page: one self-contained HTML page from an output folder.

``write_report(out_dir)`` builds the page of the folder's kind
(:func:`folder_kind`): a user cell's (:mod:`servocell.report.user`), a sweep's
(:mod:`servocell.report.sweep`) or, described here, a reproduction's.
It reads only the folder: ``metrics.json``,
``manifest.json`` (titles, paper references, parameters, seeds, figure names;
see :mod:`servocell.manifest`) and the figure files, and writes
``out_dir/report.html`` atomically: a section per scenario of the folder (manifest
order, then any scenario that has metrics but no manifest entry) with its title,
paper reference, parameters, figures, metrics and run time, then the claims
ledger of ``docs/paper-claims.md`` when the folder holds a paper scenario. A
folder written before manifests existed still gets a report, which says what is
missing. The page works offline: figures are embedded as base64 data URIs, the
CSS is inline, and there are no scripts, fonts or external links. Every piece of
text is HTML-escaped.
"""

from __future__ import annotations

import datetime as _dt
import os
import re
from collections.abc import Mapping, Sequence
from html import escape
from pathlib import Path
from typing import Any

from servocell import __version__
from servocell.errors import ServocellError
from servocell.folder import read_folder_json
from servocell.io import atomic_write_bytes
from servocell.manifest import KINDS, MANIFEST_NAME, read_manifest
from servocell.report.figures import Figure, figures_html, scenario_figures
from servocell.report.markdown import Markdown, render_markdown
from servocell.report.section import (
    elapsed_meta,
    elapsed_of,
    id_cell,
    scenario_section_html,
    seconds_cell,
)
from servocell.report.tables import key_value_table

REPORT_NAME = "report.html"
CLAIMS_RELPATH = Path("docs") / "paper-claims.md"


class MissingMetricsError(ServocellError, FileNotFoundError):
    """A folder is no output folder: no ``metrics.json`` (or sweep ``summary.json``) to report."""


def _not_an_output_folder(out_dir: Path, what: str) -> MissingMetricsError:
    return MissingMetricsError(
        f"--out: expected an output folder of `servocell reproduce`, `run` (metrics.json) or "
        f"`sweep` (summary.json), got {out_dir} {what}"
    )


def folder_kind(out_dir: Path | str) -> str:
    """What an output folder is: ``reproduction``, ``user-cell`` or ``sweep``.

    The manifest's ``kind`` says it; a folder written before manifests had a kind
    is recognised by its files (a sweep's ``summary.json``, a user run's
    ``source: "config"`` entries).

    Raises
    ------
    MissingMetricsError
        If the folder is none of them (no metrics.json, no sweep summary.json).
    OutputFileError
        If ``manifest.json`` is not a JSON object.
    """
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        raise _not_an_output_folder(out_dir, "which is not a folder")
    manifest = read_manifest(out_dir)
    kind = manifest.get("kind") if manifest is not None else None
    if kind not in KINDS:
        if manifest is not None and isinstance(manifest.get("sweep"), Mapping):
            kind = "sweep"
        elif (out_dir / "summary.json").is_file() and (out_dir / "index.json").is_file():
            kind = "sweep"
        else:
            entries = _manifest_scenarios(manifest)
            from_file = bool(entries) and all(
                e.get("source") == "config" for e in entries.values()
            )
            kind = "user-cell" if from_file else "reproduction"
    needed = "summary.json" if kind == "sweep" else "metrics.json"
    # a FIFO or a link loop by that name is refused by the reader, naming the file
    if not os.path.lexists(out_dir / needed):
        raise _not_an_output_folder(out_dir, f"with no {needed}")
    return kind


_CSS = """
:root { color-scheme: light; --fg: #1b1f24; --muted: #5b6570; --line: #d5dae0;
  --accent: #1f5fa8; --bg-alt: #f4f6f8; }
* { box-sizing: border-box; }
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, "Helvetica Neue", Arial,
  sans-serif; color: var(--fg); margin: 0; line-height: 1.45; font-size: 15px; }
main { max-width: 1200px; margin: 0 auto; padding: 1.5rem 1.5rem 4rem; }
h1 { margin: 0 0 .25rem; font-size: 1.8rem; }
h2 { margin-top: 2.5rem; padding-top: 1rem; border-top: 2px solid var(--line); }
h2 .sid { font-family: ui-monospace, SFMono-Regular, Menlo, Consolas, monospace;
  color: var(--accent); }
h3 { margin-top: 1.5rem; }
h4.table-title { margin: 1rem 0 .3rem; font-size: .95rem; font-weight: 600; }
a { color: var(--accent); }
code { font-family: ui-monospace, SFMono-Regular, Menlo, Consolas, monospace;
  font-size: .9em; background: var(--bg-alt); padding: 0 .2em; border-radius: 3px; }
.muted, .meta { color: var(--muted); }
.meta { margin: .2rem 0 1rem; }
.scroll { overflow-x: auto; max-width: 100%; }
table { border-collapse: collapse; margin: .3rem 0 1rem; font-size: .88rem; }
th, td { border: 1px solid var(--line); padding: .25rem .5rem; vertical-align: top;
  text-align: left; }
thead th { background: var(--bg-alt); position: sticky; top: 0; }
table.kv th.key { font-weight: normal; font-family: ui-monospace, SFMono-Regular, Menlo,
  Consolas, monospace; font-size: .85rem; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
td.null { color: var(--muted); text-align: center; }
td.no { color: #a4262c; font-weight: 600; }
td.absent { background: repeating-linear-gradient(45deg, #fff, #fff 4px, #f3f3f3 4px,
  #f3f3f3 8px); }
table.kv td { max-width: 60rem; overflow-wrap: anywhere; }
table.ledger td, table.ledger th { max-width: 32rem; }
tbody tr:nth-child(even) { background: #fafbfc; }
tr:target { background: #fff6d6 !important; }
figure { margin: 1rem 0; }
figure img { max-width: 100%; height: auto; border: 1px solid var(--line); }
figcaption { color: var(--muted); font-size: .85rem; }
details { margin: .5rem 0 1rem; }
summary { cursor: pointer; font-weight: 600; font-size: .95rem; }
nav.toc table { font-size: .9rem; }
a.to-contents { position: fixed; right: 1rem; bottom: 1rem; padding: .3rem .6rem;
  background: var(--bg-alt); border: 1px solid var(--line); border-radius: 4px;
  font-size: .85rem; text-decoration: none; }
.missing { color: #8a5a00; }
"""

_NO_ENTRY = "(no manifest entry)"


def _scenario_section(
    sid: str,
    entry: Mapping[str, Any] | None,
    metrics: Any,
    figures: Sequence[Figure],
    claim_refs: Sequence[tuple[str, str]],
) -> str:
    title = str(entry.get("title", "")) if entry is not None else _NO_ENTRY
    meta = []
    if entry is not None:
        paper = entry.get("paper")
        config = entry.get("config")
        if paper:
            meta.append(f"Paper: {escape(str(paper))}")
        elif isinstance(config, Mapping):
            digest = str(config.get("sha256", ""))[:12]
            meta.append(
                f"From <code>{escape(str(config.get('file', '')))}</code> "
                f"(sha256 {escape(digest)}\u2026)"
            )
        else:
            meta.append("Paper: our own scenario")
    meta += elapsed_meta(metrics)
    if claim_refs:
        links = ", ".join(f'<a href="#{escape(a)}">{escape(label)}</a>' for a, label in claim_refs)
        meta.append(f"claims ledger on <code>{escape(sid)}</code>: {links}")
    body = ["<h3>Figures</h3>", figures_html(sid, figures), "<h3>Parameters</h3>"]
    params = entry.get("params") if entry is not None else None
    if entry is None:
        body.append(
            f'<p class="missing">Not recorded: this folder\'s <code>{MANIFEST_NAME}</code> '
            "has no entry for it.</p>"
        )
    elif isinstance(params, Mapping) and params:
        body.append(key_value_table(dict(params), ("parameter", "value")))
    else:
        body.append('<p class="muted">No parameters.</p>')
    return scenario_section_html(_anchor(sid), sid, title, meta, metrics, "scenario", body)


def _anchor(sid: str) -> str:
    return "sc-" + re.sub(r"[^A-Za-z0-9_-]", "_", sid)


def default_claims_path() -> Path | None:
    """``docs/paper-claims.md`` of the source tree, or of the working folder."""
    candidates = [
        Path(__file__).resolve().parents[3] / CLAIMS_RELPATH,
        Path.cwd() / CLAIMS_RELPATH,
    ]
    return next((p for p in candidates if p.is_file()), None)


def _manifest_scenarios(manifest: Mapping[str, Any] | None) -> dict[str, Mapping[str, Any]]:
    entries = manifest.get("scenarios") if manifest is not None else None
    if not isinstance(entries, Mapping):
        return {}
    return {str(k): v for k, v in entries.items() if isinstance(v, Mapping)}


def _folder_note(out_dir: Path, manifest: Mapping[str, Any] | None, missing: list[str]) -> str:
    if manifest is None:
        return (
            f'<p class="missing">This folder has no <code>{MANIFEST_NAME}</code> (it was '
            "written by an older servocell): titles, paper references, parameters and seeds "
            "are not recorded, and figures are matched to scenarios by file name. "
            f"<code>servocell reproduce ID --out {escape(str(out_dir))}</code> rewrites a "
            "scenario with its manifest entry.</p>"
        )
    if missing:
        ids = ", ".join(f"<code>{escape(s)}</code>" for s in missing)
        return (
            f'<p class="missing">Not described in <code>{MANIFEST_NAME}</code> (metrics only): '
            f"{ids}.</p>"
        )
    return ""


def build_report(out_dir: Path | str, *, claims_path: Path | str | None = None) -> str:
    """The report page for ``out_dir`` as a string (see ``write_report``)."""
    out_dir = Path(out_dir)
    # every file is read through servocell.folder: the folder's own, regular files
    kind = folder_kind(out_dir)
    if kind == "sweep":
        from servocell.report.sweep import build_sweep_report

        return build_sweep_report(out_dir, read_manifest(out_dir), _CSS)
    data = read_folder_json(out_dir, "metrics.json") or {}
    manifest = read_manifest(out_dir)
    if kind == "user-cell" and manifest is not None:
        from servocell.report.user import build_user_report

        return build_user_report(out_dir, manifest, data, _CSS)
    entries = _manifest_scenarios(manifest)
    undescribed = [k for k in data if k not in entries]
    all_ids = list(entries) + undescribed
    figures = scenario_figures(out_dir, entries, all_ids)

    def figures_of(sid: str) -> list[Figure]:
        return figures.get(sid, [])

    # the ledger is about the paper: shown for paper scenarios (and for old folders,
    # which were all written by `servocell reproduce`)
    with_ledger = manifest is None or any(e.get("source") == "registry" for e in entries.values())
    claims_file = Path(claims_path) if claims_path is not None else default_claims_path()
    ledger: Markdown | None = None
    if with_ledger and claims_file is not None and claims_file.is_file():
        ledger = render_markdown(claims_file.read_text(encoding="utf-8"), anchor_prefix="claim")

    def mentions(sid: str) -> list[tuple[str, str]]:
        """Ledger headings and rows naming ``sid`` in a code span: (anchor, label)."""
        if ledger is None:
            return []
        tag = f"`{sid}`"
        found = [(a, text.replace("`", "")) for a, text in ledger.headings if tag in text]
        found += [(a, "row " + a.rsplit("-", 1)[-1]) for a, raw in ledger.rows if tag in raw]
        return found

    sections = [
        _scenario_section(sid, entries.get(sid), data.get(sid), figures_of(sid), mentions(sid))
        for sid in all_ids
    ]

    # summary / table of contents
    toc_rows = []
    total = 0.0
    for sid in all_ids:
        entry = data.get(sid)
        elapsed = elapsed_of(entry)
        if elapsed is not None:
            total += elapsed
        title = str(entries[sid].get("title", "")) if sid in entries else _NO_ENTRY
        status = "run" if entry is not None else "no metrics"
        toc_rows.append(
            f"<tr>{id_cell(_anchor(sid), sid)}"
            f"<td>{escape(title)}</td><td>{escape(status)}</td>"
            f'<td class="num">{len(figures_of(sid))}</td>'
            f"{seconds_cell(elapsed)}</tr>"
        )
    ledger_link = ' \u00b7 <a href="#claims">claims ledger</a>' if with_ledger else ""
    toc = (
        '<nav class="toc" id="contents"><div class="scroll"><table class="data">'
        "<thead><tr><th>id</th>"
        "<th>title</th><th>status</th><th>figures</th><th>seconds</th></tr></thead>"
        f"<tbody>{''.join(toc_rows)}</tbody></table></div></nav>"
    )
    if ledger is not None:
        claims_html = (
            '<section id="claims"><h2>Claims ledger</h2>'
            f'<p class="meta">From <code>{escape(str(CLAIMS_RELPATH))}</code>; numbers there '
            "come from <code>make run</code>.</p>"
            f"{ledger.html}</section>"
        )
    elif with_ledger:
        claims_html = (
            '<section id="claims"><h2>Claims ledger</h2><p class="missing">'
            f"<code>{escape(str(CLAIMS_RELPATH))}</code> was not found.</p></section>"
        )
    else:
        claims_html = ""
    now = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    n_run = sum(1 for sid in all_ids if sid in data)
    written_by = ""
    if manifest is not None and manifest.get("servocell_version"):
        written_by = f" \u00b7 written by servocell {escape(str(manifest['servocell_version']))}"
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        '<link rel="icon" href="data:,">'
        "<title>servocell report</title>"
        f"<style>{_CSS}</style></head><body><main>\n"
        "<header><h1>servocell report</h1>"
        f'<p class="meta">servocell {escape(__version__)} \u00b7 folder '
        f"<code>{escape(str(out_dir))}</code>{written_by} \u00b7 built {escape(now)} \u00b7 "
        f"{n_run} scenario{'s' if n_run != 1 else ''} run, {total:.1f} s in all"
        f"{ledger_link}</p>"
        f"{_folder_note(out_dir, manifest, undescribed)}"
        "<p>Every curve and number below comes from our own simulation of the system in "
        "Li &amp; Assadian, <em>Role of Uncertainty in Model Development and Control Design "
        "for a Manufacturing Process</em>; the metrics are those of "
        "<code>metrics.json</code> in this folder.</p></header>\n"
        f"{toc}\n" + "\n".join(sections) + f"\n{claims_html}\n</main>"
        # the contents stay one click away on a long page
        '<a class="to-contents" href="#contents">\u2191 contents</a></body></html>\n'
    )


def write_report(out_dir: Path | str, *, claims_path: Path | str | None = None) -> Path:
    """Write ``out_dir/report.html`` from the folder's metrics, manifest and figures.

    The page follows the folder's kind (:func:`folder_kind`): a reproduction's
    scenarios and the claims ledger; a user cell's stages, verdicts and warnings
    (:mod:`servocell.report.user`); a sweep's summary
    (:mod:`servocell.report.sweep`).

    Parameters
    ----------
    out_dir : path
        A folder written by ``servocell reproduce``, ``servocell run`` or ``servocell sweep``.
    claims_path : path, optional
        The claims ledger (markdown); default ``docs/paper-claims.md`` of the
        source tree (or of the working folder).

    Returns
    -------
    Path
        The report's path.

    Raises
    ------
    MissingMetricsError
        If ``out_dir`` is no output folder (no ``metrics.json``, no sweep ``summary.json``).
    OutputFileError
        If ``metrics.json`` or ``manifest.json`` is not a JSON object.
    """
    page = build_report(out_dir, claims_path=claims_path)
    path = Path(out_dir) / REPORT_NAME
    atomic_write_bytes(path, page.encode("utf-8"))
    return path
