"""The figure files of an output folder, and their HTML (embedded as data URIs).

Only the folder's own PNG files are embedded (:mod:`servocell.folder`): a
name the manifest gives that is not a plain file name, a link out of the folder or
a file that is no PNG is left out with a note and a warning.
"""

from __future__ import annotations

import base64
import warnings
from collections.abc import Iterable, Mapping, Sequence
from html import escape
from pathlib import Path
from typing import Any, NamedTuple

from servocell.folder import (
    FolderFileRefused,
    SkippedFileWarning,
    check_plain_name,
    read_figure,
    skipped,
)

#: The most figures one page embeds: a reproduction of every paper scenario has < 100,
#: and a manifest listing a file 10^6 times must not make a page of 10^6 copies.
MAX_FIGURES = 500


class TooManyFigures(FolderFileRefused):
    """Figures left out of a page for :data:`MAX_FIGURES` (``count`` of them)."""

    def __init__(self, count: int) -> None:
        super().__init__(f"{count:,} more", f"over the {MAX_FIGURES} figures a page embeds")
        self.count = count


class Figure(NamedTuple):
    """One figure of a scenario: its name (``""`` the main one) and file.

    ``refused`` is set when the manifest's file name is not one the report may
    read (``path`` is then the name as given); ``listed`` says the manifest named it
    (rather than the file being found by its name).
    """

    name: str
    path: Path
    refused: FolderFileRefused | None = None
    listed: bool = True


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


def listed_figure(out_dir: Path, name: str, file_name: str) -> Figure:
    """The figure ``name`` the manifest lists as ``file_name`` (refused unless a plain name)."""
    try:
        return Figure(name, Path(out_dir) / check_plain_name(file_name))
    except FolderFileRefused as err:
        return Figure(name, Path(file_name), err)


def listed_figures(out_dir: Path, sid: str, names: Sequence[str]) -> list[Figure]:
    """The figures a manifest lists for ``sid`` (file names), main figure first."""
    out = []
    for file_name in names:
        stem = Path(file_name).stem
        name = stem[len(sid) + 1 :] if stem.startswith(sid + "-") else ""
        out.append(listed_figure(out_dir, name, file_name))
    out.sort(key=lambda f: (f[0] != "", f[0]))
    return out


def scenario_figures(
    out_dir: Path, entries: Mapping[str, Any], ids: Sequence[str]
) -> dict[str, list[Figure]]:
    """Each scenario's figures: those its manifest entry lists, else the files found by name.

    ``entries`` are the manifest's scenario entries by id; ``ids`` every scenario of
    the folder (with or without an entry).
    """
    by_name = find_figures(out_dir, ids)
    out = {}
    budget = MAX_FIGURES  # for the whole page
    for sid in ids:
        entry = entries.get(sid)
        names = entry.get("figures") if isinstance(entry, Mapping) else None
        if isinstance(names, list) and all(isinstance(n, str) for n in names):
            figures = listed_figures(out_dir, sid, names[:budget])
            over = len(names) - len(figures)
        else:
            found = by_name.get(sid, [])
            figures = [Figure(n, p, listed=False) for n, p in found[:budget]]
            over = len(found) - len(figures)
        budget -= len(figures)
        if over:  # said once, in place of the figures left out
            figures.append(Figure("", Path(), TooManyFigures(over)))
        out[sid] = figures
    return out


def _figure_html(sid: str, fig: Figure) -> str:
    source = "manifest.json" if fig.listed else "folder"
    if isinstance(fig.refused, TooManyFigures):
        warnings.warn(
            f"{source}: {sid}: {fig.refused.name} figures not embedded: {fig.refused.reason}",
            SkippedFileWarning,
            2,
        )
        return (
            f'<p class="missing">{escape(fig.refused.name)} figures not embedded: '
            f"{escape(fig.refused.reason)}.</p>"
        )
    if fig.refused is not None:
        return skipped("figure", fig.refused, source)
    try:
        data = read_figure(fig.path.parent, fig.path.name)
    except FileNotFoundError:
        return (
            f'<p class="missing">Figure <code>{escape(fig.path.name)}</code> is listed in '
            "manifest.json but is not in this folder.</p>"
        )
    except FolderFileRefused as err:
        return skipped("figure", err, source)
    alt = f"{sid} figure" + (f" {fig.name}" if fig.name else "")
    uri = "data:image/png;base64," + base64.b64encode(data).decode("ascii")
    return (
        f'<figure><img src="{uri}" alt="{escape(alt)}">'
        f"<figcaption><code>{escape(fig.path.name)}</code></figcaption></figure>"
    )


def figures_html(sid: str, figures: Sequence[Figure]) -> str:
    """Each figure as an ``<img>`` with a data URI; a listed file that is gone is said so,
    one the report may not read (:mod:`servocell.folder`) is skipped with a note."""
    if not figures:
        return '<p class="muted">No figure in this folder.</p>'
    return "".join(_figure_html(sid, fig) for fig in figures)
