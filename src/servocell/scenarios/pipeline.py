"""The whole cell of Figure 4: stages 1-3 with two IRB 4600 robots (our extension).

The paper simulates single-joint cases only; this scenario runs the sequential
procedure of Figure 5 on the full 6-DOF cell of :func:`servocell.pipeline.default_scene`
(see :mod:`servocell.pipeline`). Figures: ``pipeline.png`` (the three stages on one
timeline) and ``pipeline-stage1.png`` (the viewpoints visited by the moving
algorithm and their cost).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from servocell.cell.scene import in_file_unit
from servocell.cell.stage_specs import PipelineSpec
from servocell.pipeline.run import PipelineResult, run_pipeline
from servocell.pipeline.scene import PAPER_CAMERA_CELL, CellScene, cell_scene, default_scene
from servocell.scenarios._plot import COLORS, figure
from servocell.scenarios.registry import ScenarioResult, register

PARAMS: dict[str, Any] = {
    "seed": 20261213,
    # scene overrides (the default scene's values)
    "sphere_radius_m": 0.35,
    "frame_rate_hz": 50.0,
    "weight_time": 1.0,
    "weight_energy": 0.01,
    "stage2_horizon_s": 2.0,
    "stage3_settle_s": 2.0,
    # None keeps the default scene's value (servocell.pipeline.scene.default_scene)
    "baseline_m": None,
    "compliance_deg": None,
    "tool_disturbance_deg": None,
    "feature_threshold_px": None,
    "frame_energy_j": None,
    "tau_in_s": None,
    "wn_rad_s": None,
    "zeta": None,
    "hand_eye_error_mm": None,
    "hand_eye_error_deg": None,
    # "joints": stages 2-3 over the real joint loops on the robot plant; "designed": T_in
    "inner_loop": None,
    "link_mass_error": None,
}

#: The registered scenario's overrides: parameter -> (cell field path, factor to SI).
#: The paper's parameters keep their file units (deg, mm); the scene reads the cell's.
CELL_PATHS: dict[str, tuple[str, float]] = {
    "sphere_radius_m": ("pipeline.sphere_radius_m", 1.0),
    "frame_rate_hz": ("camera.frame_rate_hz", 1.0),
    "weight_time": ("pipeline.weight_time", 1.0),
    "weight_energy": ("pipeline.weight_energy", 1.0),
    "baseline_m": ("stereo.baseline_m", 1.0),
    "compliance_deg": ("disturbances.camera_joint_rad", math.pi / 180.0),
    "tool_disturbance_deg": ("disturbances.tool_joint_rad", math.pi / 180.0),
    "feature_threshold_px": ("goals.feature_threshold_px", 1.0),
    "frame_energy_j": ("camera.energy_per_frame_j", 1.0),
    "tau_in_s": ("control.tau_in_s", 1.0),
    "wn_rad_s": ("control.wn_rad_s", 1.0),
    "zeta": ("control.zeta", 1.0),
    "hand_eye_error_mm": ("hand_eye.error_m", 1e-3),
    "hand_eye_error_deg": ("hand_eye.error_rad", math.pi / 180.0),
    "inner_loop": ("control.inner_loop", 1.0),
    "link_mass_error": ("disturbances.link_mass_error", 1.0),
}


def _plot_timeline(r: PipelineResult, cell_name: str | None = None):
    s1, s2, s3 = r.stage1, r.stage2, r.stage3
    t1 = s1.duration_s
    t2 = t1 + s2.duration_s
    goal_mm = in_file_unit(r.scene.cell.goals.position_m, "mm")
    fig, ax = figure(3, 1, width=8.0, height=2.3)
    # stage 1: camera distance to the chosen pose along the search (model positions)
    p_final = s1.trace_pos[-1]
    d1 = np.linalg.norm(s1.trace_pos - p_final, axis=1) * 1e3
    d1 = np.maximum(d1, s2.initial_position_error_mm)  # the true pose never gets closer
    ax[0].plot(s1.trace_t, d1, ".-", color=COLORS[0], label="stage 1: camera to q_v pose")
    ax[0].plot(t1 + s2.t, s2.position_error_mm, color=COLORS[1], label="stage 2: true pose error")
    ax[0].set_yscale("log")
    ax[0].set_ylabel("camera position\nerror (mm)")
    ax[0].legend(fontsize=7, loc="upper right")
    ax[1].plot(t1 + s2.t, np.maximum(s2.reference_error_px, 1e-6), color=COLORS[1])
    ax[1].set_yscale("log")
    ax[1].set_ylabel("reference image\nerror RMS (px)")
    ax[2].plot(t2 + s3.t, np.maximum(s3.position_error_m * 1e3, 1e-6), color=COLORS[2])
    ax[2].axhline(
        goal_mm,
        color="k",
        ls=":",
        lw=0.8,
        label=f"goal {goal_mm:.12g} mm",
    )
    out = ~s3.in_view
    if np.any(out):
        ax[2].fill_between(
            t2 + s3.t,
            1e-6,
            1e3,
            where=out,
            color="0.85",
            step="post",
            label="tool out of view (estimated feature)",
        )
    ax[2].set_yscale("log")
    ax[2].set_ylim(1e-4, 1e3)
    ax[2].set_ylabel("tool position\nerror (mm)")
    ax[2].set_xlabel("time (s)")
    ax[2].legend(fontsize=7, loc="upper right")
    for a in ax:
        for tb in (t1, t2):
            a.axvline(tb, color="k", lw=0.6)
        a.set_xlim(0.0, t2 + s3.duration_s)
        a.grid(True, which="both", alpha=0.3)
    top = ax[0]
    for x0, x1, name in (
        (0, t1, "1: camera pose"),
        (t1, t2, "2: adjust"),
        (t2, t2 + s3.t[-1], "3: tool"),
    ):
        top.text(
            (x0 + x1) / 2, 1.02, name, transform=top.get_xaxis_transform(), ha="center", fontsize=8
        )
    m = r.metrics
    fig.suptitle(
        ("Cell of Figure 4" if cell_name is None else f"Cell {cell_name}")
        + f" (seed {r.seed}): M = {m['stage1_images_to_average']}, tool error "
        f"{m['stage3_tool_position_error_m'] * 1e3:.4f} mm / "
        f"{m['stage3_tool_orientation_error_deg']:.4f} deg",
        fontsize=9,
    )
    fig.tight_layout()
    return fig


def _tails(r: PipelineResult, fraction: float) -> dict[str, float]:
    """Stages 2 and 3: RMS of each error over the last ``fraction`` of the stage's horizon."""
    from servocell.metrics import tail_rms

    s2, s3 = r.stage2, r.stage3
    return {
        "fraction": fraction,
        "stage2_camera_position_error_mm": tail_rms(s2.t, s2.position_error_mm, fraction),
        "stage2_camera_orientation_error_deg": tail_rms(s2.t, s2.orientation_error_deg, fraction),
        "stage2_reference_error_px": tail_rms(s2.t, s2.reference_error_px, fraction),
        "stage3_tool_position_error_mm": tail_rms(s3.t, s3.position_error_m * 1e3, fraction),
        "stage3_tool_orientation_error_deg": tail_rms(s3.t, s3.orientation_error_deg, fraction),
    }


def _plot_stage1(r: PipelineResult):
    fig, ax = figure(1, 1, width=6.5, height=4.5)
    a = ax[0]
    vs = r.stage1.visited
    ok = [v for v in vs if v.admissible]
    bad = [v for v in vs if not v.admissible]
    sc = a.scatter(
        [v.az_deg for v in ok],
        [v.el_deg for v in ok],
        c=[v.cost for v in ok],
        cmap="viridis",
        s=40,
        zorder=3,
    )
    for v in ok:
        a.annotate(
            f"M={v.M}", (v.az_deg, v.el_deg), fontsize=6, xytext=(3, 3), textcoords="offset points"
        )
    if bad:
        a.scatter(
            [v.az_deg for v in bad],
            [v.el_deg for v in bad],
            marker="x",
            color="r",
            label="inadmissible",
        )
    a.plot([v.az_deg for v in ok], [v.el_deg for v in ok], color="0.6", lw=0.6, zorder=1)
    b = r.stage1.best
    a.scatter([b.az_deg], [b.el_deg], s=200, facecolors="none", edgecolors="k", label="chosen q_v")
    v0 = vs[0]
    a.scatter(
        [v0.az_deg],
        [v0.el_deg],
        marker="s",
        s=80,
        facecolors="none",
        edgecolors="b",
        label="start",
    )
    fig.colorbar(sc, ax=a, label="cost (weighted time + energy)")
    a.set_xlabel("viewpoint azimuth (deg)")
    a.set_ylabel("viewpoint elevation (deg)")
    a.set_title("Stage 1: pattern search, one picture per visited viewpoint", fontsize=9)
    a.legend(fontsize=7)
    a.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def scene_from_params(params: Mapping[str, Any]) -> CellScene:
    """The paper cell's scene with the parameters' overrides (``None`` keeps a default).

    Each override is a cell field (:data:`CELL_PATHS`), converted to SI.
    """
    changes = {}
    for key, (path, factor) in CELL_PATHS.items():
        value = params.get(key)
        if value is not None:
            changes[path] = value if isinstance(value, str) else float(value) * factor
    return cell_scene(PAPER_CAMERA_CELL.replace(**changes)) if changes else default_scene()


@register(
    "pipeline",
    "Whole cell of Figure 4: optimal camera pose, camera adjustment, tool manipulation (6 DOF)",
    PARAMS,
    paper="Sections 4.1-4.5, Figures 4-9 (our 6-DOF extension)",
)
def run(params: Mapping[str, Any]) -> ScenarioResult:
    """Run the whole procedure; metrics as :func:`servocell.pipeline.run.run_pipeline`.

    The keys of :data:`CELL_PATHS` change the scene; the others are the stage's
    :class:`~servocell.cell.stage_specs.PipelineSpec`.
    """
    spec = PipelineSpec.from_mapping({k: v for k, v in params.items() if k not in CELL_PATHS})
    return run_on(spec, scene_from_params(params))


def run_on(
    spec: PipelineSpec,
    scene: CellScene,
    *,
    cell_name: str | None = None,
    tail_fraction: float | None = None,
    replay: bool = False,
    figures: bool = True,
) -> ScenarioResult:
    """The procedure of ``spec`` on a given :class:`~servocell.pipeline.scene.CellScene`.

    ``cell_name``: the user's cell the figures' titles name. ``tail_fraction``: also
    each error's RMS over that last fraction of its stage (``metrics["tail"]``, what
    the report's settling check reads). ``replay``: also the 3-D replay's data
    (file ``replay.json``, :func:`servocell.replay.pipeline_replay`) and what the
    camera saw (figures ``camera-1`` ..., :mod:`servocell.pipeline.camera_views`),
    computed after the run from its results (nothing random: the metrics are the same).
    ``figures=False``: no figures (a sweep keeps the numbers; drawing them took about
    three quarters of a run); the metrics are the same.
    """
    r = run_pipeline(
        scene,
        spec.seed,
        stage2_horizon_s=spec.stage2_horizon_s,
        stage3_settle_s=spec.stage3_settle_s,
    )
    drawn = {"": _plot_timeline(r, cell_name), "stage1": _plot_stage1(r)} if figures else {}
    result = ScenarioResult(dict(r.metrics), drawn)
    if tail_fraction:  # a user's cell: what the report's settling check reads
        result.metrics["tail"] = _tails(r, tail_fraction)
    if replay:
        from servocell import replay as rp
        from servocell.pipeline.camera_views import pipeline_camera_views

        record = rp.pipeline_replay(r)
        result.files.update(rp.replay_files(lambda: record))
        if result.files:  # its poses are finite: the images can be drawn
            views, record["snapshots"] = pipeline_camera_views(r)
            result.figures.update(views)
            result.files.update(rp.replay_files(lambda: record))
    return result
