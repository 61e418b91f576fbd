"""Diagrams: the public contract against python-control, nesting, wiring errors."""

import control as ct
import numpy as np
import pytest

from servocell import sim
from servocell.errors import AlgebraicLoopError, InputError

TAU = 0.01


def contract_loop():
    """The loop of the public contract (issue "Blocks with ports ...")."""
    return sim.Diagram(
        [
            sim.Sum("+-", name="err"),
            sim.LTI(ct.tf([3 * TAU, 1], [TAU**3, 3 * TAU**2]), name="ctrl"),
            sim.LTI(ct.tf([1], [1, 0, 0]), name="plant"),
        ],
        connections=[("err.y", "ctrl.u"), ("ctrl.y", "plant.u"), ("plant.y", "err.in1")],
        inputs={"r": "err.in0"},
        outputs={"y": "plant.y"},
    )


def reference_loop():
    g = ct.tf([3 * TAU, 1], [TAU**3, 3 * TAU**2], inputs="e", outputs="v", name="ctrl")
    p = ct.tf([1], [1, 0, 0], inputs="v", outputs="y", name="plant")
    return ct.interconnect([g, p, ct.summing_junction(["r", "-y"], "e")], inputs="r", outputs="y")


@pytest.fixture(scope="module")
def steps():
    loop = contract_loop()
    fine = sim.simulate(loop, t_final=0.5, dt=1e-4, inputs={"r": 1.0})
    coarse = sim.simulate(loop, t_final=0.5, dt=2e-4, inputs={"r": 1.0})
    return fine, coarse


def test_contract_shapes(steps):
    fine, _ = steps
    assert fine.t.shape == (5001,)
    assert fine.outputs["y"].shape == (1, 5001)
    assert fine.stable.shape == (1,) and fine.stable.all()


def test_step_matches_interconnect_and_converges_at_fourth_order(steps):
    fine, coarse = steps
    ref = reference_loop()
    exact_fine = ct.step_response(ref, T=fine.t).outputs
    exact_coarse = ct.step_response(ref, T=coarse.t).outputs
    err_fine = np.max(np.abs(fine.outputs["y"][0] - exact_fine))
    err_coarse = np.max(np.abs(coarse.outputs["y"][0] - exact_coarse))
    assert err_fine <= 5e-9
    assert err_coarse / err_fine >= 12.0  # 16 for an exact fourth-order method


def test_linearized_loop_has_the_poles_and_transfer_function_of_interconnect():
    ref = reference_loop()
    lin = sim.linearize(contract_loop())
    # the designed T has a triple pole at -1/tau: eigenvalues of a defective matrix
    # are ill-conditioned, so compare the characteristic polynomial and the response
    np.testing.assert_allclose(np.poly(lin.A), np.poly(ref.A), rtol=1e-9)
    w = np.logspace(0, 4, 25)
    np.testing.assert_allclose(lin(1j * w).ravel(), ref(1j * w).ravel(), rtol=1e-9)
    np.testing.assert_allclose(lin.dcgain(), 1.0, rtol=1e-9)


def test_poles_of_a_loop_with_distinct_poles():
    g1, g2 = ct.tf([2.0, 1.0], [1.0, 3.0]), ct.tf([5.0], [1.0, 1.0, 0.0])
    loop = sim.Diagram(
        [sim.Sum("+-", name="e"), sim.LTI(g1, name="c"), sim.LTI(g2, name="p")],
        [("e.y", "c.u"), ("c.y", "p.u"), ("p.y", "e.in1")],
        inputs={"r": "e.in0"},
        outputs={"y": "p.y"},
    )
    ref = ct.feedback(g1 * g2, 1)
    got = np.sort_complex(sim.linearize(loop).poles())
    want = np.sort_complex(ref.poles())
    np.testing.assert_allclose(got, want, rtol=1e-9)


def test_nested_diagram_is_a_block_of_its_outer_loop():
    inner = sim.Diagram(
        [sim.Sum("+-", name="e"), sim.Gain(50.0, name="k"), sim.LTI(ct.tf([1], [1, 0]), name="p")],
        [("e.y", "k.u"), ("k.y", "p.u"), ("p.y", "e.in1")],
        inputs={"r": "e.in0"},
        outputs={"y": "p.y"},
        name="inner",
    )
    outer = sim.Diagram(
        [
            sim.Sum("+-", name="e"),
            sim.Gain(5.0, name="k"),
            sim.LTI(ct.tf([1], [1, 0]), name="i"),
            inner,
        ],
        [("e.y", "k.u"), ("k.y", "i.u"), ("i.y", "inner.r"), ("inner.y", "e.in1")],
        inputs={"r": "e.in0"},
        outputs={"y": "inner.y"},
    )
    flat = sim.flatten(outer)
    assert "inner.p" in flat.paths
    # 5/s around 50/(s + 50): the same algebra in python-control
    ref = ct.feedback(ct.tf([5], [1, 0]) * ct.tf([50], [1, 50]), 1)
    traj = sim.simulate(
        outer, 1.0, 2.5e-4, output_dt=1e-3, inputs={"r": 1.0}, record=["inner.k.y"]
    )
    exact = ct.step_response(ref, T=traj.t).outputs
    assert np.max(np.abs(traj.outputs["y"][0] - exact)) < 1e-9
    # an internal port of the nested loop, recorded by its path: k (r_inner - y)
    u_inner = traj.outputs["inner.k.y"][0]
    assert u_inner[0] == 0.0 and u_inner.shape == traj.t.shape
    lin = sim.linearize(outer)
    np.testing.assert_allclose(np.sort(lin.poles().real), np.sort(ref.poles().real), rtol=1e-9)


def test_algebraic_loop_is_refused_naming_the_cycle():
    with pytest.raises(AlgebraicLoopError) as err:
        sim.Diagram(
            [sim.Sum("+-", name="e"), sim.Gain(2.0, name="k")],
            [("e.y", "k.u"), ("k.y", "e.in1")],
            inputs={"r": "e.in0"},
            outputs={"y": "k.y"},
        )
    message = str(err.value)
    assert "e.y -> k.u" in message and "k.y -> e.in1" in message
    assert len(err.value.cycle) == 2


def test_a_loop_through_a_state_is_not_algebraic():
    # D = 0 in the LTI: its output depends on its state only
    loop = sim.Diagram(
        [sim.Sum("+-", name="e"), sim.LTI(ct.tf([1], [1, 1]), name="p")],
        [("e.y", "p.u"), ("p.y", "e.in1")],
        inputs={"r": "e.in0"},
        outputs={"y": "p.y"},
    )
    # the plant's output is computed first, then the error that feeds it back
    assert sim.flatten(loop).paths == ["p", "e"]
    assert loop.feedthrough == frozenset()


@pytest.mark.parametrize(
    ("blocks", "connections", "inputs", "field"),
    [
        ([sim.Gain(1.0, name="k")], [], {}, "k.u"),  # unconnected input
        ([sim.Gain(1.0, name="k")], [("k.y", "k.v")], {}, "connections"),  # no such port
        ([sim.Gain(1.0, name="k")], [("x.y", "k.u")], {}, "connections"),  # no such block
        ([sim.Gain(1.0, name="k")], [("k.y", "k.u")], {"r": "k.u"}, "inputs.r"),  # driven twice
        ([sim.Gain(1.0, name="k", shape=(2,))], [], {"r": ["k.u"]}, None),  # fine
        ([sim.Gain(1.0, name="k"), sim.Gain(1.0, name="k")], [], {}, "blocks"),
        (
            [sim.Gain(1.0, name="a"), sim.Gain(1.0, name="b", shape=(3,))],
            [("a.y", "b.u")],
            {"r": "a.u"},
            "connection a.y -> b.u",
        ),
    ],
)
def test_wiring_errors_name_the_port(blocks, connections, inputs, field):
    if field is None:
        sim.Diagram(blocks, connections, inputs=inputs)
        return
    with pytest.raises(InputError) as err:
        sim.Diagram(blocks, connections, inputs=inputs)
    assert field in str(err.value)


def test_draw_returns_a_figure_with_every_block():
    fig = sim.draw(contract_loop())
    texts = {t.get_text() for t in fig.axes[0].texts}
    assert {"err", "ctrl", "plant", "Sum", "LTI"} <= texts
    assert any("in1" in t for t in texts)  # the feedback connection is labelled


def test_with_outputs_renames_ports_and_keeps_or_drops_the_others():
    loop = sim.Diagram(
        [sim.Gain(2.0, name="a"), sim.Gain(3.0, name="b")],
        connections=[("a.y", "b.u")],
        inputs={"r": "a.u"},
        outputs={"y": "b.y", "mid": "a.y"},
    )
    kept = loop.with_outputs({"out": "y"})
    assert kept.output_map == {"mid": loop.output_map["mid"], "out": loop.output_map["y"]}
    only = loop.with_outputs({"out": "y"}, keep=False)
    assert only.output_map == {"out": loop.output_map["y"]}
    traj = sim.simulate(only, t_final=0.01, dt=1e-3, inputs={"r": [1.0, 2.0]})
    np.testing.assert_allclose(traj.outputs["out"][:, -1], [6.0, 12.0])
    assert loop.output_map.keys() == {"y", "mid"}  # the original is unchanged


def test_with_outputs_refuses_an_unknown_output_and_a_name_it_would_lose():
    loop = sim.Diagram(
        [sim.Gain(2.0, name="a")], inputs={"r": "a.u"}, outputs={"y": "a.y", "z": "a.y"}
    )
    with pytest.raises(InputError, match="an output of"):
        loop.with_outputs({"out": "missing"})
    with pytest.raises(InputError, match="a name no kept output has"):
        loop.with_outputs({"z": "y"})  # z is kept (not renamed): one of the two lost
    assert loop.with_outputs({"z": "y"}, keep=False).output_map == {"z": loop.output_map["y"]}
