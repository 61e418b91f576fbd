"""The figure files of an output folder, and their HTML (embedded as data URIs)."""

from __future__ import annotations

import base64
from collections.abc import Iterable, Mapping, Sequence
from html import escape
from pathlib import Path
from typing import Any


def find_figures(out_dir: Path, known_ids: Iterable[str]) -> dict[str, list[tuple[str, Path]]]:
    """Figure files by scenario id, as ``(name, path)`` with the main figure first.

    ``<id>.png`` is the main figure (name ``""``), ``<id>-<name>.png`` the others.
    Ids may prefix each other (``fig11`` and ``fig11-mismatch``): a file belongs
    to the longest id it matches.
    """
    ids = sorted(set(known_ids), key=len, reverse=True)
    found: dict[str, list[tuple[str, Path]]] = {}
    for path in sorted(Path(out_dir).glob("*.png")):
        stem = path.stem
        for sid in ids:
            if stem == sid or stem.startswith(sid + "-"):
                found.setdefault(sid, []).append((stem[len(sid) + 1 :], path))
                break
    for figures in found.values():
        figures.sort(key=lambda f: (f[0] != "", f[0]))
    return found


def listed_figures(out_dir: Path, sid: str, names: Sequence[str]) -> list[tuple[str, Path]]:
    """The figures a manifest lists for ``sid`` (file names), main figure first."""
    out = []
    for file_name in names:
        stem = Path(file_name).stem
        name = stem[len(sid) + 1 :] if stem.startswith(sid + "-") else ""
        out.append((name, Path(out_dir) / file_name))
    out.sort(key=lambda f: (f[0] != "", f[0]))
    return out


def scenario_figures(
    out_dir: Path, entries: Mapping[str, Any], ids: Sequence[str]
) -> dict[str, list[tuple[str, Path]]]:
    """Each scenario's figures: those its manifest entry lists, else the files found by name.

    ``entries`` are the manifest's scenario entries by id; ``ids`` every scenario of
    the folder (with or without an entry).
    """
    by_name = find_figures(out_dir, ids)
    out = {}
    for sid in ids:
        entry = entries.get(sid)
        names = entry.get("figures") if isinstance(entry, Mapping) else None
        if isinstance(names, list) and all(isinstance(n, str) for n in names):
            out[sid] = listed_figures(out_dir, sid, names)
        else:
            out[sid] = by_name.get(sid, [])
    return out


def _data_uri(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def figures_html(sid: str, figures: Sequence[tuple[str, Path]]) -> str:
    """Each figure as an ``<img>`` with a data URI; a listed file that is gone is said so."""
    if not figures:
        return '<p class="muted">No figure in this folder.</p>'
    parts = []
    for name, path in figures:
        if not path.is_file():
            parts.append(
                f'<p class="missing">Figure <code>{escape(path.name)}</code> is listed in '
                "manifest.json but is not in this folder.</p>"
            )
            continue
        alt = f"{sid} figure" + (f" {name}" if name else "")
        parts.append(
            f'<figure><img src="{_data_uri(path)}" alt="{escape(alt)}">'
            f"<figcaption><code>{escape(path.name)}</code></figcaption></figure>"
        )
    return "".join(parts)
