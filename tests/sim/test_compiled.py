"""Compiled diagrams against the numpy engine, the cache, the fallback, per-run values."""

import warnings

import control as ct
import numpy as np
import pytest

from servocell import sim
from servocell.errors import InputError
from servocell.loops.joint import (
    inner_joint_loop,
    sampled_inner_joint_loop,
    youla_joint_controller,
)
from servocell.loops.robot_plant import JointElasticity, JointFriction, RobotPlant
from servocell.robots.dynamics import Dynamics
from servocell.robots.models.irb4600 import irb4600_dynamics
from servocell.scenarios.fig11 import _scaled
from servocell.sim import compiled
from servocell.sim.diagram import flatten


def both(system, *args, **kw):
    a = sim.simulate(system, *args, engine="numpy", **kw)
    b = sim.simulate(system, *args, engine="compiled", **kw)
    assert a.engine == "numpy" and b.engine in ("c", "interpreter")
    return a, b


def deviation(a, b) -> float:
    """Largest difference of two runs' outputs, relative to each output's range
    (inf when their outputs or stability differ)."""
    if a.outputs.keys() != b.outputs.keys() or not np.array_equal(a.stable, b.stable):
        return np.inf
    return max(
        float(np.max(np.abs(b.outputs[k] - a.outputs[k])))
        / (float(np.max(np.abs(a.outputs[k]))) + 1e-300)
        for k in a.outputs
    )


def loop_of(block, port_in="u"):
    """A small closed loop around ``block`` so that every port is exercised."""
    return sim.Diagram(
        [sim.Sum("+-", name="e"), block, sim.LTI(ct.tf([2.0], [1.0, 2.0]), name="lag")],
        [("e.y", f"{block.name}.{port_in}"), (f"{block.name}.y", "lag.u"), ("lag.y", "e.in1")],
        inputs={"r": "e.in0"},
        outputs={"y": f"{block.name}.y", "lag": "lag.y"},
    )


BLOCKS = {
    "lti": lambda: loop_of(sim.LTI(ct.tf([1.0, 3.0], [1.0, 2.0, 5.0]), name="b")),
    "lti_mimo": lambda: sim.Diagram(
        [
            sim.LTI(
                ct.ss([[-1.0, 2.0], [0.0, -3.0]], np.eye(2), [[1.0, 1.0]], [[0.0, 0.5]]), name="b"
            )
        ],
        inputs={"u": "b.u"},
        outputs={"y": "b.y"},
    ),
    "gain": lambda: loop_of(sim.Gain(3.0, name="b")),
    "saturation": lambda: sim.Diagram(
        [sim.LTI(ct.tf([1.0], [1.0, 0.0]), name="i"), sim.Saturation(-0.3, 0.4, name="b")],
        [("i.y", "b.u")],
        inputs={"u": "i.u"},
        outputs={"y": "b.y"},
    ),
    "switch": lambda: sim.Diagram(
        [
            sim.Step(1.0, name="s", t_step=0.3),
            sim.Switch(name="b"),
            sim.LTI(ct.tf([1.0], [1.0, 1.0]), name="a"),
        ],
        [("s.y", "b.ctrl"), ("a.y", "b.in0")],
        inputs={"u": ["a.u", "b.in1"]},
        outputs={"y": "b.y"},
    ),
    "quintic": lambda: sim.Diagram(
        [sim.Quintic([0.0, 1.0], [2.0, -1.0], 0.6, name="b")], outputs={"y": "b.y"}
    ),
    "function": lambda: loop_of(
        sim.Function(
            lambda u: 2.0 * np.tan(u),
            sym=lambda u: 2.0 * __import__("casadi").tan(u),
            inputs={"u": ()},
            outputs={"y": ()},
            name="b",
        )
    ),
    "sampled": lambda: sim.Diagram(
        [
            sim.Sum("+-", name="e"),
            sim.LTI(ct.sample_system(ct.tf([4.0, 2.0], [0.1, 1.0]), 0.02), name="c"),
            sim.ZeroOrderHold(0.02, name="h"),
            sim.LTI(ct.tf([1.0], [1.0, 1.0, 0.0]), name="p"),
        ],
        [("e.y", "c.u"), ("c.y", "h.u"), ("h.y", "p.u"), ("p.y", "e.in1")],
        inputs={"r": "e.in0"},
        outputs={"y": "p.y", "u": "h.y"},
    ),
    "multirate_noise": lambda: sim.Diagram(
        [
            sim.WhiteNoise(0.1, 0.01, name="n"),
            sim.ZeroOrderHold(0.03, name="h"),
            sim.LTI(ct.tf([1.0], [0.05, 1.0]), name="f"),
        ],
        [("n.y", "f.u"), ("f.y", "h.u")],
        outputs={"y": "h.y", "f": "f.y"},
    ),
}


@pytest.mark.parametrize("name", sorted(BLOCKS))
def test_compiled_equals_numpy_on_every_library_block(name):
    system = BLOCKS[name]()
    flat = flatten(system)
    kw = {}
    if flat.inputs:
        # a time-varying input exercises the stage-instant inputs of the compiled run
        kw["inputs"] = {
            k: (lambda t: np.sin(7.0 * t) + 0.5)
            if p.shape == ()
            else (lambda t: np.array([np.sin(7.0 * t), 1.0]))
            for k, p in flat.inputs.items()
        }
    if name == "multirate_noise":
        kw["seed"] = np.array([3, 4])
    a, b = both(system, 1.2, 2e-3, output_dt=6e-3, **kw)
    assert deviation(a, b) <= 1e-12


def test_per_run_realizations_equal_separate_runs():
    designs = [ct.tf([1.0, z], [1.0, 2 * z, 4.0]) for z in (0.3, 0.7, 1.5)]
    batch = sim.LTI(designs, name="g")
    a, b = both(batch, 2.0, 1e-3, inputs={"u": 1.0})
    assert deviation(a, b) <= 1e-12
    for i, g in enumerate(designs):
        alone = sim.simulate(sim.LTI(g, name="g"), 2.0, 1e-3, inputs={"u": 1.0}, engine="numpy")
        np.testing.assert_allclose(a.outputs["y"][i], alone.outputs["y"][0], rtol=0, atol=1e-14)


def test_one_build_serves_every_per_run_value_and_a_changed_block_rebuilds():
    def key(system, **kw):
        flat = flatten(system)
        return compiled.lower(flat, flat.outputs, {}, 1e-3, 100, 1, 1e6)[0].function

    from servocell.sim.codegen import cache_key

    def k(f):
        return cache_key(f, "cc", ("-O2",))

    base = k(key(sim.LTI([ct.tf([1.0], [1.0, 1.0]), ct.tf([2.0], [1.0, 5.0])], name="g")))
    other_values = k(key(sim.LTI([ct.tf([7.0], [1.0, 3.0]), ct.tf([1.0], [1.0, 9.0])], name="g")))
    changed = k(
        key(sim.LTI([ct.tf([1.0], [1.0, 1.0, 1.0]), ct.tf([2.0], [1.0, 5.0, 1.0])], name="g"))
    )
    assert base == other_values  # per-run values are inputs, not constants
    assert base != changed  # another structure (order) is another build
    fixed_a = k(key(sim.LTI(ct.tf([1.0], [1.0, 1.0]), name="g")))
    fixed_b = k(key(sim.LTI(ct.tf([1.0], [1.0, 2.0]), name="g")))
    assert fixed_a != fixed_b  # a block's constants are part of its structure


def test_without_a_compiler_the_interpreter_gives_the_same_bits(monkeypatch, tmp_path):
    system = BLOCKS["sampled"]()
    c = sim.simulate(system, 1.0, 2e-3, inputs={"r": 1.0}, engine="compiled")
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        interp = sim.simulate(system, 1.0, 2e-3, inputs={"r": 1.0}, engine="compiled")
    assert c.engine == "c" and interp.engine == "interpreter"
    assert any("compiler" in str(w.message).lower() for w in seen)
    for key in c.outputs:
        np.testing.assert_array_equal(interp.outputs[key], c.outputs[key])


def test_compiled_divergence_is_frozen_and_flagged():
    unstable = sim.LTI(ct.tf([1.0], [1.0, -50.0]), name="p")
    a, b = both(unstable, 1.0, 1e-3, inputs={"u": np.array([0.0, 1.0])})
    np.testing.assert_array_equal(b.stable, [True, False])
    assert b.diverged_at[1] == a.diverged_at[1]
    assert np.all(np.isfinite(b.outputs["y"]))


def test_compiled_nan_marks_the_run_unstable():
    f = sim.Function(
        lambda u: np.sqrt(u),
        sym=lambda u: __import__("casadi").sqrt(u),
        inputs={"u": ()},
        outputs={"y": ()},
        name="f",
    )
    d = sim.Diagram(
        [f, sim.LTI(ct.tf([1.0], [1.0, 0.0]), name="i")],
        [("f.y", "i.u")],
        inputs={"u": "f.u"},
        outputs={"y": "i.y"},
    )
    with np.errstate(invalid="ignore"):
        a, b = both(d, 0.5, 1e-2, inputs={"u": lambda t: 1.0 - 4.0 * t})
    assert not a.stable[0] and not b.stable[0]
    assert a.diverged_at[0] == b.diverged_at[0]
    assert np.all(np.isfinite(b.outputs["y"]))


def test_engine_compiled_is_refused_for_blocks_without_a_symbolic_form():
    f = sim.Function(lambda u: u, inputs={"u": ()}, outputs={"y": ()}, name="py_only")
    with pytest.raises(InputError, match="py_only"):
        sim.simulate(f, 0.1, 1e-2, inputs={"u": 1.0}, engine="compiled")
    assert sim.simulate(f, 0.1, 1e-2, inputs={"u": 1.0}).engine == "numpy"


# -- the joint loop: symbolic dynamics against Pinocchio, inside the whole run ----------

Q_R = np.deg2rad([30.0, 60.0, -45.0, 15.0, 45.0, 90.0])
Q0 = np.deg2rad([0.0, 10.0, -5.0, 0.0, 20.0, 0.0])


@pytest.fixture(scope="module")
def dyn():
    return irb4600_dynamics()


def cell(loop):
    return sim.Diagram(
        [sim.Step(Q_R, name="ref"), loop],
        [("ref.y", "joint_loop.q_R")],
        outputs={k: f"joint_loop.{k}" for k in loop.outputs},
    )


@pytest.mark.parametrize("variant", ["rigid", "friction", "elastic", "saturated_aw", "sampled"])
def test_compiled_joint_loop_equals_numpy(dyn, variant):
    g = youla_joint_controller(0.01)
    friction = JointFriction(np.full(6, 20.0), np.full(6, 30.0))
    el = JointElasticity(
        np.array([1e7, 1e7, 5e6, 5e5, 5e5, 1e5]),
        np.array([1e4, 1e4, 5e3, 300.0, 300.0, 50.0]),
        np.full(6, 1e-5),
    )
    dt = 2.5e-4
    if variant == "sampled":
        loop = sampled_inner_joint_loop(RobotPlant(dyn), dyn, g, 1e-3)
    elif variant == "saturated_aw":
        loop = inner_joint_loop(
            RobotPlant(dyn), dyn, g, torque_limit=0.5 * dyn.params.rated_torque, anti_windup=True
        )
    else:
        plant = RobotPlant(
            dyn,
            friction=friction if variant == "friction" else None,
            elasticity=el if variant == "elastic" else None,
        )
        loop = inner_joint_loop(plant, dyn, g)
        dt = 1e-4 if variant == "elastic" else dt
    a, b = both(cell(loop), 0.15, dt, output_dt=1e-3, params={"joint_loop.plant.q0": Q0})
    assert deviation(a, b) <= 1e-10


def test_per_run_link_scales_equal_separately_scaled_robots(dyn):
    g = youla_joint_controller(0.01)
    factors = np.array([0.8, 1.0, 1.2])
    scales = np.repeat(factors[:, None], 6, axis=1)
    params = {
        "joint_loop.plant.q0": Q0,
        "joint_loop.plant.mass_scale": scales,
        "joint_loop.plant.inertia_scale": scales,
    }
    loop = inner_joint_loop(RobotPlant(dyn), dyn, g)
    a, b = both(cell(loop), 0.1, 2.5e-4, output_dt=1e-3, params=params)
    assert deviation(a, b) <= 1e-10
    for i, f in enumerate(factors):
        true = Dynamics(dyn.robot, _scaled(dyn.params, f))
        alone = sim.simulate(
            cell(inner_joint_loop(RobotPlant(true), dyn, g)),
            0.1,
            2.5e-4,
            output_dt=1e-3,
            params={"joint_loop.plant.q0": Q0},
            engine="numpy",
        )
        np.testing.assert_allclose(
            b.outputs["q_link"][i], alone.outputs["q_link"][0], rtol=0, atol=1e-10
        )


def test_a_warm_cache_loads_the_run_without_building_its_graph(monkeypatch, tmp_path):
    from servocell.sim import codegen

    if codegen.find_compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("SERVOCELL_CACHE", str(tmp_path))
    graphs = []
    real = compiled.rk4_whole_run

    def counting(*args, **kw):
        if kw.get("function") is None:
            graphs.append(1)
        return real(*args, **kw)

    monkeypatch.setattr(compiled, "rk4_whole_run", counting)
    runs = [
        sim.simulate(BLOCKS["sampled"](), 0.5, 1e-3, inputs={"r": 1.0}, engine="compiled")
        for _ in range(2)  # two diagram objects: the process memo does not serve the second
    ]
    assert graphs == [1]
    assert [r.build["cache_hit"] for r in runs] == [False, True]
    for k in runs[0].outputs:
        assert np.array_equal(runs[0].outputs[k], runs[1].outputs[k])
    ref = sim.simulate(BLOCKS["sampled"](), 0.5, 1e-3, inputs={"r": 1.0}, engine="numpy")
    assert deviation(ref, runs[1]) <= 1e-12
