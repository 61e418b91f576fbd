"""ISO 9283 pose accuracy and repeatability of the cell: the robot alone against stage 3.

The tool robot of :func:`servocell.pipeline.default_scene` on the ISO 9283 cube
(centred on the stage-3 tool target, edge ``cube_size_m``, five poses x ``cycles``):

- *robot alone*: each cell's arm with its joint offset ``d0`` as its only kinematic
  error (the error stage 3 models), the encoder count and the joint repeatability
  noise calibrated to ABB's published RP of 0.06 mm
  (:func:`~servocell.iso9283.robot_alone.calibrate_joint_noise`);
- *robot alone, calibrated* (cell 0 only, ``calibrated_side``): the kinematic error
  our ``robot-calibration`` procedure leaves, measured at the tool point, with the
  same noise and encoder;
- *visual servoing*: stage 3 of the pipeline per pose and cycle, batched over cells
  and cycles (:mod:`servocell.iso9283.monte_carlo`).

A Monte Carlo over ``cells`` cells drawn from the scene's uncertainties (hand-eye
error, compliance, link mass error, joint offsets, image noise) gives each cell's
mean AP_p and RP_l over the poses, with intervals
(:func:`~servocell.iso9283.monte_carlo.interval`). Figures: ``iso9283.png`` (cell 0:
per-pose point clouds, AP and RP bars) and ``iso9283-cells.png`` (every cell's AP_p
and RP_l, both sides).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from servocell.cell.stage_specs import Iso9283Spec
from servocell.errors import InputError
from servocell.iso9283.cube import test_cube
from servocell.iso9283.cycle import cycle_plan
from servocell.iso9283.monte_carlo import draw_cells, interval, visual_servoing_studies
from servocell.iso9283.report import iso_table, study_figure, verdict
from servocell.iso9283.robot_alone import (
    ABB_IRB4600_RP_M,
    RobotAlone,
    after_calibration,
    calibrate_joint_noise,
    default_encoder_resolution,
    run_robot_alone,
)
from servocell.iso9283.visual_servoing import joint_offset_robot
from servocell.pipeline.scene import CellScene
from servocell.scenarios import pipeline as pipeline_scenario
from servocell.scenarios.registry import ScenarioResult, register

PARAMS: dict[str, Any] = {
    "seed": 20261216,
    "cells": 10,
    "cycles": 30,
    "cube_size_m": 0.3,
    "stage3_settle_s": 1.0,
    "stage2_horizon_s": 2.0,
    # the maker's ISO 9283 pose repeatability the arm's joint noise is calibrated to
    "rated_rp_mm": ABB_IRB4600_RP_M * 1e3,
    "encoder_counts_per_rev": 4096,
    # the verdict's targets, per pose
    "target_ap_mm": 0.1,
    "target_rp_mm": 0.05,
    "calibrated_side": True,
    # None keeps the default scene's value (servocell.pipeline.scene.default_scene)
    "tool_disturbance_deg": None,
    "compliance_deg": None,
    "hand_eye_error_mm": None,
    "hand_eye_error_deg": None,
    "link_mass_error": None,
    "frame_rate_hz": None,
    "feature_threshold_px": None,
}

ALONE, CALIBRATED, VS = "robot alone", "robot alone, calibrated", "visual servoing"


def _int(v: Any, name: str, low: int, high: int) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not low <= v <= high:
        raise InputError(name, f"an int in [{low}, {high}]", v)
    return int(v)


def _cells_figure(
    alone: np.ndarray, vs: np.ndarray, targets: tuple[float, float], cell_name: str | None = None
) -> Figure:
    fig = Figure(figsize=(9.0, 3.4))
    axes = fig.subplots(1, 2)
    idx = np.arange(alone.shape[0])
    for ax, j, name, target in zip(axes, (0, 1), ("mean AP_p", "mean RP_l"), targets, strict=True):
        ax.plot(idx, alone[:, j] * 1e3, "o", color="C0", label=ALONE)
        ax.plot(idx, vs[:, j] * 1e3, "s", color="C3", label=VS)
        ax.axhline(target, color="k", ls=":", lw=0.8, label=f"target {target:.12g} mm")
        ax.set_yscale("log")
        ax.set_xlabel("cell")
        ax.set_ylabel(f"{name} over P1-P5 (mm)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    where = "" if cell_name is None else f"Cell {cell_name}: "
    fig.suptitle(
        f"{where}ISO 9283 over {alone.shape[0]} cells drawn from the uncertainties", fontsize=9
    )
    fig.tight_layout()
    return fig


def _means(study) -> tuple[float, float]:
    return (
        float(np.mean([p.AP_p for p in study.characteristics])),
        float(np.mean([p.RP_l for p in study.characteristics])),
    )


@register(
    "iso9283",
    "ISO 9283 accuracy and repeatability: the tool robot alone against stage-3 visual servoing",
    PARAMS,
    paper="Section 4.4 and the paper's precision claim, measured as ISO 9283 (our extension)",
)
def run(params: Mapping[str, Any]) -> ScenarioResult:
    """Run the study (module docstring); metrics per side, per pose and over cells.

    The scene overrides (the keys of :data:`servocell.scenarios.pipeline.CELL_PATHS`)
    change the paper cell's scene; the others are the stage's
    :class:`~servocell.cell.stage_specs.Iso9283Spec`.
    """
    overrides = pipeline_scenario.CELL_PATHS
    spec = Iso9283Spec.from_mapping({k: v for k, v in params.items() if k not in overrides})
    return run_on(
        spec, pipeline_scenario.scene_from_params({**pipeline_scenario.PARAMS, **params})
    )


def run_on(
    spec: Iso9283Spec, scene: CellScene, *, cell_name: str | None = None, replay: bool = False
) -> ScenarioResult:
    """The study of ``spec`` on a given :class:`~servocell.pipeline.scene.CellScene`.

    ``cell_name``: the user's cell the figures' titles name. ``replay``: also the 3-D
    replay's data (file ``replay.json``, :func:`replay_of`), from the runs' own
    results (nothing random is drawn: the metrics are the same).
    """
    seed = _int(spec.seed, "seed", 0, 2**63 - 1)
    cells = _int(spec.cells, "cells", 1, 1000)
    cycles = _int(spec.cycles, "cycles", 2, 1000)
    counts = _int(spec.encoder_counts_per_rev, "encoder_counts_per_rev", 1, 2**24)
    T = scene.tool_target
    cube = test_cube(T[:3, 3], spec.cube_size_m, T[:3, :3], axes=scene.tool_base[:3, :3])
    plan = cycle_plan(cube, cycles, speed_fractions=(1.0,), stabilization_cycles=min(3, cycles))
    res = default_encoder_resolution(counts)
    rated = spec.rated_rp_m
    nominal = RobotAlone(scene.tool_robot, scene.tool_robot, encoder_resolution_rad=res)
    sigma = calibrate_joint_noise(nominal, cube.joint_solutions(scene.tool_robot), rated, cycles)
    sigma = sigma.joint_sigma_rad
    target_ap, target_rp = spec.iso_ap_m, spec.iso_rp_m

    drawn = draw_cells(scene, seed, cells, stage2_horizon_s=spec.stage2_horizon_s)
    kept: dict | None = {} if replay else None
    vs, measured = visual_servoing_studies(
        drawn, plan, sigma, res, seed, settle_s=spec.stage3_settle_s, keep=kept
    )
    alone = [
        run_robot_alone(joint_offset_robot(scene, drawn.d0[i], sigma, res, ALONE), plan, seed + i)
        for i in range(cells)
    ]
    studies = {ALONE: alone[0], VS: vs[0]}
    if spec.calibrated_side:
        true, model = after_calibration(scene.tool_robot, seed, measure_tool_point=True)
        cal = RobotAlone(true, model, sigma, res, label=CALIBRATED)
        studies = {ALONE: alone[0], CALIBRATED: run_robot_alone(cal, plan, seed), VS: vs[0]}

    m_alone = np.array([_means(s) for s in alone])
    m_vs = np.array([_means(s) for s in vs])
    rows = iso_table(studies)
    metrics: dict[str, Any] = {
        "seed": seed,
        "cells": cells,
        "cycles": cycles,
        "cube_size_m": spec.cube_size_m,
        "joint_sigma_rad": float(sigma.max()),
        "rated_rp_m": rated,
        "stage1_images_to_average": int(drawn.setups[0].M),
        "cell0": {side: st.summary() for side, st in studies.items()},
        "table": rows,
        "verdict": {side: verdict(st, target_ap, target_rp) for side, st in studies.items()},
        "cycle_time_s": {
            side: [float(x) for x in st.cycle_time_s[1.0]] for side, st in studies.items()
        },
        "monte_carlo": {
            # cycles (of each cell and pose) in which the camera loop took over
            "cycles_measured": measured.tolist(),
            "camera_pose_error_mm": interval(drawn.camera_error_mm),
            "d0_max_deg": [float(x) for x in np.degrees(np.abs(drawn.d0).max(axis=1))],
            ALONE: {
                "mean_AP_p_m": interval(m_alone[:, 0]),
                "mean_RP_l_m": interval(m_alone[:, 1]),
                "cells_meeting_target": int(
                    sum(verdict(s, target_ap, target_rp)["met"] for s in alone)
                ),
            },
            VS: {
                "mean_AP_p_m": interval(m_vs[:, 0]),
                "mean_RP_l_m": interval(m_vs[:, 1]),
                "cells_meeting_target": int(
                    sum(verdict(s, target_ap, target_rp)["met"] for s in vs)
                ),
            },
        },
    }
    figures = {
        "": study_figure(studies),
        "cells": _cells_figure(m_alone, m_vs, (target_ap * 1e3, target_rp * 1e3), cell_name),
    }
    result = ScenarioResult(metrics, figures)
    if kept is not None:
        from servocell import replay as rp

        result.files.update(rp.replay_files(lambda: replay_of(scene, drawn, cube.poses, kept)))
    return result


#: Frames of each cycle's stage-3 run in the replay.
REPLAY_FRAMES = 80


def replay_of(scene, drawn, poses: np.ndarray, kept: Mapping) -> dict[str, Any]:
    """The 3-D replay (:mod:`servocell.replay`) of the kept cycles' stage-3 runs.

    Per pose of the cube: cell 1's first cycle, and the first cycle in which the tool
    never came into view (the camera loop never took over), if any
    (:func:`~servocell.iso9283.monte_carlo.visual_servoing_studies`'s ``keep``). The
    camera robot holds each cell's pose after stage 2; the tool robot's true joints.
    """
    from servocell import replay as rp

    clips = []
    for (k, i, c), r in sorted(kept.items()):
        idx = rp.subsample(len(r.t), REPLAY_FRAMES)
        t = r.t[idx]
        lost = " \u2014 the tool never came into view" if r.entered_view_s is None else ""
        name = f"P{k + 1}, cell {i + 1}, cycle {c + 1}{lost}"
        clips.append(
            rp.make_clip(
                scene,
                name,
                [(name, 0.0, float(t[-1]))],
                t,
                rp.held(drawn.q_camera[i], len(t)),
                r.q_true[idx],
                rp.held(drawn.setups[i].T_camera_true, len(t)),
                r.final_tool_pose[:3, 3],
                tool_in_view=r.in_view[idx].astype(int).tolist(),
                target=poses[k],
            )
        )
    q_tool = next(iter(kept.values())).q_true[0]
    return rp.scene_replay(scene, clips, drawn.q_camera[0], q_tool)
