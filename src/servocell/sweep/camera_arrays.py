"""The minimal camera loop of a whole chunk as arrays: every run of the chunk at once.

The ``minimal`` realization of :func:`servocell.sweep.camera_loops.camera_loop_diagram`
(valid when ``tau_in_s == tau_in_design_s``, ideal camera) is two states per run,
``[q_v, q_v']``, and one ``tan``:

    q_v'  = w
    w'    = -2 zeta wn w + (wn^2 / C1) (u_bar - fu tan(q_v + offset))

:func:`minimal_loop_arrays` integrates it with the classical RK4 of the simulator
(:func:`servocell.sim.integrate.rk4_step`'s and the compiled engine's order of
operations, the same freeze of a run that leaves ``bound``) with each state a
contiguous ``(B,)`` array, so one numpy operation serves every run of the chunk.
The compiled engine runs the diagram's C code run by run instead; for this small
loop the arrays are several times faster (``benchmarks/sweep_throughput.py``).

Every operation is elementwise (no sums or products across runs), so a run's
numbers do not depend on the other runs of its chunk, bit for bit. Each arithmetic
operation is the one the diagram's C code performs, with the same rounding; only
``tan`` is numpy's rather than the C library's (both within a few units in the
last place), so a run agrees with the same run simulated alone through the
diagram to rounding (the tests assert 1e-12 of the distance on ``u``).
"""

from __future__ import annotations

import numpy as np

from servocell.sim import engines
from servocell.sim.integrate import step_grid
from servocell.sim.trajectory import Trajectory
from servocell.sweep.camera_loops import CameraLoopParams

__all__ = ["minimal_loop_arrays"]

_BLOCK = 8  # output instants per copy into the run-major records


class _Rhs:
    """``w'`` of every run, into preallocated buffers (no temporaries per stage)."""

    def __init__(self, p: CameraLoopParams) -> None:
        self.p = p
        # the LTI block's A[1, 1] and the gain, as camera_loops builds them
        self.a11 = -2.0 * p.zeta * p.wn
        self.tmp = np.empty(p.batch)

    def accel(self, q: np.ndarray, w: np.ndarray, out: np.ndarray) -> np.ndarray:
        """``w' = a11 w + K (target - fu tan(q + offset))`` into ``out``, (B,)."""
        p, tmp = self.p, self.tmp
        np.add(q, p.offset, out=tmp)
        np.tan(tmp, out=tmp)
        np.multiply(p.fu, tmp, out=tmp)
        np.subtract(p.target, tmp, out=tmp)
        np.multiply(p.K, tmp, out=tmp)
        np.multiply(self.a11, w, out=out)
        np.add(out, tmp, out=out)
        return out


def _outputs(p: CameraLoopParams, half, q: np.ndarray, u: np.ndarray, in_view: np.ndarray) -> None:
    """The projection's ``u = fu tan(q + offset)`` and ``in_view`` (0/1) at one instant."""
    theta = q + p.offset
    np.multiply(p.fu, np.tan(theta), out=u)
    in_view[:] = np.abs(theta) <= half


def minimal_loop_arrays(
    p: CameraLoopParams,
    horizon_s: float,
    dt_s: float,
    output_dt_s: float,
    bound: float = 1e6,
) -> Trajectory:
    """Simulate the minimal camera loop of every run of ``p`` at once (RK4, continuous).

    Parameters
    ----------
    p : CameraLoopParams
        ``B`` runs; ``tau_in_s`` must equal ``tau_in_design_s`` (the minimal
        realization's premise, checked by the caller).
    horizon_s, dt_s, output_dt_s : float, s
        Horizon, RK4 step and output spacing (as :func:`servocell.sim.simulate`).
    bound : float
        A run whose ``|q_v|`` or ``|q_v'|`` exceeds it (or turns non-finite) is
        unstable, frozen at its last state (:func:`servocell.sim.simulate`'s rule).

    Returns
    -------
    Trajectory
        ``t (K,)``, outputs ``u`` (m) and ``in_view`` (0/1), each (B, K);
        ``stable``, ``diverged_at`` (B,); ``x`` (B, K, 0): the states are not
        recorded (a chunk's metrics read only the outputs).
    """
    n_steps, every = step_grid(horizon_s, dt_s, output_dt_s)
    engines.note("numpy")
    B = p.batch
    n_out = n_steps // every + 1
    # run-major, as the metrics read them (row blocks); each instant is written
    # contiguously into a time-major block of _BLOCK instants, copied over whole
    # (measured on 4096 runs: a strided write per instant, a larger block that leaves
    # the cache, or the metrics reading a time-major record all cost more)
    u_rec = np.empty((B, n_out))
    view_rec = np.empty((B, n_out))
    u_blk, view_blk = np.empty((_BLOCK, B)), np.empty((_BLOCK, B))
    q, w = np.zeros(B), np.zeros(B)
    q_new, w_new = np.empty(B), np.empty(B)
    rhs = _Rhs(p)
    qs = np.empty(B)
    # the stage values of w are the stages of q' = w: k1 of q is w itself
    ws = [np.empty(B) for _ in range(3)]
    kw = [np.empty(B) for _ in range(4)]
    alive = np.ones(B, dtype=bool)
    diverged_at = np.full(B, np.inf)
    half = 0.5 * dt_s
    half_view = p.angle_of_view / 2

    def record(k: int) -> None:
        j = k % _BLOCK
        _outputs(p, half_view, q, u_blk[j], view_blk[j])
        if j == _BLOCK - 1 or k == n_out - 1:
            u_rec[:, k - j : k + 1] = u_blk[: j + 1].T
            view_rec[:, k - j : k + 1] = view_blk[: j + 1].T

    record(0)
    n_alive = B
    with np.errstate(over="ignore", invalid="ignore"):  # a diverging run is frozen below
        for step in range(n_steps):
            t = step * dt_s
            if n_alive:
                kq = [w]
                rhs.accel(q, w, kw[0])
                for s, h in ((1, half), (2, half), (3, dt_s)):
                    np.multiply(h, kq[s - 1], out=qs)
                    np.add(q, qs, out=qs)
                    np.multiply(h, kw[s - 1], out=ws[s - 1])
                    np.add(w, ws[s - 1], out=ws[s - 1])
                    kq.append(ws[s - 1])
                    rhs.accel(qs, ws[s - 1], kw[s])
                _combine(q, kq, dt_s, q_new)
                _combine(w, kw, dt_s, w_new)
                n_alive = _freeze(q, w, q_new, w_new, alive, diverged_at, t + dt_s, bound)
                # the new states become the current ones; the old buffers are reused
                q, q_new, w, w_new = q_new, q, w_new, w
            if (step + 1) % every == 0:
                record((step + 1) // every)
    return Trajectory(
        t=np.arange(n_out) * (every * dt_s),
        x=np.empty((B, n_out, 0)),
        outputs={"u": u_rec, "in_view": view_rec},
        stable=alive.copy(),
        diverged_at=diverged_at,
        mode="continuous",
        dt=dt_s,
        engine="numpy",
    )


def _combine(x: np.ndarray, k: list[np.ndarray], dt: float, out: np.ndarray) -> None:
    """``((k2 + k3) 2 + k1 + k4) (dt/6) + x`` into ``out``: the simulator's order."""
    np.add(k[1], k[2], out=out)
    out *= 2.0
    out += k[0]
    out += k[3]
    out *= dt / 6.0
    out += x


def _freeze(q, w, q_new, w_new, alive, diverged_at, t: float, bound: float) -> int:
    """Keep the old state of runs that left ``bound`` at ``t`` (in place); runs alive."""
    # one reduction per state decides the usual case; NaN fails the comparisons
    if alive.all() and all(
        bool(np.max(v) <= bound and np.min(v) >= -bound) for v in (q_new, w_new)
    ):
        return alive.size
    ok = (np.abs(q_new) <= bound) & (np.abs(w_new) <= bound)
    bad = alive & ~ok
    diverged_at[bad] = t
    alive &= ~bad
    np.copyto(q_new, q, where=~alive)
    np.copyto(w_new, w, where=~alive)
    return int(alive.sum())
