"""The files of an output folder the report may read: only the folder's own.

A folder can come from someone else, and its ``manifest.json`` names the files the
page embeds (figures, the configuration copy). Whoever rebuilds the report of a
received folder must not pull a local file into a page they may pass on, so every
file the report reads on a manifest's word goes through :func:`read_folder_file`:

- the name is a plain file name (:func:`check_plain_name`): no ``/`` or ``\\``, not
  ``.`` or ``..``, not absolute, no drive (``:``), not empty, no NUL;
- the file, links followed, is in the folder itself (a symlink pointing out is
  refused; one to a sibling in the folder is fine);
- it is a regular file (not a folder, FIFO or device) of at most ``max_bytes``,
  checked on the opened descriptor (:func:`open_folder_file`);
- a figure's bytes start with the PNG signature (:func:`read_figure`): the report
  writes PNG only, and nothing else (SVG is text, and scriptable) is embedded;
- a 3-D replay (``<id>-replay.json``, :func:`servocell.replay.read_replay`) is at
  most :data:`servocell.replay.MAX_REPLAY_BYTES` and passes
  :func:`servocell.replay.check_replay` (format, version, every shape, finite
  numbers); the page embeds it re-serialized, as data.

The data files read by fixed name (``metrics.json``, ``manifest.json``,
``summary.json``, ``results.parquet``) go through the same reader
(:func:`read_folder_json`, :func:`open_folder_file`); one refused stops the report
(exit 2, naming the file). A refused figure or configuration copy raises
:class:`FolderFileRefused`; the report then writes the page without it, with a
visible note, and warns (:class:`SkippedFileWarning`, which
``servocell report`` prints on stderr).
"""

from __future__ import annotations

import errno
import os
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from html import escape
from pathlib import Path
from typing import IO, Any

from servocell.errors import ServocellError
from servocell.io import MAX_FOLDER_JSON_BYTES, open_regular, parse_json_object

#: The first bytes of every PNG file.
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: A figure the report embeds (base64) is at most this large, bytes; ours are < 1 MB.
MAX_FIGURE_BYTES = 50_000_000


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


def _own_target(out_dir: Path | str, name: object) -> tuple[str, Path]:
    """``(name, target)``: the plain ``name`` and the file it resolves to, in the folder.

    Raises
    ------
    FolderFileRefused
        Not a plain name, a symbolic-link loop, or a link to a file outside the folder.
    FileNotFoundError
        No such file (nor link) in the folder.
    """
    name = check_plain_name(name)
    path = Path(out_dir) / name
    if not os.path.lexists(path):
        raise FileNotFoundError(path)
    try:  # Python 3.11 raises RuntimeError on a loop, later versions OSError
        folder = Path(out_dir).resolve()
        target = path.resolve()
    except (RuntimeError, OSError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else "a loop"
        raise FolderFileRefused(
            name, f"a symbolic link that does not resolve ({reason})"
        ) from None
    if target.parent != folder:
        raise FolderFileRefused(name, f"a link to a file outside the folder ({target})")
    return name, target


@contextmanager
def open_folder_file(out_dir: Path | str, name: object, *, max_bytes: int) -> Iterator[IO[bytes]]:
    """``out_dir/name`` open for reading, once it is known to be the folder's own file.

    The checks of the module docstring; the regular-file and size checks are made on
    the opened descriptor (:func:`servocell.io.open_regular`, the resolved file opened
    with ``O_NOFOLLOW``), so the file checked is the file read.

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
        The name is plain but no such file (or link) exists.
    """
    name, target = _own_target(out_dir, name)
    try:  # an error reading it (in the caller's block) is the file's too
        with open_regular(target, max_bytes, follow=False) as fh:
            yield fh
    except OSError as exc:
        raise FolderFileRefused(name, _reason(exc)) from None


def _reason(exc: OSError) -> str:
    if exc.errno in (errno.EINVAL, errno.EFBIG):  # open_regular's own: says it all
        return str(exc.strerror)
    return f"unreadable ({exc.strerror or exc})"


def read_folder_file(out_dir: Path | str, name: object, *, max_bytes: int) -> bytes:
    """The bytes of ``out_dir/name``, once it is known to be the folder's own file.

    See :func:`open_folder_file` (parameters and errors).
    """
    with open_folder_file(out_dir, name, max_bytes=max_bytes) as fh:
        data = fh.read(max_bytes + 1)
    if len(data) > max_bytes:  # grew since it was opened
        raise FolderFileRefused(str(name), f"larger than {max_bytes:,} bytes")
    return data


def read_folder_json(out_dir: Path | str, name: str) -> dict[str, Any] | None:
    """The JSON object of a data file the report reads by its fixed name (``metrics.json``).

    Read by :func:`read_folder_file` (capped at :data:`~servocell.io.MAX_FOLDER_JSON_BYTES`).

    Returns
    -------
    dict or None
        ``None`` when the folder has no such file.

    Raises
    ------
    FolderFileRefused
        Not the folder's own regular file (a link out, a loop, a FIFO, a folder) or too
        large; the message names the file.
    OutputFileError
        Not a JSON object (:func:`servocell.io.parse_json_object`).
    """
    path = Path(out_dir) / name
    try:
        data = read_folder_file(out_dir, name, max_bytes=MAX_FOLDER_JSON_BYTES)
    except FileNotFoundError:
        return None
    except FolderFileRefused as err:
        raise FolderFileRefused(
            str(path),
            f"expected a regular file of the folder (the report reads only the folder's "
            f"own files), got {err.reason}",
        ) from None
    return parse_json_object(data, str(path))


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
