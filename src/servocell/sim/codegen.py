"""Compile a CasADi ``Function`` to native code, with an on-disk build cache.

:func:`compile_function` generates C for a :class:`casadi.Function` (CasADi's
``CodeGenerator``), builds a shared library with the system C compiler and loads it
with :func:`casadi.external`. The result evaluates exactly like the original
function; only its speed differs.

Cache
-----
Builds live under ``$SERVOCELL_CACHE`` (default ``$XDG_CACHE_HOME/servocell`` or
``~/.cache/servocell``), in ``casadi/<key>.so`` beside a ``<key>.json`` record. The
key is a SHA-256 over

- the function's serialized form (its whole expression graph, constants included),
- the CasADi version,
- the compiler's identity (its path and the first line of ``cc --version``),
- the compile and link flags.

Per-run values must be *inputs* of the function, so they never enter the key and one
build serves a whole sweep. Writes are atomic (a temporary file, then
:func:`os.replace`) and builds of one key are serialized by an exclusive
``fcntl`` lock on ``<key>.lock``, so two sweep workers that ask for the same key
build it once; a process that finds the library loads it without taking the lock.

Floating point
--------------
The flags are ``-O2 -fPIC -shared -ffp-contract=off -fno-semantic-interposition``
and never ``-ffast-math``:
the compiler keeps the operation order and rounding of the expression graph, and
``-ffp-contract=off`` forbids fusing ``a * b + c`` into one FMA (GCC fuses by
default wherever the target has FMA, e.g. on aarch64), so the compiled function
gives the same bits as CasADi's interpreter up to the C library's elementary
functions (the same ``libm`` in both here; the tests measure it).
``-fno-semantic-interposition`` lets the compiler inline the generated helpers
(``casadi_sq``, ``casadi_fabs``, ...) that ``-fPIC`` would otherwise call through the
PLT (5 % on the Figure 11 run; the same results).

On an x86-64 whose CPU and OS support AVX, ``-mavx`` is added (:func:`host_flags`):
the same scalar IEEE operations, VEX-encoded. Measured on the ``iso9283`` stage-3
batch (300 runs of 1500 steps): 0.64x the CPU time of the SSE2 build, the same bits
(no FMA without ``-mfma``, and ``-ffp-contract=off`` in any case). The flag is part
of the cache key, so a cache folder shared with a machine without AVX never hands
it an AVX build.

Without a compiler
------------------
When no C compiler is found (``$CC`` names nothing, or ``cc`` is not on ``PATH``) or
the build fails, :func:`compile_function` returns the original function, to be run
by CasADi's interpreter (the same results, slower), and emits one
:class:`CompilerFallbackWarning` line; :attr:`CompiledFunction.engine` says which
engine runs.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import hashlib
import json
import os
import platform
import shlex
import shutil
import subprocess
import tempfile
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from servocell.errors import InputError

__all__ = [
    "DEFAULT_FLAGS",
    "CompiledFunction",
    "CompilerFallbackWarning",
    "cache_dir",
    "cache_key",
    "cached_library",
    "compile_function",
    "compile_recipe",
    "find_compiler",
    "generated_c",
    "host_flags",
    "library_path",
    "recipe_key",
]

_BASE_FLAGS: tuple[str, ...] = (
    "-O2",
    "-fPIC",
    "-shared",
    "-ffp-contract=off",
    "-fno-semantic-interposition",
)


def host_flags() -> tuple[str, ...]:
    """Code-generation flags for this machine's CPU: ``("-mavx",)`` or ``()``.

    ``("-mavx",)`` on an x86-64 whose CPU and OS support AVX (as numpy's runtime
    dispatch detects it), else ``()``: the VEX encoding of the same scalar operations
    (module docstring).

    Returns
    -------
    tuple of str
    """
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return ()
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as features
    except ImportError:  # numpy's layout changed: no AVX claimed rather than a guess
        return ()
    return ("-mavx",) if features.get("AVX") else ()


#: Compile and link flags (see the module docstring for why no fast-math and no FMA,
#: and for the host's ``-mavx``).
DEFAULT_FLAGS: tuple[str, ...] = _BASE_FLAGS + host_flags()

_LIBS = ("-lm",)


class CompilerFallbackWarning(RuntimeWarning):
    """No usable C compiler: a function runs in CasADi's interpreter instead."""


@dataclass(frozen=True)
class Compiler:
    """A C compiler found on this machine.

    Attributes
    ----------
    command : tuple of str
        The command line prefix (``$CC`` split like a shell would, or ``("cc",)``).
    path : str
        The resolved executable.
    version : str
        First line of ``<compiler> --version``.
    """

    command: tuple[str, ...]
    path: str
    version: str

    @property
    def identity(self) -> str:
        """What enters the cache key: path and version line."""
        return f"{self.path} | {self.version}"


@dataclass(frozen=True)
class CompiledFunction:
    """A function ready to evaluate, and how it was obtained.

    Attributes
    ----------
    function : casadi.Function
        The native function (``engine == "c"``) or the original one
        (``engine == "interpreter"``); same inputs and outputs either way.
    engine : str
        ``"c"`` (generated C, built with the system compiler) or ``"interpreter"``
        (CasADi's virtual machine).
    key : str
        Cache key (hex SHA-256); empty for the interpreter.
    path : pathlib.Path or None
        The shared library, or ``None`` for the interpreter.
    cache_hit : bool
        True when the library was already on disk (no compilation in this call).
    compile_s : float
        Seconds spent generating and compiling C in this call (0 on a cache hit), s.
    load_s : float
        Seconds spent loading the library (``casadi.external``), s.
    """

    function: ca.Function
    engine: str
    key: str
    path: Path | None
    cache_hit: bool
    compile_s: float
    load_s: float

    def __call__(self, *args, **kwargs):
        """Evaluate the function (positional arguments or named inputs)."""
        return self.function(*args, **kwargs)


def cache_dir() -> Path:
    """The build cache folder: ``$SERVOCELL_CACHE`` or the user cache folder.

    Returns
    -------
    pathlib.Path
        ``$SERVOCELL_CACHE`` when set and non-empty, else
        ``$XDG_CACHE_HOME/servocell``, else ``~/.cache/servocell`` (not created here).
    """
    env = os.environ.get("SERVOCELL_CACHE")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "servocell"


@functools.lru_cache(maxsize=16)
def _probe(command: tuple[str, ...], path: str) -> str | None:
    """First line of ``command --version``, or None when it does not run."""
    try:
        out = subprocess.run(
            [*command, "--version"], capture_output=True, text=True, timeout=30, check=False
        )
    except (OSError, subprocess.SubprocessError):
        return None
    if out.returncode != 0:
        return None
    lines = (out.stdout or out.stderr).strip().splitlines()
    return lines[0].strip() if lines else path


def find_compiler(env: str = "CC", default: str = "cc") -> Compiler | None:
    """The compiler named by ``$CC`` (default ``cc``), or None when there is none.

    Parameters
    ----------
    env, default : str
        The environment variable naming the compiler and the command without it
        (``"CXX"``, ``"c++"`` for the C++ compiler of :mod:`servocell.sim.lanes`).

    Returns
    -------
    Compiler or None
        None when the command is not found on ``PATH`` or ``--version`` fails.
    """
    command = tuple(shlex.split(os.environ.get(env) or default))
    if not command:
        return None
    path = shutil.which(command[0])
    if path is None:
        return None
    version = _probe(command, path)
    if version is None:
        return None
    return Compiler(command, path, version)


def cache_key(
    function: ca.Function, compiler_identity: str, flags: tuple[str, ...] = DEFAULT_FLAGS
) -> str:
    """The cache key of a build: SHA-256 over structure, CasADi, compiler and flags.

    Parameters
    ----------
    function : casadi.Function
        The function; its serialized form stands for its structure (expression
        graph and constants, names included). Per-run values that are inputs do
        not appear in it.
    compiler_identity : str
        :attr:`Compiler.identity`.
    flags : tuple of str
        Compile and link flags.

    Returns
    -------
    str
        64 hex digits.
    """
    h = hashlib.sha256()
    for part in (
        "servocell-codegen-1",
        ca.__version__,
        compiler_identity,
        " ".join(flags),
        function.serialize(),
    ):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()


def _fallback(function: ca.Function, reason: str) -> CompiledFunction:
    warnings.warn(
        f"servocell: {reason}; {function.name()} runs in CasADi's interpreter (slower)",
        CompilerFallbackWarning,
        stacklevel=3,
    )
    return CompiledFunction(function, "interpreter", "", None, False, 0.0, 0.0)


def _load(name: str, path: Path) -> tuple[ca.Function, float]:
    t0 = time.perf_counter()
    f = ca.external(name, str(path))
    return f, time.perf_counter() - t0


@contextlib.contextmanager
def _locked(path: Path):
    with open(path, "a+b") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def generated_c(function: ca.Function) -> str:
    """CasADi's C for ``function`` (one file, no header), as :func:`compile_function` builds it."""
    gen = ca.CodeGenerator(f"{function.name()}.c", {"with_header": False})
    gen.add(function)
    return gen.dump()


def _build(source: str, name: str, compiler: Compiler, flags, libs, suffix: str, so: Path) -> None:
    """Compile ``source`` into ``so`` atomically (raises RuntimeError with the first error)."""
    with tempfile.TemporaryDirectory(dir=so.parent, prefix=".build-") as tmp:
        c_file = Path(tmp) / f"{name}{suffix}"
        c_file.write_text(source)
        # built inside the cache folder, so the final rename stays on one filesystem
        tmp_so = Path(tmp) / f"{name}.so"
        cmd = [*compiler.command, *flags, str(c_file), "-o", str(tmp_so), *libs]
        out = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if out.returncode != 0 or not tmp_so.exists():
            lines = (out.stderr or out.stdout).strip().splitlines()
            # the first error, not the "In file included from" that precedes it
            detail = [ln for ln in lines if "error" in ln] or lines
            raise RuntimeError(detail[0] if detail else f"exit code {out.returncode}")
        os.replace(tmp_so, so)


def compile_function(
    function: ca.Function,
    *,
    cache: Path | str | None = None,
    flags: tuple[str, ...] = DEFAULT_FLAGS,
) -> CompiledFunction:
    """Native code for ``function``, built once per key and loaded from the cache.

    Parameters
    ----------
    function : casadi.Function
        Any CasADi function (SX or MX) that CasADi can generate C for.
    cache : path, optional
        Cache folder (default :func:`cache_dir`); builds go to its ``casadi/``.
    flags : tuple of str
        Compile and link flags (default :data:`DEFAULT_FLAGS`); part of the key.

    Returns
    -------
    CompiledFunction
        ``engine == "c"`` with the loaded library, or ``engine == "interpreter"``
        (and one :class:`CompilerFallbackWarning`) when there is no working compiler.

    Raises
    ------
    InputError
        ``function`` is not a ``casadi.Function``.
    """
    if not isinstance(function, ca.Function):
        raise InputError("function", "a casadi.Function", type(function).__name__)
    flags = tuple(str(f) for f in flags)
    compiler = find_compiler()
    if compiler is None:
        cc = os.environ.get("CC") or "cc"
        return _fallback(function, f"no C compiler ({cc!r} not found or not working)")
    key = cache_key(function, compiler.identity, flags)
    return _cached(key, function.name(), lambda: function, compiler, flags, cache)


def recipe_key(recipe: str, compiler_identity: str, flags: tuple[str, ...] = DEFAULT_FLAGS) -> str:
    """The cache key of a build named by a recipe (:func:`compile_recipe`): 64 hex digits.

    SHA-256 over the recipe text, the CasADi version, the compiler and the flags; a
    prefix apart from :func:`cache_key`'s, so the two kinds of key never meet.
    """
    h = hashlib.sha256()
    for part in ("servocell-codegen-recipe-1", ca.__version__, compiler_identity, " ".join(flags)):
        h.update(part.encode())
        h.update(b"\0")
    h.update(recipe.encode())
    return h.hexdigest()


def compile_recipe(
    recipe: str,
    name: str,
    make: Callable[[], ca.Function],
    *,
    cache: Path | str | None = None,
    flags: tuple[str, ...] = DEFAULT_FLAGS,
) -> CompiledFunction:
    """Like :func:`compile_function`, keyed by a recipe: ``make()`` only when needed.

    For a function whose expression graph is expensive to build but determined by a
    short text (:func:`servocell.sim.whole_run.whole_run_recipe`: the one-step
    functions, the grid, the construction's source): a cache hit loads the library
    without calling ``make``; a miss (or no compiler) calls it once.

    Parameters
    ----------
    recipe : str
        Text that determines the function ``make`` returns (the caller's promise).
    name : str
        The function's name (its symbol in the library); ``make()`` must return a
        function of that name.
    make : callable
        Builds the function.
    cache, flags
        As in :func:`compile_function`.

    Returns
    -------
    CompiledFunction
    """
    if not isinstance(recipe, str) or not recipe:
        raise InputError("recipe", "a non-empty str", recipe)
    flags = tuple(str(f) for f in flags)
    compiler = find_compiler()
    if compiler is None:
        cc = os.environ.get("CC") or "cc"
        return _fallback(make(), f"no C compiler ({cc!r} not found or not working)")

    def checked() -> ca.Function:
        function = make()
        if not isinstance(function, ca.Function) or function.name() != name:
            raise InputError("make", f"a casadi.Function named {name!r}", function)
        return function

    return _cached(
        recipe_key(recipe, compiler.identity, flags), name, checked, compiler, flags, cache
    )


def library_path(key: str, cache: Path | str | None = None) -> Path:
    """Where the build of ``key`` lives (or will): ``<cache>/casadi/<key>.so``."""
    return (Path(cache) if cache is not None else cache_dir()) / "casadi" / f"{key}.so"


def cached_library(
    key: str,
    name: str,
    source: Callable[[], tuple[str, dict]],
    compiler: Compiler,
    flags: tuple[str, ...],
    *,
    libs: tuple[str, ...] = _LIBS,
    suffix: str = ".c",
    cache: Path | str | None = None,
) -> tuple[Path, bool, float]:
    """``<key>.so`` of the build cache, compiled from ``source()`` when missing.

    The cache's rules (module docstring): a library on disk is complete (atomic
    rename) and loaded without the lock; a miss takes the key's lock, calls
    ``source()`` (the text and the extra fields of the ``<key>.json`` record) and
    compiles it with ``compiler``, ``flags`` and ``libs``.

    Returns
    -------
    (pathlib.Path, bool, float)
        The library, whether it was on disk already, and the compile seconds (0 on a hit).

    Raises
    ------
    RuntimeError, OSError
        The build failed (the compiler's first error line).
    """
    so = library_path(key, cache)
    folder = so.parent
    if so.exists():  # complete by construction (atomic rename): no lock needed
        return so, True, 0.0
    folder.mkdir(parents=True, exist_ok=True)
    with _locked(folder / f"{key}.lock"):
        if so.exists():  # another process built it while we waited
            return so, True, 0.0
        text, extra = source()
        t0 = time.perf_counter()
        _build(text, name, compiler, flags, libs, suffix, so)
        compile_s = time.perf_counter() - t0
        record = {
            "function": name,
            "casadi": ca.__version__,
            "compiler": compiler.identity,
            "flags": list(flags),
            "compile_s": compile_s,
            **extra,
        }
        tmp = folder / f".{key}.json.{os.getpid()}"
        tmp.write_text(json.dumps(record, indent=1))
        os.replace(tmp, folder / f"{key}.json")
    return so, False, compile_s


def _cached(key, name, make, compiler, flags, cache) -> CompiledFunction:
    """Load ``<key>.so`` from the cache, or build ``make()`` into it under the lock."""
    made: list[ca.Function] = []

    def source() -> tuple[str, dict]:
        made.append(make())
        return generated_c(made[0]), {"n_in": made[0].n_in(), "n_out": made[0].n_out()}

    try:
        so, hit, compile_s = cached_library(key, name, source, compiler, flags, cache=cache)
    except (RuntimeError, OSError) as exc:
        return _fallback(made[0] if made else make(), f"C build failed ({exc})")
    f, load_s = _load(name, so)
    return CompiledFunction(f, "c", key, so, hit, compile_s, load_s)
