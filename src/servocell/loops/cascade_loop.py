"""The paper's cascade as a diagram: outer controller, inner loop, measurement.

Every loop of the paper (Figures 8, 10, 12-15, 20-22) and of the 6-DOF cell has one
shape::

    target ─►(+)─ e ─► outer ─┬─(+)─ q_R ─► inner ─── q ──┬──► outputs
              ▲−              │  ▲                        │
              │        feedforward (optional)             │
              └──── y ◄─── measurement ◄──────────────────┘

:func:`cascade` wires it from blocks (each may itself be a diagram: the inner loop
can be the designed ``T_in`` as one ``sim.LTI`` or the real joint loops of
``loops.joint.inner_joint_loop`` on the robot plant; the measurement a camera
model, an averaging camera, the HIL image path or a stereo pose estimate). Port
conventions:

- ``inner``: input ``q_R``, output ``q`` (scalar or vector, rad);
- ``measurement``: input ``q`` (and any other input named like an output of
  ``inner``, wired from it, e.g. ``q_rate``); output ``y`` (compared with the target by the
  cascade) or ``e`` (the error itself, when the measurement already expresses it
  in the outer loop's coordinates, e.g. through an image Jacobian);
- ``outer``: input ``u`` (the error), output ``y`` (its part of ``q_R``), as
  ``sim.LTI`` has; any other input of ``outer`` is wired from the measurement
  output of that name (a state estimate a feedback-linearizing law needs);
- ``feedforward`` (optional): output ``y`` added to the outer output; a
  two-degree-of-freedom feedforward may also read the measurement: its inputs are
  driven by the measurement's outputs of the same name (or ``q``, the inner
  loop's), and measurement inputs named after a feedforward output by it (e.g.
  the model's prediction the measurement compares with); measurement inputs named
  after an inner-loop output (other than ``q``) are driven by it;
- ``target`` (optional): a source block with output ``y``; without it the target
  is the diagram's input ``target``.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from servocell.errors import InputError
from servocell.sim.block import Block
from servocell.sim.diagram import Diagram
from servocell.sim.library import Constant, Sum


def _needs(block: Block, role: str, inputs: tuple[str, ...], outputs: tuple[str, ...]) -> None:
    for port in inputs:
        if port not in block.inputs:
            raise InputError(f"{role}", f"a block with input port {port!r}", block)
    for port in outputs:
        if port not in block.outputs:
            raise InputError(f"{role}", f"a block with output port {port!r}", block)


def cascade(
    inner: Block,
    outer: Block,
    measurement: Block,
    *,
    feedforward: Block | None = None,
    target: Block | None = None,
    name: str = "cascade",
) -> Diagram:
    """The cascade of ``outer`` around ``inner``, closed through ``measurement``.

    Parameters
    ----------
    inner, outer, measurement : Block
        See the module docstring for their ports. Their names must differ and not
        be ``err``, ``ref`` (used by the cascade).
    feedforward : Block, optional
        Added to the outer controller's output to form ``q_R``.
    target : Block, optional
        Source of the target (output ``y``); else the diagram input ``target``.
    name : str

    Returns
    -------
    Diagram
        Outputs ``q`` (the inner loop's), ``q_R``, ``e`` (the outer loop's error),
        ``y`` (the measurement, when it has one) and every other output of
        ``inner``, ``measurement`` and ``feedforward`` (but its ``y``) under
        ``<block>_<port>``; inputs the
        ``target`` (when not given as a block) and any unconnected input of the
        measurement (e.g. a disturbance) under its own name.
    """
    _needs(inner, "inner", ("q_R",), ("q",))
    _needs(outer, "outer", ("u",), ("y",))
    _needs(measurement, "measurement", ("q",), ())
    from_inner = [k for k in measurement.inputs if k != "q" and k in inner.outputs]
    from_measurement = [k for k in outer.inputs if k != "u"]
    _needs(measurement, "measurement", (), tuple(from_measurement))
    has_y = "y" in measurement.outputs
    if not has_y and "e" not in measurement.outputs:
        raise InputError("measurement", "a block with output port 'y' or 'e'", measurement)
    blocks: list[Block] = [inner, outer, measurement]
    wires = [(f"{inner.name}.q", f"{measurement.name}.q")]
    wires += [(f"{inner.name}.{k}", f"{measurement.name}.{k}") for k in from_inner]
    wires += [(f"{measurement.name}.{k}", f"{outer.name}.{k}") for k in from_measurement]
    inputs: dict[str, str | list[str]] = {}
    outputs = {"q": f"{inner.name}.q"}
    if has_y:
        blocks.append(Sum("+-", name="err", shape=measurement.outputs["y"].shape))
        wires += [(f"{measurement.name}.y", "err.in1"), ("err.y", f"{outer.name}.u")]
        if target is not None:
            blocks.append(target)
            wires.append((f"{target.name}.y", "err.in0"))
        else:
            inputs["target"] = "err.in0"
        outputs |= {"e": "err.y", "y": f"{measurement.name}.y"}
    else:
        wires.append((f"{measurement.name}.e", f"{outer.name}.u"))
        outputs["e"] = f"{measurement.name}.e"
    if feedforward is not None:
        for port in feedforward.inputs:
            if port not in measurement.outputs and port != "q":
                raise InputError(
                    "feedforward", "inputs named after measurement outputs or 'q'", port
                )
            src = measurement.name if port in measurement.outputs else inner.name
            wires.append((f"{src}.{port}", f"{feedforward.name}.{port}"))
        blocks += [feedforward, Sum("++", name="ref", shape=inner.inputs["q_R"].shape)]
        wires += [
            (f"{feedforward.name}.y", "ref.in0"),
            (f"{outer.name}.y", "ref.in1"),
            ("ref.y", f"{inner.name}.q_R"),
        ]
        outputs["q_R"] = "ref.y"
    else:
        wires.append((f"{outer.name}.y", f"{inner.name}.q_R"))
        outputs["q_R"] = f"{outer.name}.y"
    for block in (inner, measurement, feedforward):
        for port in block.outputs if block is not None else ():
            ref = f"{block.name}.{port}"
            if ref not in outputs.values() and not (block is feedforward and port == "y"):
                outputs[f"{block.name}_{port}"] = ref
    for port in measurement.inputs:
        if feedforward is not None and port in feedforward.outputs and port != "y":
            wires.append((f"{feedforward.name}.{port}", f"{measurement.name}.{port}"))
        elif port != "q" and port not in from_inner:
            inputs[port] = f"{measurement.name}.{port}"
    return Diagram(blocks, wires, inputs=inputs, outputs=outputs, name=name)


def camera_loop(
    outer: Block,
    camera: Block,
    target,
    *,
    tau_in_s: float,
    inner: Block | None = None,
    rate: bool = False,
    name: str,
    outputs: Mapping[str, str],
    joint_speed: bool = False,
) -> Diagram:
    """A SISO camera loop: :func:`cascade` with a per-run target and renamed outputs.

    What every single-joint camera loop of the paper is (Figures 12-15, classical
    IBVS, the HIL image path): ``outer`` around the inner loop, closed through the
    ``camera``, compared with the constant target ``u*``.

    Parameters
    ----------
    outer, camera : Block
        The outer controller and the measurement (ports as :func:`cascade`).
    target : (B,) array_like
        ``u*`` of each run, image units (a per-run ``Constant`` named ``target``).
    tau_in_s : float
        Time constant of the designed inner loop ``T_in``, s (when ``inner`` is None).
    inner : Block, optional
        Another inner loop (ports ``q_R -> q``); default :func:`designed_inner_loop`.
    rate : bool
        The default inner loop with its rate ``q_rate`` (rad/s).
    name : str
    outputs : mapping of str to str
        Extra names of the cascade's outputs, new -> existing
        (:meth:`~servocell.sim.diagram.Diagram.with_outputs`).
    joint_speed : bool
        Also name the inner loop's rate ``inner_q_rate`` (rad/s) ``joint_speed``,
        when the inner loop has one.
    """
    c = cascade(
        inner if inner is not None else designed_inner_loop(tau_in_s, rate=rate),
        outer,
        camera,
        target=Constant(target, name="target", per_run=True),
        name=name,
    )
    if joint_speed and "inner_q_rate" in c.output_map:
        outputs = {**outputs, "joint_speed": "inner_q_rate"}
    return c.with_outputs(outputs)


def renamed(
    block: Block,
    inputs: dict[str, str],
    outputs: dict[str, str],
    *,
    name: str,
) -> Diagram:
    """``block`` behind new port names: ``inputs`` / ``outputs`` map new -> own port.

    E.g. a ``sim.LTI`` (``u -> y``) as an inner loop (``q_R -> q``).
    """
    return Diagram(
        [block],
        inputs={k: f"{block.name}.{v}" for k, v in inputs.items()},
        outputs={k: f"{block.name}.{v}" for k, v in outputs.items()},
        name=name,
    )


def designed_inner_loop(
    tau_in_s: float, n: int | None = None, *, rate: bool = False, name: str = "inner"
) -> Diagram:
    """The designed joint loop ``T_in = (3 tau s + 1)/(tau s + 1)^3`` (Eq. 42) as an inner loop.

    The paper's Sections 6-7 take the feedback-linearized Youla joint loop as its
    design ``T_in``; ``n`` joints (vector ports) or one (scalar, ``n=None``).
    Ports ``q_R`` -> ``q``, rad; with ``rate`` also ``q_rate`` (``dq/dt``, rad/s:
    ``T_in`` has relative degree 2, so ``C B = 0`` and ``dq/dt = C A x`` exactly, in
    the same realization).
    """
    from servocell.control import youla
    from servocell.loops.joint import per_joint
    from servocell.sim.library import LTI, Function, realize

    t_in = youla.inner_loop(tau_in_s)
    system = t_in if n is None else per_joint(t_in, n)
    if not rate:
        return renamed(LTI(system, name="t_in"), {"q_R": "u"}, {"q": "y"}, name=name)
    A, B, C, _ = realize(system)
    k = C.shape[0]
    lti = LTI.from_matrices(
        A, B, np.vstack([C, C @ A]), np.zeros((2 * k, B.shape[1])), name="t_in"
    )
    shape = () if n is None else (n,)

    def split(y, xp):
        return {
            "q": xp.entry(y, 0) if n is None else xp.part(y, 0, k),
            "q_rate": xp.entry(y, k) if n is None else xp.part(y, k),
        }

    parts = Function(
        split,
        xp=True,
        inputs={"y": (2 * k,)},
        outputs={"q": shape, "q_rate": shape},
        units={"q": "rad", "q_rate": "rad/s"},
        name="parts",
    )
    return Diagram(
        [lti, parts],
        [("t_in.y", "parts.y")],
        inputs={"q_R": "t_in.u"},
        outputs={"q": "parts.q", "q_rate": "parts.q_rate"},
        name=name,
    )
