"""Compiled batches across vector lanes: ``L`` runs per instruction.

A whole-run library (:mod:`servocell.sim.whole_run`, :mod:`servocell.sim.codegen`)
evaluates one run per call. Its generated C does all arithmetic on ``casadi_real``
(a ``#define``), so the same text compiled as C++ with ``casadi_real`` a class around
a GCC vector of ``L`` doubles evaluates ``L`` runs at once, each lane one run: every
``+ - * /``, comparison, ``sqrt`` is the IEEE operation of the scalar build on each
lane, and an input or output entry is ``L`` consecutive doubles (the lanes of a group
of runs interleaved, ``(m, L)`` per group).

What the transformation touches (:func:`lane_source`)
----------------------------------------------------
- ``casadi_real`` becomes ``sc_v`` (the prelude :data:`PRELUDE`): arithmetic,
  compound assignment, unary minus; comparisons, ``!``, ``&&``, ``||`` give 1.0 or
  0.0 per lane, as C's ``int`` results converted to double do (NaN compares false, is
  true as a condition);
- the SX ``if_else_zero`` that CasADi writes as ``(c?y:0)`` (and ``(c?y:n)``)
  becomes a per-lane select, so a run that diverges freezes in its own lane only;
- elementary functions run per lane through the C library (the same bits as the
  scalar build), except ``sin`` and ``cos`` with ``math="vector"``: glibc's vector
  math library ``libmvec`` (``_ZGVeN8v_sin`` for AVX-512, ``_ZGVdN4v_sin`` AVX2,
  ``_ZGVbN2v_sin`` SSE2), a few ulp from ``libm``'s results; with per-lane libm,
  the SX code's pairs ``sin(a)``, ``cos(a)`` are one ``sincos`` per lane (glibc's
  gives sin's and cos's bits: measured on 2e7 arguments and by the tests);
- a real converted to an integer (``Function.conditional``'s branch index, the step
  index, the same in every lane by construction) takes lane 0 and records a
  per-thread flag when the lanes differ, which the caller turns into an error;
- pre-C99 branches (``x>0 ? x : -x``) are dropped for C99's ``fabs``.

Anything else that branches on a real has no conversion to ``bool`` and fails to
compile; :func:`compile_lanes` then warns and returns None, and the caller runs the
scalar build. The flags are the scalar build's (``-O2 -ffp-contract=off``, no
fast-math) plus the ISA's; the lane width, the math and the ISA flags are part of
the cache key.

Lane width (:func:`lane_width`)
-------------------------------
``$SERVOCELL_LANES``: ``auto`` (default: 8 with AVX-512F, 4 with AVX2, else 1, as
numpy's run-time CPU dispatch detects them), ``1`` (the scalar build), or ``2``,
``4``, ``8`` (capped by what the CPU has). With ``auto`` a batch of at least
:data:`AUTO_BUILD_RUN_STEPS` run-steps compiles a missing lane build, a smaller one
uses it only when it is in the cache already (exact math gives the same bits either
way); a width named explicitly is built for any batch of at least that many runs.

Math (:func:`lane_math`)
------------------------
``$SERVOCELL_LANE_MATH``: ``exact`` (default: per-lane ``libm``, the scalar build's
bits) or ``vector`` (libmvec's sin and cos). ``exact`` is the default because a
run's numbers must not depend on the batch it ran in: a sweep is a pure function of
its samples whatever the chunking (``tests/sweep/test_determinism.py``), and a
batch smaller than the lane width, or a single run, runs on the scalar build. With
``vector`` a run through sin/cos differs from the same run alone in the last bits
(the IRB 4600 loop's outputs by up to 8.5e-16 rad over 1 s); it is faster where sin
and cos weigh (1.3-2.1x the exact lanes on that loop, measured under varying load).
"""

from __future__ import annotations

import hashlib
import os
import platform
import re
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from servocell.errors import InputError
from servocell.sim.codegen import (
    CompilerFallbackWarning,
    cached_library,
    find_compiler,
    generated_c,
    library_path,
    recipe_key,
)

__all__ = [
    "AUTO_BUILD_RUN_STEPS",
    "ENV",
    "MATH_ENV",
    "PRELUDE",
    "LaneBuild",
    "compile_lanes",
    "lane_flags",
    "lane_math",
    "lane_requested",
    "lane_source",
    "lane_width",
    "supported_lanes",
]

ENV = "SERVOCELL_LANES"
MATH_ENV = "SERVOCELL_LANE_MATH"

# the scalar build's floating-point flags (codegen), C++ for the operators
_BASE = ("-O2", "-fPIC", "-shared", "-ffp-contract=off", "-fno-semantic-interposition")
# C-isms of the generated code that C++ refuses (`casadi_copy(0, 0, 0+ i*0)`: an
# integer zero as a pointer) are accepted as C accepts them
_CXX = ("-fpermissive",)
# lanes -> (ISA flags, libmvec's ISA letter)
_ISA = {8: (("-mavx512f",), "e"), 4: (("-mavx2",), "d"), 2: (("-msse2",), "b")}

#: The C++ prelude of a lane build (``SC_LANES``, ``SC_MVEC`` and the libmvec
#: symbols come as ``-D`` flags, :func:`lane_flags`).
PRELUDE = r"""
#include <math.h>
typedef double sc_vd __attribute__((vector_size(8 * SC_LANES), aligned(8)));
typedef long long sc_vi __attribute__((vector_size(8 * SC_LANES), aligned(8)));
struct sc_v {
  sc_vd v;
  constexpr sc_v() : v{} {}
  constexpr sc_v(double x) : v{x - sc_vd{}} {}
  constexpr sc_v(sc_vd x) : v(x) {}
  explicit operator long long() const;
};
/* C's int result of a comparison, as a double: 1.0 or 0.0 per lane */
static inline sc_v sc_mask(sc_vi m) { sc_vd one = 1.0 - sc_vd{}; return (sc_vd)(m & (sc_vi)one); }
static inline sc_v operator+(sc_v a, sc_v b) { return a.v + b.v; }
static inline sc_v operator-(sc_v a, sc_v b) { return a.v - b.v; }
static inline sc_v operator*(sc_v a, sc_v b) { return a.v * b.v; }
static inline sc_v operator/(sc_v a, sc_v b) { return a.v / b.v; }
static inline sc_v operator-(sc_v a) { return -a.v; }
static inline sc_v operator+(sc_v a) { return a; }
static inline sc_v& operator+=(sc_v& a, sc_v b) { a.v += b.v; return a; }
static inline sc_v& operator-=(sc_v& a, sc_v b) { a.v -= b.v; return a; }
static inline sc_v& operator*=(sc_v& a, sc_v b) { a.v *= b.v; return a; }
static inline sc_v& operator/=(sc_v& a, sc_v b) { a.v /= b.v; return a; }
static inline sc_v operator<(sc_v a, sc_v b) { return sc_mask(a.v < b.v); }
static inline sc_v operator<=(sc_v a, sc_v b) { return sc_mask(a.v <= b.v); }
static inline sc_v operator>(sc_v a, sc_v b) { return sc_mask(a.v > b.v); }
static inline sc_v operator>=(sc_v a, sc_v b) { return sc_mask(a.v >= b.v); }
static inline sc_v operator==(sc_v a, sc_v b) { return sc_mask(a.v == b.v); }
static inline sc_v operator!=(sc_v a, sc_v b) { return sc_mask(a.v != b.v); }
static inline sc_v operator!(sc_v a) { return sc_mask(a.v == 0.0); }
static inline sc_v operator&&(sc_v a, sc_v b) { return sc_mask((a.v != 0.0) & (b.v != 0.0)); }
static inline sc_v operator||(sc_v a, sc_v b) { return sc_mask((a.v != 0.0) | (b.v != 0.0)); }
/* C's (c ? y : 0) and (c ? y : n) per lane: the bits of y, or +0.0 / n */
static inline sc_v sc_if_zero(sc_v c, sc_v y) { return (sc_vd)((sc_vi)y.v & (c.v != 0.0)); }
static inline sc_v sc_if_else(sc_v c, sc_v y, sc_v n) {
  sc_vi m = c.v != 0.0;
  return (sc_vd)(((sc_vi)y.v & m) | ((sc_vi)n.v & ~m));
}
/* a real used as an integer (a branch index) must be one value in every lane */
static __thread int sc_nonuniform = 0;
inline sc_v::operator long long() const {
  for (int i = 1; i < SC_LANES; ++i) if (!(v[i] == v[0])) sc_nonuniform = 1;
  return (long long) v[0];
}
#define SC_LANEWISE1(F) static inline sc_v F(sc_v a) { \
  sc_v r; for (int i = 0; i < SC_LANES; ++i) r.v[i] = ::F(a.v[i]); return r; }
#define SC_LANEWISE2(F) static inline sc_v F(sc_v a, sc_v b) { \
  sc_v r; for (int i = 0; i < SC_LANES; ++i) r.v[i] = ::F(a.v[i], b.v[i]); return r; }
SC_LANEWISE1(sqrt) SC_LANEWISE1(fabs) SC_LANEWISE1(floor) SC_LANEWISE1(ceil)
SC_LANEWISE1(tan) SC_LANEWISE1(exp) SC_LANEWISE1(log) SC_LANEWISE1(asin) SC_LANEWISE1(acos)
SC_LANEWISE1(atan) SC_LANEWISE1(sinh) SC_LANEWISE1(cosh) SC_LANEWISE1(tanh) SC_LANEWISE1(erf)
SC_LANEWISE1(log1p) SC_LANEWISE1(expm1) SC_LANEWISE1(asinh) SC_LANEWISE1(acosh)
SC_LANEWISE1(atanh)
SC_LANEWISE2(pow) SC_LANEWISE2(fmod) SC_LANEWISE2(fmin) SC_LANEWISE2(fmax) SC_LANEWISE2(atan2)
SC_LANEWISE2(copysign) SC_LANEWISE2(hypot) SC_LANEWISE2(remainder)
#if SC_MVEC
typedef double sc_nv __attribute__((vector_size(8 * SC_MVEC)));
extern "C" sc_nv SC_MVEC_SIN(sc_nv);
extern "C" sc_nv SC_MVEC_COS(sc_nv);
#define SC_VECTORWISE(F, G) static inline sc_v F(sc_v a) { sc_v r; \
  for (int i = 0; i < SC_LANES; i += SC_MVEC) { sc_nv x, y; \
    __builtin_memcpy(&x, (double*)&a.v + i, sizeof x); y = G(x); \
    __builtin_memcpy((double*)&r.v + i, &y, sizeof y); } return r; }
SC_VECTORWISE(sin, SC_MVEC_SIN) SC_VECTORWISE(cos, SC_MVEC_COS)
static inline sc_v sc_sin_cos(sc_v a, sc_v* c) { *c = cos(a); return sin(a); }
#else
SC_LANEWISE1(sin) SC_LANEWISE1(cos)
/* sin and cos of one argument in one call per lane: glibc's sincos, which gives
   sin's and cos's bits (same reduction and kernels; the tests compare) */
static inline sc_v sc_sin_cos(sc_v a, sc_v* c) {
  sc_v s;
  for (int i = 0; i < SC_LANES; ++i) {
    double si, ci;
    ::sincos(a.v[i], &si, &ci);
    s.v[i] = si;
    c->v[i] = ci;
  }
  return s;
}
#endif
static inline sc_v sc_cos_sin(sc_v a, sc_v* s) { sc_v c; *s = sc_sin_cos(a, &c); return c; }
#define casadi_real sc_v
#define CASADI_SYMBOL_EXPORT extern "C" __attribute__((visibility("default")))
"""

# CasADi's SX if_else_zero / if_else on work variables or literals
_OPERAND = r"(a\d+|[-+]?[0-9.]+(?:e[-+]?\d+)?)"
_IF_ZERO = re.compile(rf"\({_OPERAND}\?{_OPERAND}:0\)")
_IF_ELSE = re.compile(rf"\({_OPERAND}\?{_OPERAND}:{_OPERAND}\)")


def supported_lanes() -> int:
    """The widest lane width this CPU and OS run: 8 (AVX-512F), 4 (AVX2) or 1.

    From numpy's run-time dispatch (CPUID and the OS's saved register state), so a
    machine without the vector unit, or another architecture, gets 1 (the scalar build).
    """
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return 1
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as features
    except ImportError:  # numpy's layout changed: no vector unit claimed rather than a guess
        return 1
    if features.get("AVX512F"):
        return 8
    return 4 if features.get("AVX2") else 1


def lane_width(requested: int | str | None = None) -> int:
    """The lane width of a compiled batch: ``requested`` or ``$SERVOCELL_LANES``.

    Parameters
    ----------
    requested : int or str, optional
        ``"auto"``, 1, 2, 4 or 8; default ``$SERVOCELL_LANES`` (``auto`` when unset).

    Returns
    -------
    int
        1, 2, 4 or 8: ``auto`` is :func:`supported_lanes`; a width the CPU lacks falls
        back to :func:`supported_lanes` (2 needs only x86-64's SSE2).

    Raises
    ------
    InputError
        A value other than those.
    """
    value = os.environ.get(ENV, "") if requested is None else requested
    text = str(value).strip().lower() or "auto"
    if text == "auto":
        return supported_lanes()
    if text not in ("1", "2", "4", "8"):
        raise InputError(ENV, "auto, 1, 2, 4 or 8", value)
    lanes, best = int(text), supported_lanes()
    if lanes == 2 and platform.machine().lower() in ("x86_64", "amd64"):
        return 2
    return lanes if lanes <= best else best


#: Run-steps (runs x steps) from which ``auto`` compiles a missing lane build: below,
#: only a lane build already in the cache is used (its compile, 1-5 s of C++, would
#: cost more than the lanes save on a small batch). Measured: the IRB 4600 loop's
#: scalar step costs 1.6 us per run, its 8-lane build saves ~65 % of that and
#: compiles in ~4 s, so one batch of 4e6 run-steps pays for it and a cached build
#: serves every later batch; the suite's small test batches never compile one.
AUTO_BUILD_RUN_STEPS = 1_000_000


def lane_requested() -> bool:
    """True when ``$SERVOCELL_LANES`` names a width (lanes whatever the batch's size)."""
    return os.environ.get(ENV, "").strip().lower() not in ("", "auto")


def lane_math(requested: str | None = None) -> str:
    """``"exact"`` (per-lane libm) or ``"vector"`` (libmvec's sin and cos), default
    ``$SERVOCELL_LANE_MATH`` or ``"exact"`` (module docstring).

    Raises
    ------
    InputError
        Another value.
    """
    value = os.environ.get(MATH_ENV, "") if requested is None else requested
    text = str(value).strip().lower() or "exact"
    if text not in ("vector", "exact"):
        raise InputError(MATH_ENV, "vector or exact", value)
    return text


def lane_flags(lanes: int, math: str) -> tuple[str, ...]:
    """Compile flags of a lane build: the scalar build's, the ISA's, the prelude's macros."""
    if lanes not in _ISA:
        raise InputError("lanes", "2, 4 or 8", lanes)
    isa, letter = _ISA[lanes]
    if math == "exact":
        mvec: tuple[str, ...] = ("-DSC_MVEC=0",)
    else:  # libmvec's names: _ZGV <ISA letter> N <lanes> v_<function>
        names = [f"-DSC_MVEC_{f.upper()}=_ZGV{letter}N{lanes}v_{f}" for f in ("sin", "cos")]
        mvec = (f"-DSC_MVEC={lanes}", *names)
    return (*_BASE, *_CXX, *isa, f"-DSC_LANES={lanes}", *mvec)


def lane_source(source: str, name: str) -> str:
    """CasADi's generated C for ``name`` rewritten for a lane build (module docstring).

    Parameters
    ----------
    source : str
        :func:`servocell.sim.codegen.generated_c` of the function.
    name : str
        The function's name; ``<name>_lanes()`` and ``<name>_lane_error()`` are added
        (the width, and the per-thread flag of a lane-dependent branch, read and reset).

    Returns
    -------
    str
        C++ source.
    """
    text = source.replace("#if __STDC_VERSION__ < 199901L", "#if 0")
    text = _pair_sin_cos(text)
    text = _IF_ZERO.sub(r"sc_if_zero(\1,\2)", text)
    text = _IF_ELSE.sub(r"sc_if_else(\1,\2,\3)", text)
    tail = (
        f'extern "C" int {name}_lanes(void) {{ return SC_LANES; }}\n'
        f'extern "C" int {name}_lane_error(void) '
        "{ int e = sc_nonuniform; sc_nonuniform = 0; return e; }\n"
    )
    return f"{PRELUDE}\n{text}\n{tail}"


_TRIG = re.compile(r"^  (a\d+)=(sin|cos)\((a\d+)\);$")
_DECLS = re.compile(r"^  casadi_real a0+\b.*;$")


def _pair_sin_cos(text: str) -> str:
    """``aX=cos(aY); ... aZ=sin(aY);`` (the SX code's pairs, a few lines apart) as one
    ``sincos`` per lane: the first computes both and keeps the other in ``sc_stash``,
    the second reads it. Only when nothing between assigns ``aY`` or takes a sine or
    cosine; each SX function declares its own ``sc_stash``."""
    lines = text.split("\n")
    for i, line in enumerate(lines):
        if _DECLS.match(line):
            lines[i] = line + " casadi_real sc_stash;"
            continue
        first = _TRIG.match(line)
        if first is None or first.group(1) == first.group(3):
            continue
        target, fn, arg = first.groups()
        for j in range(i + 1, min(i + 8, len(lines))):
            other = _TRIG.match(lines[j])
            if other is not None:
                if other.group(3) == arg and other.group(2) != fn:
                    call = "sc_cos_sin" if fn == "cos" else "sc_sin_cos"
                    lines[i] = f"  {target}={call}({arg},&sc_stash);"
                    lines[j] = f"  {other.group(1)}=sc_stash;"
                break
            if lines[j].startswith(f"  {arg}=") or not lines[j].startswith("  a"):
                break
    return "\n".join(lines)


@dataclass(frozen=True)
class LaneBuild:
    """A lane library in the build cache.

    Attributes
    ----------
    path : pathlib.Path
        The shared library (call it with :class:`servocell.sim.native.NativeFunction`).
    name : str
        The function's symbol.
    lanes : int
        Runs per call.
    math : str
        ``"vector"`` or ``"exact"``.
    key : str
        Cache key (hex SHA-256).
    cache_hit : bool
        True when it was on disk already.
    compile_s : float
        Seconds spent generating and compiling in this call (0 on a hit), s.
    """

    path: Path
    name: str
    lanes: int
    math: str
    key: str
    cache_hit: bool
    compile_s: float


def _source_digest() -> str:
    return hashlib.sha256(Path(__file__).read_bytes()).hexdigest()


_DIGEST = _source_digest()


def compile_lanes(
    recipe: str,
    name: str,
    make: Callable[[], ca.Function],
    lanes: int,
    math: str = "exact",
    *,
    cache: Path | str | None = None,
    build: bool = True,
) -> LaneBuild | None:
    """The lane build of the function a recipe names, from the cache or compiled.

    Parameters
    ----------
    recipe, name, make
        As in :func:`servocell.sim.codegen.compile_recipe` (``make()`` runs on a miss).
    lanes : int
        2, 4 or 8.
    math : str
        ``"vector"`` or ``"exact"`` (:func:`lane_math`).
    cache : path, optional
        Cache folder (default :func:`servocell.sim.codegen.cache_dir`).
    build : bool
        Compile on a miss; False: only a library already in the cache (else None,
        silently).

    Returns
    -------
    LaneBuild or None
        None (and one :class:`~servocell.sim.codegen.CompilerFallbackWarning`) when
        there is no C++ compiler or the build fails: run the scalar build instead.
    """
    math = lane_math(math)
    flags = lane_flags(lanes, math)
    compiler = find_compiler("CXX", "c++")
    if compiler is None and not build:
        return None
    if compiler is None:
        cxx = os.environ.get("CXX") or "c++"
        warnings.warn(
            f"servocell: no C++ compiler ({cxx!r}) for the {lanes}-lane build; "
            "the batch runs one run at a time",
            CompilerFallbackWarning,
            stacklevel=2,
        )
        return None
    key = recipe_key(f"{recipe}\nlanes {_DIGEST}", compiler.identity, flags)
    if not build and not library_path(key, cache).exists():
        return None

    def source() -> tuple[str, dict]:
        return lane_source(generated_c(make()), name), {"lanes": lanes, "math": math}

    libs = ("-lmvec", "-lm") if math == "vector" else ("-lm",)
    try:
        so, hit, compile_s = cached_library(
            key, name, source, compiler, flags, libs=libs, suffix=".cpp", cache=cache
        )
    except (RuntimeError, OSError) as exc:
        warnings.warn(
            f"servocell: the {lanes}-lane build of {name} failed ({exc}); "
            "the batch runs one run at a time",
            CompilerFallbackWarning,
            stacklevel=2,
        )
        return None
    return LaneBuild(so, name, lanes, math, key, hit, compile_s)
