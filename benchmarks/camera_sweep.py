"""Benchmark ``camera_adjustment_sweep``: 1000 runs of the Section 6 camera loop.

The continuous nonlinear model-linearization loop (Figure 15: inner loop T_in, Youla
controller designed on the plant linearized at each run's phi, camera
``u = fu tan(phi + q_vf)``) over a 10 x 10 x 10 grid of phi, d and zeta, 2 s at a
1 kHz output, all in one compiled batch (``sim.simulate`` on
``loops.camera_siso.model_linearization_diagram``: one build, the designs and
bearings per-run values), on 1 and on 2 threads (the faster is the headline,
``threads`` says which). The ``tan`` floor is what the camera's ``tan`` alone costs
(evaluations x measured ns per ``tan``); ``servocell_over_tan_floor`` is our CPU
time over it. The numpy engine's time is reported beside it. The baseline is python-control's
``input_output_response`` on the same loop written as a ``control.nlsys`` (one run
per call), timed on a spread subset of the runs.

Both sides are measured against a DOP853 rtol 1e-12 ``solve_ivp`` reference on the
shared runs. The baseline uses the fastest solver setting found whose error stays
under 1e-7 m; ours the largest RK4 step (dividing the output step) that does.
Our time is the simulation alone; building the 1000 controllers (one Youla design
per run) is reported separately as ``servocell_build_s``. Times are wall clock
(``ratio_per_run``, the goal's measure), best of a few repeats; CPU times are
reported beside them.
"""

from __future__ import annotations

import math
import time
import tracemalloc
from typing import Any

import control as ct
import numpy as np
from scipy.integrate import solve_ivp

from servocell import sim
from servocell.control import youla
from servocell.loops.camera_siso import (
    CameraArm,
    ModelLinearizationDesign,
    model_linearization_diagram,
)
from servocell.sim.lti import LTIBlock

HORIZON_S = 2.0
OUTPUT_DT_S = 1e-3
GOAL_ERROR_M = 1e-7
GOAL_RATIO = 150.0
STRETCH_RATIO = 300.0
GOAL_MEMORY_MB = 500.0
FU_M = 2.8e-3
TAU_IN_S = 0.01
WN_RAD_S = 10.0
N_SHARED = 12
STEPS_S = (2e-3, 1e-3, 5e-4, 2.5e-4)
# loosest first within each method: the first setting under the goal is its fastest
SOLVERS = ("RK45", "DOP853", "LSODA", "RK23")
RTOLS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10)
ATOL_FACTORS = (1e-2, 1e-5)


def _grid() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    deg = np.pi / 180.0
    phi, d, zeta = np.meshgrid(
        np.linspace(-50.0, 50.0, 10) * deg,
        np.linspace(-10.0, 10.0, 10) * deg,
        np.linspace(0.3, 2.0, 10),
        indexing="ij",
    )
    return phi.ravel(), d.ravel(), zeta.ravel()


def _nx(loop: ModelLinearizationDesign) -> int:
    """States per run: the inner loop's 3 and the controller's."""
    return 3 + loop.controller.n


def _equations(loop: ModelLinearizationDesign, b: int):
    """The same loop for one run, written out for scipy and python-control.

    It uses the design's realizations (the same equations, not our code path):
    ``e = target - fu tan(phi + C_in x_in + d + q_v0)``, ``q_R = C_c x_c + D_c e``.
    """
    arm, ctl = loop.arm, loop.controller
    inner = LTIBlock.from_tf(youla.inner_loop(arm.tau_in_s))
    A_in, B_in, C_in = inner.A[0], inner.B[0], inner.C[0]
    A_c, B_c, C_c, D_c = ctl.A[b], ctl.B[b], ctl.C[b], float(ctl.D[b])
    offset = float(arm.phi[b] + arm.d[b] + arm.q_v0)
    fu, target, n = float(arm.fu), float(loop.target[b]), inner.n

    def rhs(t, x):
        x_in, x_c = x[:n], x[n:]
        e = target - fu * math.tan(offset + C_in @ x_in)
        q_R = C_c @ x_c + D_c * e
        return np.concatenate([A_in @ x_in + B_in * q_R, A_c @ x_c + B_c * e])

    def out(x):
        return fu * math.tan(offset + C_in @ x[:n])

    return rhs, out


def _nlsys(loop: ModelLinearizationDesign, b: int) -> ct.NonlinearIOSystem:
    rhs, out = _equations(loop, b)
    return ct.nlsys(
        lambda t, x, u, params: rhs(t, x),
        lambda t, x, u, params: out(x),
        inputs=0,
        outputs=1,
        states=_nx(loop),
        name=f"camera_run_{b}",
    )


def _baseline(systems, t_eval, x0, method, rtol, atol):
    """Outputs (n, K), wall and CPU seconds per run of input_output_response."""
    outs = []
    t0, c0 = time.perf_counter(), time.process_time()
    for sys in systems:
        resp = ct.input_output_response(
            sys,
            t_eval,
            0.0,
            x0,
            solve_ivp_method=method,
            solve_ivp_kwargs={"rtol": rtol, "atol": atol},
        )
        outs.append(np.asarray(resp.outputs).reshape(-1))
    n = len(systems)
    return np.array(outs), (time.perf_counter() - t0) / n, (time.process_time() - c0) / n


def _best_of(fn, repeat: int = 3) -> tuple[float, float, Any]:
    """Best wall and best CPU seconds of ``repeat`` calls, and the last result."""
    best, best_cpu, out = np.inf, np.inf, None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return best, best_cpu, out


def _tan_ns() -> float:
    """Measured nanoseconds per ``tan`` (libm through numpy, 10^7 arguments, best of 3)."""
    x = np.linspace(-1.0, 1.0, 10_000_000)
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        np.tan(x)
        best = min(best, time.perf_counter() - t0)
    return best / x.size * 1e9


def _builds(diagram, dt: float) -> dict[str, Any]:
    """Compile seconds with a cold cache and load seconds with the warm one."""
    import os
    import tempfile

    from servocell.sim import compiled

    old = os.environ.get("SERVOCELL_CACHE")
    with tempfile.TemporaryDirectory() as cache:
        os.environ["SERVOCELL_CACHE"] = cache
        try:
            cold = sim.simulate(diagram, HORIZON_S, dt, output_dt=OUTPUT_DT_S, engine="compiled")
            compiled._BUILT.pop(diagram, None)  # forget the process's copy: load from disk
            warm = sim.simulate(diagram, HORIZON_S, dt, output_dt=OUTPUT_DT_S, engine="compiled")
        finally:
            if old is None:
                os.environ.pop("SERVOCELL_CACHE", None)
            else:
                os.environ["SERVOCELL_CACHE"] = old
    return {
        "compile_cold_s": cold.build["compile_s"],
        "load_warm_s": warm.build["load_s"],
        "warm_cache_hit": warm.build["cache_hit"],
    }


def run() -> dict[str, Any]:
    """Time both sides and return the ``camera_adjustment_sweep`` figures."""
    phi, d, zeta = _grid()
    t0 = time.perf_counter()
    loop = ModelLinearizationDesign(CameraArm(phi, d, fu=FU_M, tau_in_s=TAU_IN_S), WN_RAD_S, zeta)
    build_s = time.perf_counter() - t0
    runs = phi.size
    shared = np.unique(np.linspace(0, runs - 1, N_SHARED).round().astype(int))
    t_eval = np.arange(round(HORIZON_S / OUTPUT_DT_S) + 1) * OUTPUT_DT_S
    x0 = np.zeros(_nx(loop))

    # reference: DOP853 at rtol 1e-12 with a negligible atol
    u_ref = []
    for b in shared:
        rhs, out = _equations(loop, b)
        sol = solve_ivp(rhs, (0.0, HORIZON_S), x0, "DOP853", t_eval=t_eval, rtol=1e-12, atol=1e-20)
        if not sol.success:
            raise RuntimeError(f"reference failed on run {b}: {sol.message}")
        u_ref.append([out(x) for x in sol.y.T])
    u_ref = np.array(u_ref)

    # baseline: for each method the loosest tolerance under the goal, then the fastest
    systems = [_nlsys(loop, b) for b in shared]
    baseline = None
    for method in SOLVERS:
        for atol_factor in ATOL_FACTORS:
            for rtol in RTOLS:
                atol = rtol * atol_factor
                try:
                    # one run first: most failing settings fail there, cheaply
                    u0, _, _ = _baseline(systems[:1], t_eval, x0, method, rtol, atol)
                    if np.max(np.abs(u0 - u_ref[:1])) >= GOAL_ERROR_M:
                        continue
                    u_b, per_run, per_run_cpu = _baseline(systems, t_eval, x0, method, rtol, atol)
                except RuntimeError:
                    continue
                err = float(np.max(np.abs(u_b - u_ref)))
                if err >= GOAL_ERROR_M:
                    continue
                if baseline is None or per_run < baseline["per_run"]:
                    baseline = {
                        "per_run": per_run,
                        "per_run_cpu": per_run_cpu,
                        "solver": f"{method} rtol={rtol:g} atol={atol:g}",
                        "args": (method, rtol, atol),
                        "u": u_b,
                        "error": err,
                    }
                break
    if baseline is None:
        raise RuntimeError("no baseline solver setting met the accuracy goal")
    # time the winner once more (the search timed each setting once)
    _u, again, again_cpu = _baseline(systems, t_eval, x0, *baseline["args"])
    baseline["per_run"] = min(baseline["per_run"], again)
    baseline["per_run_cpu"] = min(baseline["per_run_cpu"], again_cpu)

    # ours: the loop as a compiled diagram (sim.simulate); the largest step dividing
    # the output step whose error is under the goal, chosen on the shared runs alone,
    # then timed on all runs (one build serves every run: designs are per-run values)
    sub = ModelLinearizationDesign(
        CameraArm(phi[shared], d[shared], fu=FU_M, tau_in_s=TAU_IN_S), WN_RAD_S, zeta[shared]
    )
    sub_diagram = model_linearization_diagram(sub)
    dt, ours_err = None, None
    for step in STEPS_S:
        every = round(OUTPUT_DT_S / step)
        if every < 1 or not math.isclose(every * step, OUTPUT_DT_S, rel_tol=1e-9):
            continue
        traj = sim.simulate(sub_diagram, HORIZON_S, step, output_dt=OUTPUT_DT_S)
        err = float(np.max(np.abs(traj.outputs["u"] - u_ref)))
        if err < GOAL_ERROR_M:
            dt, ours_err = step, err
            break
    if dt is None:
        raise RuntimeError("no step met the accuracy goal")
    diagram = model_linearization_diagram(loop)
    builds = _builds(diagram, dt)
    timed = {}
    for threads in (1, 2):
        timed[threads] = _best_of(
            lambda th=threads: sim.simulate(
                diagram, HORIZON_S, dt, output_dt=OUTPUT_DT_S, engine="compiled", threads=th
            )
        )
    seconds, cpu_s, traj = min(timed.values(), key=lambda v: v[0])
    threads_used = min(timed, key=lambda k: timed[k][0])
    engine = traj.engine
    u_ours = traj.outputs["u"][shared]
    ours_err = max(ours_err, float(np.max(np.abs(u_ours - u_ref))))
    theta = np.arctan(traj.outputs["u"] / FU_M)
    all_in_view = bool(traj.stable.all() and np.all(np.abs(theta) <= loop.arm.angle_of_view / 2))
    del traj
    # the same diagram on the numpy engine (block by block, no compilation)
    numpy_s, _numpy_cpu, _ = _best_of(
        lambda: sim.simulate(diagram, HORIZON_S, dt, output_dt=OUTPUT_DT_S, engine="numpy"), 1
    )

    # peak memory of one 1000-run simulation, traced separately (numpy buffers only:
    # CasADi's own work memory is not traced)
    tracemalloc.start()
    traj = sim.simulate(diagram, HORIZON_S, dt, output_dt=OUTPUT_DT_S, engine="compiled")
    _current, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    del traj
    n_steps = round(HORIZON_S / dt)
    # each RK4 step evaluates the camera (one tan) at its 4 stages, and each recorded
    # instant once more
    tan_evals = runs * (4 * n_steps + round(HORIZON_S / OUTPUT_DT_S) + 1)
    tan_ns = _tan_ns()
    per_run = seconds / runs
    ratio = baseline["per_run"] / per_run
    diff = float(np.max(np.abs(u_ours - baseline["u"])))
    peak_mb = peak / 2**20
    floor_s = tan_evals * tan_ns * 1e-9
    return {
        "runs": int(runs),
        "engine": engine,
        "threads": threads_used,
        "servocell_per_run_s_by_threads": {str(k): v[0] / runs for k, v in timed.items()},
        "numpy_engine_per_run_s": numpy_s / runs,
        "tan_evaluations": int(tan_evals),
        "tan_ns_each": tan_ns,
        "tan_floor_s": floor_s,
        "servocell_cpu_over_tan_floor": cpu_s / floor_s,
        **builds,
        "baseline_runs": int(shared.size),
        "all_runs_in_view": all_in_view,
        "servocell_s": seconds,
        "servocell_per_run_s": per_run,
        "servocell_build_s": build_s,
        "baseline_per_run_s": baseline["per_run"],
        "ratio_per_run": ratio,
        # CPU time too: on a shared, loaded machine wall time swings with contention
        "servocell_cpu_s": cpu_s,
        "baseline_cpu_per_run_s": baseline["per_run_cpu"],
        "ratio_per_run_cpu": baseline["per_run_cpu"] / (cpu_s / runs),
        "max_abs_diff_m": diff,
        "servocell_error_m": ours_err,
        "baseline_error_m": baseline["error"],
        "baseline_solver": baseline["solver"],
        "servocell_dt_s": dt,
        "peak_memory_mb": peak_mb,
        "peak_memory_method": "tracemalloc peak (numpy buffers), a separate 1000-run simulate",
        "goal_ratio_per_run": GOAL_RATIO,
        "stretch_ratio_per_run": STRETCH_RATIO,
        "goal_met": bool(
            ratio >= GOAL_RATIO
            and diff <= GOAL_ERROR_M
            and ours_err < GOAL_ERROR_M
            and peak_mb < GOAL_MEMORY_MB
        ),
        "stretch_met": bool(ratio >= STRETCH_RATIO),
        "accuracy_met": bool(diff <= GOAL_ERROR_M and ours_err < GOAL_ERROR_M),
        "memory_met": bool(peak_mb < GOAL_MEMORY_MB),
        "mode": "continuous",
    }
