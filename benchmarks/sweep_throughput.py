"""Benchmark ``sweep_throughput``: Monte Carlo samples per second of the camera loop.

The loop, horizon, output rate and accuracy rule of ``camera_adjustment_sweep``
(benchmarks/camera_sweep.py): the continuous nonlinear model-linearization loop of
Figure 15 (fu = 2.8 mm, tau_in_s = 0.01 s, wn = 10 rad/s), 2 s at a 1 kHz output, with
phi ~ U(-50, 50) deg, d ~ U(-10, 10) deg and zeta ~ U(0.3, 2.0) (the ranges of its
grid, sampled instead of gridded). The RK4 step is chosen by the same rule: the
largest of its candidate steps (dividing the output step) whose error against a
DOP853 rtol 1e-12 reference of its own equations stays under 1e-7 m on spread runs.
The sweep integrates the loop's minimal realization (the design cancels the inner
loop's poles exactly; see ``servocell.sweep.camera``), which allows a larger step
than the 6-state form at the same accuracy, every run of a chunk at once as numpy
arrays (``servocell.sweep.camera_arrays``); the 6-state form (the compiled diagram,
run by run) is reported too.

Measured end to end through :func:`servocell.sweep.run_sweep` (sampling, one
``simulate`` per chunk, metrics, Parquet chunks, index, summary; no figures):

- ``samples_per_s_local``: a local process pool of all cores;
- ``samples_per_s_dask``: ``--dask local`` (a LocalCluster of 2 worker processes,
  its start-up included);
- ``ratio``: against a serial loop of single runs (the same chunk function on one
  sample at a time), timed on a subset and extrapolated per sample.

Beside them: the CPU seconds of each path, the wall seconds after the evaluation
(``after_evaluation_s_local``: the summary, whose RBD-FAST bootstrap is most of it),
and where one chunk's CPU goes (``chunk_cpu_us_per_sample``: drawing, simulating,
the metrics and the rest of ``run_chunk``, per sample of a 4096-sample chunk).
"""

from __future__ import annotations

import json
import math
import os
import resource
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

sys.path.insert(0, str(Path(__file__).resolve().parent))

import camera_sweep
from servocell.loops.camera_siso import CameraArm, ModelLinearizationDesign
from servocell.sweep import parse_sweep, run_sweep
from servocell.sweep.runner import run_chunk

N_SAMPLES = 100_000
N_SERIAL = 100
N_SHARED = 6
SEED = 20261213
# issue 28 (item 7) raised the goal from 5,000 (15,154 before the loops were diagrams)
GOAL_SAMPLES_PER_S = 15_000.0
STRETCH_SAMPLES_PER_S = 20_000.0
CHUNK = 4096  # the automatic chunk size of a 100,000-sample sweep on 2 workers
_CPU = [0.0]  # CPU seconds of the last _timed_sweep
MAX_SECONDS = 120.0  # per path; fewer samples (recorded) if a pilot says it would take longer


def _sweep(samples: int, dt: float, realization: str = "auto") -> dict[str, Any]:
    return {
        "name": "sweep-throughput",
        "scenario": "camera-adjustment",
        "samples": samples,
        "seed": SEED,
        "metrics": ["final_error_m", "settling_time_s", "overshoot_pct", "stable", "left_view"],
        "settings": {
            "horizon_s": camera_sweep.HORIZON_S,
            "dt_s": dt,
            "output_dt_s": camera_sweep.OUTPUT_DT_S,
            "realization": realization,
        },
        "nominal": {
            "fu_m": camera_sweep.FU_M,
            "fu_design_m": camera_sweep.FU_M,
            "tau_in_s": camera_sweep.TAU_IN_S,
            "tau_in_design_s": camera_sweep.TAU_IN_S,
            "wn_rad_s": camera_sweep.WN_RAD_S,
        },
        "parameters": {
            "phi_deg": {"distribution": "uniform", "low": -50.0, "high": 50.0},
            "d_deg": {"distribution": "uniform", "low": -10.0, "high": 10.0},
            "zeta": {"distribution": "uniform", "low": 0.3, "high": 2.0},
        },
    }


def _u(cols: dict[str, np.ndarray], dt: float, realization: str) -> np.ndarray:
    """Image coordinate trajectories (n, K) of the given samples through the sweep loop."""
    from servocell.sweep.camera import CameraSettings, simulate_chunk
    from servocell.sweep.samplers import draw_parameters

    cfg = parse_sweep(_sweep(N_SHARED, dt, realization))
    from servocell.sweep import get_scenario

    scen = get_scenario(cfg.scenario)
    params, rngs = draw_parameters(cfg, scen.parameters, cols["sample"])
    settings: CameraSettings = scen.resolved_settings(cfg)
    return simulate_chunk(settings, params, rngs).outputs["u"]


def _reference(cols: dict[str, np.ndarray]) -> np.ndarray:
    """DOP853 rtol 1e-12 atol 1e-14 on camera_sweep's equations of the same runs, (n, K)."""
    deg = np.pi / 180.0
    phi, d, zeta = cols["phi_deg"] * deg, cols["d_deg"] * deg, cols["zeta"]
    loop = ModelLinearizationDesign(
        CameraArm(phi, d, fu=camera_sweep.FU_M, tau_in_s=camera_sweep.TAU_IN_S),
        camera_sweep.WN_RAD_S,
        zeta,
    )
    t_eval = np.arange(round(camera_sweep.HORIZON_S / camera_sweep.OUTPUT_DT_S) + 1) * (
        camera_sweep.OUTPUT_DT_S
    )
    out = []
    for b in range(phi.size):
        rhs, y = camera_sweep._equations(loop, b)
        sol = solve_ivp(
            rhs,
            (0.0, camera_sweep.HORIZON_S),
            np.zeros(camera_sweep._nx(loop)),
            "DOP853",
            t_eval=t_eval,
            rtol=1e-12,
            atol=1e-14,  # states are O(1) rad; camera_sweep's 1e-20 costs minutes per run here
        )
        out.append([y(x) for x in sol.y.T])
    return np.array(out)


def _choose_step(
    realization: str, cols: dict[str, np.ndarray], ref: np.ndarray
) -> tuple[float, float]:
    """The largest candidate step of camera_sweep under its accuracy goal, and its error."""
    for step in camera_sweep.STEPS_S:
        every = round(camera_sweep.OUTPUT_DT_S / step)
        if every < 1 or not math.isclose(every * step, camera_sweep.OUTPUT_DT_S, rel_tol=1e-9):
            continue
        err = float(np.max(np.abs(_u(cols, step, realization) - ref)))
        if err < camera_sweep.GOAL_ERROR_M:
            return step, err
    raise RuntimeError("no step met the accuracy goal")


def _peak_rss_mb() -> float:
    """Largest resident set of this process or any finished child, MB."""
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return max(own, kids) / 1024.0


def _cpu_s() -> float:
    """CPU seconds of this process and its finished children (the pool's workers)."""
    own, kids = (resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _timed_sweep(data: dict[str, Any], **kw) -> tuple[float, float, dict]:
    cfg = parse_sweep(data)
    with tempfile.TemporaryDirectory() as tmp:
        t0, c0 = time.perf_counter(), _cpu_s()
        report = run_sweep(cfg, Path(tmp) / "sweep", figures=False, **kw)
        total = time.perf_counter() - t0
        _CPU[0] = _cpu_s() - c0
    if report.failed_chunks or report.summary["completed"] != cfg.samples:
        raise RuntimeError(f"sweep incomplete: {report.failed_chunks}")
    return total, report.seconds, report.summary


def _pilot_samples(dt: float, workers: int) -> int:
    """Samples that fit MAX_SECONDS at the speed of a short pilot (at most N_SAMPLES)."""
    n = 4000
    total, _, _ = _timed_sweep(_sweep(n, dt), workers=workers)
    rate = n / total
    return int(min(N_SAMPLES, max(n, round(rate * MAX_SECONDS, -3))))


def _chunk_breakdown(js: str) -> dict[str, float]:
    """CPU microseconds per sample of one chunk's parts (best of 3 chunks each).

    ``metrics`` is the best ``evaluate`` (simulation and metrics) less the best
    simulation; ``run_chunk`` is the whole chunk (drawing, evaluation, columns).
    """
    from servocell.sweep import get_scenario
    from servocell.sweep.camera import evaluate, simulate_chunk
    from servocell.sweep.samplers import draw_parameters

    cfg = parse_sweep(json.loads(js))
    scen = get_scenario(cfg.scenario)
    settings = scen.resolved_settings(cfg)
    best: dict[str, float] = {}
    for rep in range(3):
        idx = np.arange(rep * CHUNK, (rep + 1) * CHUNK)
        c = [time.process_time()]
        params, rngs = draw_parameters(cfg, scen.parameters, idx)
        c.append(time.process_time())
        simulate_chunk(settings, params, rngs)
        c.append(time.process_time())
        evaluate(settings, params, rngs)
        c.append(time.process_time())
        run_chunk(js, int(idx[0]), int(idx[-1]) + 1)
        c.append(time.process_time())
        for k, v in zip(("draw", "simulate", "evaluate", "run_chunk"), np.diff(c), strict=True):
            best[k] = min(best.get(k, math.inf), float(v) * 1e6 / CHUNK)
    best["metrics"] = best["evaluate"] - best["simulate"]
    return best


def run() -> dict[str, Any]:
    """Time the sweep locally, on a LocalCluster and as a serial loop of single runs."""
    workers = os.cpu_count() or 1
    probe = parse_sweep(_sweep(N_SHARED, 1e-3))
    cols = run_chunk(probe.model_dump_json(), 0, N_SHARED)
    ref = _reference(cols)
    dt, err = _choose_step("auto", cols, ref)
    dt_full, err_full = _choose_step("full", cols, ref)

    # serial loop of single runs (same chunk function, one sample per call)
    js = parse_sweep(_sweep(N_SAMPLES, dt)).model_dump_json()
    run_chunk(js, 0, 1)
    t0, c0 = time.perf_counter(), time.process_time()
    singles = [run_chunk(js, i, i + 1) for i in range(N_SERIAL)]
    serial_per_sample = (time.perf_counter() - t0) / N_SERIAL
    serial_cpu_per_sample = (time.process_time() - c0) / N_SERIAL
    breakdown = _chunk_breakdown(js)
    batched = run_chunk(js, 0, N_SERIAL)
    diffs = []
    for key in ("final_error_m", "settling_time_s", "overshoot_pct"):
        one = np.concatenate([c[key] for c in singles])
        both = np.isfinite(one) & np.isfinite(batched[key])
        if not np.array_equal(np.isfinite(one), np.isfinite(batched[key])):
            diffs.append(math.inf)
        diffs.append(float(np.max(np.abs(one[both] - batched[key][both]), initial=0.0)))
    max_diff = max(diffs)

    n_local = _pilot_samples(dt, workers)
    load = os.getloadavg()[0]
    local_s, local_eval_s, summary = _timed_sweep(_sweep(n_local, dt), workers=workers)
    local_cpu_s = _CPU[0]
    n_dask = min(n_local, N_SAMPLES)
    dask_s, _dask_eval_s, summary_dask = _timed_sweep(_sweep(n_dask, dt), workers=2, dask="local")
    dask_cpu_s = _CPU[0]
    same = n_dask == n_local and summary == summary_dask

    # the 6-state realization at its own step, on fewer samples
    n_full = 8000
    full_s, _, _ = _timed_sweep(_sweep(n_full, dt_full, "full"), workers=workers)
    full_cpu_s = _CPU[0]

    local_rate = n_local / local_s
    return {
        # the minimal loop runs as numpy arrays across each chunk: nothing is compiled
        # (the full realization's figures are the compiled diagram's)
        "engine": "numpy",
        "compile_cold_s": None,
        "load_warm_s": None,
        "samples_local": n_local,
        "samples_dask": n_dask,
        "samples_requested": N_SAMPLES,
        "workers": workers,
        "samples_per_s_local": local_rate,
        "samples_per_s_local_evaluation": n_local / local_eval_s,
        "cpu_s_local": local_cpu_s,
        # load-independent: samples per CPU second of the pool (the machine is shared)
        "samples_per_cpu_s_local": n_local / local_cpu_s,
        # the summary (and the rest after the chunks), wall seconds
        "after_evaluation_s_local": local_s - local_eval_s,
        "chunk_cpu_us_per_sample": breakdown,
        "samples_per_s_dask": n_dask / dask_s,
        "cpu_s_dask": dask_cpu_s,
        "samples_per_s_serial": 1.0 / serial_per_sample,
        "serial_cpu_s_per_sample": serial_cpu_per_sample,
        "serial_samples_timed": N_SERIAL,
        "ratio": local_rate * serial_per_sample,
        "dask_summary_equals_local": bool(same),
        "peak_memory_mb": _peak_rss_mb(),
        "peak_memory_method": "max ru_maxrss of this process and its finished children",
        "dt_s": dt,
        "error_m": err,
        "realization": "minimal (2 states)",
        "samples_per_s_local_full_realization": n_full / full_s,
        "cpu_s_local_full_realization": full_cpu_s,
        "samples_local_full_realization": n_full,
        "dt_full_realization_s": dt_full,
        "error_full_realization_m": err_full,
        "goal_samples_per_s": GOAL_SAMPLES_PER_S,
        "stretch_samples_per_s": STRETCH_SAMPLES_PER_S,
        "goal_met": bool(local_rate >= GOAL_SAMPLES_PER_S),
        "stretch_met": bool(local_rate >= STRETCH_SAMPLES_PER_S),
        "max_abs_diff_batched_vs_single": max_diff,
        "mode": "continuous",
        "load_average_1min": load,
    }


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
