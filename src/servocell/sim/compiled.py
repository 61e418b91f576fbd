"""Diagrams lowered to CasADi and compiled: the whole fixed-step run as native code.

:func:`lower` writes a flattened diagram's derivatives, discrete updates and
outputs as CasADi SX expressions of one run (every leaf block gives its
``sym_*`` form), and :func:`servocell.sim.whole_run.rk4_whole_run` turns them into
one function for the whole run: RK4 steps, sample instants, recorded outputs and
the freeze of a diverging run, with the same semantics as the numpy engine
(:mod:`servocell.sim.integrate`). Everything that varies between runs is an input
of that function, so one build serves a whole sweep:

- ``x0``, ``z0``: initial states;
- ``u``: the diagram's external inputs at every step instant and half step
  (evaluated in numpy beforehand, so a callable or a time series works as in the
  numpy engine), then the random blocks' draws;
- ``p``: every leaf parameter (``"plant.q0"``, ``"plant.mass_scale"``, ...).

:func:`build` compiles it with :func:`servocell.sim.codegen.compile_recipe` (C
code, the system compiler, an on-disk cache keyed by the run's recipe;
CasADi's interpreter when no compiler is found) and keeps the result for the
process, so a second simulation of the same diagram and grid costs no rebuild.
"""

from __future__ import annotations

import math
import os
import weakref
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from servocell.sim import engines
from servocell.sim.diagram import FlatDiagram
from servocell.sim.inputs import fill_inputs
from servocell.sim.whole_run import WholeRun, rk4_whole_run, whole_run_recipe

if TYPE_CHECKING:
    from servocell.sim.run import EngineBatch
    from servocell.sim.trajectory import Trajectory


@dataclass
class Layout:
    """Where each quantity sits in the compiled function's vectors.

    Attributes
    ----------
    inputs : dict of str to slice
        External inputs in ``u`` (one instant's rows).
    noise : dict of int to slice
        Random leaves' draws in ``u``.
    params : list of dict of str to slice
        Each leaf's parameters in ``p``, in evaluation order.
    outputs : dict of str to slice
        Reported ports in ``y``.
    nu, n_p : int
        Rows of one instant's ``u``, and of ``p``.
    """

    inputs: dict[str, slice]
    noise: dict[int, slice]
    params: list[dict[str, slice]]
    outputs: dict[str, slice]
    nu: int
    n_p: int


def symbolic(flat: FlatDiagram) -> bool:
    """True when every leaf of ``flat`` has a symbolic form."""
    return all(leaf.block.symbolic for leaf in flat.leaves)


def diagram_layout(flat: FlatDiagram, report: dict[str, tuple[int, str]]) -> Layout:
    k = 0
    inputs = {}
    for name, port in flat.inputs.items():
        inputs[name] = slice(k, k + port.size)
        k += port.size
    noise = {}
    for i, leaf in enumerate(flat.leaves):
        if leaf.block.noise_shape is not None:
            size = int(np.prod(leaf.block.noise_shape, dtype=int))
            noise[i] = slice(k, k + size)
            k += size
    nu = k
    k = 0
    params = []
    for leaf in flat.leaves:
        own = {}
        for name, value in leaf.block.params.items():
            own[name] = slice(k, k + value.size)
            k += value.size
        params.append(own)
    n_p = k
    k = 0
    outputs = {}
    for name, (i, port) in report.items():
        size = flat.leaves[i].block.outputs[port].size
        outputs[name] = slice(k, k + size)
        k += size
    return Layout(inputs, noise, params, outputs, nu, n_p)


class Lowering:
    """The flat diagram's signals as SX expressions of (t, x, z, u, p)."""

    def __init__(self, flat: FlatDiagram, layout: Layout, steps: dict[int, int], dt: float):
        self.flat, self.layout, self.steps, self.dt = flat, layout, steps, dt
        # one rate: every discrete leaf samples at every update
        self.one_rate = len(set(steps.values())) <= 1

    def _p(self, i: int, p, u):
        out = {k: p[s] for k, s in self.layout.params[i].items()}
        if i in self.layout.noise:
            out["noise"] = u[self.layout.noise[i]]
        return out

    def _signal(self, outs, u, src):
        if src[0] == "ext":
            return u[self.layout.inputs[src[1]]]
        return outs[src[1]][src[2]]

    def outputs(self, t, x, z, u, p, sampling: bool):
        """Every leaf's outputs; ``sampling``: at a sample instant (fresh discrete outputs)."""
        outs: list[dict] = []
        hits = {}
        for i, leaf in enumerate(self.flat.leaves):
            b = leaf.block
            xs, zs = x[leaf.x.start : leaf.x.stop], z[leaf.z.start : leaf.z.start + b.nz]
            held = {k: z[s.start : s.stop] for k, s in leaf.held.items()}
            if b.period is not None and not sampling:
                outs.append(held)
                continue
            u_ft = {k: self._signal(outs, u, leaf.sources[k]) for k in b.feedthrough}
            fresh = {
                k: ca.reshape(ca.SX(v), -1, 1)
                for k, v in b.sym_output(t, xs, zs, u_ft, self._p(i, p, u)).items()
            }
            if b.period is None:
                outs.append(fresh)
                continue
            hit = self._hit(i, t)
            hits[i] = hit
            outs.append(
                fresh if hit is None else {k: ca.if_else(hit, fresh[k], held[k]) for k in fresh}
            )
        return outs, hits

    def _hit(self, i: int, t):
        if self.one_rate:
            return None  # always, at an update
        k = ca.floor(t / self.dt + 0.5)
        return ca.fmod(k, self.steps[i]) == 0

    def derivative(self, t, x, z, u, p):
        outs, _ = self.outputs(t, x, z, u, p, sampling=False)
        parts = []
        for i, leaf in enumerate(self.flat.leaves):
            b = leaf.block
            if not b.nx:
                continue
            u_all = {k: self._signal(outs, u, s) for k, s in leaf.sources.items()}
            zs = z[leaf.z.start : leaf.z.start + b.nz]
            d = b.sym_derivative(t, x[leaf.x.start : leaf.x.stop], zs, u_all, self._p(i, p, u))
            parts.append(ca.reshape(ca.SX(d), -1, 1))
        return ca.vertcat(*parts) if parts else ca.SX(0, 1)

    def update(self, t, x, z, u, p):
        outs, hits = self.outputs(t, x, z, u, p, sampling=True)
        new = [z[k] for k in range(z.shape[0])]
        for i, leaf in enumerate(self.flat.leaves):
            b = leaf.block
            if b.period is None:
                continue
            hit = hits[i]
            start = leaf.z.start
            if b.nz:
                u_all = {k: self._signal(outs, u, s) for k, s in leaf.sources.items()}
                zs = z[start : start + b.nz]
                zn = ca.reshape(
                    ca.SX(
                        b.sym_update(t, x[leaf.x.start : leaf.x.stop], zs, u_all, self._p(i, p, u))
                    ),
                    -1,
                    1,
                )
                if hit is not None:
                    zn = ca.if_else(hit, zn, zs)
                for j in range(b.nz):
                    new[start + j] = zn[j]
            for name, s in leaf.held.items():
                v = outs[i][name]  # fresh when hit, else the held value
                for j in range(s.stop - s.start):
                    new[s.start + j] = v[j]
        return ca.vertcat(*new) if new else ca.SX(0, 1)

    def report(self, t, x, z, u, p, report):
        outs, _ = self.outputs(t, x, z, u, p, sampling=False)
        ys = [ca.reshape(outs[i][port], -1, 1) for i, port in report.values()]
        return ca.vertcat(*ys) if ys else ca.SX(0, 1)


def _step_functions(flat, report, steps, dt, n_steps, every, bound):
    """The layout and :func:`rk4_whole_run`'s arguments (one step's SX functions, the grid)."""
    layout = diagram_layout(flat, report)
    low = Lowering(flat, layout, steps, dt)
    t = ca.SX.sym("t")
    x, z = ca.SX.sym("x", flat.nx), ca.SX.sym("z", flat.nz)
    u, p = ca.SX.sym("u", layout.nu), ca.SX.sym("p", layout.n_p)
    sampled = bool(steps)
    args = [t, x, z, u, p] if sampled else [t, x, u, p]
    names = ["t", "x", "z", "u", "p"] if sampled else ["t", "x", "u", "p"]
    zz = z if sampled else ca.SX(0, 1)
    f = ca.Function("f", args, [low.derivative(t, x, zz, u, p)], names, ["xdot"])
    out = ca.Function("out", args, [low.report(t, x, zz, u, p, report)], names, ["y"])
    kw = {}
    if sampled:
        kw["update"] = ca.Function("update", args, [low.update(t, x, z, u, p)], names, ["z_next"])
        kw["period_steps"] = math.gcd(*steps.values())
    kw.update(every=every, output=out, bound=bound, midpoint=True, name=_RUN_NAME)
    return layout, (f, dt, n_steps), kw


_RUN_NAME = "servocell_run"


def lower(
    flat: FlatDiagram,
    report: dict[str, tuple[int, str]],
    steps: dict[int, int],
    dt: float,
    n_steps: int,
    every: int,
    bound: float,
) -> tuple[WholeRun, Layout]:
    """The whole run of ``flat`` as one CasADi function (see the module docstring)."""
    layout, args, kw = _step_functions(flat, report, steps, dt, n_steps, every, bound)
    return rk4_whole_run(*args, **kw), layout


_BUILT: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _build_key(batch: EngineBatch) -> tuple:
    """What decides the build besides the diagram: the grid, what is reported, and
    where (and with which compilers) it is built."""
    from servocell.sim.codegen import cache_dir

    env = tuple(os.environ.get(k) for k in ("CC", "CXX", "PATH"))
    where = (str(cache_dir()), *env)
    return (batch.dt, batch.n_steps, batch.every, batch.bound, tuple(batch.report.items()), where)


def build(batch: EngineBatch):
    """``batch``'s diagram lowered and compiled (cached per diagram object and grid).

    What decides the build is the plan's diagram, grid (``dt``, ``n_steps``,
    ``every``), recorded outputs and bound; its inputs, parameters and initial states
    are the build's arguments, so another batch of the same diagram and grid reuses it.

    The on-disk cache is keyed by the run's recipe
    (:func:`servocell.sim.whole_run.whole_run_recipe`: the one-step functions, the
    grid, the construction), so a warm cache loads the library without building the
    whole run's expression graph (~1.5 s per 1000 records); only a miss builds it.

    Returns
    -------
    (WholeRun, Layout, servocell.sim.codegen.CompiledFunction)
    """
    from servocell.sim.codegen import compile_recipe

    flat, report, steps, dt = batch.flat, batch.report, batch.steps, batch.dt
    n_steps, every, bound = batch.n_steps, batch.every, batch.bound
    key = _build_key(batch)
    per_diagram = _BUILT.setdefault(batch.diagram, {})
    if key not in per_diagram:
        layout, args, kw = _step_functions(flat, report, steps, dt, n_steps, every, bound)
        made: list[WholeRun] = []

        def make() -> ca.Function:
            made.append(rk4_whole_run(*args, **kw))
            return made[0].function

        compiled = compile_recipe(whole_run_recipe(*args, **kw), _RUN_NAME, make)
        run = made[0] if made else rk4_whole_run(*args, function=compiled.function, **kw)
        # the recipe's arguments kept for the lane builds of the same run
        per_diagram[key] = (run, layout, compiled, (args, kw), {})
    return per_diagram[key][:3]


def build_lanes(batch: EngineBatch, lanes: int, math: str, build: bool = True):
    """The ``lanes``-wide build of ``batch``'s run (:mod:`servocell.sim.lanes`), or None.

    Kept beside :func:`build`'s (call that first), per width and math; None when the
    lane build is not possible here (no C++ compiler, a failed build: one warning) or,
    with ``build=False``, not in the cache; the scalar build then runs the batch.
    """
    from servocell.sim.lanes import compile_lanes

    *_, (args, kw), lane_builds = _BUILT[batch.diagram][_build_key(batch)]
    if (lanes, math) not in lane_builds:
        made = compile_lanes(
            whole_run_recipe(*args, **kw),
            _RUN_NAME,
            lambda: rk4_whole_run(*args, **kw).function,
            lanes,
            math,
            build=build,
        )
        if made is None and not build:
            return None  # not in the cache: a bigger batch may still build it
        lane_builds[lanes, math] = made
    return lane_builds[lanes, math]


def _forward_fill(y: np.ndarray) -> np.ndarray:
    """Non-finite entries replaced by the last finite value of their run (0 before any).

    The numpy engine does the same to the outputs of a frozen run, so no NaN leaves
    the simulator from either engine.
    """
    bad = ~np.isfinite(y)
    if not bad.any():
        return y
    y = y.copy()
    for k in range(y.shape[1]):
        if k == 0:
            y[:, 0][bad[:, 0]] = 0.0
        else:
            row = y[:, k]
            row[bad[:, k]] = y[:, k - 1][bad[:, k]]
    return y


def step_inputs(in_fns, layout: Layout, B: int, n_steps: int, dt: float, noise=None, steps=None):
    """The inputs ``u`` on the step grid, ``(B, n_steps + 1, 2 nu)``.

    Each step column holds ``[u(t_k); u(t_k + dt/2)]``: the stage instants of RK4,
    computed as the numpy engine computes them (``t + 0.5 dt``), each input
    evaluated on all of them at once (:func:`servocell.sim.inputs.fill_inputs`);
    then the random leaves' draws (``noise``, by leaf) at their sample columns, when
    given.
    """
    grid = np.arange(n_steps + 1) * dt
    U = np.zeros((B, n_steps + 1, 2 * layout.nu))
    nu = layout.nu
    fill_inputs(in_fns, layout.inputs, [(U[:, :, :nu], grid), (U[:, :, nu:], grid + 0.5 * dt)])
    for i, s in layout.noise.items():
        draws = noise[i].reshape(B, noise[i].shape[1], -1)  # (B, samples, size)
        k = steps[i]
        cols = np.arange(0, n_steps + 1, k)
        for half in (0, layout.nu):
            U[:, cols, s.start + half : s.stop + half] = draws[:, : cols.size]
    return U


def param_matrix(per_leaf, layout: Layout, B: int) -> np.ndarray:
    """Every leaf parameter of every run, ``(B, n_p)``, in :attr:`Layout.params` order."""
    P = np.zeros((B, layout.n_p))
    for i, own in enumerate(layout.params):
        for name, s in own.items():
            P[:, s] = np.broadcast_to(
                per_leaf[i][name].reshape(per_leaf[i][name].shape[0], -1), (B, s.stop - s.start)
            )
    return P


def _on_threads(whole: WholeRun, path, x0, z0, U, P, threads: int) -> dict:
    """:meth:`WholeRun.evaluate`'s result, the runs shared among ``threads`` threads.

    Through the library ``path`` with ``ctypes`` (:mod:`servocell.sim.native`), which
    releases the GIL per call; a CasADi thread ``map`` of the whole run would take
    about as long to build as a 300-run batch takes to run. Single-run layouts as in
    ``evaluate``: column-major ``(n, m)`` is C-order ``(m, n)``. A lane build of the
    run evaluates its lanes' runs per call, the same layouts.
    """
    from servocell.sim.native import native_function

    f = native_function(str(path), _RUN_NAME)
    B, K = x0.shape[0], len(whole.t)
    args = [np.ascontiguousarray(a, dtype=float).reshape(B, -1) for a in (x0, z0, U, P)]
    res = {
        "x": np.empty((B, K, f.out_sizes[0] // K)),
        "z": np.empty((B, K, whole.nz)),
        "y": np.empty((B, K, whole.ny)),
        "stable": np.empty(B),
        "diverged_at": np.empty(B),
    }
    f.evaluate_runs(args, [r.reshape(B, -1) for r in res.values()], threads)
    res["stable"] = res["stable"] > 0.5
    return {"t": whole.t.copy(), **res}


def native_trajectory(
    batch: EngineBatch,
    layout: Layout,
    y: np.ndarray,
    t: np.ndarray,
    x: np.ndarray,
    stable: np.ndarray,
    diverged_at: np.ndarray,
    *,
    time_major: bool,
) -> Trajectory:
    """The :class:`~servocell.sim.trajectory.Trajectory` of a native engine's run of ``batch``.

    Each recorded output is cut from the output rows ``y`` ((B, K, rows), or (K, B,
    rows) when ``time_major``) and given its port's shape: (B, K, *shape).
    """
    from servocell.sim.trajectory import Trajectory

    flat = batch.flat
    outputs = {}
    for name, s in layout.outputs.items():
        i, port = batch.report[name]
        shape = flat.leaves[i].block.outputs[port].shape
        rows = y[:, :, s].reshape(*y.shape[:2], *shape)
        outputs[name] = rows.swapaxes(0, 1) if time_major else rows
    return Trajectory(
        t=t,
        x=x,
        outputs=outputs,
        stable=stable,
        diverged_at=diverged_at,
        mode="sampled" if batch.steps else "continuous",
        dt=batch.dt,
        blocks={leaf.path: leaf.x for leaf in flat.leaves if leaf.block.nx},
        seeds=batch.seeds,
    )


def run(batch: EngineBatch) -> Trajectory:
    """Simulate ``batch`` compiled (called by :func:`servocell.sim.simulate`)."""
    flat, dt, threads = batch.flat, batch.dt, batch.threads
    whole, layout, compiled = build(batch)
    x0 = batch.x0
    B = x0.shape[0]
    U = step_inputs(batch.in_fns, layout, B, batch.n_steps, dt, batch.noise, batch.steps)
    P = param_matrix(batch.per_leaf, layout, B)
    z0 = np.zeros((B, flat.nz))
    lane = None
    if B > 1 and compiled.engine == "c":
        from servocell.sim import lanes as lane_mod

        lanes = lane_mod.lane_width()
        # a missing build is compiled when asked for or when the batch pays for it
        worth = lane_mod.lane_requested() or B * batch.n_steps >= lane_mod.AUTO_BUILD_RUN_STEPS
        # fewer runs than lanes: the padded lanes would cost about what they save
        if 1 < lanes <= B:
            lane = build_lanes(batch, lanes, lane_mod.lane_math(), build=worth)
    if lane is not None:
        res = _on_threads(whole, lane.path, x0, z0, U, P, threads)
    elif threads > 1 and B > 1 and compiled.engine == "c":
        res = _on_threads(whole, compiled.path, x0, z0, U, P, threads)
    else:
        res = whole.evaluate(
            x0,
            u=U,
            p=P,
            z0=z0,
            function=compiled.function,
            parallelization="thread" if threads > 1 and B > 1 else "serial",
            threads=threads,
        )
    y = _forward_fill(res["y"])
    traj = native_trajectory(
        batch, layout, y, res["t"], res["x"], res["stable"], res["diverged_at"], time_major=False
    )
    traj.engine = compiled.engine
    traj.build = {
        "cache_hit": compiled.cache_hit,
        "compile_s": compiled.compile_s,
        "load_s": compiled.load_s,
        "key": compiled.key,
        "lanes": lane.lanes if lane is not None else 1,
        "lane_math": lane.math if lane is not None else None,
        "lane_key": lane.key if lane is not None else None,
        "lane_compile_s": lane.compile_s if lane is not None else 0.0,
    }
    engines.note(compiled.engine)
    return traj
