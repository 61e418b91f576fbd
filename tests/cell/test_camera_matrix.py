"""The camera fields every stage must see (issue 27, "Done when"): a fixed matrix.

Not derived from :data:`~servocell.scenarios.cell_stages.UNUSED` (that list could be wrong with the
stages): for each (field, stage) pair below, the stage runs on a small cell with the
field at two values and its metrics must differ.

- ``camera.distortion`` and ``camera.read_noise_grey`` change pipeline, iso9283 and
  vs_6dof;
- ``camera.latency_frames`` changes camera_adjustment, tool_manipulation, pipeline,
  iso9283 and vs_6dof;
- a lens (``camera.fu_m``) at a fixed pixel pitch changes every camera stage.
"""

from __future__ import annotations

import functools
import json
import math
from typing import Any

import matplotlib.pyplot as plt
import pytest

from servocell.cell import Cell
from servocell.pipeline.scene import cell_scene
from servocell.scenarios.cell_stages import stage_spec

pytestmark = [
    pytest.mark.filterwarnings("ignore::servocell.sim.codegen.CompilerFallbackWarning"),
    pytest.mark.usefixtures("interpreter_without_layout"),
]

#: A small cell: short horizons, few dampings and runs, a 10 Hz camera (few frames)
#: with a fixed pixel pitch (so the lens sets the angle of view too).
SMALL = {
    "camera.frame_rate_hz": 10.0,
    "camera.pixel_pitch_m": 5.3e-6,
    "camera_adjustment.phi_rad": math.radians(20.0),
    "camera_adjustment.horizon_s": 0.3,
    "camera_adjustment.zetas": (1.0,),
    "camera_adjustment.zeta_sweep": (0.9,),
    "camera_adjustment.noise_study_frames": (1,),
    "tool_manipulation.horizon_s": 0.3,
    "tool_manipulation.zetas": (1.0,),
    "tool_manipulation.controllers": ("feedforward_feedback",),
    "tool_manipulation.noise_study_frames": (1,),
    "pipeline.stage2_horizon_s": 0.1,
    "pipeline.stage3_settle_s": 0.1,
    "vs_6dof.horizon_s": 0.5,
    "iso9283.cells": 1,
    "iso9283.cycles": 2,
    "iso9283.stage3_settle_s": 0.2,
}
BASE = Cell().replace(**SMALL)

#: The other value of each field (the base: the cell's default, SMALL's pitch).
OTHER: dict[str, Any] = {
    "camera.distortion": (-0.3, 0.05, 0.0, 0.0, 0.0),
    "camera.read_noise_grey": 8.0,
    "camera.latency_frames": 2,
    "camera.fu_m": 3.5e-3,
}

MATRIX = [
    ("camera.distortion", "pipeline", None),
    ("camera.distortion", "iso9283", None),
    ("camera.distortion", "vs_6dof", None),
    ("camera.read_noise_grey", "pipeline", None),
    ("camera.read_noise_grey", "iso9283", None),
    ("camera.read_noise_grey", "vs_6dof", None),
    ("camera.latency_frames", "camera_adjustment", None),
    ("camera.latency_frames", "tool_manipulation", None),
    ("camera.latency_frames", "pipeline", None),
    ("camera.latency_frames", "iso9283", None),
    ("camera.latency_frames", "vs_6dof", None),
    ("camera.fu_m", "camera_adjustment", None),
    ("camera.fu_m", "tool_manipulation", None),
    ("camera.fu_m", "pipeline", None),
    ("camera.fu_m", "iso9283", None),
    ("camera.fu_m", "vs_6dof", None),
]


def _run(stage: str, cell: Cell) -> str:
    """The stage's metrics on ``cell``, as canonical JSON."""
    from servocell.scenarios import camera_adjustment, iso9283, pipeline, tool_manipulation
    from servocell.scenarios import vs_6dof as vs

    p = stage_spec(cell, stage)
    if stage == "camera_adjustment":
        metrics = camera_adjustment.run_case(p, "cell-camera-adjustment").metrics
    elif stage == "tool_manipulation":
        metrics = tool_manipulation.run_tool(p, "cell-tool-manipulation").metrics
    elif stage == "pipeline":
        metrics = pipeline.run_on(p, cell_scene(cell)).metrics
    elif stage == "vs_6dof":
        metrics = vs.compare_laws(p, scene=cell_scene(cell)).metrics
    else:
        metrics = iso9283.run_on(p, cell_scene(cell)).metrics
    plt.close("all")
    return json.dumps(metrics, sort_keys=True, default=repr)


@functools.cache
def _base(stage: str) -> str:
    return _run(stage, BASE)


def test_the_other_values_differ_from_the_base():
    for path, value in OTHER.items():
        section, name = path.split(".")
        assert getattr(getattr(BASE, section), name) != value, path


@pytest.mark.parametrize(
    ("path", "stage"),
    [pytest.param(f, s, marks=m or (), id=f"{f}-{s}") for f, s, m in MATRIX],
)
def test_the_stage_sees_the_camera_field(path, stage):
    changed = BASE.replace(**{path: OTHER[path]})
    assert _run(stage, changed) != _base(stage), f"{stage} ignores {path}"
