"""Scenario ``ibvs-siso``: classical IBVS against the Youla design on case 1's camera arm.

Case 1 of Section 6.4 (Figure 16: ``phi = 20 deg``, ``d = 0``, ``fu = 2.8 mm``,
``tau_in = 0.01 s``, target ``u = 0``) with the same plant (inner loop ``T_in`` and the
nonlinear camera of Eq. 43), driven by

- the classical IBVS law (Section 3) commanding the joint rate, integrated into the
  joint reference (:class:`servocell.loops.ibvs_siso.IBVSLoop`), over a gain sweep
  from slow to unstable, with the current interaction entry (and, for comparison,
  the desired and mean ones);
- the paper's model-linearization (Youla) design at case 1's ``zeta_opt`` (the same
  zeta sweep and criterion as ``fig16``), and, at that zeta, over a sweep of ``wn``.

Comparisons, all continuous-time on both sides except the noise one, which is
sampled-data on both sides:

- speed: settling time of each design;
- equal peak control effort: the effort is the peak joint speed ``|dq_v/dt|`` (the
  Youla controller has a direct feedthrough, so its ``q_R`` jumps at t = 0 and the
  peak ``|dq_R/dt|`` is unbounded for it); the IBVS gain with Youla's peak joint
  speed is interpolated over a fine gain sweep and then simulated;
- equal settling time: the IBVS gain that settles as fast as Youla, and the efforts;
- the same measurement noise: both laws fed by the same camera (``frame_rate_hz``,
  per-frame std ``noise_frame_sigma_m``, mean of M frames held) with the *same*
  noise realization; the steady-state std of ``u`` is that of the noisy run minus its
  noise-free twin.

Stability: the current-interaction law commands ``-lambda sin(theta) cos(theta)``,
a bounded rate, so above the limit the loop settles into a limit cycle instead of
diverging. A run is therefore stable when it does not diverge *and* its error peak
over the last ``stability_window_s`` is below ``stability_decay_ratio`` times the
peak over the window before (or below ``1e-9`` of the distance).

Scope: both designs see the nominal plant. The Youla controller cancels ``T_in``
exactly (``Y = T_out / P``), which is where its advantage at equal effort comes from;
how much of it survives an inner loop that differs from its model is not tested here.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import matplotlib
import numpy as np

from servocell.control import youla
from servocell.loops.camera_siso import (
    AveragedModelLinearizationLoop,
    CameraArm,
    ModelLinearizationLoop,
    model_linearization_controller,
)
from servocell.loops.ibvs_siso import AveragedIBVSLoop, IBVSLoop, stability_limit
from servocell.scenarios._plot import COLORS, figure
from servocell.scenarios.camera_adjustment import CASES, COMMON, _arm, _run_metrics, _zeta_opt
from servocell.scenarios.registry import ScenarioResult, register
from servocell.sim.integrate import Trajectory, simulate
from servocell.sim.lti import LTIBlock

_COMMON_KEYS = (
    "fu_m",
    "angle_of_view_deg",
    "tau_in_s",
    "wn_rad_s",
    "target_m",
    "horizon_s",
    "dt_s",
    "output_dt_s",
    "zeta_sweep",
    "zeta_opt_max_overshoot_pct",
    "noise_frame_sigma_m",
    "noise_frame_rate_hz",
    "noise_horizon_s",
    "noise_window_s",
    "seed",
)

PARAMS: dict[str, Any] = {
    **{k: COMMON[k] for k in _COMMON_KEYS},
    "phi_deg": CASES["fig16"]["phi_deg"],
    "d_deg": CASES["fig16"]["d_deg"],
    "gains_per_s": [1.0, 2.0, 5.0, 10.0, 20.0, 40.0, 60.0, 80.0, 100.0, 150.0, 175.0, 190.0],
    "fine_gains_per_s": [float(f"{g:.4g}") for g in np.geomspace(1.0, 250.0, 49)],
    "interaction_variants": ["desired", "mean"],
    "youla_wn_sweep_rad_s": [2.0, 3.0, 5.0, 7.0, 10.0, 14.0, 20.0, 28.0, 40.0, 56.0],
    "noise_frames": [1, 4],
    "noise_realizations": 16,
    "stability_window_s": 1.0,
    "stability_decay_ratio": 0.99,
}


@dataclass(frozen=True, eq=False)
class _YoulaWnBatch:
    """:class:`ModelLinearizationLoop` with ``wn`` per run (it takes one ``wn`` per batch).

    The same blocks, built from the public :func:`model_linearization_controller`:
    ``q_R = G_out(wn_b, zeta_b) (u* - u)`` into the arm. States: arm, then controller.
    """

    arm: CameraArm
    wn: np.ndarray
    zeta: np.ndarray
    target: float
    controller: LTIBlock = field(init=False, repr=False)

    def __post_init__(self) -> None:
        C1 = youla.camera_linearization_gain(self.arm.fu, float(self.arm.phi[0]))
        tfs = [
            model_linearization_controller(C1, self.arm.tau_in, float(w), float(z))
            for w, z in zip(self.wn, self.zeta, strict=True)
        ]
        object.__setattr__(self, "controller", LTIBlock.from_tf(tfs))

    @property
    def nx(self) -> int:
        return self.arm.nx + self.controller.n

    def derivatives(self, t: float, x: np.ndarray) -> np.ndarray:
        xi, xc = x[:, : self.arm.nx], x[:, self.arm.nx :]
        e = self.target - self.arm.feature(xi)
        q_R = self.controller.output(xc, e)
        return np.concatenate(
            [self.arm.derivatives(xi, q_R), self.controller.derivatives(xc, e)], axis=1
        )

    def outputs(self, t: float, x: np.ndarray) -> dict[str, np.ndarray]:
        xi = x[:, : self.arm.nx]
        return {"u": self.arm.feature(xi), "in_view": self.arm.in_view(xi).astype(float)}


@dataclass(frozen=True, eq=False)
class _Stack:
    """Independent batched systems run as one batch: rows stacked, states zero-padded.

    One integration pass instead of one per system (the fixed-step loop's cost is
    mostly per step, barely per run). Outputs are the keys every system has.
    """

    systems: tuple[Any, ...]
    sizes: tuple[int, ...]
    rows: tuple[slice, ...] = field(init=False)

    def __post_init__(self) -> None:
        edges = itertools.accumulate((0, *self.sizes))
        object.__setattr__(self, "rows", tuple(slice(a, b) for a, b in itertools.pairwise(edges)))

    @property
    def nx(self) -> int:
        return max(s.nx for s in self.systems)

    def stack(self, parts: list[np.ndarray], width: int) -> np.ndarray:
        out = np.zeros((sum(self.sizes), width))
        for sl, part in zip(self.rows, parts, strict=True):
            out[sl, : part.shape[1]] = part
        return out

    def _args(self, x, z):
        for s, sl in zip(self.systems, self.rows, strict=True):
            yield s, sl, (x[sl, : s.nx],) if z is None else (x[sl, : s.nx], z[sl, : s.nz])

    def derivatives(self, t: float, x: np.ndarray, z: np.ndarray | None = None) -> np.ndarray:
        return self.stack([s.derivatives(t, *a) for s, _sl, a in self._args(x, z)], self.nx)

    def outputs(self, t: float, x: np.ndarray, z: np.ndarray | None = None):
        outs = [s.outputs(t, *a) for s, _sl, a in self._args(x, z)]
        keys = set.intersection(*(set(o) for o in outs))
        return {k: np.concatenate([np.asarray(o[k], dtype=float) for o in outs]) for k in keys}

    def part(self, traj: Trajectory, i: int) -> Trajectory:
        """The trajectory of system ``i`` alone."""
        sl = self.rows[i]
        return Trajectory(
            t=traj.t,
            x=traj.x[sl, :, : self.systems[i].nx],
            outputs={k: v[sl] for k, v in traj.outputs.items()},
            stable=traj.stable[sl],
            diverged_at=traj.diverged_at[sl],
            mode=traj.mode,
            dt=traj.dt,
        )


@dataclass(frozen=True, eq=False)
class _SampledStack(_Stack):
    """:class:`_Stack` of sampled-data systems with one common period."""

    @property
    def nz(self) -> int:
        return max(s.nz for s in self.systems)

    @property
    def period(self) -> float:
        periods = {s.period for s in self.systems}
        if len(periods) != 1:
            raise ValueError(f"stacked systems need one period, got {sorted(periods)}")
        return periods.pop()

    def update(self, t: float, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        return self.stack([s.update(t, *a) for s, _sl, a in self._args(x, z)], self.nz)


def _run_together(p: Mapping[str, Any], systems, x0s, z0s=None, horizon=None) -> list[Trajectory]:
    """Simulate independent systems in one pass; one trajectory per system."""
    sizes = tuple(x.shape[0] for x in x0s)
    st = (_Stack if z0s is None else _SampledStack)(tuple(systems), sizes)
    z0 = None if z0s is None else st.stack(list(z0s), st.nz)
    traj = simulate(
        st,
        st.stack(list(x0s), st.nx),
        p["horizon_s"] if horizon is None else horizon,
        p["dt_s"],
        output_dt=p["output_dt_s"],
        z0=z0,
    )
    return [st.part(traj, i) for i in range(len(systems))]


def _joint_speed(traj: Trajectory, arm: CameraArm, b: int) -> np.ndarray:
    """``dq_v/dt`` (K,), rad/s, of run ``b`` from its inner-loop states."""
    return arm.q_v_rate(traj.x[b, :, : arm.nx])


def _metrics(
    traj: Trajectory, b: int, arm: CameraArm, p: Mapping[str, Any], speed: np.ndarray | None = None
) -> dict[str, Any]:
    """Step metrics of run ``b`` (DESIGN.md definitions) with the decay test for stability."""
    target = p["target_m"]
    m = _run_metrics(traj, b, target)
    valid = traj.valid()[b]
    e = np.abs(traj.outputs["u"][b] - target)
    distance = abs(traj.outputs["u"][b, 0] - target)
    w = p["stability_window_s"]
    t_end = traj.t[-1]
    last = float(np.max(e[traj.t >= t_end - w]))
    prev = float(np.max(e[(traj.t >= t_end - 2 * w) & (traj.t < t_end - w)]))
    ratio = last / prev if prev > 0 else 0.0
    decaying = last <= 1e-9 * distance or ratio < p["stability_decay_ratio"]
    stable = bool(m["stable"] and decaying)
    if not stable:
        for k in ("overshoot_pct", "settling_time_s", "rise_time_s", "final_error_m"):
            m[k] = None
        m["settled"] = False
    m["stable"] = stable
    m["left_view"] = bool(np.any(traj.outputs["in_view"][b][valid] < 0.5))
    m["decay_ratio_last_window"] = ratio
    speed = _joint_speed(traj, arm, b) if speed is None else speed
    m["peak_joint_speed_rad_s"] = float(np.max(np.abs(speed[valid])))
    return m


def _best(rows: list[dict[str, Any]], max_overshoot: float) -> dict[str, Any] | None:
    ok = [r for r in rows if r["stable"] and r["settled"] and r["overshoot_pct"] <= max_overshoot]
    return min(ok, key=lambda r: r["settling_time_s"]) if ok else None


def _interp_gain(rows: list[dict[str, Any]], key: str, value: float) -> float | None:
    """Gain at which ``key`` (monotone over ``rows``, sorted by gain) equals ``value``."""
    x = np.array([r[key] for r in rows], dtype=float)
    g = np.log([r["gain"] for r in rows])
    order = np.argsort(x)
    x, g = x[order], g[order]
    if rows and (np.any(np.diff(x) <= 0) or not x[0] <= value <= x[-1]):
        return None
    return float(np.exp(np.interp(value, x, g))) if rows else None


def _ibvs_sweep(p: Mapping[str, Any]) -> tuple[IBVSLoop, list[float], list[str]]:
    """The IBVS batch: the gain sweep, the fine sweep, then the interaction variants."""
    gains = list(p["gains_per_s"])
    fine = list(p["fine_gains_per_s"])
    variants = list(p["interaction_variants"])
    all_gains = gains + fine + gains * len(variants)
    choice = ["current"] * (len(gains) + len(fine)) + [v for v in variants for _ in gains]
    loop = IBVSLoop(_arm(p, len(all_gains)), np.array(all_gains), p["target_m"], tuple(choice))
    return loop, all_gains, choice


def _ibvs_rows(p, traj, loop, all_gains, choice) -> tuple[list, list, list]:
    def row(b: int) -> dict[str, Any]:
        return {"gain": all_gains[b], "interaction": choice[b], **_metrics(traj, b, loop.arm, p)}

    n, nf = len(p["gains_per_s"]), len(p["fine_gains_per_s"])
    rows = [row(b) for b in range(len(all_gains))]
    return rows[:n], rows[n : n + nf], rows[n + nf :]


def _noise(p: Mapping[str, Any], zeta_opt: float, gains: dict[str, float]) -> dict[str, Any]:
    """Both designs under the same camera and the same noise realizations (sampled-data).

    For each M, ``R = noise_realizations`` noisy runs and one noise-free twin (same
    sampling and averaging latency). The steady-state std is the RMS of ``u_noisy -
    u_clean`` over the last ``noise_window_s`` pooled over the R realizations (the
    deviation has zero mean by construction, so no window mean is removed: that would
    bias slow loops low); ``steady_std_se_m`` is its standard error over realizations.
    The Youla runs draw channel ``k`` of each frame's draw, and the IBVS runs on the
    same layout take the same channel, so both see identical noise sequences.
    """
    frames = [int(m) for m in p["noise_frames"]]
    R = int(p["noise_realizations"])
    nf = len(frames)
    # layout: [M_0 x R noisy, ..., M_nf-1 x R noisy, clean twins M_0 .. M_nf-1]
    lay_frames = np.array([m for m in frames for _ in range(R)] + frames, dtype=float)
    lay_sigma = np.r_[np.full(nf * R, p["noise_frame_sigma_m"]), np.zeros(nf)]
    n = lay_frames.size
    hz, seed = p["noise_frame_rate_hz"], p["seed"]
    T = p["noise_horizon_s"]

    ml = ModelLinearizationLoop(_arm(p, n), p["wn_rad_s"], np.full(n, zeta_opt), p["target_m"])
    cam_y = AveragedModelLinearizationLoop(ml, hz, lay_frames, lay_sigma, seed)

    names = list(gains)
    k = len(names)
    ib = IBVSLoop(_arm(p, n * k), np.repeat([gains[g] for g in names], n), p["target_m"])
    cam_i = AveragedIBVSLoop(
        ib, hz, np.tile(lay_frames, k), np.tile(lay_sigma, k), seed, np.tile(np.arange(n), k)
    )
    (xy, zy), (xi, zi) = cam_y.initial_state(), cam_i.initial_state()
    tr_y, tr_i = _run_together(p, [cam_y, cam_i], [xy, xi], [zy, zi], horizon=T)

    window = tr_y.t >= T - p["noise_window_s"]

    def std(tr: Trajectory, offset: int, i: int) -> tuple[float | None, float | None]:
        noisy = offset + i * R + np.arange(R)
        clean = offset + nf * R + i
        if not (np.all(tr.stable[noisy]) and tr.stable[clean]):
            return None, None
        d = tr.outputs["u"][noisy][:, window] - tr.outputs["u"][clean, window]
        ms = np.mean(d**2, axis=1)  # per realization
        rms = float(np.sqrt(np.mean(ms)))
        se = float(np.std(ms, ddof=1) / np.sqrt(R) / (2 * rms)) if R > 1 and rms > 0 else None
        return rms, se

    runs = []
    for i, m in enumerate(frames):
        base = {
            "frames": m,
            "frame_sigma_m": p["noise_frame_sigma_m"],
            "frame_rate_hz": hz,
            "measurement_std_m": p["noise_frame_sigma_m"] / np.sqrt(m),
            "averaging_latency_s": m / (2.0 * hz),
            "realizations": R,
            "seed": seed,
        }
        sd, se = std(tr_y, 0, i)
        runs.append(
            {
                "design": "youla",
                "label": "youla_zeta_opt",
                "zeta": zeta_opt,
                "gain": None,
                **base,
                "steady_std_m": sd,
                "steady_std_se_m": se,
            }
        )
        for j, g in enumerate(names):
            sd, se = std(tr_i, j * n, i)
            runs.append(
                {
                    "design": "ibvs",
                    "label": g,
                    "zeta": None,
                    "gain": gains[g],
                    **base,
                    "steady_std_m": sd,
                    "steady_std_se_m": se,
                }
            )
    # the same realization: every IBVS block's measurement error at t = 0 is Youla's
    err_y = tr_y.outputs["measured"][:, 0] - tr_y.outputs["u"][:, 0]
    err_i = (tr_i.outputs["measured"][:, 0] - tr_i.outputs["u"][:, 0]).reshape(k, n)
    same = bool(np.allclose(err_i, err_y[None, :], rtol=1e-9, atol=1e-18))
    return {"runs": runs, "same_noise_realization": same, "mode": tr_i.mode}


def run(p: Mapping[str, Any]) -> ScenarioResult:
    """Run the scenario ``ibvs-siso`` (parameters: :data:`PARAMS`)."""
    target = p["target_m"]
    max_os = p["zeta_opt_max_overshoot_pct"]

    # Youla (model linearization): the fig16 zeta sweep gives zeta_opt
    # (one pass with the IBVS gain sweep, the fine sweep and the interaction variants)
    zs = list(p["zeta_sweep"])
    ml = ModelLinearizationLoop(_arm(p, len(zs)), p["wn_rad_s"], np.array(zs), target)
    ib, all_gains, choice = _ibvs_sweep(p)
    tr_ml, tr_ib = _run_together(p, [ml, ib], [ml.initial_state(), ib.initial_state()])
    zeta_rows = [{"zeta": z, **_metrics(tr_ml, b, ml.arm, p)} for b, z in enumerate(zs)]
    zeta_opt = _zeta_opt(zeta_rows, max_os)
    if zeta_opt is None:
        raise RuntimeError("no zeta in the sweep meets the overshoot criterion")
    b_opt = zs.index(zeta_opt)
    youla_row = zeta_rows[b_opt]

    # IBVS: the gain sweep, a fine sweep for interpolation, interaction variants
    runs, fine_rows, var_rows = _ibvs_rows(p, tr_ib, ib, all_gains, choice)
    stable_gains = [r["gain"] for r in runs if r["stable"]]
    unstable_gains = [r["gain"] for r in runs if not r["stable"]]
    max_stable = max(stable_gains) if stable_gains else None
    fine_stable = [r["gain"] for r in fine_rows if r["stable"]]
    fine_unstable = [r["gain"] for r in fine_rows if not r["stable"]]
    lim, w_lim = stability_limit(p["tau_in_s"])

    every = runs + fine_rows
    best = _best(every, max_os)
    best_any = min(
        (r for r in every if r["stable"] and r["settled"]), key=lambda r: r["settling_time_s"]
    )

    # equal effort and equal settling: interpolate over the fine sweep, then simulate
    mono = [
        r for r in fine_rows if r["stable"] and r["settled"] and best and r["gain"] <= best["gain"]
    ]
    g_eff = _interp_gain(mono, "peak_joint_speed_rad_s", youla_row["peak_joint_speed_rad_s"])
    g_set = _interp_gain(mono, "settling_time_s", youla_row["settling_time_s"])
    confirm_gains = [g for g in (g_eff, g_set) if g is not None]

    # Youla at zeta_opt over wn (its settling-vs-effort curve) with the IBVS runs at the
    # interpolated gains, in one pass
    wns = list(p["youla_wn_sweep_rad_s"])
    yw = _YoulaWnBatch(_arm(p, len(wns)), np.array(wns), np.full(len(wns), zeta_opt), target)
    cf = IBVSLoop(_arm(p, max(len(confirm_gains), 1)), np.array(confirm_gains or [1.0]), target)
    tr_yw, tr_cf = _run_together(p, [yw, cf], [np.zeros((len(wns), yw.nx)), cf.initial_state()])
    wn_rows = [
        {"wn_rad_s": w, "zeta": zeta_opt, **_metrics(tr_yw, b, yw.arm, p)}
        for b, w in enumerate(wns)
    ]
    by_gain = {
        g: {"gain": g, **_metrics(tr_cf, b, cf.arm, p)} for b, g in enumerate(confirm_gains)
    }
    eq_eff = eq_set = None
    if g_eff is not None:
        r = by_gain[g_eff]
        eq_eff = {
            "youla_peak_joint_speed_rad_s": youla_row["peak_joint_speed_rad_s"],
            "youla_settling_time_s": youla_row["settling_time_s"],
            "youla_overshoot_pct": youla_row["overshoot_pct"],
            "ibvs_gain": g_eff,
            "ibvs_peak_joint_speed_rad_s": r["peak_joint_speed_rad_s"],
            "ibvs_settling_time_s": r["settling_time_s"],
            "ibvs_overshoot_pct": r["overshoot_pct"],
            "ibvs_over_youla_settling": (
                r["settling_time_s"] / youla_row["settling_time_s"] if r["settled"] else None
            ),
        }
    if g_set is not None:
        r = by_gain[g_set]
        eq_set = {
            "youla_settling_time_s": youla_row["settling_time_s"],
            "youla_peak_joint_speed_rad_s": youla_row["peak_joint_speed_rad_s"],
            "ibvs_gain": g_set,
            "ibvs_settling_time_s": r["settling_time_s"],
            "ibvs_peak_joint_speed_rad_s": r["peak_joint_speed_rad_s"],
            "ibvs_overshoot_pct": r["overshoot_pct"],
            "ibvs_over_youla_peak_speed": (
                r["peak_joint_speed_rad_s"] / youla_row["peak_joint_speed_rad_s"]
            ),
        }

    # the effort curves compared point by point: IBVS settling at each Youla wn's effort
    ibvs_ok = mono  # stable, settled, gain <= the best's: overshoot <= max_os
    curve = []
    for r in wn_rows:
        if not (r["stable"] and r["settled"]):
            continue
        g = _interp_gain(ibvs_ok, "peak_joint_speed_rad_s", r["peak_joint_speed_rad_s"])
        ts_ib = None
        if g is not None:
            ts_ib = float(
                np.interp(
                    np.log(g),
                    np.log([q["gain"] for q in ibvs_ok]),
                    [q["settling_time_s"] for q in ibvs_ok],
                )
            )
        curve.append(
            {
                "wn_rad_s": r["wn_rad_s"],
                "peak_joint_speed_rad_s": r["peak_joint_speed_rad_s"],
                "youla_settling_time_s": r["settling_time_s"],
                "youla_overshoot_pct": r["overshoot_pct"],
                "ibvs_gain_same_peak": g,
                "ibvs_settling_time_s_same_peak": ts_ib,
            }
        )

    noise_gains = {"ibvs_equal_effort": g_eff, "ibvs_equal_settling": g_set}
    if best is not None:
        noise_gains["ibvs_best"] = best["gain"]
    noise = _noise(p, zeta_opt, {k: v for k, v in noise_gains.items() if v is not None})

    youla_best = _best(wn_rows, max_os)
    metrics: dict[str, Any] = {
        "runs": runs,
        "max_stable_gain": max_stable,
        "min_unstable_gain": min(unstable_gains) if unstable_gains else None,
        "max_stable_gain_fine": max(fine_stable) if fine_stable else None,
        "min_unstable_gain_fine": min(fine_unstable) if fine_unstable else None,
        "theoretical_max_stable_gain": lim,
        "theoretical_oscillation_rad_s": w_lim,
        "youla_zeta_opt": zeta_opt,
        "youla_settling_time_s": youla_row["settling_time_s"],
        "youla_overshoot_pct": youla_row["overshoot_pct"],
        "youla_peak_joint_speed_rad_s": youla_row["peak_joint_speed_rad_s"],
        "ibvs_best_settling_time_s": best["settling_time_s"] if best else None,
        "ibvs_best_gain": best["gain"] if best else None,
        "ibvs_best_overshoot_pct": best["overshoot_pct"] if best else None,
        "ibvs_best_peak_joint_speed_rad_s": best["peak_joint_speed_rad_s"] if best else None,
        "ibvs_best_settling_any_overshoot_s": best_any["settling_time_s"],
        "ibvs_best_gain_any_overshoot": best_any["gain"],
        "ibvs_best_any_overshoot_pct": best_any["overshoot_pct"],
        "best_max_overshoot_pct": max_os,
        "equal_effort": eq_eff,
        "equal_settling": eq_set,
        "effort_curves": curve,
        "youla_wn_sweep": wn_rows,
        "youla_best_settling_time_s": youla_best["settling_time_s"] if youla_best else None,
        "youla_best_wn_rad_s": youla_best["wn_rad_s"] if youla_best else None,
        "ibvs_fine_sweep": [
            {
                k: r[k]
                for k in (
                    "gain",
                    "stable",
                    "overshoot_pct",
                    "settling_time_s",
                    "peak_joint_speed_rad_s",
                )
            }
            for r in fine_rows
        ],
        "interaction_variants": [
            {
                k: r[k]
                for k in (
                    "gain",
                    "interaction",
                    "stable",
                    "overshoot_pct",
                    "settling_time_s",
                    "peak_joint_speed_rad_s",
                )
            }
            for r in var_rows
        ],
        "noise_runs": noise["runs"],
        "same_noise_realization": noise["same_noise_realization"],
        "mode": tr_ib.mode,
        "noise_mode": noise["mode"],
        "effort_measure": "peak |dq_v/dt| (joint speed), rad/s",
        "dt_s": p["dt_s"],
        "seed": p["seed"],
    }
    metrics["verdict"] = _verdict(metrics)
    figures = {
        "": _plot_sweep(tr_ib, tr_ml, b_opt, runs, zeta_opt, p),
        "effort": _plot_effort(fine_rows, wn_rows, zeta_rows, youla_row, zeta_opt, eq_eff),
    }
    return ScenarioResult(metrics, figures)


def _fmt(x: float | None, spec: str = ".3g") -> str:
    return "n/a" if x is None else format(x, spec)


def _verdict(m: Mapping[str, Any]) -> str:
    """A conclusion computed from the numbers (no pre-written winner)."""
    parts = []
    score = {"youla": 0, "ibvs": 0}
    ee = m["equal_effort"]
    if ee and ee["ibvs_over_youla_settling"] is not None:
        r = ee["ibvs_over_youla_settling"]
        win = "youla" if r > 1 else "ibvs"
        score[win] += 1
        parts.append(
            f"at equal peak joint speed ({_fmt(ee['youla_peak_joint_speed_rad_s'])} rad/s) "
            f"Youla settles in {_fmt(ee['youla_settling_time_s'])} s, IBVS (gain "
            f"{_fmt(ee['ibvs_gain'])} 1/s) in {_fmt(ee['ibvs_settling_time_s'])} s "
            f"({_fmt(max(r, 1 / r))}x {'slower' if r > 1 else 'faster'})"
        )
    es = m["equal_settling"]
    if es:
        r = es["ibvs_over_youla_peak_speed"]
        score["youla" if r > 1 else "ibvs"] += 1
        parts.append(
            f"at equal settling time ({_fmt(es['youla_settling_time_s'])} s) IBVS needs "
            f"{_fmt(r)}x Youla's peak joint speed"
        )
    curve = list(m["effort_curves"])
    faster = [c for c in curve if c["ibvs_settling_time_s_same_peak"] is not None]
    n_y = sum(c["youla_settling_time_s"] < c["ibvs_settling_time_s_same_peak"] for c in faster)
    beyond = [c for c in curve if c["ibvs_settling_time_s_same_peak"] is None]
    if curve:
        parts.append(
            f"over the Youla wn sweep Youla is faster at equal effort in {n_y} of {len(faster)} "
            f"comparable points; {len(beyond)} Youla points lie beyond the effort range of "
            f"IBVS responses with <= {_fmt(m['best_max_overshoot_pct'])} % overshoot"
        )
    if m["ibvs_best_settling_time_s"] is not None and m["youla_best_settling_time_s"] is not None:
        yb, ib = m["youla_best_settling_time_s"], m["ibvs_best_settling_time_s"]
        score["youla" if yb < ib else "ibvs"] += 1
        parts.append(
            f"fastest response with <= {_fmt(m['best_max_overshoot_pct'])} % overshoot: Youla "
            f"{_fmt(yb)} s (wn {_fmt(m['youla_best_wn_rad_s'])} rad/s) vs IBVS {_fmt(ib)} s "
            f"(gain {_fmt(m['ibvs_best_gain'])} 1/s; its overshoot grows past that gain as the "
            f"inner loop's lag, ignored by the kinematic law, takes over)"
        )
    eq_set_gain = es["ibvs_gain"] if es else None
    stds = {}
    for r in m["noise_runs"]:
        if r["label"] in ("youla_zeta_opt", "ibvs_equal_settling"):
            stds.setdefault(r["frames"], {})[r["label"]] = r["steady_std_m"]
    ratios = []
    for frames, d in sorted(stds.items()):
        if d.get("youla_zeta_opt") and d.get("ibvs_equal_settling"):
            ratios.append((frames, d["ibvs_equal_settling"] / d["youla_zeta_opt"]))
    eff = {}
    for r in m["noise_runs"]:
        if r["label"] in ("youla_zeta_opt", "ibvs_equal_effort") and r["steady_std_m"]:
            eff.setdefault(r["frames"], {})[r["label"]] = r["steady_std_m"]
    eff_ratios = [
        (f, d["ibvs_equal_effort"] / d["youla_zeta_opt"])
        for f, d in sorted(eff.items())
        if len(d) == 2
    ]
    if ratios and eq_set_gain is not None:
        worse = sum(r > 1 for _, r in ratios)
        if worse * 2 > len(ratios):
            score["youla"] += 1
        elif worse * 2 < len(ratios):
            score["ibvs"] += 1
        parts.append(
            "same noise, equal settling time: IBVS/Youla steady std = "
            + ", ".join(f"{_fmt(r)} (M = {f})" for f, r in ratios)
        )
    if eff_ratios:
        parts.append(
            "same noise, equal peak effort (IBVS then slower): IBVS/Youla steady std = "
            + ", ".join(f"{_fmt(r)} (M = {f})" for f, r in eff_ratios)
        )
    if score["youla"] > score["ibvs"]:
        head = (
            f"Youla (model linearization) is better on {score['youla']} of "
            f"{sum(score.values())} counts; the paper's claim that the dynamic design serves "
            "fast responses better holds here"
        )
    elif score["ibvs"] > score["youla"]:
        head = (
            f"classical IBVS is better on {score['ibvs']} of {sum(score.values())} counts; "
            "the paper's claim that the dynamic design serves fast responses better is not "
            "supported here"
        )
    else:
        head = "neither design is better overall on these counts"
    return head + ": " + "; ".join(parts) + "."


def _plot_sweep(tr_ib, tr_ml, b_opt, runs, zeta_opt, p):
    fig, ax = figure(1, height=3.8)
    a = ax[0]
    cmap = matplotlib.colormaps["viridis"]
    for b, r in enumerate(runs):
        valid = tr_ib.valid()[b]
        lab = f"IBVS lambda = {r['gain']:g} 1/s" + ("" if r["stable"] else " (unstable)")
        a.plot(
            tr_ib.t[valid],
            tr_ib.outputs["u"][b, valid] * 1e3,
            color=cmap(b / max(len(runs) - 1, 1)) if r["stable"] else "r",
            lw=1.0 if r["stable"] else 0.5,
            alpha=1.0 if r["stable"] else 0.6,
            label=lab,
        )
    a.plot(
        tr_ml.t,
        tr_ml.outputs["u"][b_opt] * 1e3,
        "k--",
        lw=1.6,
        label=f"Youla, zeta_opt = {zeta_opt:g}, wn = {p['wn_rad_s']:g} rad/s",
    )
    a.axhline(p["target_m"] * 1e3, color="k", lw=0.6)
    span = abs(tr_ib.outputs["u"][0, 0]) * 1e3
    a.set_ylim(-1.2 * span, 1.6 * span)
    a.set_xlim(0, 1.5)
    a.set_xlabel("time (s)")
    a.set_ylabel("u (mm on the image plane)")
    a.set_title(
        f"IBVS gain sweep, case 1 (phi = {p['phi_deg']:g} deg, d = {p['d_deg']:g} deg, "
        f"tau_in = {p['tau_in_s']:g} s)",
        fontsize=9,
    )
    a.legend(fontsize=6, ncol=3, loc="upper right")
    a.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _plot_effort(fine_rows, wn_rows, zeta_rows, youla_row, zeta_opt, eq_eff):
    fig, ax = figure(1, height=3.6)
    a = ax[0]

    def pts(rows, ok):
        sel = [r for r in rows if r["stable"] and r["settled"] and ok(r)]
        return [r["peak_joint_speed_rad_s"] for r in sel], [r["settling_time_s"] for r in sel]

    x, y = pts(fine_rows, lambda r: r["overshoot_pct"] <= 1.0)
    a.loglog(x, y, "o-", ms=3, color=COLORS[0], label="IBVS gain sweep, overshoot <= 1 %")
    x, y = pts(fine_rows, lambda r: r["overshoot_pct"] > 1.0)
    a.loglog(x, y, "o", ms=3, mfc="none", color=COLORS[0], label="IBVS, overshoot > 1 %")
    x, y = pts(wn_rows, lambda r: True)
    a.loglog(x, y, "s-", ms=4, color=COLORS[1], label=f"Youla, zeta = {zeta_opt:g}, wn sweep")
    x, y = pts(zeta_rows, lambda r: True)
    a.loglog(x, y, ".", ms=4, color=COLORS[2], label="Youla, wn = 10 rad/s, zeta sweep")
    a.loglog(
        [youla_row["peak_joint_speed_rad_s"]],
        [youla_row["settling_time_s"]],
        "k*",
        ms=10,
        label="Youla at zeta_opt (paper tuning)",
    )
    if eq_eff and eq_eff["ibvs_settling_time_s"] is not None:
        a.loglog(
            [eq_eff["ibvs_peak_joint_speed_rad_s"]],
            [eq_eff["ibvs_settling_time_s"]],
            "kP",
            ms=8,
            label=f"IBVS at equal peak effort (lambda = {eq_eff['ibvs_gain']:.3g} 1/s)",
        )
    a.set_xlabel("peak joint speed |dq_v/dt| (rad/s)")
    a.set_ylabel("2 % settling time (s)")
    a.set_title("settling time vs peak control effort, case 1", fontsize=9)
    a.legend(fontsize=7)
    a.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return fig


register(
    "ibvs-siso",
    "Classical IBVS vs the Youla design on the SISO camera arm (case 1)",
    PARAMS,
    paper="Sections 3 and 6.4 (Figure 16's case): the paper's claim about fast responses",
)(run)
