"""Linearize a diagram at an operating point to a ``control.StateSpace``."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import control as ct
import numpy as np

from servocell.errors import InputError
from servocell.sim.block import Block
from servocell.sim.diagram import as_diagram, flatten
from servocell.sim.run import BatchRun, bind, initial_states


def linearize(
    system: Block,
    *,
    x0: np.ndarray | Mapping[str, Any] | None = None,
    u0: Mapping[str, Any] | None = None,
    params: Mapping[str, Any] | None = None,
    t: float = 0.0,
    step: float | None = None,
) -> ct.StateSpace:
    """The Jacobians of a continuous diagram at ``(x0, u0)`` as a state-space system.

    ``dx = A dx + B du``, ``dy = C dx + D du`` for the deviations from the operating
    point, by central differences (exact up to rounding for linear diagrams). Inputs
    and outputs are the diagram's ports, flattened entry by entry in their order
    (``"q[0]"``, ... for vectors); states are named ``"block.x[i]"``.

    Parameters
    ----------
    system : Block
        A diagram without discrete blocks.
    x0 : (nx,) ndarray or dict, optional
        Operating point states (as in :func:`servocell.sim.simulate`; default: each
        block's initial state).
    u0 : dict of str to array_like, optional
        Operating point inputs (default zeros).
    params : dict, optional
        Parameter values (one run).
    t : float
        Time of the operating point, s (for time-varying blocks).
    step : float, optional
        Relative difference step (default ``eps ** (1/3)``).
    """
    diagram = as_diagram(system)
    flat = flatten(diagram)
    if any(leaf.block.period for leaf in flat.leaves):
        raise InputError("system", "a continuous diagram (no discrete blocks)", "discrete blocks")
    per_leaf, x0_given, sizes = bind(flat, params, x0)
    if any(b != 1 for b in sizes.values()):
        raise InputError("params", "one operating point (no batch)", sizes)
    x_op = initial_states(flat, per_leaf, x0_given, 1)[0]
    u0 = dict(u0 or {})
    unknown = set(u0) - set(flat.inputs)
    if unknown:
        raise InputError(
            "u0", f"input ports of the diagram ({sorted(flat.inputs)})", sorted(unknown)
        )
    in_names, in_slices, u_op = [], {}, []
    k = 0
    for name, port in flat.inputs.items():
        v = np.broadcast_to(np.asarray(u0.get(name, 0.0), dtype=float), port.shape).ravel()
        in_slices[name] = slice(k, k + v.size)
        in_names += [name] if port.shape == () else [f"{name}[{i}]" for i in range(v.size)]
        u_op.append(v)
        k += v.size
    u_op = np.concatenate(u_op) if u_op else np.zeros(0)
    n, m = flat.nx, u_op.size
    current = {"u": u_op[None]}

    def make(name):
        shape = flat.inputs[name].shape
        return lambda tt: current["u"][:, in_slices[name]].reshape(-1, *shape)

    run = BatchRun(flat, {k: make(k) for k in flat.inputs}, per_leaf, {}, {}, 1.0, 1, flat.outputs)
    out_names, out_sizes = [], []
    for name, (i, port) in flat.outputs.items():
        shape = flat.leaves[i].block.outputs[port].shape
        size = int(np.prod(shape, dtype=int))
        out_names += [name] if shape == () else [f"{name}[{j}]" for j in range(size)]
        out_sizes.append(size)

    def f(xv: np.ndarray, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # all perturbations as one batch: rows are independent runs
        current["u"] = uv
        dx = run.derivatives(t, xv)
        ys = run.outputs(t, xv)
        y = np.concatenate([ys[k].reshape(xv.shape[0], -1) for k in flat.outputs], axis=1)
        return dx, y

    rel = np.finfo(float).eps ** (1 / 3) if step is None else float(step)
    hx = rel * np.maximum(1.0, np.abs(x_op))
    hu = rel * np.maximum(1.0, np.abs(u_op))
    X = np.repeat(x_op[None], 2 * (n + m), axis=0)
    U = np.repeat(u_op[None], 2 * (n + m), axis=0)
    for j in range(n):
        X[2 * j, j] += hx[j]
        X[2 * j + 1, j] -= hx[j]
    for j in range(m):
        U[2 * (n + j), j] += hu[j]
        U[2 * (n + j) + 1, j] -= hu[j]
    dx, y = f(X, U)
    h = np.concatenate([hx, hu])
    jac_f = ((dx[0::2] - dx[1::2]) / (2 * h[:, None])).T
    jac_g = ((y[0::2] - y[1::2]) / (2 * h[:, None])).T
    states = [f"{leaf.path}.x[{i}]" for leaf in flat.leaves for i in range(leaf.block.nx)]
    return ct.ss(
        jac_f[:, :n],
        jac_f[:, n:],
        jac_g[:, :n],
        jac_g[:, n:],
        inputs=in_names,
        outputs=out_names,
        states=states,
    )
