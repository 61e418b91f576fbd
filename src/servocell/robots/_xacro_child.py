"""Expand one xacro file in a confined child process.

Run by :mod:`servocell.robots.xacro_sandbox`.

A xacro file is a program (its ``${...}`` expressions are Python), so this script is
run as ``python -I <this file>`` with an empty environment, a fresh temporary working
directory and the request (JSON: ``path``, ``args``, ``packages``, the limits) on
stdin. Before the file is read it

1. sets its own OS limits (CPU seconds, address space, no file written, no core
   dump, no new process) and, where the OS allows, moves into a new network
   namespace with no interface (so no network);
2. installs an audit hook that ends the process at once, with a fixed exit status,
   when anything tries to run a command, fork, open a socket, load a C library,
   write or delete a file, or read a file outside the xacro file's folder, the
   given package folders and the Python installation.

It imports nothing of servocell (so nothing of the parent's import path is needed)
and writes the URDF text to stdout. Every failure is an exit status from
:data:`EXIT`; the only text written on a failure is an exception class name, which
the parent accepts only from a fixed list, so no file content or environment value
can come back through an error.
"""

import json
import os
import resource
import sys

#: Exit statuses the parent maps to its messages (their names are its keys).
EXIT = {
    "failed": 3,  # the file does not expand (a xacro or Python error)
    "command": 4,  # tried to run a command, fork or load a C library
    "network": 5,  # tried to open a socket
    "read": 6,  # tried to read a file outside the allowed folders
    "write": 7,  # tried to write, create or delete a file
    "setup": 8,  # the limits could not be set: nothing was expanded
    "memory": 9,  # ran out of the address-space limit
    "expression": 10,  # an expression outside the evaluated subset (xacro_expressions)
}

_COMMAND = (
    "os.system",
    "os.exec",
    "os.posix_spawn",
    "os.spawn",
    "os.fork",
    "os.forkpty",
    "os.kill",
    "os.killpg",
    "subprocess.Popen",
    "pty.spawn",
    "ctypes.dlopen",
    "ctypes.dlsym",
    "ctypes.cdata",
    "ctypes.call_function",
    "_posixsubprocess",
    "sys.remote_exec",
)
#: Folder listings: allowed inside the readable folders only (imports list them).
_LIST = ("os.listdir", "os.scandir", "glob.glob")
#: Events that open another interpreter (one without this hook), a database or a
#: memory map without an ``open`` event.
_READ = ("cpython.PyInterpreterState_New", "sqlite3.connect", "mmap.__new__")
_WRITE = (
    "os.remove",
    "os.unlink",
    "os.rename",
    "os.replace",
    "os.rmdir",
    "os.mkdir",
    "os.chmod",
    "os.chown",
    "os.link",
    "os.symlink",
    "os.truncate",
    "os.utime",
    "os.setxattr",
    "os.removexattr",
    "shutil.",
)
_WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_APPEND | os.O_TRUNC


def _limit(which: int, value: int) -> None:
    resource.setrlimit(which, (value, value))


def _confine(limits: dict) -> None:
    """The OS limits of this process (all before the file is read)."""
    _limit(resource.RLIMIT_CPU, int(limits["cpu_s"]))
    _limit(resource.RLIMIT_AS, int(limits["memory_bytes"]))
    _limit(resource.RLIMIT_FSIZE, 0)
    _limit(resource.RLIMIT_CORE, 0)
    _limit(resource.RLIMIT_NPROC, 0)
    _no_network()
    _drop_capabilities()


def _drop_capabilities() -> None:
    """Give up every capability (root keeps its uid, not its powers) and gain none.

    Run as root, the child could otherwise undo its network namespace (``setns`` into
    the parent's needs CAP_SYS_ADMIN), ignore RLIMIT_NPROC or override file
    permissions. Where the calls fail (not Linux), nothing is dropped: the docs say so.
    """
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        pr_set_no_new_privs, pr_capbset_drop = 38, 24
        libc.prctl(pr_set_no_new_privs, 1, 0, 0, 0)
        for cap in range(64):  # the bounding set first (needs CAP_SETPCAP, still held)
            libc.prctl(pr_capbset_drop, cap, 0, 0, 0)

        class Header(ctypes.Structure):
            _fields_ = [("version", ctypes.c_uint32), ("pid", ctypes.c_int)]

        class Data(ctypes.Structure):
            _fields_ = [
                ("effective", ctypes.c_uint32),
                ("permitted", ctypes.c_uint32),
                ("inheritable", ctypes.c_uint32),
            ]

        header = Header(0x20080522, 0)  # _LINUX_CAPABILITY_VERSION_3
        libc.capset(ctypes.byref(header), (Data * 2)())
    except (OSError, AttributeError):
        pass


def _no_network() -> bool:
    """Move into a new, empty network namespace if the OS allows (Linux; root or user ns)."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        clone_newnet, clone_newuser = 0x40000000, 0x10000000
        return libc.unshare(clone_newnet) == 0 or libc.unshare(clone_newuser | clone_newnet) == 0
    except (OSError, AttributeError):  # not Linux, no libc symbol: the docs say so
        return False


def _roots(path: str, packages: dict) -> tuple[list[str], list[str]]:
    """(folders whose files may be read, the xacro file's ancestors for package.xml)."""
    import site
    import sysconfig

    here = os.path.dirname(os.path.realpath(path))
    roots = [here, *(os.path.realpath(p) for p in packages.values())]
    roots += [os.path.realpath(p) for p in (sys.prefix, sys.base_prefix, sys.exec_prefix)]
    roots += [os.path.realpath(p) for p in site.getsitepackages()]
    roots += [os.path.realpath(p) for p in sysconfig.get_paths().values()]
    roots += [os.path.realpath(p) for p in sys.path if p]
    ancestors = []
    while True:
        ancestors.append(here)
        parent = os.path.dirname(here)
        if parent == here:
            break
        here = parent
    return sorted(set(roots)), ancestors


def _inside(path: str, roots: list[str]) -> bool:
    return any(path == r or path.startswith(r.rstrip(os.sep) + os.sep) for r in roots)


def _install_hook(roots: list[str], ancestors: list[str]) -> None:
    # Everything the hook uses is bound here, once: module globals could be rebound
    # later, the hook's own closure cannot.
    command, write, read, listing = _COMMAND, _WRITE, _READ, _LIST
    write_flags, codes, inside = _WRITE_FLAGS, dict(EXIT), _inside
    realpath, fsdecode, basename, dirname = (
        os.path.realpath,
        os.fsdecode,
        os.path.basename,
        os.path.dirname,
    )
    roots, ancestors = tuple(roots), frozenset(ancestors)
    flush, leave = sys.stdout.flush, os._exit

    def refuse(kind: str) -> None:
        flush()
        leave(codes[kind])  # not an exception: the file cannot catch it

    def hook(event: str, args: tuple) -> None:
        if event.startswith(command):
            refuse("command")
        if event.startswith("socket."):
            refuse("network")
        if event.startswith(write):
            refuse("write")
        if event.startswith(read):
            refuse("read")
        if event.startswith(listing):
            where = args[0] if args and args[0] is not None else "."
            if isinstance(where, int) or not inside(realpath(fsdecode(where)), roots):
                refuse("read")
        if event == "open":
            name, mode, flags = args
            if isinstance(name, int):
                return  # an already-open descriptor (stdin, stdout)
            if (mode is not None and any(c in str(mode) for c in "wax+")) or (
                isinstance(flags, int) and flags & write_flags
            ):
                refuse("write")
            real = realpath(fsdecode(name))
            package_xml = basename(real) == "package.xml"
            if not (inside(real, roots) or (package_xml and dirname(real) in ancestors)):
                refuse("read")

    sys.addaudithook(hook)


def _caused_by(exc: BaseException, kind: type) -> bool:
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, kind):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__ or getattr(exc, "exc", None)
    return False


def _load_expressions():
    """``xacro_expressions`` beside this file, by path (``-I``: no servocell on the path)."""
    import importlib.util

    here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "xacro_expressions.py")
    spec = importlib.util.spec_from_file_location("servocell_xacro_expressions", here)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses and the like look their module up
    spec.loader.exec_module(module)
    return module


def main() -> int:
    request = json.loads(sys.stdin.read())
    try:
        _confine(request["limits"])
        roots, ancestors = _roots(request["path"], request["packages"])
    except (OSError, ValueError, KeyError):
        return EXIT["setup"]
    try:
        import xacro
        from xacro import substitution_args
        from xacrodoc import XacroDoc
        from xacrodoc import packages as xacro_packages

        expressions = _load_expressions()
        expressions.install(xacro, substitution_args)
        refused = expressions.Refused
    except Exception:  # any failure here means nothing can be expanded
        return EXIT["setup"]
    _install_hook(roots, ancestors)
    try:
        if request["packages"]:
            xacro_packages.update_package_cache(request["packages"])
        # meshes are never opened, so their package:// URIs are left unresolved
        doc = XacroDoc.from_file(request["path"], subargs=request["args"], resolve_packages=False)
        text = doc.to_urdf_string()
    except BaseException as exc:  # xacro raises many kinds; only the class name goes back
        if _caused_by(exc, MemoryError):  # xacro wraps what it catches in its own error
            return EXIT["memory"]
        if _caused_by(exc, refused):
            return EXIT["expression"]
        sys.stdout.buffer.write(type(exc).__name__.encode("ascii", "replace"))
        return EXIT["failed"]
    sys.stdout.buffer.write(text.encode("utf-8"))
    return 0


if __name__ == "__main__":
    status = main()
    sys.stdout.flush()
    os._exit(status)  # no interpreter clean-up code (atexit) of the file's runs
