"""The files of an output folder the report may read: only the folder's own.

A folder can come from someone else, and its ``manifest.json`` names the files the
page embeds (figures, the configuration copy). Whoever rebuilds the report of a
received folder must not pull a local file into a page they may pass on, so every
file the report reads on a manifest's word goes through :func:`read_folder_file`:

- the name is a plain file name (:func:`check_plain_name`): no ``/`` or ``\\``, not
  ``.`` or ``..``, not absolute, no drive (``:``), not empty, no NUL;
- the file, links followed, is in the folder itself (a symlink pointing out is
  refused; one to a sibling in the folder is fine);
- it is a regular file (not a folder, FIFO or device) of at most ``max_bytes``;
- a figure's bytes start with the PNG signature (:func:`read_figure`): the report
  writes PNG only, and nothing else (SVG is text, and scriptable) is embedded;
- a 3-D replay (``<id>-replay.json``, :func:`read_replay`) is at most
  :data:`MAX_REPLAY_BYTES` and passes :func:`servocell.replay.check_replay` (format,
  version, every shape, finite numbers); the page embeds it re-serialized, as data.

A refused file raises :class:`FolderFileRefused`; the report then writes the page
without it, with a visible note, and warns (:class:`SkippedFileWarning`, which
``servocell report`` prints on stderr).
"""

from __future__ import annotations

import os
import stat
import warnings
from collections.abc import Sequence
from html import escape
from pathlib import Path

from servocell.errors import ServocellError

#: The first bytes of every PNG file.
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: A figure the report embeds (base64) is at most this large, bytes; ours are < 1 MB.
MAX_FIGURE_BYTES = 50_000_000
#: A replay file is at most this large, bytes; a run's is a few hundred kB.
MAX_REPLAY_BYTES = 8_000_000


class FolderFileRefused(ServocellError, ValueError):
    """A file a folder's manifest names is not one the report may read; ``reason`` says why."""

    def __init__(self, name: str, reason: str) -> None:
        super().__init__(f"{name}: {reason}")
        self.name = name
        self.reason = reason


class SkippedFileWarning(UserWarning):
    """The report left out a file the folder names (its message says which and why)."""


def check_plain_name(name: object) -> str:
    """``name`` if it is a plain file name inside a folder, else :class:`FolderFileRefused`.

    Parameters
    ----------
    name : object
        As read from ``manifest.json``.

    Raises
    ------
    FolderFileRefused
        Not a string, empty, ``.``/``..``, or holding a separator (``/``, ``\\``), a
        drive (``:``) or NUL; an absolute path always holds a separator.
    """
    if not isinstance(name, str):
        raise FolderFileRefused(repr(name), f"not a file name (a {type(name).__name__})")
    if name in ("", ".", ".."):
        raise FolderFileRefused(name, "not a plain file name (empty, '.' or '..')")
    for char, what in (("/", "'/'"), ("\\", "'\\'"), (":", "':'"), ("\x00", "NUL")):
        if char in name:
            raise FolderFileRefused(name, f"not a plain file name in the folder (it holds {what})")
    return name


def read_folder_file(out_dir: Path | str, name: object, *, max_bytes: int) -> bytes:
    """The bytes of ``out_dir/name``, once it is known to be the folder's own file.

    Parameters
    ----------
    out_dir : path
        The output folder.
    name : object
        The file's name, as the manifest gives it (checked by :func:`check_plain_name`).
    max_bytes : int
        The largest file read, bytes.

    Raises
    ------
    FolderFileRefused
        For any of the reasons in the module docstring, or a file that cannot be read.
    FileNotFoundError
        The name is plain but no such file (or link target) exists.
    """
    name = check_plain_name(name)
    folder = Path(out_dir).resolve()
    path = Path(out_dir) / name
    if not os.path.lexists(path):
        raise FileNotFoundError(path)
    target = path.resolve()
    if target.parent != folder:
        raise FolderFileRefused(name, f"a link to a file outside the folder ({target})")
    try:
        st = os.stat(target)
    except OSError as exc:
        raise FolderFileRefused(name, f"unreadable ({exc.strerror})") from None
    if not stat.S_ISREG(st.st_mode):
        raise FolderFileRefused(name, "not a regular file")
    if st.st_size > max_bytes:
        raise FolderFileRefused(name, f"larger than {max_bytes:,} bytes ({st.st_size:,})")
    try:
        with open(target, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise FolderFileRefused(name, f"unreadable ({exc.strerror})") from None
    if len(data) > max_bytes:  # grew since it was measured
        raise FolderFileRefused(name, f"larger than {max_bytes:,} bytes")
    return data


def check_own_files(out_dir: Path | str, names: Sequence[str]) -> None:
    """The data files the report reads by fixed name (``metrics.json`` ...) are the folder's.

    A file that does not exist passes (the report says what is missing).

    Raises
    ------
    FolderFileRefused
        One of them is a link to a file outside the folder.
    """
    folder = Path(out_dir).resolve()
    for name in names:
        path = Path(out_dir) / name
        if path.is_symlink() and path.resolve().parent != folder:
            raise FolderFileRefused(
                f"{path}",
                f"a link to a file outside the folder ({path.resolve()}); the "
                "report reads only the folder's own files",
            )


def read_figure(out_dir: Path | str, name: object) -> bytes:
    """A figure's PNG bytes (:func:`read_folder_file`, and the bytes must be a PNG).

    Raises
    ------
    FolderFileRefused
        See :func:`read_folder_file`; also when the file does not start with the PNG
        signature.
    FileNotFoundError
        No such file.
    """
    data = read_folder_file(out_dir, name, max_bytes=MAX_FIGURE_BYTES)
    if not data.startswith(PNG_SIGNATURE):
        raise FolderFileRefused(str(name), "not a PNG image (the report embeds PNG figures only)")
    return data


def read_replay(out_dir: Path | str, name: object) -> dict:
    """A stage's 3-D replay data (:func:`read_folder_file`, then :func:`servocell.replay.decode`).

    Raises
    ------
    FolderFileRefused
        See :func:`read_folder_file`; also when the bytes are not a replay the viewer
        can play (the reason names the first problem found).
    FileNotFoundError
        No such file.
    """
    from servocell.replay import ReplayError, decode

    data = read_folder_file(out_dir, name, max_bytes=MAX_REPLAY_BYTES)
    try:
        return decode(data)
    except ReplayError as err:
        raise FolderFileRefused(str(name), f"not a replay file ({err})") from None


def skipped(what: str, err: FolderFileRefused, source: str = "manifest.json") -> str:
    """Warn that ``what`` (``figure``, ``configuration copy``) was left out of the page.

    Returns
    -------
    str
        The note the page shows in its place (HTML).
    """
    warnings.warn(f"{source}: {what} {err.name} skipped: {err.reason}", SkippedFileWarning, 2)
    return (
        f'<p class="missing">{escape(what)} <code>{escape(err.name)}</code> skipped: '
        f"{escape(err.reason)} (the report embeds only this folder's own files).</p>"
    )
