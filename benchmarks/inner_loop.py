"""Benchmark ``inner_loop_6dof``: 1 s of the Figure 11 loop, ours against plain solve_ivp.

Both sides simulate the same continuous loop (nominal = true estimated IRB 4600,
Youla joint controllers, step to q_R) with the same Pinocchio calls per derivative
evaluation (``rnea`` for the interface, ``aba`` for the plant). Each side's error is
measured against a DOP853 rtol 1e-12 reference; the baseline runs at the loosest
tolerance that keeps its error under 1e-6 rad, ours at the largest step that does.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from servocell.loops.joint import (
    InnerJointLoop,
    JointController,
    NonlinearInterface,
    RobotPlant,
    youla_joint_controller,
)
from servocell.loops.reference import StepReference
from servocell.robots.models.irb4600 import irb4600_dynamics
from servocell.sim.integrate import simulate

HORIZON_S = 1.0
OUTPUT_DT_S = 1e-3
GOAL_ERROR_RAD = 1e-6
Q_R = np.deg2rad([30.0, 60.0, -45.0, 15.0, 45.0, 90.0])


def _plain_rhs(dyn, tau: float):
    """The same loop written out by hand for solve_ivp: x = [q, qd, xc]."""
    model, data, B = dyn.model, dyn.data, dyn.B
    # G = (3 tau s + 1) / (tau^3 s + 3 tau^2) = d + c / (s + p)
    p = 3.0 / tau
    d = 3.0 / tau**2
    c = (1.0 - d * 3.0 * tau**2) / tau**3  # residue of the strictly proper part

    def rhs(t, x):
        q, qd, xc = x[:6], x[6:12], x[12:]
        e = Q_R - q
        v = c * xc + d * e
        u = pin.rnea(model, data, q, qd, v) + B * qd
        qdd = pin.aba(model, data, q, qd, u - B * qd)
        return np.concatenate([qd, qdd, -p * xc + e])

    return rhs


def _time(fn, repeat: int = 3) -> tuple[float, Any]:
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def run() -> dict[str, Any]:
    """Time both sides and return the ``inner_loop_6dof`` figures."""
    dyn = irb4600_dynamics()
    tau = 0.01
    t_eval = np.arange(round(HORIZON_S / OUTPUT_DT_S) + 1) * OUTPUT_DT_S
    rhs = _plain_rhs(dyn, tau)
    x0 = np.zeros(18)
    ref = solve_ivp(rhs, (0, HORIZON_S), x0, "DOP853", t_eval=t_eval, rtol=1e-12, atol=1e-14)
    q_ref = ref.y[:6].T

    # baseline: the loosest tolerance (and the fastest of the usual solvers) under the goal
    baseline = None
    for method in ("RK45", "DOP853", "LSODA"):
        for rtol in (1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10):
            sol = solve_ivp(
                rhs, (0, HORIZON_S), x0, method, t_eval=t_eval, rtol=rtol, atol=rtol * 1e-2
            )
            err = float(np.max(np.abs(sol.y[:6].T - q_ref)))
            if sol.success and err < GOAL_ERROR_RAD:
                seconds, sol = _time(
                    lambda m=method, r=rtol: solve_ivp(
                        rhs, (0, HORIZON_S), x0, m, t_eval=t_eval, rtol=r, atol=r * 1e-2
                    )
                )
                if baseline is None or seconds < baseline["seconds"]:
                    baseline = {
                        "seconds": seconds,
                        "solver": f"{method} rtol={rtol:g} atol={rtol * 1e-2:g}",
                        "q": sol.y[:6].T,
                        "error": err,
                    }
                break

    # ours: the largest step whose error is under the goal
    loop = InnerJointLoop(
        RobotPlant(dyn),
        NonlinearInterface(dyn),
        JointController.from_tf(youla_joint_controller(tau), 6),
        StepReference(Q_R[None]),
    )
    xl0 = loop.initial_state(np.zeros((1, 6)))
    ours = None
    for dt in (1e-3, 5e-4, 2.5e-4, 1.25e-4):
        traj = simulate(loop, xl0, HORIZON_S, dt, output_dt=OUTPUT_DT_S)
        err = float(np.max(np.abs(traj.outputs["q_link"][0] - q_ref)))
        if err < GOAL_ERROR_RAD:
            seconds, traj = _time(
                lambda d=dt: simulate(loop, xl0, HORIZON_S, d, output_dt=OUTPUT_DT_S)
            )
            ours = {"seconds": seconds, "dt": dt, "q": traj.outputs["q_link"][0], "error": err}
            break
    if ours is None or baseline is None:
        raise RuntimeError("no setting met the accuracy goal")
    rtf = HORIZON_S / ours["seconds"]
    return {
        "servocell_s": ours["seconds"],
        "baseline_s": baseline["seconds"],
        "ratio": baseline["seconds"] / ours["seconds"],
        "real_time_factor": rtf,
        "real_time_factor_goal": 50.0,
        "goal_met": bool(rtf >= 50.0),
        "max_abs_diff_rad": float(np.max(np.abs(ours["q"] - baseline["q"]))),
        "servocell_error_rad": ours["error"],
        "baseline_error_rad": baseline["error"],
        "servocell_dt_s": ours["dt"],
        "baseline_solver": baseline["solver"],
        "mode": "continuous",
    }
