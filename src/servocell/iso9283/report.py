"""The ISO 9283 report: a table per pose, the verdict against a target, the figure.

Units at this edge: mm for positions, deg for angles, s for times (the figures
inside are SI; the keys carry the unit).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from matplotlib.figure import Figure

from servocell._validate import positive
from servocell.errors import InputError
from servocell.iso9283.robot_alone import CubeStudy

__all__ = ["iso_table", "markdown_table", "study_figure", "verdict"]

_COLUMNS = (
    ("pose", "pose", ""),
    ("side", "side", ""),
    ("AP_p_mm", "AP_p", "mm"),
    ("AP_x_mm", "AP_x", "mm"),
    ("AP_y_mm", "AP_y", "mm"),
    ("AP_z_mm", "AP_z", "mm"),
    ("RP_l_mm", "RP_l", "mm"),
    ("AP_a_deg", "AP_a", "deg"),
    ("AP_b_deg", "AP_b", "deg"),
    ("AP_c_deg", "AP_c", "deg"),
    ("RP_a_deg", "RP_a", "+-deg"),
    ("RP_b_deg", "RP_b", "+-deg"),
    ("RP_c_deg", "RP_c", "+-deg"),
    ("vAP_p_mm", "vAP_p", "mm"),
    ("PSt_s", "PSt", "s"),
    ("PSo_mm", "PSo", "mm"),
    ("cycle_time_s", "cycle", "s"),
)


def iso_table(studies: Mapping[str, CubeStudy], speed_fraction: float = 1.0) -> list[dict]:
    """One row per pose and study (side): AP, RP, orientation, vAP, PSt, PSo, cycle time.

    Parameters
    ----------
    studies : mapping of str to CubeStudy
        Side label (``"robot alone"``, ``"visual servoing"``) to its study.
    speed_fraction : float
        Which tested speed the time columns show.
    """
    if not studies:
        raise InputError("studies", "at least one study", studies)
    rows = []
    for k in range(5):
        for side, st in studies.items():
            pc = st.characteristics[k]
            row: dict = {"pose": f"P{k + 1}", "side": side}
            for key in ("AP_p", "AP_x", "AP_y", "AP_z", "RP_l"):
                row[f"{key}_mm"] = 1e3 * getattr(pc, key)
            for key in ("AP_a", "AP_b", "AP_c", "RP_a", "RP_b", "RP_c"):
                v = getattr(pc, key)
                row[f"{key}_deg"] = None if v is None else float(np.degrees(v))
            row["vAP_p_mm"] = None if st.vap_m is None else 1e3 * float(st.vap_m[k])
            if speed_fraction in st.stabilization_time_s:
                row["PSt_s"] = float(st.stabilization_time_s[speed_fraction][k])
                row["PSo_mm"] = 1e3 * float(st.overshoot_m[speed_fraction][k])
                row["cycle_time_s"] = float(st.cycle_time_s[speed_fraction][k])
            else:
                row["PSt_s"] = row["PSo_mm"] = row["cycle_time_s"] = None
            rows.append(row)
    return rows


def markdown_table(rows: list[dict]) -> str:
    """The rows of :func:`iso_table` as a Markdown table (columns with values only)."""
    cols = [c for c in _COLUMNS if any(r.get(c[0]) is not None for r in rows)]
    head = "| " + " | ".join(f"{name} ({unit})" if unit else name for _, name, unit in cols) + " |"
    rule = "|" + "|".join("---" for _ in cols) + "|"

    def cell(v):
        if v is None:
            return ""
        if isinstance(v, float):
            return f"{v:.4f}" if abs(v) >= 1e-3 or v == 0 else f"{v:.2e}"
        return str(v)

    body = ["| " + " | ".join(cell(r.get(key)) for key, _, _ in cols) + " |" for r in rows]
    return "\n".join([head, rule, *body])


def verdict(study: CubeStudy, target_ap_m: float, target_rp_m: float) -> dict:
    """Pass or fail of every pose against targets for ``AP_p`` and ``RP_l`` (m)."""
    ap_t = positive("target_ap_m", target_ap_m)
    rp_t = positive("target_rp_m", target_rp_m)
    poses = {
        f"P{k + 1}": {"AP_p_ok": pc.AP_p <= ap_t, "RP_l_ok": pc.RP_l <= rp_t}
        for k, pc in enumerate(study.characteristics)
    }
    return {
        "target_AP_p_m": ap_t,
        "target_RP_l_m": rp_t,
        "poses": poses,
        "met": all(p["AP_p_ok"] and p["RP_l_ok"] for p in poses.values()),
    }


def study_figure(studies: Mapping[str, CubeStudy]) -> Figure:
    """Per-pose point clouds and AP_p, RP_l bars per pose.

    Top: for each pose, every side's attained positions about *its own* barycentre
    (x-y, um) with the ``RP_l`` circle: the repeatability, readable even when AP is
    a thousand times larger. Bottom: ``AP_p`` and ``RP_l`` per pose (mm, log scale).
    """
    if not studies:
        raise InputError("studies", "at least one study", studies)
    fig = Figure(figsize=(12.0, 6.6))
    gs = fig.add_gridspec(2, 5, height_ratios=(1.0, 0.9))
    colours = ("C0", "C3", "C2", "C1")
    ang = np.linspace(0.0, 2.0 * np.pi, 100)
    for k in range(5):
        ax = fig.add_subplot(gs[0, k])
        for i, (side, st) in enumerate(studies.items()):
            d = 1e6 * (st.positions[k] - st.positions[k].mean(axis=0))
            rp = 1e6 * st.characteristics[k].RP_l
            c = colours[i % len(colours)]
            ax.plot(d[:, 0], d[:, 1], ".", ms=3, color=c, label=side)
            ax.plot(rp * np.cos(ang), rp * np.sin(ang), "-", lw=0.8, color=c)
        ax.plot(0.0, 0.0, "k+", ms=8)
        # y = 1 is where the automatic placement puts a title over an axes without
        # ticks on top; given, it spares a y-axis layout per axes at every draw
        ax.set_title(f"P{k + 1}", fontsize=9, y=1.0)
        ax.set_xlabel("x - barycentre (um)", fontsize=8)
        if k == 0:
            ax.set_ylabel("y - barycentre (um)", fontsize=8)
            ax.legend(fontsize=6, loc="upper left")
        ax.set_aspect("equal", adjustable="datalim")
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
    idx = np.arange(5)
    width = 0.8 / len(studies)
    for j, (key, title) in enumerate(
        (("AP_p", "pose accuracy AP_p"), ("RP_l", "repeatability RP_l"))
    ):
        ax = fig.add_subplot(gs[1, 0:2] if j == 0 else gs[1, 3:5])
        for i, (side, st) in enumerate(studies.items()):
            vals = [1e3 * getattr(pc, key) for pc in st.characteristics]
            ax.bar(idx + i * width, vals, width, label=side, color=colours[i % len(colours)])
        ax.set_xticks(idx + 0.4 - width / 2, [f"P{k + 1}" for k in idx])
        ax.set_ylabel("mm")
        ax.set_yscale("log")
        ax.set_title(title, fontsize=9, y=1.0)
        ax.grid(True, axis="y", which="both", alpha=0.3)
        ax.legend(fontsize=7)
    n = next(iter(studies.values())).positions.shape[1]
    fig.suptitle(f"ISO 9283, {n} cycles per pose: scatter about the barycentre (circle: RP_l)")
    fig.tight_layout()
    return fig
