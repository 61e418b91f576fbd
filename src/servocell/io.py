"""Atomic output: a failed or interrupted run never leaves a half-written file."""

from __future__ import annotations

import errno
import json
import math
import os
import stat
import tempfile
import threading
import tomllib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import numpy as np

from servocell.errors import InputError, ServocellError

MAX_TOML_BYTES = 10_000_000  # a configuration or sweep file is a few kB; 10 MB is not one
#: Deepest nesting of tables and arrays read from a TOML file (a cell file is 4 deep):
#: the validators after the parser recurse once per level.
MAX_TOML_DEPTH = 64
#: The largest JSON file of an output folder read (metrics, manifest, summary, index),
#: bytes: a full reproduction's metrics.json is 0.2-0.4 MB.
MAX_FOLDER_JSON_BYTES = 64 * 2**20
#: What a number over Python's int-conversion limit is called in a message.
TOO_LONG = "a number too long (over Python's limit of 4300 digits for a whole number)"


class NonFiniteOutputError(ServocellError, ValueError):
    """A value bound for a file is NaN or infinite."""


class OutputFileError(ServocellError, ValueError):
    """An existing output file cannot be merged into (corrupt or not a JSON object)."""


class OutputWriteError(ServocellError, OSError):
    """An output file could not be written for want of room (a full disk, a quota).

    Not the user's input: the command line exits 1 with this message, which names
    the file; the file is left as it was (see :func:`atomic_write_bytes`).
    """

    def __str__(self) -> str:  # the message alone, not OSError's "[Errno 28] ..."
        return str(self.strerror)


#: The errors of a full disk or quota: an environment failure, said as such.
_NO_ROOM = frozenset({errno.ENOSPC, errno.EDQUOT})


def _no_room(path: Path, exc: OSError) -> OutputWriteError:
    reason = (exc.strerror or os.strerror(exc.errno or 0)).lower()
    return OutputWriteError(
        exc.errno, f"{path}: could not be written: {reason}; free some space and run again"
    )


def atomic_write_bytes(path: Path | str, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder.

    Raises
    ------
    OutputWriteError
        The disk (or the quota) is full; ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        if exc.errno in _NO_ROOM:
            raise _no_room(path, exc) from None
        raise
    try:
        # mkstemp makes the file 0600; outputs get the usual umask-based mode
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError) and exc.errno in _NO_ROOM:
            raise _no_room(path, exc) from None
        raise


def to_jsonable(value: Any, where: str = "metrics") -> Any:
    """Convert numpy scalars and arrays to plain JSON types, refusing NaN and inf.

    Raises
    ------
    NonFiniteOutputError
        If a float is NaN or infinite: a diverged run must be reported as
        ``stable: false`` with ``null`` figures, never as NaN.
    """
    if isinstance(value, dict):
        return {str(k): to_jsonable(v, f"{where}.{k}") for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist(), where)
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        x = float(value)
        if not math.isfinite(x):
            raise NonFiniteOutputError(f"{where}: expected a finite number, got {x}")
        return x
    if value is None or isinstance(value, str):
        return value
    raise TypeError(f"{where}: cannot store a {type(value).__name__} in JSON")


def atomic_write_json(path: Path | str, obj: Any, where: str | None = None) -> None:
    """Write ``obj`` as indented JSON, atomically, with NaN refused.

    ``where`` names the root in the error of a non-finite value (default: the
    file's stem, e.g. ``summary.failure_rate.value``).
    """
    where = Path(path).stem if where is None else where
    text = json.dumps(to_jsonable(obj, where), indent=2, allow_nan=False) + "\n"
    atomic_write_bytes(path, text.encode())


@contextmanager
def open_regular(path: Path | str, max_bytes: int, *, follow: bool = True) -> Iterator[IO[bytes]]:
    """Open ``path`` for reading once it is known to be a regular file of at most ``max_bytes``.

    The file is opened first (``O_NONBLOCK``: a FIFO does not block the open) and the
    checks are made on the opened descriptor, so the file checked is the file read:
    nothing can swap it between a check by name and the open.

    Parameters
    ----------
    path : path
    max_bytes : int
        The largest size accepted, bytes.
    follow : bool
        Follow a symbolic link as the last component; ``False`` refuses one (``ELOOP``).

    Raises
    ------
    OSError
        Unreadable, not a regular file (a folder, FIFO or device: ``EINVAL``), or larger
        than ``max_bytes`` (``EFBIG``); ``strerror`` says which.
    """
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)
    if not follow:
        flags |= getattr(os, "O_NOFOLLOW", 0)
    fd = os.open(path, flags)
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = "a folder" if stat.S_ISDIR(st.st_mode) else "a FIFO, socket or device"
            raise OSError(errno.EINVAL, f"not a regular file ({kind})")
        if st.st_size > max_bytes:
            raise OSError(errno.EFBIG, f"larger than {max_bytes:,} bytes ({st.st_size:,})")
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        fh = os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise
    with fh:
        yield fh


def read_regular(path: Path | str, max_bytes: int, *, follow: bool = True) -> bytes:
    """The bytes of a regular file of at most ``max_bytes`` (see :func:`open_regular`).

    Raises
    ------
    OSError
        As :func:`open_regular`; also when the file grew past ``max_bytes`` since opened.
    """
    with open_regular(path, max_bytes, follow=follow) as fh:
        data = fh.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise OSError(errno.EFBIG, f"larger than {max_bytes:,} bytes")
    return data


def parse_json_object(data: bytes, where: str) -> dict[str, Any]:
    """The JSON object in ``data`` (UTF-8; NaN and Infinity refused).

    Raises
    ------
    OutputFileError
        Not UTF-8, not JSON, nested deeper than the parser's stack, a number too long,
        or not an object; the message starts with ``where`` (the file).
    """
    try:
        parsed = json.loads(data.decode("utf-8"), parse_constant=_no_constant)
    except RecursionError:
        raise OutputFileError(
            f"{where}: expected a JSON object, got JSON nested deeper than the parser's stack"
        ) from None
    except (UnicodeDecodeError, ValueError) as exc:  # JSONDecodeError is a ValueError
        got = TOO_LONG if is_too_long_number(exc) else f"unreadable JSON ({exc})"
        raise OutputFileError(f"{where}: expected a JSON object, got {got}") from None
    if not isinstance(parsed, dict):
        raise OutputFileError(f"{where}: expected a JSON object, got a {type(parsed).__name__}")
    return parsed


def is_too_long_number(exc: BaseException) -> bool:
    """``exc`` is Python's refusal of an integer over its int-conversion digit limit."""
    return type(exc) is ValueError and "integer string conversion" in str(exc)


def read_json_object(path: Path | str, max_bytes: int = MAX_FOLDER_JSON_BYTES) -> dict[str, Any]:
    """The JSON object stored at ``path`` ({} when missing).

    Read by :func:`read_regular`: a folder, FIFO or device, or a file over
    ``max_bytes``, is refused, never waited on or read without end.

    Raises
    ------
    OutputFileError
        If the file is unreadable, not a regular file, too large, not valid JSON or
        does not hold an object.
    """
    path = Path(path)
    if not os.path.lexists(path):
        return {}
    try:
        data = read_regular(path, max_bytes)
    except OSError as exc:
        raise OutputFileError(
            f"{path}: expected a regular file holding a JSON object, got {exc.strerror or exc}"
        ) from None
    return parse_json_object(data, str(path))


def _no_constant(name: str) -> Any:
    # NaN, Infinity and -Infinity are not JSON: a file holding them is corrupt
    raise ValueError(f"{name} is not a JSON number")


def merge_json(path: Path | str, key: str, value: Any) -> None:
    """Set ``key`` in the JSON object stored at ``path`` (created if missing).

    Read, update and write happen under an exclusive lock on ``.<name>.lock`` next
    to the file, so processes merging into one file at once lose no key.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with _locked(path.parent / f".{path.name}.lock"):
        data = read_json_object(path)
        data[key] = value
        atomic_write_json(path, data)


@contextmanager
def _locked(lock: Path):
    fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            import fcntl
        except ImportError:  # not POSIX: no lock (merges there must not race)
            yield
            return
        fcntl.flock(fd, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


def ensure_writable_folder(out: Path | str, field: str = "--out") -> None:
    """Check that ``out`` is or can become a writable folder (leaving nothing behind).

    Raises
    ------
    InputError
        When ``out`` is a file, or it (or its nearest existing parent, when it does not
        exist yet) is not a folder this process can write into.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(field, "a folder", f"a file: {out}")
    probe = out
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise InputError(field, "a writable folder", f"{out} (inside the file {probe})")
    try:  # a real write: permissions, read-only mounts and root are all caught alike
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as exc:
        raise InputError(field, "a writable folder", f"{out} ({probe}: {exc.strerror})") from None


def read_toml(
    path: Path | str,
    field: str,
    *,
    error: type[InputError] = InputError,
    readable: str = "a readable TOML file",
) -> dict[str, Any]:
    """Read a TOML file, turning an unreadable or malformed file into ``error``.

    Parameters
    ----------
    path : path
        The file.
    field : str
        The name the message gives the file (e.g. ``CONFIG``).
    error : InputError subclass
        Raised as ``error(field, expected, got)``.
    readable : str
        What the message expects of an unreadable file.
    """
    path = Path(path)
    try:
        raw = read_regular(path, MAX_TOML_BYTES)
        text = raw.decode("utf-8").removeprefix("\ufeff")  # a byte-order mark is not syntax
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
        raise error(field, readable, f"{path} ({reason})") from None
    return parse_toml(text, field, str(path), error=error)


def parse_toml(
    text: str, field: str, where: str, *, error: type[InputError] = InputError
) -> dict[str, Any]:
    """Parse TOML text, turning every way it can fail into ``error`` (no bare exception).

    Parameters
    ----------
    text : str
    field : str
        The name the message gives the file (e.g. ``CONFIG``).
    where : str
        The file, for the message.
    error : InputError subclass

    Raises
    ------
    error
        Invalid TOML, nested deeper than :data:`MAX_TOML_DEPTH`, or a number over
        Python's int-conversion limit (``tomllib`` raises a bare ``ValueError``).
    """
    deep = f"TOML nested at most {MAX_TOML_DEPTH} levels deep"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(field, "valid TOML", f"{where}: {exc}") from None
    except RecursionError:  # inline arrays and tables: the parser recurses
        raise error(field, deep, f"{where} (deeper than the parser's stack)") from None
    except ValueError as exc:  # a number over the int-conversion limit, or a bad value
        got = TOO_LONG if is_too_long_number(exc) else str(exc)
        raise error(field, "a TOML file", f"{where}: {got}") from None
    # dotted headers ([a.a.a...]) nest without the parser recursing, but every
    # validator after it would
    if _depth(data) > MAX_TOML_DEPTH:
        raise error(field, deep, f"{where} (more levels)")
    return data


def _depth(data: Any) -> int:
    """Nesting depth of dicts and lists (a scalar 0), without recursion."""
    deepest, stack = 0, [(data, 0)]
    while stack:
        item, level = stack.pop()
        if isinstance(item, dict):
            item = list(item.values())
        if isinstance(item, list):
            deepest = max(deepest, level + 1)
            if level + 1 > MAX_TOML_DEPTH:
                return level + 1  # no need to walk the rest
            stack.extend((v, level + 1) for v in item)
    return deepest


def figure_png(fig, dpi: int = 120) -> bytes:
    """A matplotlib figure as PNG bytes (how every saved figure is rendered).

    The bytes of ``fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")``,
    laid out once instead of twice: for a figure without a live layout engine
    (plain, or laid out by ``fig.tight_layout()``, which leaves a placeholder) the
    tight box is measured here at ``dpi`` and handed to ``savefig``, which then
    skips the measuring draw it makes before the real one. A figure with a live
    engine (``layout="constrained"`` ...) is saved as above: its layout runs in
    that first draw.

    The draw also reuses the measuring renderer (re-made at the saved box's size,
    where ``savefig`` would make a new one): matplotlib caches text metrics and
    parsed mathtext per renderer object, so the draw does not lay out again every
    label the measure has just laid out at the same ``dpi``. A figure without an Agg
    canvas is saved through a temporary one, as ``savefig`` would for a PNG.
    """
    import io as _io

    import matplotlib as mpl
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.layout_engine import PlaceHolderLayoutEngine

    buf = _io.BytesIO()
    engine = fig.get_layout_engine()
    live = engine is not None and not isinstance(engine, PlaceHolderLayoutEngine)
    if live or mpl.rcParams["figure.autolayout"] or mpl.rcParams["figure.constrained_layout.use"]:
        fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
        return buf.getvalue()
    canvas = fig.canvas
    # a figure made without pyplot (matplotlib.figure.Figure) is saved through an Agg
    # canvas, as savefig would make one for a PNG, and gets its own canvas back after
    agg = canvas if isinstance(canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    had_renderer = "renderer" in vars(agg)
    previous = vars(agg).get("renderer")
    try:
        bbox, renderer = _tight_bbox_inches(fig, dpi)
        fig.set_layout_engine(None)  # savefig draws to measure whenever an engine is set
        agg.get_renderer = _renderer_reuser(agg, renderer)
        fig.savefig(buf, format="png", dpi=dpi, bbox_inches=bbox)
    finally:
        vars(agg).pop("get_renderer", None)
        # the canvas keeps no renderer of the saved box's size under its own key
        if had_renderer:
            agg.renderer = previous
        else:
            vars(agg).pop("renderer", None)
        if agg is not canvas:
            fig.set_canvas(canvas)
        if engine is not None:
            fig.set_layout_engine(engine)
    return buf.getvalue()


def _renderer_reuser(canvas, renderer):
    """``canvas.get_renderer`` for one ``savefig``: ``renderer`` re-made at the saved size.

    ``RendererAgg.__init__`` on the same object (what its ``__setstate__`` does) gives a
    fresh buffer of the size ``savefig`` asks for, so the pixels are those of a new
    renderer, while matplotlib's per-renderer caches (text metrics, keyed by the
    object; the mathtext parser, kept) still hold what the measure computed.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    made: list = []  # the size re-made at: later calls in the same save reuse it

    def get_renderer():
        if canvas.figure.dpi != renderer.dpi:  # not the save measured for
            return FigureCanvasAgg.get_renderer(canvas)
        w, h = canvas.get_width_height(physical=True)
        # once per save: a second call (a draw_event callback, copy_from_bbox) would
        # otherwise wipe what the draw has drawn so far
        if made != [(w, h)]:
            parser = renderer.mathtext_parser
            renderer.__init__(w, h, renderer.dpi)
            renderer.mathtext_parser = parser
            made[:] = [(w, h)]
        return renderer

    return get_renderer


#: the mathtext parsers figure_png's renderers share, per thread (see _shared_mathtext_parser)
_MATHTEXT_PARSERS = threading.local()


def _mathtext_settings() -> tuple:
    """The rcParams a parse reads that its cache key does not hold (mathtext.*, kerning)."""
    import matplotlib as mpl

    if not _MATHTEXT_KEYS:
        _MATHTEXT_KEYS.extend(
            k
            for k in sorted(mpl.rcParams)
            if k.startswith("mathtext.") or k == "text.kerning_factor"
        )
    return tuple(str(mpl.rcParams[k]) for k in _MATHTEXT_KEYS)


#: the rcParams names _mathtext_settings reads (listed once)
_MATHTEXT_KEYS: list[str] = []


def _shared_mathtext_parser(renderer):
    """One mathtext parser for the figures this thread renders with the same settings.

    matplotlib caches parsed expressions (its last 50) keyed by the parser, and each
    renderer makes its own: with one parser, a tick label such as ``$10^{-2}$`` of
    the next log axis is not parsed again (a few ms each). That cache is keyed on
    the expression, dpi and font only, so a parser is shared only while the other
    ``mathtext.*`` rcParams are the same, and only within one thread: a parse holds
    the FreeType fonts of the thread that made it, which matplotlib keeps per
    thread because drawing with them from two threads at once is not safe.
    """
    parsers = vars(_MATHTEXT_PARSERS).setdefault("by_settings", {})
    return parsers.setdefault(_mathtext_settings(), renderer.mathtext_parser)


def use_shared_mathtext(fig) -> None:
    """Make the renderer ``fig``'s Agg canvas lays out with use :func:`figure_png`'s parser.

    ``fig.tight_layout()`` measures with the canvas's renderer (at the figure's own
    dpi); made here, at the figure's final size, it is the one the canvas keeps, and
    with the shared parser the ``$10^k$`` tick labels of one figure's layout are
    parsed once per thread and settings, not once per figure. Nothing changes in the
    pixels (see :func:`_shared_mathtext_parser`). A canvas other than Agg is left alone.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    if isinstance(fig.canvas, FigureCanvasAgg):
        renderer = fig.canvas.get_renderer()
        renderer.mathtext_parser = _shared_mathtext_parser(renderer)


def _tight_bbox_inches(fig, dpi: int):
    """``savefig``'s ``bbox_inches="tight"`` box of ``fig`` (on an Agg canvas) at ``dpi``,
    inches (padded), and the renderer it was measured with (the whole figure at ``dpi``)."""
    import matplotlib as mpl
    from matplotlib.backends.backend_agg import RendererAgg

    old_dpi = fig.dpi
    try:
        fig.dpi = dpi  # the renderer savefig measures with: the whole figure at dpi
        w, h = fig.canvas.get_width_height(physical=True)
        # a renderer of its own (not the canvas's cached one): the draw reuses it
        renderer = RendererAgg(w, h, dpi)
        renderer.mathtext_parser = _shared_mathtext_parser(renderer)
        bbox = fig.get_tightbbox(renderer)
    finally:
        fig.dpi = old_dpi
    pad = mpl.rcParams["savefig.pad_inches"]
    return bbox.padded(pad, pad), renderer


def save_figure(fig, path: Path | str, dpi: int = 120) -> None:
    """Save a matplotlib figure as PNG, atomically."""
    atomic_write_bytes(path, figure_png(fig, dpi))
