"""Expand a xacro file into URDF text in a confined child process.

A xacro file is a program: its ``${...}`` expressions are Python, evaluated by the
``xacro`` package with a filter that checks names but not string constants, so a
file can reach ``os.system``, read files and environment variables, or never
return. :func:`expand_xacro` therefore runs the expansion in a child interpreter
(``python -I``, empty environment, a fresh temporary working directory) that

- has OS limits: :data:`CPU_SECONDS` of CPU, :data:`MEMORY_BYTES` of address
  space, no file written (``RLIMIT_FSIZE`` 0), no core dump, no new process;
- runs in a new network namespace with no interface where the OS allows it
  (Linux, as root or with unprivileged user namespaces); elsewhere the network
  is not cut by the OS, only by the audit hook below;
- ends itself (audit hook, defence in depth; the OS limits are the boundary) when
  the file tries to run a command, fork, load a C library, open a socket, write
  or delete a file, or read a file outside its own folder, the given package
  folders and the Python installation;

and is stopped after :data:`WALL_SECONDS` or once its output passes
:data:`MAX_OUTPUT_BYTES`. Its errors are reported by a fixed text per cause: no
message of the child (which could hold file contents or environment values) is
ever shown.

A program that runs one model many times (a sweep's worker processes) can be
handed the text a parent process expanded: inside :func:`given_expansions`,
:func:`expand_xacro` returns it for the same request (:func:`expansion_key`)
instead of starting a child.
"""

from __future__ import annotations

import builtins
import contextlib
import contextvars
import json
import os
import selectors
import signal
import subprocess
import sys
import tempfile
import time
import types
from collections.abc import Iterator, Mapping
from pathlib import Path

from servocell.errors import Described, InputError
from servocell.robots import _xacro_child

#: CPU time the expansion may use, s.
CPU_SECONDS = 10
#: Wall-clock time the expansion may take (it may also wait, not compute), s.
WALL_SECONDS = 30.0
#: Address space of the child interpreter, bytes (1 GiB).
MEMORY_BYTES = 1 << 30
#: Largest URDF text the expansion may produce, bytes (16 MiB).
MAX_OUTPUT_BYTES = 16 << 20

_EXPECTED = "a xacro file that expands to URDF"

_CAUSE = {
    "command": "the file tried to run a command or load a library (refused)",
    "network": "the file tried to use the network (refused)",
    "read": "the file tried to read a file outside its folder and the package folders (refused)",
    "write": "the file tried to write or delete a file (refused)",
    "setup": "the expansion's limits could not be set up (nothing was expanded)",
    "expression": (
        "the file has an expression outside the arithmetic servocell evaluates (refused; "
        "see docs/configuration.md)"
    ),
}


#: Expansions handed over by whoever allowed them (:func:`given_expansions`): key -> text.
_GIVEN: contextvars.ContextVar[Mapping[str, str]] = contextvars.ContextVar(
    "servocell_xacro_given", default=types.MappingProxyType({})
)


def _request(
    path: Path,
    xacro_args: Mapping[str, str] | None,
    packages: Mapping[str, Path | str] | None,
) -> dict[str, object]:
    return {
        "path": str(Path(path).resolve()),
        "args": {str(k): str(v) for k, v in (xacro_args or {}).items()},
        "packages": {str(k): str(Path(v).resolve()) for k, v in (packages or {}).items()},
    }


def expansion_key(
    path: Path | str,
    xacro_args: Mapping[str, str] | None = None,
    packages: Mapping[str, Path | str] | None = None,
) -> str:
    """What identifies one expansion: the resolved file, its args and package folders."""
    return json.dumps(_request(Path(path), xacro_args, packages), sort_keys=True)


@contextlib.contextmanager
def given_expansions(texts: Mapping[str, str]) -> Iterator[None]:
    """Within the block, :func:`expand_xacro` returns ``texts[key]`` without a child.

    Parameters
    ----------
    texts : mapping of str to str
        :func:`expansion_key` -> the URDF text :func:`expand_xacro` gave for it in
        the process that was allowed to expand the file (a sweep's parent). The text
        is still checked as data by whoever loads it (:func:`servocell.robots.load_urdf`).

    Notes
    -----
    This does not allow a xacro file: the caller's ``allow_xacro`` still decides;
    it only saves a worker from expanding what its parent already expanded. The
    texts are held in a :class:`contextvars.ContextVar` (each thread of a Dask
    worker sees its own).
    """
    token = _GIVEN.set({**_GIVEN.get(), **texts})
    try:
        yield
    finally:
        _GIVEN.reset(token)


def _limits() -> dict[str, float]:
    return {"cpu_s": CPU_SECONDS, "memory_bytes": MEMORY_BYTES}


def _run_child(request: bytes, cwd: str) -> tuple[int, bytes, str | None]:
    """(exit status, stdout, the limit that stopped it or None)."""
    proc = subprocess.Popen(
        [sys.executable, "-I", _xacro_child.__file__],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        cwd=cwd,
        env={"LC_ALL": "C.UTF-8"},
        start_new_session=True,  # no terminal signals; killed as a group below
    )
    assert proc.stdin is not None and proc.stdout is not None
    try:
        proc.stdin.write(request)
        proc.stdin.close()
    except BrokenPipeError:
        pass  # the child died at once: its status says why
    out = bytearray()
    stopped = None
    deadline = time.monotonic() + WALL_SECONDS
    with selectors.DefaultSelector() as sel:
        sel.register(proc.stdout, selectors.EVENT_READ)
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                stopped = "wall"
                break
            if not sel.select(left):
                continue
            chunk = os.read(proc.stdout.fileno(), 1 << 16)
            if not chunk:
                break
            out += chunk
            if len(out) > MAX_OUTPUT_BYTES:
                stopped = "output"
                break
    if stopped is None:
        try:  # its output closed, the child may still wait without using CPU
            proc.wait(timeout=max(deadline - time.monotonic(), 0.0))
        except subprocess.TimeoutExpired:
            stopped = "wall"
    if stopped is not None:
        _kill(proc)
    proc.stdout.close()
    status = proc.wait()
    return status, bytes(out), stopped


def _kill(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def _cause(status: int, out: bytes, stopped: str | None) -> str:
    """A fixed description of why the expansion failed (nothing of the child's text)."""
    if stopped == "wall":
        return f"the expansion took over {WALL_SECONDS:g} s (stopped)"
    if stopped == "output":
        return f"the expansion's output passed {MAX_OUTPUT_BYTES >> 20} MiB (stopped)"
    if status in (-signal.SIGXCPU, -signal.SIGKILL) or status == 128 + signal.SIGXCPU:
        return f"the expansion used over {CPU_SECONDS} s of CPU (stopped)"
    kinds = {v: k for k, v in _xacro_child.EXIT.items()}
    kind = kinds.get(status)
    if kind == "memory":
        return f"the expansion needed over {MEMORY_BYTES / 2**30:g} GiB of memory (stopped)"
    if kind == "failed":
        name = out.decode("ascii", "replace")
        # only a built-in exception's or xacro's own class name is shown (the file
        # could otherwise choose the text)
        known = isinstance(getattr(builtins, name, None), type) or name == "XacroException"
        return f"the file does not expand ({name if known else 'an error'} in xacro)"
    if kind in _CAUSE:
        return str(_CAUSE[kind])
    # the exit status is the child's choice (the file's, had it run code): not shown
    return "the expansion ended unexpectedly"


def expand_xacro(
    path: Path,
    field: str,
    xacro_args: Mapping[str, str] | None = None,
    packages: Mapping[str, Path | str] | None = None,
) -> str:
    """The URDF text of the xacro file ``path``, expanded in a confined child process.

    Parameters
    ----------
    path : Path
        The ``*.xacro`` file.
    field : str
        What every error names (the file, or the configuration field).
    xacro_args : mapping of str to str, optional
        Values of the file's ``<xacro:arg>``.
    packages : mapping of str to path, optional
        Folders of the ROS packages named in ``$(find pkg)`` (their files may be read).

    Returns
    -------
    str
        The URDF text (still to be checked as data: it is the file's output), or
        the one :func:`given_expansions` holds for this request.

    Raises
    ------
    InputError
        The file does not expand, or the child hit a limit or a refused operation;
        the message gives a fixed cause, never the child's own text.
    """
    given = _GIVEN.get().get(expansion_key(path, xacro_args, packages))
    if given is not None:  # expanded by the process that handed it over
        return given
    request = json.dumps({**_request(path, xacro_args, packages), "limits": _limits()})
    with tempfile.TemporaryDirectory(prefix="servocell-xacro-") as cwd:
        status, out, stopped = _run_child(request.encode("utf-8"), cwd)
    if status != 0 or stopped is not None:
        raise InputError(field, _EXPECTED, Described(_cause(status, out, stopped)))
    try:
        return out.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(field, _EXPECTED, Described("output that is not UTF-8 text")) from None
