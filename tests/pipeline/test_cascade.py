"""pipeline.cascade: what stages 2 and 3 share (the diagrams' keys)."""

from __future__ import annotations

import pytest

from servocell.pipeline.cascade import cell_key
from servocell.pipeline.scene import default_scene
from servocell.pipeline.stage2 import stage2_diagram
from servocell.pipeline.stage3 import stage3_diagram

# every cell field both stage diagrams are built from, and a changed value
_FIELDS = {
    "camera.frame_rate_hz": 100.0,
    "control.tau_in_s": 0.02,
    "control.wn_rad_s": 12.0,
    "control.zeta": 0.8,
    "camera.distortion": (-0.05, 0.0, 0.0, 0.0, 0.0),
    "camera.latency_frames": 2,
}


@pytest.fixture(scope="module")
def scene():
    return default_scene()


def test_cell_key_changes_with_each_field_the_builds_read(scene):
    base = cell_key(scene.cell, "joints")
    for path, value in _FIELDS.items():
        assert cell_key(scene.with_cell(**{path: value}).cell, "joints") != base, path
    assert cell_key(scene.cell, "designed") != base


@pytest.mark.parametrize("path", ["camera.latency_frames", "control.zeta"])
def test_both_stage_diagrams_are_rebuilt_when_a_keyed_field_changes(scene, path):
    other = scene.with_cell(**{path: _FIELDS[path]})
    assert stage2_diagram(scene, 8, inner="designed") is stage2_diagram(scene, 8, inner="designed")
    assert stage2_diagram(other, 8, inner="designed") is not stage2_diagram(
        scene, 8, inner="designed"
    )
    assert stage3_diagram(other, 8, 1.0, inner="designed") is not stage3_diagram(
        scene, 8, 1.0, inner="designed"
    )
