"""The report: one self-contained HTML page from an output folder.

``write_report(out_dir)`` reads ``out_dir/metrics.json`` and the figure files
``<id>.png`` / ``<id>-<name>.png`` beside it, and writes ``out_dir/report.html``
atomically: a section per registered scenario (registry order) with its title,
paper reference, parameters, figures, metrics and run time, then the claims
ledger of ``docs/paper-claims.md``. The page works offline: figures are embedded
as base64 data URIs, the CSS is inline, and there are no scripts, fonts or
external links. Every piece of text is HTML-escaped.
"""

from __future__ import annotations

import base64
import datetime as _dt
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from html import escape
from pathlib import Path
from typing import Any

from servocell import __version__, scenarios
from servocell.errors import ServocellError
from servocell.io import atomic_write_bytes, read_json_object

REPORT_NAME = "report.html"
CLAIMS_RELPATH = Path("docs") / "paper-claims.md"

#: inline lists longer than this are elided in the middle (the data stays in metrics.json)
_MAX_INLINE_ITEMS = 64
#: tables other than ``runs`` with more rows than this are folded into <details>
_FOLD_ROWS = 30


class MissingMetricsError(ServocellError, FileNotFoundError):
    """An output folder has no ``metrics.json`` to build a report from."""


# ---------------------------------------------------------------------------
# values


def format_number(value: Any) -> str:
    """A number (or scalar) as short text: 4 significant digits for floats.

    Integers are printed in full (seeds, counts); ``None`` is an em dash (a
    figure that does not exist, e.g. the settling time of a run that never
    settled); booleans are ``true``/``false`` as in the JSON file.
    """
    if value is None:
        return "\u2014"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        if value == 0:
            return "0"
        text = f"{value:.4g}"
        if "e" in text:
            mantissa, exponent = text.split("e")
            text = f"{mantissa}e{int(exponent)}"
        return text
    return str(value)


def _is_scalar(value: Any) -> bool:
    return value is None or isinstance(value, (bool, int, float, str))


def format_value(value: Any) -> str:
    """Plain text for any JSON value: scalars formatted, containers shown compactly."""
    if _is_scalar(value):
        return format_number(value)
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{k}: {format_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, Sequence):
        items = list(value)
        if len(items) > _MAX_INLINE_ITEMS:
            head = ", ".join(format_value(v) for v in items[: _MAX_INLINE_ITEMS - 4])
            tail = ", ".join(format_value(v) for v in items[-2:])
            return f"[{head}, \u2026, {tail}] ({len(items)} values)"
        return "[" + ", ".join(format_value(v) for v in items) + "]"
    return str(value)


def _cell(value: Any) -> str:
    """One escaped table cell, classed by kind so numbers align right."""
    text = escape(format_value(value))
    if value is None:
        return f'<td class="null">{text}</td>'
    if isinstance(value, bool):
        return f'<td class="{"yes" if value else "no"}">{text}</td>'
    if isinstance(value, (int, float)):
        return f'<td class="num">{text}</td>'
    return f"<td>{text}</td>"


def flatten(mapping: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested dicts as one level with dotted keys (lists are kept as values)."""
    flat: dict[str, Any] = {}
    for key, value in mapping.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            flat.update(flatten(value, f"{name}."))
        else:
            flat[name] = value
    return flat


def _is_record_list(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, Mapping) for v in value)


def _is_record_dict(value: Any) -> bool:
    return (
        isinstance(value, Mapping)
        and bool(value)
        and all(isinstance(v, Mapping) and v for v in value.values())
    )


def _union_keys(rows: Iterable[Mapping[str, Any]]) -> list[str]:
    keys: dict[str, None] = {}
    for row in rows:
        keys.update(dict.fromkeys(row))
    return list(keys)


def records_table(
    rows: Sequence[Mapping[str, Any]],
    *,
    labels: Sequence[str] | None = None,
    label_header: str = "",
) -> str:
    """A table with one row per record and the union of their (flattened) keys.

    ``labels`` (optional) adds a first column naming each row, headed ``label_header``.
    """
    flat = [flatten(r) for r in rows]
    columns = _union_keys(flat)
    heads = ([label_header] if labels is not None else []) + columns
    head = "".join(f"<th>{escape(c)}</th>" for c in heads)
    body = []
    for n, row in enumerate(flat):
        label = f'<th class="key">{escape(labels[n])}</th>' if labels is not None else ""
        cells = "".join(_cell(row[c]) if c in row else '<td class="absent"></td>' for c in columns)
        body.append(f"<tr>{label}{cells}</tr>")
    return (
        '<div class="scroll"><table class="data">'
        f"<thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table></div>"
    )


def key_value_table(items: Mapping[str, Any], headers: tuple[str, str]) -> str:
    """A two-column table: name, value."""
    rows = "".join(
        f'<tr><th class="key">{escape(k)}</th>{_cell(v)}</tr>' for k, v in items.items()
    )
    return (
        f'<div class="scroll"><table class="kv"><thead><tr><th>{escape(headers[0])}</th>'
        f"<th>{escape(headers[1])}</th></tr></thead><tbody>{rows}</tbody></table></div>"
    )


def metrics_html(metrics: Mapping[str, Any]) -> str:
    """The metrics of one scenario: scalars in one table, record lists as tables.

    ``runs`` (one row per run, the union of keys as columns) comes first; other
    lists of records and dicts of records (e.g. one entry per variant) get a
    table each; nested dicts of scalars are flattened into the scalar table.
    """
    scalars: dict[str, Any] = {}
    tables: list[tuple[str, str, int]] = []
    for key, value in metrics.items():
        if key == "elapsed_s":
            continue
        if _is_record_list(value):
            tables.append((key, records_table(value), len(value)))
        elif _is_record_dict(value):
            table = records_table(list(value.values()), labels=list(value), label_header=key)
            tables.append((key, table, len(value)))
        elif isinstance(value, Mapping) and value:
            scalars.update(flatten(value, f"{key}."))
        else:
            scalars[key] = value
    tables.sort(key=lambda t: t[0] != "runs")  # stable: runs first, others in file order
    parts = []
    if scalars:
        parts.append(key_value_table(scalars, ("metric", "value")))
    for name, table, n in tables:
        caption = f"<code>{escape(name)}</code> ({n} row{'s' if n != 1 else ''})"
        if name != "runs" and n > _FOLD_ROWS:
            parts.append(f"<details><summary>{caption}</summary>{table}</details>")
        else:
            parts.append(f'<h4 class="table-title">{caption}</h4>{table}')
    return "".join(parts) or '<p class="muted">No metrics.</p>'


# ---------------------------------------------------------------------------
# markdown (the subset the claims ledger uses)


@dataclass
class Markdown:
    """Rendered markdown and the table rows it contains (for cross-references)."""

    html: str
    rows: list[tuple[str, str]] = field(default_factory=list)  # (anchor, raw row text)
    headings: list[tuple[str, str]] = field(default_factory=list)  # (anchor, text)


_CODE = re.compile(r"`([^`]+)`")
_BOLD = re.compile(r"\*\*(.+?)\*\*")
_ITALIC = re.compile(r"(?<![\w*])\*(?!\s)(.+?)(?<!\s)\*(?![\w*])")
_LINK = re.compile(r"\[([^\]]+)\]\(([^)\s]+)\)")
_TABLE_SEP = re.compile(r"^\s*\|?\s*:?-{3,}:?\s*(\|\s*:?-{3,}:?\s*)*\|?\s*$")


def inline_markdown(text: str) -> str:
    """Escape ``text`` and render code spans, bold, italic and links (as text)."""
    pieces = []
    for i, part in enumerate(_CODE.split(text)):
        if i % 2:
            pieces.append(f"<code>{escape(part)}</code>")
            continue
        part = escape(part, quote=False)
        part = _BOLD.sub(r"<strong>\1</strong>", part)
        part = _ITALIC.sub(r"<em>\1</em>", part)
        # offline page: links are shown as their text and target, never followed
        part = _LINK.sub(r'\1 (<span class="url">\2</span>)', part)
        pieces.append(part)
    return "".join(pieces)


def _split_row(line: str) -> list[str]:
    line = line.strip()
    if line.startswith("|"):
        line = line[1:]
    if line.endswith("|") and not line.endswith("\\|"):
        line = line[:-1]
    cells, current, in_code = [], [], False
    i = 0
    while i < len(line):
        ch = line[i]
        if ch == "\\" and i + 1 < len(line) and line[i + 1] == "|":
            current.append("|")
            i += 2
            continue
        if ch == "`":
            in_code = not in_code
        if ch == "|" and not in_code:
            cells.append("".join(current).strip())
            current = []
        else:
            current.append(ch)
        i += 1
    cells.append("".join(current).strip())
    return cells


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-") or "section"


def render_markdown(text: str, *, anchor_prefix: str = "md") -> Markdown:
    """Render headings, pipe tables, bullet lists and paragraphs to HTML.

    Every table body row gets an anchor ``<anchor_prefix>-row-<n>`` (from 1), so
    other parts of the page can link to a claim.
    """
    lines = text.splitlines()
    out: list[str] = []
    doc = Markdown("")
    paragraph: list[str] = []
    bullets: list[str] = []
    row_number = 0
    used: set[str] = set()

    def flush() -> None:
        if paragraph:
            out.append(f"<p>{inline_markdown(' '.join(paragraph))}</p>")
            paragraph.clear()
        if bullets:
            items = "".join(f"<li>{inline_markdown(b)}</li>" for b in bullets)
            out.append(f"<ul>{items}</ul>")
            bullets.clear()

    i = 0
    while i < len(lines):
        line = lines[i]
        stripped = line.strip()
        heading = re.match(r"^(#{1,6})\s+(.*?)\s*#*\s*$", stripped)
        if not stripped:
            flush()
        elif heading:
            flush()
            # the page's own h1/h2 frame the ledger: its headings start at h3
            level = min(len(heading.group(1)) + 2, 6)
            anchor = f"{anchor_prefix}-{_slug(heading.group(2))}"
            while anchor in used:  # two headings with one text stay two anchors
                anchor += "-1"
            used.add(anchor)
            doc.headings.append((anchor, heading.group(2)))
            out.append(
                f'<h{level} id="{escape(anchor)}">{inline_markdown(heading.group(2))}</h{level}>'
            )
        elif (
            (stripped.startswith("|") or "|" in stripped)
            and i + 1 < len(lines)
            and _TABLE_SEP.match(lines[i + 1])
        ):
            flush()
            header = _split_row(stripped)
            i += 2
            body = []
            while i < len(lines) and lines[i].strip() and "|" in lines[i]:
                row_number += 1
                cells = _split_row(lines[i])
                cells += [""] * (len(header) - len(cells))
                anchor = f"{anchor_prefix}-row-{row_number}"
                doc.rows.append((anchor, lines[i]))
                tds = "".join(f"<td>{inline_markdown(c)}</td>" for c in cells)
                body.append(f'<tr id="{escape(anchor)}">{tds}</tr>')
                i += 1
            ths = "".join(f"<th>{inline_markdown(c)}</th>" for c in header)
            out.append(
                '<div class="scroll"><table class="ledger">'
                f"<thead><tr>{ths}</tr></thead><tbody>{''.join(body)}</tbody></table></div>"
            )
            continue
        elif re.match(r"^[-*]\s+", stripped):
            if paragraph:
                flush()
            bullets.append(re.sub(r"^[-*]\s+", "", stripped))
        elif bullets and line.startswith((" ", "\t")):
            bullets[-1] += " " + stripped
        else:
            if bullets:
                flush()
            paragraph.append(stripped)
        i += 1
    flush()
    doc.html = "\n".join(out)
    return doc


# ---------------------------------------------------------------------------
# figures


def find_figures(out_dir: Path, known_ids: Iterable[str]) -> dict[str, list[tuple[str, Path]]]:
    """Figure files by scenario id, as ``(name, path)`` with the main figure first.

    ``<id>.png`` is the main figure (name ``""``), ``<id>-<name>.png`` the others.
    Ids may prefix each other (``fig11`` and ``fig11-mismatch``): a file belongs
    to the longest id it matches.
    """
    ids = sorted(set(known_ids), key=len, reverse=True)
    found: dict[str, list[tuple[str, Path]]] = {}
    for path in sorted(out_dir.glob("*.png")):
        stem = path.stem
        for sid in ids:
            if stem == sid or stem.startswith(sid + "-"):
                found.setdefault(sid, []).append((stem[len(sid) + 1 :], path))
                break
    for figures in found.values():
        figures.sort(key=lambda f: (f[0] != "", f[0]))
    return found


def _data_uri(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _figures_html(sid: str, figures: Sequence[tuple[str, Path]]) -> str:
    if not figures:
        return '<p class="muted">No figure in this folder.</p>'
    parts = []
    for name, path in figures:
        label = path.name
        alt = f"{sid} figure" + (f" {name}" if name else "")
        parts.append(
            f'<figure><img src="{_data_uri(path)}" alt="{escape(alt)}">'
            f"<figcaption><code>{escape(label)}</code></figcaption></figure>"
        )
    return "".join(parts)


# ---------------------------------------------------------------------------
# the page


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
.missing { color: #8a5a00; }
"""


def _scenario_section(
    sc: scenarios.Scenario | None,
    sid: str,
    metrics: Mapping[str, Any] | None,
    figures: Sequence[tuple[str, Path]],
    claim_refs: Sequence[tuple[str, str]],
) -> str:
    title = sc.title if sc else "(not a registered scenario)"
    parts = [
        f'<section id="{escape(_anchor(sid))}">',
        f'<h2><span class="sid">{escape(sid)}</span> \u2014 {escape(title)}</h2>',
    ]
    meta = []
    if sc is not None:
        meta.append(f"Paper: {escape(sc.paper)}" if sc.paper else "Paper: our own scenario")
    if metrics is not None and isinstance(metrics.get("elapsed_s"), (int, float)):
        meta.append(f"took {metrics['elapsed_s']:.2f} s")
    if claim_refs:
        links = ", ".join(f'<a href="#{escape(a)}">{escape(label)}</a>' for a, label in claim_refs)
        meta.append(f"claims ledger on <code>{escape(sid)}</code>: {links}")
    if meta:
        parts.append('<p class="meta">' + " \u00b7 ".join(meta) + "</p>")
    if metrics is None:
        parts.append(
            '<p class="missing">Not run in this folder: '
            f"<code>servocell reproduce {escape(sid)} --out DIR</code> adds it.</p>"
        )
    parts.append("<h3>Figures</h3>")
    parts.append(_figures_html(sid, figures))
    if sc is not None:
        parts.append("<h3>Parameters</h3>")
        if sc.params:
            parts.append(key_value_table(dict(sc.params), ("parameter", "value")))
        else:
            parts.append('<p class="muted">No parameters.</p>')
    if metrics is not None:
        parts.append("<h3>Metrics</h3>")
        parts.append(metrics_html(metrics) if isinstance(metrics, Mapping) else _scalar(metrics))
    parts.append("</section>")
    return "\n".join(parts)


def _scalar(value: Any) -> str:
    return f"<p><code>{escape(format_value(value))}</code></p>"


def _anchor(sid: str) -> str:
    return "sc-" + re.sub(r"[^A-Za-z0-9_-]", "_", sid)


def default_claims_path() -> Path | None:
    """``docs/paper-claims.md`` of the source tree, or of the working folder."""
    candidates = [
        Path(__file__).resolve().parents[2] / CLAIMS_RELPATH,
        Path.cwd() / CLAIMS_RELPATH,
    ]
    return next((p for p in candidates if p.is_file()), None)


def build_report(out_dir: Path | str, *, claims_path: Path | str | None = None) -> str:
    """The report page for ``out_dir`` as a string (see ``write_report``)."""
    out_dir = Path(out_dir)
    metrics_file = out_dir / "metrics.json"
    if not metrics_file.is_file():
        raise MissingMetricsError(
            f"{out_dir}: expected a folder with metrics.json "
            f"(run `servocell reproduce --out {out_dir}` first), got none"
        )
    data = read_json_object(metrics_file)
    registered = scenarios.all_scenarios()
    reg_ids = [sc.id for sc in registered]
    extra_ids = [k for k in data if k not in reg_ids]
    figures = find_figures(out_dir, reg_ids + extra_ids)

    claims_file = Path(claims_path) if claims_path is not None else default_claims_path()
    ledger = None
    if claims_file is not None and claims_file.is_file():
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
        _scenario_section(sc, sc.id, data.get(sc.id), figures.get(sc.id, []), mentions(sc.id))
        for sc in registered
    ]
    sections += [
        _scenario_section(None, sid, data[sid], figures.get(sid, []), mentions(sid))
        for sid in extra_ids
    ]

    # summary / table of contents
    toc_rows = []
    total = 0.0
    for sid in reg_ids + extra_ids:
        entry = data.get(sid)
        elapsed = entry.get("elapsed_s") if isinstance(entry, Mapping) else None
        if isinstance(elapsed, (int, float)):
            total += elapsed
        sc_title = next((sc.title for sc in registered if sc.id == sid), "(unregistered)")
        status = "run" if entry is not None else "not run"
        toc_rows.append(
            f'<tr><td><a href="#{escape(_anchor(sid))}"><code>{escape(sid)}</code></a></td>'
            f"<td>{escape(sc_title)}</td><td>{escape(status)}</td>"
            f'<td class="num">{len(figures.get(sid, []))}</td>'
            + (
                f'<td class="num">{elapsed:.2f}</td>'
                if isinstance(elapsed, (int, float))
                else '<td class="null">\u2014</td>'
            )
            + "</tr>"
        )
    ledger_link = ' \u00b7 <a href="#claims">claims ledger</a>' if ledger else ""
    toc = (
        '<nav class="toc"><div class="scroll"><table class="data"><thead><tr><th>id</th>'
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
    else:
        claims_html = (
            '<section id="claims"><h2>Claims ledger</h2><p class="missing">'
            f"<code>{escape(str(CLAIMS_RELPATH))}</code> was not found.</p></section>"
        )
    now = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    n_run = sum(1 for sid in reg_ids if sid in data)
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        '<link rel="icon" href="data:,">'
        "<title>servocell report</title>"
        f"<style>{_CSS}</style></head><body><main>\n"
        "<header><h1>servocell report</h1>"
        f'<p class="meta">servocell {escape(__version__)} \u00b7 folder '
        f"<code>{escape(str(out_dir))}</code> \u00b7 built {escape(now)} \u00b7 "
        f"{n_run} of {len(reg_ids)} registered scenarios run, {total:.1f} s in all"
        f"{ledger_link}</p>"
        "<p>Every curve and number below comes from our own simulation of the system in "
        "Li &amp; Assadian, <em>Role of Uncertainty in Model Development and Control Design "
        "for a Manufacturing Process</em>; the metrics are those of "
        "<code>metrics.json</code> in this folder.</p></header>\n"
        f"{toc}\n" + "\n".join(sections) + f"\n{claims_html}\n</main></body></html>\n"
    )


def write_report(out_dir: Path | str, *, claims_path: Path | str | None = None) -> Path:
    """Write ``out_dir/report.html`` from ``metrics.json`` and the figures there.

    Parameters
    ----------
    out_dir : path
        A folder written by ``servocell reproduce``.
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
        If ``out_dir`` has no ``metrics.json``.
    OutputFileError
        If ``metrics.json`` is not a JSON object.
    """
    page = build_report(out_dir, claims_path=claims_path)
    path = Path(out_dir) / REPORT_NAME
    atomic_write_bytes(path, page.encode("utf-8"))
    return path
