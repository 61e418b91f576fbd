"""The hybrid engine (Python discrete blocks, compiled continuous part) against numpy."""

import casadi as ca
import control as ct
import numpy as np
import pytest

from servocell import sim
from servocell.errors import InputError
from servocell.sim.block import Block
from servocell.sim.diagram import flatten
from servocell.sim.hybrid import _batch, _Bound, usable

PERIOD = 0.004


class NoisyPI(Block):
    """A Python-only discrete PI controller (no ``sym_*``) with measurement noise.

    ``y = k e + ki z_0 + 0.05 noise``; ``z_0`` integrates ``e``; ``z_1`` counts the
    samples, and from sample ``trip`` on the integral turns NaN (a fit that failed).
    """

    def __init__(self, name="pi"):
        self.noise_shape = (1,)
        self._declare(
            name,
            {"e": ()},
            {"y": ()},
            nz=2,
            period=PERIOD,
            params={"k": 2.0, "ki": 1.0, "trip": 1e9},
        )

    def output(self, t, x, z, u, p):
        return {"y": p["k"] * u["e"] + p["ki"] * z[:, 0] + 0.05 * p["noise"][:, 0]}

    def update(self, t, x, z, u, p):
        z = z.copy()
        z[:, 0] += PERIOD * u["e"]
        z[:, 1] += 1.0
        z[z[:, 1] >= p["trip"], 0] = np.nan
        return z


def _loop():
    return sim.Diagram(
        [
            sim.Sum("+-", name="err"),
            NoisyPI(),
            sim.LTI(ct.tf([1.0], [1.0, 1.0, 0.0]), name="plant"),
            sim.ZeroOrderHold(0.006, name="sensor"),  # a second rate, symbolic
        ],
        [
            ("err.y", "pi.e"),
            ("pi.y", "plant.u"),
            ("plant.y", "sensor.u"),
            ("sensor.y", "err.in1"),
        ],
        inputs={"r": "err.in0"},
        outputs={"y": "plant.y", "u": "pi.y", "m": "sensor.y"},
    )


def _deviation(a, b) -> float:
    """Largest difference of the outputs and states, relative to each one's range."""
    pairs = [(a.outputs[k], b.outputs[k]) for k in a.outputs] + [(a.x, b.x)]
    return max(float(np.max(np.abs(q - p)) / (np.max(np.abs(p)) + 1e-300)) for p, q in pairs)


def _both(system, *args, _simulate=sim.simulate, **kw):
    a = _simulate(system, *args, engine="numpy", **kw)
    b = _simulate(system, *args, engine="hybrid", **kw)
    assert a.engine == "numpy" and b.engine in ("c+numpy", "interpreter+numpy")
    assert a.outputs.keys() == b.outputs.keys()
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_array_equal(a.stable, b.stable)
    np.testing.assert_array_equal(a.diverged_at, b.diverged_at)
    assert (a.mode, a.dt, a.blocks) == (b.mode, b.dt, b.blocks)
    np.testing.assert_array_equal(a.seeds, b.seeds)
    return a, b


def test_hybrid_equals_numpy_with_a_python_discrete_block_and_diverging_runs():
    loop = _loop()
    assert usable(flatten(loop)) and not NoisyPI.symbolic
    a, b = _both(
        loop,
        1.2,
        1e-3,
        output_dt=6e-3,  # not a multiple of the 4 ms sample: segments of 2 steps
        inputs={"r": lambda t: 1.0 + 0.3 * np.sin(9.0 * t)},
        params={"pi.k": [2.0, 2.0, 3e4], "pi.trip": [1e9, 30.0, 1e9]},
        record=["err.y"],
        seed=np.array([5, 6, 7]),
        bound=1e3,
    )
    # run 0 settles; run 1's discrete state turns NaN at its 30th sample (index 29)
    # and freezes it there; run 2 leaves the bound
    np.testing.assert_array_equal(b.stable, [True, False, False])
    assert b.diverged_at[1] == pytest.approx(29 * PERIOD, abs=1e-12)
    assert 0.0 < b.diverged_at[2] < 1.2
    assert all(np.all(np.isfinite(v)) for v in b.outputs.values())
    assert _deviation(a, b) <= 1e-12
    # the noise is the runs' own: another seed changes the answer
    c = sim.simulate(loop, 1.2, 1e-3, output_dt=6e-3, inputs={"r": 1.0}, seed=8, engine="hybrid")
    d = sim.simulate(loop, 1.2, 1e-3, output_dt=6e-3, inputs={"r": 1.0}, seed=9, engine="hybrid")
    assert np.max(np.abs(c.outputs["u"] - d.outputs["u"])) > 1e-3


def test_auto_runs_the_hybrid_and_threads_change_no_bit():
    loop, kw = _loop(), {"inputs": {"r": 1.0}, "seed": np.array([1, 2, 3])}
    serial = sim.simulate(loop, 0.4, 1e-3, **kw)
    assert serial.engine in ("c+numpy", "interpreter+numpy")
    threaded = sim.simulate(loop, 0.4, 1e-3, threads=2, engine="hybrid", **kw)
    for k in serial.outputs:
        np.testing.assert_array_equal(serial.outputs[k], threaded.outputs[k])


def test_hybrid_refuses_a_python_only_continuous_block():
    f = sim.Function(lambda u: 2.0 * u, inputs={"u": ()}, outputs={"y": ()}, name="f")
    loop = sim.Diagram([f], inputs={"u": "f.u"}, outputs={"y": "f.y"})
    assert not usable(flatten(loop))
    with pytest.raises(InputError, match=r"engine: .*no symbolic form for f"):
        sim.simulate(loop, 0.1, 1e-2, inputs={"u": 1.0}, engine="hybrid")
    with pytest.raises(InputError, match="'hybrid'"):
        sim.simulate(loop, 0.1, 1e-2, inputs={"u": 1.0}, engine="fast")


def test_hybrid_equals_numpy_on_the_vs_6dof_cell():
    from servocell.scenarios import vs_6dof

    p = vs_6dof.VS6DofSpec.from_mapping(dict(vs_6dof.VS_6DOF_PARAMS, horizon_s=0.3))
    env = vs_6dof._setup(p)
    diagram, kw = vs_6dof._simulation(p, env, vs_6dof._stage3(p, env))
    assert kw.pop("engine") == "hybrid"  # what the scenario runs
    a, b = _both(diagram, **kw)
    assert b.x.shape == (len(vs_6dof.LAWS), 31, 42)
    assert np.all(b.stable)
    assert np.ptp(b.outputs["q_link"], axis=1).max() > 1e-3  # the robot moved
    assert _deviation(a, b) <= 1e-9


def test_bound_calls_give_the_dm_calls_numbers():
    # the engine binds numpy memory (B, n) as CasADi's (n, B): the same numbers as
    # calling on DM copies of the transposes, for a mapped function, a (n, B g) input
    # passed as a non-contiguous (B, g, n) slice and an empty input
    a, u, e = ca.SX.sym("a", 3), ca.SX.sym("u", 2, 4), ca.SX.sym("e", 0)
    f = ca.Function("f", [a, u, e], [ca.vertcat(ca.sin(a) * ca.sum2(u)[0], ca.sum1(ca.sum2(u)))])
    B = 5
    rng = np.random.default_rng(0)
    A, U, E = rng.normal(size=(B, 3)), rng.normal(size=(B, 7, 2)), np.zeros((B, 0))
    mapped = _batch(f, B, 1)
    want = np.asarray(mapped(A.T, U[:, 2:6].reshape(B * 4, 2).T, E.T)).T
    got = _Bound(mapped)(np.empty((B, 4)), A, U[:, 2:6], E)
    assert got.tobytes() == want.tobytes()


def test_bound_places_a_structural_zero_and_refuses_a_wrong_out():
    # a buffer holds only the structural nonzeros: a result with a structural zero
    # is placed by casadi (DM call), and an out _Bound cannot fill in place is refused
    x = ca.SX.sym("x", 3)
    f = ca.Function("f", [x], [ca.vertcat(ca.SX(1, 1), 2 * x[1], 3 * x[2])])
    assert f.nnz_out(0) == 2
    got = _Bound(f)(np.full(3, -9.0), np.array([1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(got, [0.0, 4.0, 9.0])
    g = _Bound(ca.Function("g", [x], [2 * x]))
    for out in (np.zeros((3, 2))[:, 0], np.zeros(3, np.float32), np.zeros(4)):
        with pytest.raises(ValueError, match="out must be"):
            g(out, np.ones(3))
    with pytest.raises(ValueError, match="argument sizes"):
        g(np.zeros(3), np.ones(4))
