"""The figures of ``ibvs-siso``: the gain sweep and settling time against peak effort."""

from __future__ import annotations

import matplotlib

from servocell.scenarios._plot import COLORS, figure

__all__ = ["plot_effort", "plot_sweep"]


def plot_sweep(tr_ib, tr_ml, b_opt, runs, zeta_opt, p):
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
        f"tau_in_s = {p['tau_in_s']:g} s)",
        fontsize=9,
    )
    a.legend(fontsize=6, ncol=3, loc="upper right")
    a.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def plot_effort(fine_rows, wn_rows, zeta_rows, youla_row, zeta_opt, eq_eff):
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
