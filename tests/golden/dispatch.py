"""Run the golden scenarios at another CPU dispatch level, and measure the spread.

numpy (its SIMD kernels), OpenBLAS (its BLAS/LAPACK kernels) and glibc's libm (which
the compiled C calls) each pick code by the CPU they run on, so the same scenario
differs in the last bits from one x86-64 machine to another. Three variables force a
lower level on this machine:

- ``NPY_DISABLE_CPU_FEATURES``: numpy's dispatch groups (``X86_V4``: AVX-512; ``X86_V3``:
  AVX2 and FMA); numpy's baseline (``X86_V2``) stays;
- ``OPENBLAS_CORETYPE``: OpenBLAS's kernel (``SkylakeX``, ``Haswell``, ``Sandybridge``, ...);
- ``GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA,...``: the features glibc's ifuncs (libm's
  variants of exp, sin, pow, ...) may use.

:data:`LEVELS` names the levels; :func:`level_below_native` picks the one the test
runs (the highest this CPU can be told to use below what it has).
``python tests/golden/dispatch.py --measure`` runs every level this CPU allows and
prints, per golden key that moves beyond the global tolerance, the largest departure
from the golden value: the measurement behind ``golden.KEY_TOLERANCES``.
``python tests/golden/dispatch.py --check LEVEL`` runs the golden scenarios at one
level and prints their differences (exit 1 if any): what the test runs.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent

_AVX512 = ("AVX512F", "AVX512DQ", "AVX512BW", "AVX512VL", "AVX512CD")

#: name -> (numpy groups disabled, OpenBLAS kernel, glibc hwcaps masked).
LEVELS: dict[str, tuple[tuple[str, ...], str, tuple[str, ...]]] = {
    "avx512": ((), "SkylakeX", ()),
    "avx2": (("X86_V4", "AVX512_ICL", "AVX512_SPR"), "Haswell", _AVX512),
    "sse4": (
        ("X86_V3", "X86_V4", "AVX512_ICL", "AVX512_SPR"),
        "Nehalem",
        (*_AVX512, "AVX2", "FMA", "AVX", "F16C", "BMI1", "BMI2", "LZCNT", "MOVBE"),
    ),
}


def _cpu_has(feature: str) -> bool:
    from numpy._core._multiarray_umath import __cpu_features__

    return bool(__cpu_features__.get(feature))


def available_levels() -> list[str]:
    """The levels this CPU can run, highest first."""
    out = []
    if _cpu_has("X86_V4"):
        out.append("avx512")
    if _cpu_has("X86_V3"):
        out.append("avx2")
    out.append("sse4")
    return out


def level_below_native() -> str:
    """The highest level below this CPU's own (``sse4`` on a CPU without AVX2)."""
    levels = available_levels()
    return levels[1] if len(levels) > 1 else levels[0]


def level_env(level: str, base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment that runs a process at ``level`` (from ``base``, default ours)."""
    numpy_off, coretype, hwcaps = LEVELS[level]
    env = dict(os.environ if base is None else base)
    env.pop("OPENBLAS_L2_SIZE", None)
    env["OPENBLAS_CORETYPE"] = coretype
    if numpy_off:
        env["NPY_DISABLE_CPU_FEATURES"] = " ".join(numpy_off)
    else:
        env.pop("NPY_DISABLE_CPU_FEATURES", None)
    if hwcaps:
        env["GLIBC_TUNABLES"] = "glibc.cpu.hwcaps=" + ",".join("-" + h for h in hwcaps)
    else:
        env.pop("GLIBC_TUNABLES", None)
    env["MPLBACKEND"] = "Agg"
    return env


def probe() -> dict[str, object]:
    """What this process runs at: numpy's dispatch targets in use, OpenBLAS's kernel."""
    import ctypes

    import numpy as np
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    core = None
    for lib in sorted(Path(np.__path__[0] + ".libs").glob("libscipy_openblas*")):
        getter = getattr(ctypes.CDLL(str(lib)), "scipy_openblas_get_corename64_", None)
        if getter is not None:
            getter.restype = ctypes.c_char_p
            core = getter().decode()
    return {
        "numpy_targets": sorted(t for t in __cpu_dispatch__ if __cpu_features__.get(t)),
        "openblas_core": core,
    }


def probe_at(level: str) -> dict[str, object]:
    """:func:`probe` in a child process at ``level``."""
    proc = subprocess.run(
        [sys.executable, str(Path(__file__)), "--probe"],
        env=level_env(level),
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    return json.loads(proc.stdout)


def run_metrics(ids: list[str]) -> dict:
    """The golden view (wall clock stripped) of each scenario's metrics, in-process."""
    sys.path.insert(0, str(HERE.parent))
    from golden.golden import strip_wall_clock
    from servocell import (
        reproduce,  # noqa: F401  registers the example sweep
        scenarios,
    )
    from servocell.io import to_jsonable

    return {sid: strip_wall_clock(to_jsonable(scenarios.get(sid)().metrics, sid)) for sid in ids}


#: Rough seconds of the longer golden scenarios (the rest take about 2): only to share
#: them out between the child processes of :func:`metrics_at`.
_WEIGHT = {
    "vs-6dof": 30,
    "pipeline": 15,
    "iso9283": 10,
    "image-averaging": 8,
    "fig16-hil": 6,
    "camera-calibration": 6,
}


def metrics_at(level: str, ids: list[str], timeout: float = 900.0, jobs: int = 2) -> dict:
    """Run ``ids`` at ``level`` in ``jobs`` child processes at once; golden views by id.

    The test that calls it runs alone in its process, so the children use the cores
    the test run leaves idle; each child's results are its own in-process run.
    """
    groups: list[list[str]] = [[] for _ in range(max(1, jobs))]
    load = [0] * len(groups)
    for sid in sorted(ids, key=lambda i: -_WEIGHT.get(i, 2)):
        k = load.index(min(load))
        groups[k].append(sid)
        load[k] += _WEIGHT.get(sid, 2)
    with tempfile.TemporaryDirectory() as tmp:
        procs = []
        for k, group in enumerate(g for g in groups if g):
            out = Path(tmp) / f"metrics-{k}.json"
            proc = subprocess.Popen(
                [sys.executable, str(Path(__file__)), "--dump", str(out), *group],
                env=level_env(level),
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
            )
            procs.append((proc, out))
        merged: dict = {}
        for proc, out in procs:
            try:
                _, err = proc.communicate(timeout=timeout)
            except subprocess.TimeoutExpired:
                for other, _ in procs:
                    other.kill()
                raise
            if proc.returncode != 0:
                raise RuntimeError(f"level {level}: exit {proc.returncode}\n{err[-3000:]}")
            merged.update(json.loads(out.read_text()))
        return merged


def _measure() -> None:
    import math
    import re

    sys.path.insert(0, str(HERE.parent))
    from golden.golden import ATOL, RTOL, load

    golden = load()
    ids = sorted(golden)
    spread: dict[str, float] = {}

    def walk(g, v, path):
        if isinstance(g, dict):
            for k in g:
                walk(g[k], v[k], f"{path}.{k}")
        elif isinstance(g, list):
            for i, (a, b) in enumerate(zip(g, v, strict=True)):
                walk(a, b, f"{path}[{i}]")
        elif isinstance(g, float) and not math.isclose(v, g, rel_tol=RTOL, abs_tol=ATOL):
            key = re.sub(r"\[\d+\]", "[*]", path)
            spread[key] = max(spread.get(key, 0.0), abs(v - g))

    for level in available_levels():
        got = metrics_at(level, ids)
        for sid in ids:
            walk(golden[sid], got[sid], sid)
        print(f"level {level}: done", file=sys.stderr)
    for key, s in sorted(spread.items()):
        print(f"{key}: {s:.3g}")


if __name__ == "__main__":
    if len(sys.argv) == 2 and sys.argv[1] == "--probe":
        print(json.dumps(probe()))
    elif len(sys.argv) >= 3 and sys.argv[1] == "--dump":
        Path(sys.argv[2]).write_text(json.dumps(run_metrics(sys.argv[3:])))
    elif len(sys.argv) == 2 and sys.argv[1] == "--measure":
        _measure()
    elif len(sys.argv) == 3 and sys.argv[1] == "--check":
        sys.path.insert(0, str(HERE.parent))
        from golden.golden import differences, load

        golden = load()
        got = metrics_at(sys.argv[2], sorted(golden))
        lines = [d for sid in sorted(golden) for d in differences(golden[sid], got[sid], sid)]
        print("\n".join(lines) or "no differences")
        sys.exit(1 if lines else 0)
    else:
        sys.exit(
            "usage: python tests/golden/dispatch.py --measure | --check LEVEL | --dump OUT ID ..."
        )
