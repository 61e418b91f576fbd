"""The figures of the ``vs-6dof`` scenario: feature paths, errors, peak speeds and torques."""

from __future__ import annotations

import numpy as np

from servocell.scenarios._plot import COLORS, figure
from servocell.scenarios._vs_6dof_metrics import alive_samples

__all__ = ["plot_comparison", "plot_image"]


def plot_image(stage, traj, runs, key):
    """The measured left-image feature paths of each law from the stage's offset start."""
    main = [i for i, r in enumerate(runs) if r["start"] == "offset"]
    fig, ax = figure(2, (len(main) + 1) // 2, width=13.0, height=2.6)
    s_star = stage["s_star"].reshape(-1, 4)
    for a, i in zip(ax, main, strict=False):
        # a diverged run's path stops where it diverged (later samples repeat that state)
        n = alive_samples(traj, i)
        s = traj.outputs["s"][i][:n].reshape(n, -1, 4)
        for k in range(s.shape[1]):
            a.plot(s[:, k, 0], s[:, k, 1], color=COLORS[k % len(COLORS)], lw=0.8)
            a.plot(s[0, k, 0], s[0, k, 1], "o", color=COLORS[k % len(COLORS)], ms=3)
            a.plot(s_star[k, 0], s_star[k, 1], "x", color="k", ms=5)
        a.set_title(runs[i]["law"] + ("" if runs[i]["stable"] else " (unstable)"), fontsize=8)
        a.invert_yaxis()
        a.set_aspect("equal", adjustable="datalim")
        a.tick_params(labelsize=6)
    fig.suptitle(
        f"vs-6dof {key}: measured left-image feature paths (undistorted; o start, x goal), px",
        fontsize=9,
    )
    fig.tight_layout()
    return fig


def plot_comparison(traj, runs, key):
    """The true pose errors, peak speeds and torques of the laws; the 180 deg retreat."""
    main = [r for r in runs if r["start"] == "offset"]
    rot = [r for r in runs if r["start"] == "rot180"]
    fig, ax = figure(4 if rot else 3, height=2.4)
    for k, r in enumerate(main):
        style = "-" if k < 6 else "--" if k < 9 else ":"
        c = COLORS[k % len(COLORS)]
        # a diverged run's curves stop at the instant it diverged
        pos = np.maximum(r["position_error_mm"], 1e-4)
        t = traj.t[: len(pos)]
        label = r["law"] + ("" if r["stable"] else " (unstable)")
        ax[0].semilogy(t, pos, style, color=c, lw=0.9, label=label)
        ang = np.maximum(r["orientation_error_deg"], 1e-5)
        ax[1].semilogy(t, ang, style, color=c, lw=0.9)
    ax[0].set_ylabel("position error (mm)")
    ax[1].set_ylabel("orientation error (deg)")
    ax[1].set_xlabel("time (s)")
    ax[0].legend(fontsize=6, ncol=5)
    x = np.arange(len(main))
    speed = [r["peak_speed_over_rated"] for r in main]
    torque = [r["peak_torque_over_rated"] for r in main]
    ax[2].bar(x - 0.2, speed, 0.4, label="peak joint speed / rated")
    ax[2].bar(x + 0.2, torque, 0.4, label="peak joint torque / rated")
    ax[2].axhline(1.0, color="k", lw=0.6)
    ax[2].set_xticks(x, [r["law"] for r in main], rotation=30, fontsize=6)
    ax[2].legend(fontsize=6)
    if rot:
        for k, r in enumerate(rot):
            style = "-" if k < 6 else "--" if k < 9 else ":"
            back = r["backward_mm"]
            ax[3].plot(traj.t[: len(back)], back, style, color=COLORS[k % len(COLORS)], lw=0.9)
        ax[3].set_ylabel("retreat (mm; < 0 advance)")
        ax[3].set_xlabel("time (s): 180 deg about the optical axis (colours as above)")
    ax[0].set_title(f"vs-6dof {key}: true pose error (noise, M-frame mean, latency)", fontsize=9)
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    return fig
