"""Compile cache and native builds of CasADi functions (servocell.sim.codegen)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from servocell.errors import InputError
from servocell.sim import codegen
from servocell.sim.codegen import CompilerFallbackWarning, cache_key, compile_function

needs_cc = pytest.mark.skipif(codegen.find_compiler() is None, reason="no C compiler")


def _function(gain: float = 2.0, name: str = "f") -> ca.Function:
    """Elementary functions and a division, with a per-run input p."""
    x, p = ca.SX.sym("x", 3), ca.SX.sym("p")
    y = ca.sin(x) * p + ca.tan(x[0]) / (x[1] ** 2 + gain) + ca.exp(-x[2] * p) * ca.sqrt(p)
    return ca.Function(name, [x, p], [y, ca.sumsqr(y)], ["x", "p"], ["y", "s"])


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    monkeypatch.setenv("SERVOCELL_CACHE", str(tmp_path))
    return tmp_path


def test_cache_dir_follows_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("SERVOCELL_CACHE", str(tmp_path / "c"))
    assert codegen.cache_dir() == tmp_path / "c"
    monkeypatch.delenv("SERVOCELL_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
    assert codegen.cache_dir() == tmp_path / "x" / "servocell"


@needs_cc
def test_compiled_equals_interpreter_bitwise(cache):
    f = _function()
    c = compile_function(f)
    assert c.engine == "c" and not c.cache_hit and c.compile_s > 0
    assert c.path.parent == cache / "casadi" and c.path.exists()
    rng = np.random.default_rng(0)
    X, P = rng.normal(size=(3, 5000)), rng.uniform(0.1, 3.0, (1, 5000))
    ref = f.map(5000)(X, P)
    out = c.function.map(5000)(X, P)
    for a, b in zip(ref, out, strict=True):
        assert np.array_equal(np.array(a), np.array(b))  # the same bits
    record = json.loads((cache / "casadi" / f"{c.key}.json").read_text())
    assert record["casadi"] == ca.__version__ and "-ffp-contract=off" in record["flags"]


def _cpuinfo_flags() -> set[str] | None:
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return None
    line = next((ln for ln in text.splitlines() if ln.startswith("flags")), None)
    return None if line is None else set(line.split(":", 1)[1].split())


def test_host_flags_follow_the_cpu():
    import platform

    if platform.machine().lower() not in ("x86_64", "amd64"):
        assert codegen.host_flags() == ()  # an x86 flag given to another compiler fails
        return
    flags = _cpuinfo_flags()
    if flags is None:
        pytest.skip("the kernel's CPU flags (Linux) are the reference")
    # the kernel lists avx only when the CPU has it and the OS saves its state
    assert codegen.host_flags() == (("-mavx",) if "avx" in flags else ())
    assert codegen.DEFAULT_FLAGS[: len(codegen._BASE_FLAGS)] == codegen._BASE_FLAGS


@needs_cc
@pytest.mark.skipif(codegen.host_flags() != ("-mavx",), reason="no AVX on this host")
def test_avx_build_equals_sse2_build_bitwise(cache):
    f = _function()
    sse2 = compile_function(f, flags=codegen._BASE_FLAGS)
    avx = compile_function(f, flags=(*codegen._BASE_FLAGS, "-mavx"))
    assert sse2.key != avx.key and avx.engine == sse2.engine == "c"
    rng = np.random.default_rng(1)
    X, P = rng.normal(size=(3, 5000)), rng.uniform(0.1, 3.0, (1, 5000))
    for a, b in zip(sse2.function.map(5000)(X, P), avx.function.map(5000)(X, P), strict=True):
        assert np.array_equal(np.array(a), np.array(b))


@needs_cc
def test_second_call_hits_the_cache(cache):
    first = compile_function(_function())
    second = compile_function(_function())  # rebuilt from scratch: same structure
    assert second.cache_hit and second.compile_s == 0.0 and second.key == first.key
    assert second.load_s < 0.1
    assert np.array_equal(
        np.array(second([0.1, 0.2, 0.3], 1.5)[0]), np.array(first([0.1, 0.2, 0.3], 1.5)[0])
    )


def test_key_changes_with_structure_not_with_inputs():
    ident = "cc | test"
    k = cache_key(_function(2.0), ident)
    assert cache_key(_function(2.0), ident) == k
    # a constant inside the graph is structure; a per-run value is an input and is not
    assert cache_key(_function(3.0), ident) != k
    assert cache_key(_function(2.0, name="g"), ident) != k
    assert cache_key(_function(2.0), "cc | other version") != k
    assert cache_key(_function(2.0), ident, ("-O3", "-fPIC", "-shared")) != k


def test_no_compiler_falls_back_to_the_interpreter(cache, monkeypatch):
    monkeypatch.setenv("CC", str(cache / "no-such-compiler"))
    f = _function()
    with pytest.warns(CompilerFallbackWarning, match="no C compiler") as record:
        c = compile_function(f)
    assert len(record) == 1 and "\n" not in str(record[0].message)
    assert c.engine == "interpreter" and c.path is None and c.function is f
    assert not (cache / "casadi").exists()


def test_no_cc_on_path_falls_back(cache, monkeypatch):
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", str(cache))  # a folder without any compiler
    with pytest.warns(CompilerFallbackWarning, match="'cc' not found"):
        c = compile_function(_function())
    assert c.engine == "interpreter"


@needs_cc
def test_failing_build_falls_back(cache, monkeypatch):
    with pytest.warns(CompilerFallbackWarning, match="C build failed"):
        c = compile_function(_function(), flags=("-O2", "--no-such-flag-for-cc"))
    assert c.engine == "interpreter"


def test_bad_input():
    with pytest.raises(InputError, match=r"function: expected a casadi\.Function"):
        compile_function(lambda x: x)


_WORKER = textwrap.dedent(
    """
    import json, sys, time
    import casadi as ca
    sys.path.insert(0, sys.argv[2])
    from test_codegen import _function
    from servocell.sim.codegen import compile_function
    t0 = time.perf_counter()
    c = compile_function(_function(), cache=sys.argv[1])
    total = time.perf_counter() - t0
    y = float(c([0.1, 0.2, 0.3], 1.5)[1])
    print(json.dumps({"hit": c.cache_hit, "engine": c.engine, "key": c.key,
                      "load_s": c.load_s, "total_s": total, "y": y}))
    """
)


def _workers(cache: Path, count: int) -> list[dict]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _WORKER, str(cache), str(Path(__file__).parent)],
            stdout=subprocess.PIPE,
            text=True,
            env=env,
        )
        for _ in range(count)
    ]
    outs = [p.communicate(timeout=120)[0] for p in procs]
    assert all(p.returncode == 0 for p in procs)
    return [json.loads(o.strip().splitlines()[-1]) for o in outs]


@needs_cc
def test_two_processes_building_one_key(tmp_path):
    results = _workers(tmp_path, 2)
    assert {r["engine"] for r in results} == {"c"}
    assert len({r["key"] for r in results}) == 1 and len({r["y"] for r in results}) == 1
    # the lock makes one of them build and the other load what it built
    assert sorted(r["hit"] for r in results) == [False, True]
    folder = tmp_path / "casadi"
    assert sorted(p.suffix for p in folder.iterdir()) == [".json", ".lock", ".so"]
    # a third process finds the build and loads it in milliseconds
    (late,) = _workers(tmp_path, 1)
    assert late["hit"] and late["load_s"] < 0.05
    assert late["y"] == results[0]["y"]


@needs_cc
def test_a_recipe_hit_loads_without_building(cache):
    made = []

    def make():
        made.append(1)
        return _function(name="g")

    first = codegen.compile_recipe("g, gain 2", "g", make)
    second = codegen.compile_recipe("g, gain 2", "g", make)
    assert made == [1] and not first.cache_hit and second.cache_hit
    assert second.path == first.path
    direct = _function(name="g")
    x = [0.1, -0.4, 0.3]
    assert np.array_equal(np.array(second(x, 1.5)[0]), np.array(direct(x, 1.5)[0]))
    other = codegen.compile_recipe("g, gain 3", "g", lambda: _function(3.0, name="g"))
    assert other.key != first.key and not other.cache_hit
    # a recipe key never meets a structure key
    assert first.key != cache_key(direct, codegen.find_compiler().identity)


def test_a_recipe_checks_its_inputs(cache):
    with pytest.raises(InputError, match="recipe"):
        codegen.compile_recipe("", "g", lambda: _function(name="g"))
    if codegen.find_compiler() is not None:
        with pytest.raises(InputError, match="make"):
            codegen.compile_recipe("wrong name", "g", lambda: _function(name="h"))
