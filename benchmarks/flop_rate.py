"""Benchmark ``flop_rate``: this machine's scalar arithmetic rate, and the RK4 limit it sets.

Two figures of the CPU, measured in C built by the project's compiler
(:func:`servocell.sim.codegen.find_compiler`, the compiled engine's own flags plus
no vectorization, so every operation is a scalar one as in the generated code),
or in numpy when there is no compiler (then a far lower bound, recorded as such):

- ``flops_per_s``: independent scalar multiply-adds (12 chains ``a = a m + c``, two
  operations each; no FMA, as the engine builds with ``-ffp-contract=off``);
- ``sincos_pair_s``: one ``sin`` and one ``cos`` of the same argument (the C
  library's, as the generated code calls them).

And the work of one compiled RK4 step of the IRB 4600 joint loop (the
``inner_loop_6dof`` diagram): the CasADi instructions of the step function the
compiled engine runs (``Function.instruction_id``), by kind. ``step_flops`` counts
the arithmetic (add, sub, mul, div, square, twice, neg, inv); ``sin``/``cos`` and the
divergence checks (comparisons, ``fabs``, ``if_else``) are counted apart.

The limit of fixed RK4 on this machine is then ``1 / (steps per simulated second x
(step_flops / flops_per_cpu_s + sincos pairs x sincos_pair_cpu_s))``: the
real-time factor if the step did nothing but its arithmetic at the measured rate
(per CPU second: the cores are shared; wall-clock rates are recorded beside).
``benchmarks/run.py`` puts the ratio of ``inner_loop_6dof.rk4_real_time_factor`` to
it beside that benchmark's figures.
"""

from __future__ import annotations

import collections
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

CHAINS = 12  # the C source's ALL() list
MADD_ITERATIONS = 50_000_000  # 1.2e9 flops: ~0.1 s at 10 Gflop/s
SINCOS_ITERATIONS = 5_000_000
STEP_DT_S = 5e-4  # the inner_loop benchmarks' step; the step's operations do not depend on it
ARITHMETIC = ("OP_ADD", "OP_SUB", "OP_MUL", "OP_DIV", "OP_SQ", "OP_TWICE", "OP_NEG", "OP_INV")

_C_SOURCE = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static double clock_s(clockid_t id) {
    struct timespec t;
    clock_gettime(id, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}
/* wall clock and this process's CPU time (the machine is shared: the CPU time is
   what the operations took when they ran) */
#define now() clock_s(CLOCK_MONOTONIC)
#define cpu() clock_s(CLOCK_PROCESS_CPUTIME_ID)

int main(int argc, char **argv) {
    long n = atol(argv[1]), n_trig = atol(argv[2]);
    /* values known only at run time: nothing folds at compile time */
    volatile double seed = 1.0;
    double m = seed * 0.9999999, c = seed * 1e-9;
    /* 12 independent multiply-add chains, all in registers (with m and c, 14 of the
       16 xmm registers; 16 chains spill three to the stack, whose reloads then set
       the pace): the rate, not one chain's latency */
#define CHAIN(k) double a##k = seed + 0.01 * k;
#define STEP(k) a##k = a##k * m + c;
#define ALL(X) X(0) X(1) X(2) X(3) X(4) X(5) X(6) X(7) X(8) X(9) X(10) X(11)
    ALL(CHAIN)
    double t0 = now(), c0 = cpu();
    for (long i = 0; i < n; i++) {
        ALL(STEP)
    }
    double t1 = now(), c1 = cpu();
    double x = seed * 0.1, s = 0.0;
    for (long i = 0; i < n_trig; i++) {
        s += sin(x) + cos(x);
        x += 1e-3;
        if (x > 6.0) x -= 6.0;
    }
    double t2 = now(), c2 = cpu();
#define SUM(k) + a##k
    double sink = s ALL(SUM);
    printf("{\"madd_s\": %.9g, \"sincos_s\": %.9g, \"madd_cpu_s\": %.9g, "
           "\"sincos_cpu_s\": %.9g, \"sink\": %.17g}\n",
           t1 - t0, t2 - t1, c1 - c0, c2 - c1, sink);
    return 0;
}
"""


def _c_rates(repeats: int = 9) -> dict[str, Any] | None:
    """Best-of-``repeats`` C timings, or None without a compiler."""
    from servocell.sim.codegen import DEFAULT_FLAGS, find_compiler

    compiler = find_compiler()
    if compiler is None:
        return None
    # the engine's flags as a program (not a shared library), kept scalar
    flags = [f for f in DEFAULT_FLAGS if f not in ("-shared", "-fPIC")]
    flags += ["-fno-tree-vectorize", "-fno-tree-slp-vectorize"]
    with tempfile.TemporaryDirectory() as tmp:
        src, exe = Path(tmp) / "rate.c", Path(tmp) / "rate"
        src.write_text(_C_SOURCE)
        subprocess.run(
            [*compiler.command, *flags, str(src), "-o", str(exe), "-lm"],
            check=True,
            capture_output=True,
        )
        runs = []
        for _ in range(repeats):
            out = subprocess.run(
                [str(exe), str(MADD_ITERATIONS), str(SINCOS_ITERATIONS)],
                check=True,
                capture_output=True,
                text=True,
            )
            runs.append(json.loads(out.stdout))
    best = {k: min(r[k] for r in runs) for k in runs[0] if k != "sink"}
    return {
        "method": f"C ({compiler.version}; {' '.join(flags)})",
        "flops_per_s": 2.0 * CHAINS * MADD_ITERATIONS / best["madd_s"],
        "sincos_pair_s": best["sincos_s"] / SINCOS_ITERATIONS,
        # per CPU second: the rate while the program ran (the cores are shared)
        "flops_per_cpu_s": 2.0 * CHAINS * MADD_ITERATIONS / best["madd_cpu_s"],
        "sincos_pair_cpu_s": best["sincos_cpu_s"] / SINCOS_ITERATIONS,
        "repeats": repeats,
    }


def _numpy_rates() -> dict[str, Any]:
    """numpy's rate on arrays (no compiler): a lower bound of the scalar C rate."""
    x = np.linspace(0.0, 6.0, 1_000_000)
    a = np.ones_like(x)
    t0 = time.perf_counter()
    for _ in range(20):
        a *= 0.9999999
        a += 1e-9
    madd_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    s = np.sin(x) + np.cos(x)
    sincos_s = time.perf_counter() - t0
    assert np.isfinite(s).all()
    return {
        "method": "numpy arrays (no C compiler found): a lower bound",
        "flops_per_s": 2.0 * 20 * x.size / madd_s,
        "sincos_pair_s": sincos_s / x.size,
        "flops_per_cpu_s": 2.0 * 20 * x.size / madd_s,
        "sincos_pair_cpu_s": sincos_s / x.size,
        "repeats": 1,
    }


def step_operations(dt: float = STEP_DT_S) -> dict[str, Any]:
    """The instructions of one compiled RK4 step of the IRB 4600 loop, by kind."""
    import casadi as ca

    import inner_loop
    from servocell.loops.robot_plant import RobotPlant
    from servocell.robots.models.irb4600 import irb4600_dynamics
    from servocell.sim import compiled
    from servocell.sim.run import plan

    dyn = irb4600_dynamics()
    # a two-step run: the step function is the same for any horizon
    b = plan(inner_loop.cell(RobotPlant(dyn), dyn), 2 * dt, dt, output_dt=dt)
    whole, _ = compiled.lower(b.flat, b.report, b.steps, b.dt, b.n_steps, b.every, b.bound)
    step = whole.function.find_function("step")
    names = {getattr(ca, k): k for k in dir(ca) if k.startswith("OP_")}
    kinds = collections.Counter(
        names[step.instruction_id(i)] for i in range(step.n_instructions())
    )
    flops = sum(kinds[k] for k in ARITHMETIC)
    return {
        "step_flops": flops,
        "step_sin": kinds["OP_SIN"],
        "step_cos": kinds["OP_COS"],
        "step_instructions": step.n_instructions(),
        "step_operations": dict(sorted(kinds.items())),
        "step_dt_s": dt,
        "step_states": int(b.flat.nx),
    }


def limit_real_time_factor(
    ops: dict[str, Any], rates: dict[str, Any], dt: float, *, trig: bool = True
) -> float:
    """The real-time factor of fixed RK4 at step ``dt`` if a step cost only its operations.

    At the per-CPU-second rates (the figure of the machine while the operations ran;
    the benchmarks' own real-time factors come per wall and per CPU second too).
    """
    pairs = max(ops["step_sin"], ops["step_cos"]) if trig else 0
    step_s = ops["step_flops"] / rates["flops_per_cpu_s"] + pairs * rates["sincos_pair_cpu_s"]
    return dt / step_s


def beside_inner_loop(inner: dict[str, Any], rate: dict[str, Any]) -> dict[str, Any]:
    """Keys for ``inner_loop_6dof``: its step's operations, the rates, the limit, the ratio.

    Parameters
    ----------
    inner : dict
        The ``inner_loop_6dof`` results (``rk4_dt_s``, ``rk4_real_time_factor``,
        ``rk4_real_time_factor_cpu``).
    rate : dict
        The ``flop_rate`` results.
    """
    dt = inner["rk4_dt_s"]
    limit = limit_real_time_factor(rate, rate, dt)
    return {
        "step_flops": rate["step_flops"],
        "step_sincos_pairs": max(rate["step_sin"], rate["step_cos"]),
        "flops_per_cpu_s": rate["flops_per_cpu_s"],
        "sincos_pair_cpu_s": rate["sincos_pair_cpu_s"],
        "rk4_limit_real_time_factor": limit,
        "rk4_limit_real_time_factor_flops_only": limit_real_time_factor(
            rate, rate, dt, trig=False
        ),
        # measured / limit: 1 would be a step that costs only its arithmetic
        "rk4_to_limit_ratio": inner["rk4_real_time_factor"] / limit,
        "rk4_to_limit_ratio_cpu": inner["rk4_real_time_factor_cpu"] / limit,
    }


def run() -> dict[str, Any]:
    """Measure the rates, count the step, and give the RK4 limit at the benchmarks' step."""
    rates = _c_rates() or _numpy_rates()
    ops = step_operations()
    return {
        **rates,
        **ops,
        "limit_real_time_factor": limit_real_time_factor(ops, rates, STEP_DT_S),
        "limit_real_time_factor_flops_only": limit_real_time_factor(
            ops, rates, STEP_DT_S, trig=False
        ),
        "load_average_1min": os.getloadavg()[0],
    }


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
