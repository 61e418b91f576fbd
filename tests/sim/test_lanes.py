"""Compiled batches across vector lanes (servocell.sim.lanes) against the run-by-run build."""

import casadi as ca
import control as ct
import numpy as np
import pytest

from servocell import sim
from servocell.errors import InputError
from servocell.sim import codegen, lanes
from servocell.sim.native import NativeFunction

# 2 lanes (SSE2) run on any x86-64; the widest is the CPU's own (AVX2 4, AVX-512 8)
X86 = lanes.lane_width("2") == 2
WIDTHS = sorted({2, lanes.supported_lanes()} - {1}) if X86 else []
needs_cxx = pytest.mark.skipif(
    not X86 or codegen.find_compiler() is None or codegen.find_compiler("CXX", "c++") is None,
    reason="no x86-64 or no C/C++ compiler",
)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SERVOCELL_CACHE", str(tmp_path))
    return tmp_path


def close(ref, got) -> float:
    """Largest |got - ref| / max(1, |ref|) over every output and state (inf when the
    stability flags or divergence times differ)."""
    if not np.array_equal(ref.stable, got.stable) or not np.array_equal(
        ref.diverged_at, got.diverged_at
    ):
        return np.inf
    pairs = [(ref.outputs[k], got.outputs[k]) for k in ref.outputs] + [(ref.x, got.x)]
    return max(float(np.max(np.abs(g - r) / np.maximum(1.0, np.abs(r)))) for r, g in pairs)


def pendulum() -> sim.Diagram:
    """A loop through sin and cos (the vector math; a pair of one argument, which the
    lane build takes as one sincos, and a lone sine) and a saturation (a select)."""
    f = sim.Function(
        lambda u: np.sin(3.0 * u) + 0.5 * np.cos(3.0 * u) + 0.2 * np.sin(u),
        sym=lambda u: ca.sin(3.0 * u) + 0.5 * ca.cos(3.0 * u) + 0.2 * ca.sin(u),
        inputs={"u": ()},
        outputs={"y": ()},
        name="f",
    )
    return sim.Diagram(
        [
            sim.Sum("+-", name="e"),
            f,
            sim.Saturation(-0.8, 0.8, name="s"),
            sim.LTI(ct.tf([4.0], [1.0, 1.5, 4.0]), name="p"),
        ],
        [("e.y", "f.u"), ("f.y", "s.u"), ("s.y", "p.u"), ("p.y", "e.in1")],
        inputs={"r": "e.in0"},
        outputs={"y": "p.y", "u": "s.y"},
    )


def sampled() -> sim.Diagram:
    """Sampled data: a discrete controller, a hold at another rate, per-run noise."""
    return sim.Diagram(
        [
            sim.Sum("+-+", name="e"),
            sim.LTI(ct.sample_system(ct.tf([4.0, 2.0], [0.1, 1.0]), 0.02), name="c"),
            sim.ZeroOrderHold(0.02, name="h"),
            sim.ZeroOrderHold(0.03, name="h3"),
            sim.WhiteNoise(0.05, 0.01, name="n"),
            sim.LTI(ct.tf([1.0], [1.0, 1.0, 0.0]), name="p"),
        ],
        [
            ("e.y", "c.u"),
            ("c.y", "h.u"),
            ("h.y", "p.u"),
            ("p.y", "e.in1"),
            ("n.y", "e.in2"),
            ("p.y", "h3.u"),
        ],
        inputs={"r": "e.in0"},
        outputs={"y": "p.y", "u": "h.y", "slow": "h3.y"},
    )


def run(monkeypatch, system, width, *args, math=None, **kw):
    monkeypatch.setenv(lanes.ENV, str(width))
    if math is None:
        monkeypatch.delenv(lanes.MATH_ENV, raising=False)
    else:
        monkeypatch.setenv(lanes.MATH_ENV, math)
    traj = sim.simulate(system, *args, engine="compiled", **kw)
    assert traj.engine == "c" and traj.build["lanes"] == width
    return traj


def same_bits(a, b) -> bool:
    return (
        all(np.array_equal(a.outputs[k], b.outputs[k]) for k in a.outputs)
        and np.array_equal(a.x, b.x)
        and np.array_equal(a.stable, b.stable)
        and np.array_equal(a.diverged_at, b.diverged_at)
    )


@needs_cxx
@pytest.mark.parametrize("width", WIDTHS)
def test_lanes_equal_the_run_by_run_build(cache, monkeypatch, width):
    B = 2 * width + 3  # a last, short group of lanes
    kw = {"inputs": {"r": np.linspace(-1.5, 2.5, B)}, "output_dt": 0.01}
    ref = run(monkeypatch, pendulum(), 1, 2.0, 1e-3, **kw)
    # the default, per-lane libm: the scalar build's bits
    got = run(monkeypatch, pendulum(), width, 2.0, 1e-3, **kw)
    assert got.build["lane_math"] == "exact" and same_bits(ref, got)
    # libmvec's sin and cos: a few ulp apart, within the 1e-12 x max(1, |y|)
    vec = run(monkeypatch, pendulum(), width, 2.0, 1e-3, math="vector", **kw)
    assert vec.build["lane_math"] == "vector" and vec.build["lane_key"] != got.build["lane_key"]
    assert close(ref, vec) <= 1e-12
    # lanes inside each thread's runs: the same bits on any number of threads
    two = run(monkeypatch, pendulum(), width, 2.0, 1e-3, threads=2, math="vector", **kw)
    assert same_bits(vec, two)


@needs_cxx
@pytest.mark.parametrize("width", WIDTHS)
def test_a_diverging_run_freezes_in_its_own_lane(cache, monkeypatch, width):
    B = width + 1
    u = np.zeros(B)
    u[1] = 1e3  # run 1 leaves the bound early; its lane neighbours stay at rest
    u[B - 1] = -30.0  # in the short group, beside its padding: later, the other sign
    system = sim.LTI(ct.tf([1.0], [1.0, -10.0]), name="p")
    kw = {"inputs": {"u": u}}
    ref = run(monkeypatch, system, 1, 1.5, 1e-3, **kw)
    got = run(monkeypatch, system, width, 1.5, 1e-3, **kw)
    assert not ref.stable[1] and not ref.stable[B - 1] and ref.stable[0]
    assert np.isinf(ref.diverged_at[0]) and ref.diverged_at[1] < ref.diverged_at[B - 1] < 1.5
    assert same_bits(ref, got) and np.all(np.isfinite(got.outputs["y"]))


@needs_cxx
@pytest.mark.parametrize("width", WIDTHS)
def test_sampled_data_diagrams_in_lanes(cache, monkeypatch, width):
    B = width + 3
    kw = {
        "inputs": {"r": np.linspace(0.5, 1.5, B)},
        "params": {"n.sigma": np.linspace(0.0, 0.1, B)},
        "seed": np.arange(B) + 5,
        "output_dt": 6e-3,
    }
    ref = run(monkeypatch, sampled(), 1, 1.2, 2e-3, **kw)
    got = run(monkeypatch, sampled(), width, 1.2, 2e-3, **kw)
    assert same_bits(ref, got)
    vec = run(monkeypatch, sampled(), width, 1.2, 2e-3, math="vector", **kw)
    assert close(ref, vec) <= 1e-12
    # and the numpy engine's results (its own tolerance, as in test_compiled)
    numpy = sim.simulate(sampled(), 1.2, 2e-3, engine="numpy", **kw)
    assert np.allclose(numpy.outputs["y"], got.outputs["y"], rtol=1e-9, atol=1e-12)


@needs_cxx
def test_without_the_vector_unit_the_scalar_build_runs(cache, monkeypatch):
    monkeypatch.setattr(lanes, "supported_lanes", lambda: 4)  # AVX2, no AVX-512
    assert lanes.lane_width("8") == lanes.lane_width("auto") == 4 and lanes.lane_width("1") == 1
    monkeypatch.setattr(lanes, "supported_lanes", lambda: 1)
    assert lanes.lane_width("8") == lanes.lane_width("auto") == 1
    monkeypatch.setenv(lanes.ENV, "8")
    kw = {"inputs": {"r": np.linspace(-1.0, 1.0, 9)}, "output_dt": 0.01}
    traj = sim.simulate(pendulum(), 1.0, 1e-3, engine="compiled", **kw)
    assert traj.build["lanes"] == 1 and traj.build["lane_key"] is None
    assert not list(cache.glob("casadi/*.cpp")) and all(
        "lanes" not in p.read_text() for p in cache.glob("casadi/*.json")
    )


@needs_cxx
def test_a_failed_lane_build_warns_and_runs_the_scalar_build(cache, monkeypatch):
    monkeypatch.setenv("CXX", str(cache / "no-such-compiler"))
    kw = {"inputs": {"r": np.linspace(-1.0, 1.0, 9)}, "output_dt": 0.01}
    monkeypatch.setenv(lanes.ENV, "2")
    with pytest.warns(codegen.CompilerFallbackWarning, match="C\\+\\+ compiler"):
        traj = sim.simulate(pendulum(), 1.0, 1e-3, engine="compiled", **kw)
    assert traj.engine == "c" and traj.build["lanes"] == 1


@needs_cxx
def test_the_lane_width_is_part_of_the_key(cache):
    x = ca.SX.sym("x", 2)
    f = ca.Function("g", [x], [ca.if_else(x[0] > x[1], ca.sin(x[0]), ca.sqrt(x[1]))])
    builds = [
        lanes.compile_lanes("recipe g", "g", lambda: f, w, m)
        for w, m in [(2, "vector"), (2, "exact")]
        + [(lanes.supported_lanes(), "vector")] * (lanes.supported_lanes() > 2)
    ]
    assert len({b.key for b in builds}) == len(builds)
    assert not builds[0].cache_hit
    again = lanes.compile_lanes("recipe g", "g", lambda: f, 2, "vector")
    assert again.cache_hit and again.key == builds[0].key
    X = np.array([[1.0, 0.5], [0.2, 4.0], [np.nan, 1.0], [-1.0, -2.0], [3.0, 9.0]])
    ref = np.array([f(xi) for xi in X]).reshape(-1, 1)
    for b in builds:
        native = NativeFunction(b.path, "g")
        assert native.lanes == b.lanes
        Y = np.full((len(X), 1), -7.0)
        native.evaluate_runs([X], [Y])
        np.testing.assert_allclose(Y, ref, rtol=1e-15, atol=0)  # NaN where the reference's


def test_bad_settings_are_refused(monkeypatch):
    monkeypatch.setenv(lanes.ENV, "16")
    with pytest.raises(InputError, match="SERVOCELL_LANES: expected auto, 1, 2, 4 or 8"):
        lanes.lane_width()
    with pytest.raises(InputError, match="SERVOCELL_LANE_MATH"):
        lanes.lane_math("fast")
    with pytest.raises(InputError, match="lanes: expected 2, 4 or 8"):
        lanes.lane_flags(3, "exact")


def test_the_lane_source_rewrites_selects_and_pairs_sin_with_cos():
    x = ca.SX.sym("x", 2)
    y = ca.if_else(x[0] <= x[1], ca.sin(x[0]) * ca.cos(x[0]), 2.0 * ca.sin(x[1]))
    text = lanes.lane_source(codegen.generated_c(ca.Function("h", [x], [y])), "h")
    body = text[len(lanes.PRELUDE) :]
    assert "sc_if_zero(" in body and "?a" not in body
    # sin(x0) and cos(x0) in one call, sin(x1) alone
    assert body.count("&sc_stash)") == 1 and body.count("=sin(") == 1 and "=cos(" not in body
    assert "h_lanes(void)" in text and "h_lane_error(void)" in text


@needs_cxx
def test_a_branch_that_differs_between_lanes_is_an_error(cache):
    x = ca.MX.sym("x")
    switch = ca.Function.conditional(
        "sw", [ca.Function("twice", [x], [2.0 * x])], ca.Function("same", [x], [x])
    )
    i = ca.MX.sym("i")
    f = ca.Function("br", [i, x], [switch(i, x)])
    build = lanes.compile_lanes("recipe br", "br", lambda: f, 2, "exact")
    native = NativeFunction(build.path, "br")
    X = np.arange(1.0, 6.0).reshape(-1, 1)
    # one branch per group of two lanes (the last group padded with its last run)
    index = np.array([[0.0], [0.0], [1.0], [1.0], [1.0]])
    Y = np.empty_like(X)
    native.evaluate_runs([index, X], [Y])
    # case 0 doubles, any other index is the default
    np.testing.assert_array_equal(Y[:, 0], [2.0, 4.0, 3.0, 4.0, 5.0])
    index[0] = 1.0  # lanes 0 and 1 would take different branches
    with pytest.raises(RuntimeError, match="evaluation failed for run 0"):
        native.evaluate_runs([index, X], [Y])


@needs_cxx
def test_auto_compiles_a_lane_build_only_for_a_big_batch(cache, monkeypatch):
    width = lanes.supported_lanes()
    if width == 1:
        pytest.skip("no vector unit")
    monkeypatch.delenv(lanes.ENV, raising=False)
    kw = {"inputs": {"r": np.linspace(-1.0, 1.0, width + 1)}, "output_dt": 0.01}
    assert (width + 1) * 1000 < lanes.AUTO_BUILD_RUN_STEPS
    small = sim.simulate(pendulum(), 1.0, 1e-3, engine="compiled", **kw)
    assert small.build["lanes"] == 1 and len(list(cache.glob("casadi/*.json"))) == 1
    # once a lane build is in the cache, auto uses it for any batch of >= width runs
    run(monkeypatch, pendulum(), width, 1.0, 1e-3, **kw)
    monkeypatch.delenv(lanes.ENV)
    again = sim.simulate(pendulum(), 1.0, 1e-3, engine="compiled", **kw)
    assert again.build["lanes"] == width and same_bits(small, again)
