"""examples/urdf_camera_cell.toml: real parts' files (a published URDF, a ROS camera_info file)
in all six stages at 15 Hz, through ``servocell run`` (issue 27, "Done when"), and the
URDF robot drawn with its own meshes in the report's replay (issue 31), in Chromium.

The run uses the example's own file with shorter horizons written over it, in a copy
of the examples folder (the cell's paths are relative to it).
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from servocell.cell.model import STAGES
from servocell.cli import app
from servocell.config import load_cell
from test_report import CHROMIUM, CHROMIUM_ARGS, _sync_playwright

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
EXAMPLE = EXAMPLES / "urdf_camera_cell.toml"

#: Lines written over the example's (section -> key = value), and sections added.
SHORT = {
    "camera_adjustment": {"horizon_s": "0.6", "zeta_sweep": "[1.0]", "zetas": "[1.0]"},
    "tool_manipulation": {"horizon_s": "0.6"},
    "iso9283": {"cells": "1", "cycles": "2", "stage3_settle_s": "0.3"},
    "pipeline": {"stage2_horizon_s": "0.4", "stage3_settle_s": "0.4"},
}
ADDED = """
[joint_loop]
horizon_s = 0.3

[vs_6dof]
horizon_s = 0.5
"""


def _short_copy(folder: Path) -> Path:
    """The example, with shorter horizons, beside copies of the files it names."""
    for sub in ("robots", "cameras"):
        shutil.copytree(EXAMPLES / sub, folder / sub)
    text = EXAMPLE.read_text()
    for section, keys in SHORT.items():
        head = f"[{section}]\n"
        start = text.index(head) + len(head)
        end = text.find("\n[", start)
        body = text[start : end if end >= 0 else len(text)]
        for key, value in keys.items():
            line = f"{key} = {value}\n"
            body, n = re.subn(rf"^{key} = .*$\n", line, body, flags=re.M)
            if not n:
                body = line + body
        text = text[:start] + body + (text[end:] if end >= 0 else "")
    path = folder / EXAMPLE.name
    path.write_text(text + ADDED)
    return path


def test_the_cell_is_the_files_it_names():
    cell = load_cell(EXAMPLE)
    info = yaml.safe_load((EXAMPLES / "cameras" / "imx290_8mm.yaml").read_text())
    fx, _, cx, _, fy, cy = info["camera_matrix"]["data"][:6]
    cam = cell.camera
    assert cam.frame_rate_hz == 15.0 and cam.resolution_px == (1920, 1080)
    assert cam.fu_m == pytest.approx(fx * cam.pixel_pitch_m, rel=1e-12)
    assert cam.fv_m == pytest.approx(fy * cam.pixel_pitch_m, rel=1e-12)
    assert cam.principal_point_px == (cx, cy)
    assert cam.distortion == tuple(info["distortion_coefficients"]["data"])
    assert cell.tool_robot.model == str(EXAMPLES / "robots" / "ur5" / "ur5_robot.urdf")
    assert cell.camera_robot.model == "irb4600"
    assert set(cell.stages) == set(STAGES)


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("urdf-camera-cell")
    cfg = _short_copy(folder)
    out = folder / "out"
    result = CliRunner().invoke(app, ["run", str(cfg), "--out", str(out)])
    assert result.exit_code == 0, result.output
    return out


def test_all_six_stages_run_at_15_hz_and_write_the_report(run_folder):
    metrics = json.loads((run_folder / "metrics.json").read_text())
    manifest = json.loads((run_folder / "manifest.json").read_text())
    assert (run_folder / "report.html").stat().st_size > 0
    ran = {key: value for key, value in metrics.items() if isinstance(value, dict)}
    assert len(ran) == 6, sorted(metrics)
    assert not any("failed" in m for m in ran.values())
    text = (run_folder / "report.html").read_text()
    # the robot by its URDF name and file, the camera by its calibration file
    assert "ur5" in text and "ur5_robot.urdf" in text and "imx290_8mm.yaml" in text
    assert manifest
    # the cell's parameters show the values the calibration file gave, with the file as
    # their source (the config copy names only the file)
    assert re.search(
        r"distortion</th><td>\[-0.185, 0.11, 0.0004, -0.0002, 0\]</td>.*?"
        r'<td class="set">camera.file</td>',
        text,
    )


_SHAPES = """() => {
    const v = window.servocellReplay.viewers.find(x => x.shapes.tool.length > 0);
    if (!v) return null;
    v.setFrame(v.clip.t_s.length - 1);
    const frames = v.clip.links.tool[v.clip.t_s.length - 1];
    const origin = (r) => new THREE.Vector3(r[3], r[7], r[11]);
    const box = (m) => new THREE.Box3().setFromObject(m);
    const named = (link) => v.shapes.tool.find(m => m.userData.link === link);
    return {
        count: v.shapes.tool.length,
        visible: v.shapes.tool.every(m => m.visible),
        rodsHidden: v.links.tool.slice(0, -1).every(r => !r.visible),
        baseGap: box(named('base_link')).distanceToPoint(origin(frames[0])),
        wristGap: box(named('wrist_3_link')).distanceToPoint(origin(frames[frames.length - 1])),
        wristToBase: box(named('wrist_3_link')).distanceToPoint(origin(frames[0])),
    };
}"""


def test_the_urdf_robot_is_drawn_with_its_meshes_in_chromium(run_folder):
    with _sync_playwright()() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            page = browser.new_context(offline=True).new_page()
            errors: list[str] = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto((run_folder / "report.html").as_uri(), wait_until="load")
            page.wait_for_function("() => window.servocellReplay !== undefined")
            got = page.evaluate(_SHAPES)
        finally:
            browser.close()
    assert not errors
    assert got is not None, "no replay drew the URDF robot's shapes"
    # the UR5's seven links, each with its (collision) mesh; the chain's rods hidden
    assert got["count"] == 7 and got["visible"] and got["rodsHidden"]
    # the base mesh holds the robot's base frame, the wrist mesh the flange (tool0):
    # touching them (0 m), while the wrist is far from the base
    assert got["baseGap"] < 0.01 and got["wristGap"] < 0.05
    assert got["wristToBase"] > 0.2
    assert np.isfinite(list(got.values())[3:]).all()
