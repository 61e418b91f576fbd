"""Benchmark ``vs_6dof_hybrid``: the vs-6dof scenario's two stage simulations, hybrid vs numpy.

The two ``servocell.sim.simulate`` calls of the vs-6dof scenario (stage 2: 36 runs,
stage 3: 12 runs, 2.5 s at 1 ms, the camera, laws and joint-rate map at 50 fps), on
the hybrid engine (the discrete Python blocks in numpy, the joint loops and the
plant between frames as native code: what the scenario runs) and on the numpy
engine (every block in Python at every RK4 stage: what it ran before), alternating
in this one process, warm cache (each build loaded once before timing). The ratio is
numpy over hybrid of the median wall clocks; the largest difference between their
answers is relative to each recorded signal's range. ``scenario_s``: the whole
scenario (stages, simulations, metrics, figures) once per engine, alternating.
``compile_cold_s``: the hybrid builds' compile seconds into an empty cache, in a
subprocess.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from servocell import sim
from servocell.scenarios import vs_6dof

REPEAT = 3

_COLD = """
import json, time
from servocell import sim
from servocell.scenarios import vs_6dof
p = vs_6dof.VS6DofSpec.from_mapping(vs_6dof.VS_6DOF_PARAMS)
env = vs_6dof._setup(p)
out = []
for build in (vs_6dof._stage2, vs_6dof._stage3):
    diagram, kw = vs_6dof._simulation(p, env, build(p, env))
    t0 = time.perf_counter()
    traj = sim.simulate(diagram, **kw)
    out.append({"run_s": time.perf_counter() - t0, **traj.build})
print(json.dumps(out))
"""


def _cold() -> list[dict[str, Any]]:
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, SERVOCELL_CACHE=cache)
        out = subprocess.run(
            [sys.executable, "-c", _COLD], capture_output=True, text=True, check=True, env=env
        )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _deviation(a, b) -> float:
    pairs = [(a.outputs[k], b.outputs[k]) for k in a.outputs] + [(a.x, b.x)]
    return max(float(np.max(np.abs(q - p)) / (np.max(np.abs(p)) + 1e-300)) for p, q in pairs)


def _stages():
    p = vs_6dof.VS6DofSpec.from_mapping(vs_6dof.VS_6DOF_PARAMS)
    env = vs_6dof._setup(p)
    sims = []
    for build in (vs_6dof._stage2, vs_6dof._stage3):
        diagram, kw = vs_6dof._simulation(p, env, build(p, env))
        sims.append((diagram, kw))
    return sims


def _time(sims, engine: str):
    t0 = time.perf_counter()
    trajs = [sim.simulate(d, **{**kw, "engine": engine}) for d, kw in sims]
    return time.perf_counter() - t0, trajs


def _scenario(engine: str) -> float:
    real = vs_6dof._simulation

    def with_engine(p, env, stage):
        diagram, kw = real(p, env, stage)
        return diagram, {**kw, "engine": engine}

    vs_6dof._simulation = with_engine
    try:
        t0 = time.perf_counter()
        vs_6dof.compare_laws(vs_6dof.VS6DofSpec.from_mapping(vs_6dof.VS_6DOF_PARAMS))
        return time.perf_counter() - t0
    finally:
        vs_6dof._simulation = real
        plt.close("all")  # the scenario's figures


def run(repeat: int = REPEAT) -> dict[str, Any]:
    """Time both engines side by side; return the ``vs_6dof_hybrid`` figures."""
    cold = _cold()
    load_before = os.getloadavg()
    sims = _stages()
    _time(sims, "hybrid")  # builds loaded (or compiled) once, outside the timing
    times: dict[str, list[float]] = {"numpy": [], "hybrid": []}
    last: dict[str, list] = {}
    for _ in range(repeat):
        for engine in ("numpy", "hybrid"):
            seconds, last[engine] = _time(sims, engine)
            times[engine].append(seconds)
    scenario = {"numpy": [], "hybrid": []}
    for engine in ("numpy", "hybrid"):
        scenario[engine].append(_scenario(engine))
    load_after = os.getloadavg()
    med = {k: float(np.median(v)) for k, v in times.items()}
    return {
        "seconds_numpy": med["numpy"],
        "seconds_hybrid": med["hybrid"],
        "ratio": med["numpy"] / med["hybrid"],
        "ratio_per_repeat": [n / h for n, h in zip(times["numpy"], times["hybrid"], strict=True)],
        "seconds_all": times,
        "engine": last["hybrid"][0].engine,
        "scenario_s": scenario,
        "scenario_ratio": scenario["numpy"][0] / scenario["hybrid"][0],
        "compile_cold_s": [c["compile_s"] for c in cold],
        "first_run_cold_cache_s": [c["run_s"] for c in cold],
        "max_difference_range_relative": max(
            _deviation(a, b) for a, b in zip(last["numpy"], last["hybrid"], strict=True)
        ),
        "same_stability": all(
            np.array_equal(a.stable, b.stable)
            for a, b in zip(last["numpy"], last["hybrid"], strict=True)
        ),
        "load_average": {"before": list(load_before), "after": list(load_after)},
    }


if __name__ == "__main__":
    print(json.dumps(run(int(sys.argv[1]) if len(sys.argv) > 1 else REPEAT), indent=1))
