"""Benchmarks ``inner_loop_6dof`` and ``inner_loop_6dof_batch``: the Figure 11 loop.

The loop (nominal = true estimated IRB 4600 unless scaled, Youla joint controllers,
Eq. 23 interface, step to q_R) is the diagram ``servocell.loops.joint.inner_joint_loop``
run through the public ``servocell.sim.simulate``, compiled (the whole fixed-step run
as native code). The baseline is plain ``scipy.integrate.solve_ivp`` calling
Pinocchio (``rnea`` for the interface, ``aba`` for the plant) on the same loop
written out by hand, at the loosest tolerance (of RK45, DOP853, LSODA) whose error
against a DOP853 rtol 1e-12 reference stays under 1e-6 rad; ours runs at the largest
step that does. Both sides simulate the continuous loop. Beside fixed RK4 runs
``method="dopri5"`` (compiled Dormand-Prince 5(4), the loosest ``rtol`` of 1e-4 ...
1e-8, ``atol = rtol / 100``, under the same goal); ``real_time_factor`` is the faster
of the two, ``method`` says which, and ``rk4_*`` / ``dopri5_*`` give both.

``inner_loop_6dof_batch``: 1000 runs whose true robot scales each link's mass and
rotational inertia by U(0.8, 1.2) (one draw per link and run), in one compiled
batch (one build: the scales are inputs), against the same runs through
``solve_ivp`` (timed on a subset; its runs are independent, so runs per second is
the measure). ``runs_per_cpu_s`` is the batch on one thread across the CPU's vector
lanes (:mod:`servocell.sim.lanes`, the default per-lane ``libm``: the scalar build's
bits), per process CPU second, beside the scalar build one run per call
(``SERVOCELL_LANES=1``, ``scalar_runs_per_cpu_s``) and the lanes with libmvec's sin
and cos (``SERVOCELL_LANE_MATH=vector``, ``vector_runs_per_cpu_s``), all in the
same process, with the largest differences from the scalar build.

Every figure is wall clock (best of a few repeats) with the process CPU seconds
beside it, the threads used, and the build: compile seconds with a cold cache and
the load seconds of a second process with the warm cache.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from servocell import sim
from servocell.loops.joint import inner_joint_loop, youla_joint_controller
from servocell.loops.robot_plant import RobotPlant
from servocell.robots.dynamics import DynamicParams, Dynamics, LinkInertia
from servocell.robots.models.irb4600 import irb4600_dynamics
from timing import best_of

HORIZON_S = 1.0
OUTPUT_DT_S = 1e-3
GOAL_ERROR_RAD = 1e-6
TAU_S = 0.01
Q_R = np.deg2rad([30.0, 60.0, -45.0, 15.0, 45.0, 90.0])
# issue 28 replaced the goals 200x / 300 runs/s (met) by these
GOAL_RTF, STRETCH_RTF = 600.0, 1000.0
GOAL_RUNS_PER_S, STRETCH_RUNS_PER_S = 1000.0, 2000.0
# issue 28 item 5: runs per process CPU second on one thread (vector lanes)
GOAL_RUNS_PER_CPU_S, STRETCH_RUNS_PER_CPU_S = 1000.0, 2000.0


def cell(plant: RobotPlant, nominal: Dynamics) -> sim.Diagram:
    """The Figure 11 step: a reference source around the joint-loop diagram."""
    loop = inner_joint_loop(plant, nominal, youla_joint_controller(TAU_S))
    return sim.Diagram(
        [sim.Step(Q_R, name="ref"), loop],
        [("ref.y", "joint_loop.q_R")],
        outputs={"q_link": "joint_loop.q_link"},
    )


def scaled(params: DynamicParams, factors: np.ndarray) -> DynamicParams:
    """Link masses and inertias times ``factors`` (6,): the true robot of one run."""
    links = tuple(
        LinkInertia(lk.mass * s, lk.com, lk.inertia * s)
        for lk, s in zip(params.links, factors, strict=True)
    )
    return DynamicParams(links, params.actuators, params.gravity)


def plain_rhs(nominal: Dynamics, true: Dynamics):
    """The loop written out by hand for solve_ivp: x = [q, qd, xc]."""
    # G = (3 tau s + 1) / (tau^3 s + 3 tau^2) = d + c / (s + p)
    p = 3.0 / TAU_S
    d = 3.0 / TAU_S**2
    c = (1.0 - d * 3.0 * TAU_S**2) / TAU_S**3  # residue of the strictly proper part

    def rhs(t, x):
        q, qd, xc = x[:6], x[6:12], x[12:]
        e = Q_R - q
        v = c * xc + d * e
        u = pin.rnea(nominal.model, nominal.data, q, qd, v) + nominal.B * qd
        qdd = pin.aba(true.model, true.data, q, qd, u - true.B * qd)
        return np.concatenate([qd, qdd, -p * xc + e])

    return rhs


def _t_eval() -> np.ndarray:
    return np.arange(round(HORIZON_S / OUTPUT_DT_S) + 1) * OUTPUT_DT_S


def _baseline(rhs, q_ref: np.ndarray) -> dict[str, Any]:
    """The fastest solve_ivp setting under the accuracy goal."""
    t_eval, x0 = _t_eval(), np.zeros(18)
    best = None
    for method in ("RK45", "DOP853", "LSODA"):
        for rtol in (1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10):
            kw = {"t_eval": t_eval, "rtol": rtol, "atol": rtol * 1e-2}
            sol = solve_ivp(rhs, (0, HORIZON_S), x0, method, **kw)
            err = float(np.max(np.abs(sol.y[:6].T - q_ref)))
            if sol.success and err < GOAL_ERROR_RAD:
                sec, cpu, sol = best_of(
                    lambda m=method, k=kw: solve_ivp(rhs, (0, HORIZON_S), x0, m, **k)
                )
                if best is None or sec < best["seconds"]:
                    best = {
                        "seconds": sec,
                        "cpu_s": cpu,
                        "method": method,
                        "rtol": rtol,
                        "q": sol.y[:6].T,
                        "error": err,
                    }
                break
    if best is None:
        raise RuntimeError("no solve_ivp setting met the accuracy goal")
    return best


_WARM = """
import json, sys, time
t0 = time.perf_counter()
sys.path.insert(0, sys.argv[1])
import inner_loop as b
from servocell import sim
from servocell.loops.robot_plant import RobotPlant
from servocell.robots.models.irb4600 import irb4600_dynamics
dyn = irb4600_dynamics()
t1 = time.perf_counter()
traj = sim.simulate(b.cell(RobotPlant(dyn), dyn), b.HORIZON_S, float(sys.argv[2]),
                    output_dt=b.OUTPUT_DT_S, engine="compiled")
t2 = time.perf_counter()
print(json.dumps({"cache_hit": traj.build["cache_hit"], "load_s": traj.build["load_s"],
                  "first_simulate_s": t2 - t1, "imports_s": t1 - t0}))
"""


def _builds(dt: float) -> dict[str, Any]:
    """Cold compile in a fresh cache, then a second process loading the warm cache."""
    old = os.environ.get("SERVOCELL_CACHE")
    with tempfile.TemporaryDirectory() as cache:
        os.environ["SERVOCELL_CACHE"] = cache
        try:
            dyn = irb4600_dynamics()
            t0 = time.perf_counter()
            traj = sim.simulate(
                cell(RobotPlant(dyn), dyn), HORIZON_S, dt, output_dt=OUTPUT_DT_S, engine="compiled"
            )
            first = time.perf_counter() - t0
            warm = subprocess.run(
                [sys.executable, "-c", _WARM, str(Path(__file__).resolve().parent), repr(dt)],
                capture_output=True,
                text=True,
                check=True,
                env=dict(os.environ),
            )
        finally:
            if old is None:
                os.environ.pop("SERVOCELL_CACHE", None)
            else:
                os.environ["SERVOCELL_CACHE"] = old
    second = json.loads(warm.stdout.strip().splitlines()[-1])
    return {
        "engine": traj.engine,
        "compile_cold_s": traj.build["compile_s"],
        "first_simulate_cold_s": first,
        "warm_cache_hit": second["cache_hit"],
        "load_warm_s": second["load_s"],
        "first_simulate_warm_s": second["first_simulate_s"],
    }


def _dopri(loop: sim.Diagram, q_ref: np.ndarray) -> dict[str, Any] | None:
    """``method="dopri5"`` at the loosest tolerance under the accuracy goal (or None).

    ``atol = rtol / 100`` (the baseline's); the output grid is the reference's.
    """
    for rtol in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8):
        kw = {"method": "dopri5", "rtol": rtol, "atol": rtol * 1e-2, "engine": "compiled"}
        traj = sim.simulate(loop, HORIZON_S, OUTPUT_DT_S, **kw)
        err = float(np.max(np.abs(traj.outputs["q_link"][0] - q_ref)))
        if err < GOAL_ERROR_RAD:
            sec, cpu, traj = best_of(
                lambda k=kw: sim.simulate(loop, HORIZON_S, OUTPUT_DT_S, **k), 7
            )
            return {
                "method": f"dopri5 rtol={rtol:g} atol={rtol * 1e-2:g}",
                "seconds": sec,
                "cpu_s": cpu,
                "error": err,
                "q": traj.outputs["q_link"][0],
                "steps": int(traj.solver["steps"][0]),
                "rejected": int(traj.solver["rejected"][0]),
                "evaluations": int(traj.solver["evaluations"][0]),
            }
    return None


def run() -> dict[str, Any]:
    """Time both sides and return the ``inner_loop_6dof`` figures."""
    dyn = irb4600_dynamics()
    rhs = plain_rhs(dyn, dyn)
    ref = solve_ivp(
        rhs, (0, HORIZON_S), np.zeros(18), "DOP853", t_eval=_t_eval(), rtol=1e-12, atol=1e-14
    )
    q_ref = ref.y[:6].T
    baseline = _baseline(rhs, q_ref)
    loop = cell(RobotPlant(dyn), dyn)
    ours = None
    for dt in (1e-3, 5e-4, 2.5e-4, 1.25e-4):
        traj = sim.simulate(loop, HORIZON_S, dt, output_dt=OUTPUT_DT_S, engine="compiled")
        err = float(np.max(np.abs(traj.outputs["q_link"][0] - q_ref)))
        if err < GOAL_ERROR_RAD:
            sec, cpu, traj = best_of(
                lambda d=dt: sim.simulate(
                    loop, HORIZON_S, d, output_dt=OUTPUT_DT_S, engine="compiled"
                ),
                7,
            )
            ours = {
                "method": f"rk4 dt={dt:g}",
                "seconds": sec,
                "cpu_s": cpu,
                "dt": dt,
                "q": traj.outputs["q_link"][0],
                "error": err,
                "engine": traj.engine,
            }
            break
    if ours is None:
        raise RuntimeError("no step met the accuracy goal")
    numpy_s, _, numpy_traj = best_of(
        lambda: sim.simulate(loop, HORIZON_S, ours["dt"], output_dt=OUTPUT_DT_S, engine="numpy"), 1
    )
    dp = _dopri(loop, q_ref)
    rk4_rtf = HORIZON_S / ours["seconds"]
    # the figure: the fastest method that meets the accuracy goal
    fastest = dp if dp is not None and dp["seconds"] < ours["seconds"] else ours
    rtf = HORIZON_S / fastest["seconds"]
    return {
        "method": fastest["method"],
        "rk4_real_time_factor": rk4_rtf,
        "rk4_real_time_factor_cpu": HORIZON_S / ours["cpu_s"],
        "rk4_dt_s": ours["dt"],
        "rk4_cpu_s": ours["cpu_s"],
        "rk4_error_rad": ours["error"],
        "rk4_evaluations": 4 * round(HORIZON_S / ours["dt"]),
        **({f"dopri5_{k}": v for k, v in dp.items() if k not in ("q", "method")} if dp else {}),
        "dopri5_real_time_factor": HORIZON_S / dp["seconds"] if dp else None,
        "dopri5_real_time_factor_cpu": HORIZON_S / dp["cpu_s"] if dp else None,
        "servocell_s": fastest["seconds"],
        "servocell_cpu_s": fastest["cpu_s"],
        "baseline_s": baseline["seconds"],
        "baseline_cpu_s": baseline["cpu_s"],
        "ratio": baseline["seconds"] / ours["seconds"],
        "real_time_factor": rtf,
        "real_time_factor_goal": GOAL_RTF,
        "real_time_factor_stretch": STRETCH_RTF,
        "goal_met": bool(rtf >= GOAL_RTF),
        "stretch_met": bool(rtf >= STRETCH_RTF),
        "threads": 1,
        "engine": ours["engine"],
        "max_abs_diff_rad": float(np.max(np.abs(fastest["q"] - baseline["q"]))),
        "servocell_error_rad": fastest["error"],
        "baseline_error_rad": baseline["error"],
        "servocell_dt_s": fastest.get("dt"),  # None: the steps were dopri5's own
        "baseline_solver": f"{baseline['method']} rtol={baseline['rtol']:g}",
        "numpy_engine_real_time_factor": HORIZON_S / numpy_s,
        "numpy_engine_max_diff_rad": float(
            np.max(np.abs(numpy_traj.outputs["q_link"][0] - ours["q"]))
        ),
        **_builds(ours["dt"]),
        "mode": "continuous",
        "load_average_1min": os.getloadavg()[0],
    }


def run_batch(n_runs: int = 1000, subset: int = 8) -> dict[str, Any]:
    """``inner_loop_6dof_batch``: 1000 runs with per-run link scales U(0.8, 1.2)."""
    dyn = irb4600_dynamics()
    rng = np.random.default_rng(11)
    scales = rng.uniform(0.8, 1.2, (n_runs, 6))
    loop = cell(RobotPlant(dyn), dyn)
    dt = 5e-4  # the single-run benchmark's step (error under 1e-6 rad)
    params = {"joint_loop.plant.mass_scale": scales, "joint_loop.plant.inertia_scale": scales}
    out: dict[str, Any] = {"runs": n_runs, "dt_s": dt, "mode": "continuous"}
    results = {}
    for threads in (1, 2):
        sec, cpu, traj = best_of(
            lambda th=threads: sim.simulate(
                loop,
                HORIZON_S,
                dt,
                output_dt=OUTPUT_DT_S,
                params=params,
                engine="compiled",
                threads=th,
            ),
            3,
        )
        results[threads] = traj
        out[f"threads_{threads}_s"] = sec
        out[f"threads_{threads}_cpu_s"] = cpu
        out[f"threads_{threads}_runs_per_s"] = n_runs / sec
    out["engine"] = results[1].engine
    out["all_stable"] = bool(results[1].stable.all())
    out["threads_bitwise_equal"] = bool(
        np.array_equal(results[1].outputs["q_link"], results[2].outputs["q_link"])
    )
    del results[2]
    out.update(_lanes_against_scalar(loop, dt, params, n_runs, results[1], out))
    best = max(out["threads_1_runs_per_s"], out["threads_2_runs_per_s"])
    out.update(
        runs_per_s=best,
        runs_per_s_goal=GOAL_RUNS_PER_S,
        runs_per_s_stretch=STRETCH_RUNS_PER_S,
        goal_met=bool(best >= GOAL_RUNS_PER_S),
        goal_met_on_one_thread=bool(out["threads_1_runs_per_s"] >= GOAL_RUNS_PER_S),
        stretch_met=bool(best >= STRETCH_RUNS_PER_S),
    )
    # baseline: the same runs through solve_ivp at the setting the single-run
    # benchmark picks (the fastest under the accuracy goal on the nominal robot)
    rhs = plain_rhs(dyn, dyn)
    q_ref = (
        solve_ivp(
            rhs, (0, HORIZON_S), np.zeros(18), "DOP853", t_eval=_t_eval(), rtol=1e-12, atol=1e-14
        )
        .y[:6]
        .T
    )
    setting = _baseline(rhs, q_ref)
    method, rtol = setting["method"], setting["rtol"]
    t_eval, diff, c0, t0 = _t_eval(), 0.0, time.process_time(), time.perf_counter()
    for k in range(subset):
        true = Dynamics(dyn.robot, scaled(dyn.params, scales[k]))
        sol = solve_ivp(
            plain_rhs(dyn, true),
            (0, HORIZON_S),
            np.zeros(18),
            method,
            t_eval=t_eval,
            rtol=rtol,
            atol=rtol * 1e-2,
        )
        diff = max(diff, float(np.max(np.abs(sol.y[:6].T - results[1].outputs["q_link"][k]))))
    wall = time.perf_counter() - t0
    out.update(
        baseline_solver=f"{method} rtol={rtol:g} atol={rtol * 1e-2:g}",
        baseline_subset_runs=subset,
        baseline_runs_per_s=subset / wall,
        baseline_cpu_s_per_run=(time.process_time() - c0) / subset,
        ratio=best / (subset / wall),
        max_abs_diff_rad=diff,
        load_average_1min=os.getloadavg()[0],
    )
    return out


def _lanes_against_scalar(loop, dt, params, n_runs, lanes_traj, out) -> dict[str, Any]:
    """One thread: the lanes (``out``'s ``threads_1``, the default math) against the
    scalar build and the vector-math lanes, runs per CPU second and the largest
    differences."""
    kw = {"output_dt": OUTPUT_DT_S, "params": params, "engine": "compiled", "threads": 1}
    saved = {k: os.environ.get(k) for k in ("SERVOCELL_LANES", "SERVOCELL_LANE_MATH")}
    figures: dict[str, Any] = {
        "lanes": lanes_traj.build["lanes"],
        "lane_math": lanes_traj.build["lane_math"],
        "lane_compile_s": lanes_traj.build["lane_compile_s"],
    }
    runs = {}
    try:
        for label, env in (
            ("scalar", {"SERVOCELL_LANES": "1"}),
            ("vector", {"SERVOCELL_LANE_MATH": "vector"}),
        ):
            os.environ.update(env)
            sec, cpu, runs[label] = best_of(lambda: sim.simulate(loop, HORIZON_S, dt, **kw), 3)
            for k in env:
                os.environ.pop(k)
                if saved[k] is not None:
                    os.environ[k] = saved[k]
            figures[f"{label}_runs_per_cpu_s"] = n_runs / cpu
            figures[f"{label}_threads_1_s"] = sec
            figures[f"{label}_lanes"] = runs[label].build["lanes"]
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    ref, vec = runs["scalar"], runs["vector"]
    rate = n_runs / out["threads_1_cpu_s"]

    def rel(a, b) -> float:  # the measure, |a - b| / max(1, |b|)
        return float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b))))

    figures.update(
        runs_per_cpu_s=rate,
        runs_per_cpu_s_goal=GOAL_RUNS_PER_CPU_S,
        runs_per_cpu_s_stretch=STRETCH_RUNS_PER_CPU_S,
        runs_per_cpu_s_goal_met=bool(rate >= GOAL_RUNS_PER_CPU_S),
        runs_per_cpu_s_stretch_met=bool(rate >= STRETCH_RUNS_PER_CPU_S),
        vector_runs_per_cpu_s_goal_met=bool(
            figures["vector_runs_per_cpu_s"] >= GOAL_RUNS_PER_CPU_S
        ),
        lanes_ratio_cpu=rate / figures["scalar_runs_per_cpu_s"],
        vector_ratio_cpu=figures["vector_runs_per_cpu_s"] / figures["scalar_runs_per_cpu_s"],
        lanes_bitwise_equal=bool(
            np.array_equal(lanes_traj.outputs["q_link"], ref.outputs["q_link"])
            and np.array_equal(lanes_traj.x, ref.x)
            and np.array_equal(lanes_traj.stable, ref.stable)
        ),
        # outputs q_link (rad), then the states (q, qd, the controllers' integrator
        # states up to ~3e4)
        vector_max_diff_rel=rel(vec.outputs["q_link"], ref.outputs["q_link"]),
        vector_state_max_abs_diff=float(np.max(np.abs(vec.x - ref.x))),
        vector_state_max_diff_rel=rel(vec.x, ref.x),
        vector_stable_equal=bool(np.array_equal(vec.stable, ref.stable)),
        lanes_load_average_1min=os.getloadavg()[0],
    )
    return figures
