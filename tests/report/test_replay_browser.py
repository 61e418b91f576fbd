"""The report's 3-D replay, played in a real (headless, offline) Chromium.

A short pipeline cell is run by ``servocell run``; its report must draw the run from
the folder's replay data: the drawn tool point ends where the run recorded it, the
markers the run recorded as unseen are drawn as unseen, the slider moves the scene,
with no console error and no request leaving the page.
"""

from __future__ import annotations

import json
import re
from importlib import resources

import numpy as np
import pytest
from typer.testing import CliRunner

from servocell.cli import app
from test_report import CHROMIUM, CHROMIUM_ARGS, _sync_playwright

#: A pipeline whose stages 2 and 3 last a few tenths of a second (seed chosen so that
#: the tool enters the view during stage 3: markers are both unseen and seen).
SHORT_CELL = """
name = "short"
seed = 7
stages = ["pipeline"]
[pipeline]
stage2_horizon_s = 0.3
stage3_settle_s = 0.3
"""

#: Chromium's software GL notes performance (a console warning the page does not
#: write); anything else the console says fails the test.
_DRIVER_NOTE = re.compile(r"^\[\.WebGL-[0-9a-fx]+\]GL Driver Message \(OpenGL, Performance")


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    bundle = resources.files("servocell.report").joinpath("vendor/three.bundle.js")
    if not bundle.is_file():
        pytest.fail(f"three.js is not bundled ({bundle} is missing): run `make js` (npm)")
    folder = tmp_path_factory.mktemp("replay")
    cfg = folder / "short.toml"
    cfg.write_text(SHORT_CELL)
    out = folder / "out"
    result = CliRunner().invoke(app, ["run", str(cfg), "--out", str(out)])
    assert result.exit_code == 0, result.output
    return out


def _open(context, out, problems, requests):
    page = context.new_page()
    page.on(
        "console",
        lambda m: (
            problems.append(f"console {m.type}: {m.text}")
            if m.type in {"error", "warning"} and not _DRIVER_NOTE.match(m.text)
            else None
        ),
    )
    page.on("pageerror", lambda e: problems.append(f"page error: {e}"))
    page.on("request", lambda r: requests.append(r.url))
    page.goto((out / "report.html").as_uri(), wait_until="load")
    page.wait_for_function("() => window.servocellReplay !== undefined")
    return page


#: The drawn tool point and the run's recorded one, both projected with the page's camera.
_TOOL_POINT = """() => {
    const v = window.servocellReplay.viewers[0];
    const K = v.clip.t_s.length;
    v.setFrame(K - 1);
    const p = v.toolPoint.getWorldPosition(new THREE.Vector3());
    const rec = v.clip.final_tool_position_m;
    const target = v.scene.getObjectByName('target').getWorldPosition(new THREE.Vector3());
    const rod = v.scene.getObjectByName('tool-tool');
    // the tool's rod, drawn along the chain: from the flange joint to the tool point
    const half = new THREE.Vector3(0, 0.5, 0).applyMatrix4(rod.matrixWorld);
    const flange = v.joints.tool[v.joints.tool.length - 1].getWorldPosition(new THREE.Vector3());
    const pos = v.path.geometry.attributes.position;
    return {
        frame: v.frame, K,
        drawn: v.project(p.x, p.y, p.z), recorded: v.project(rec[0], rec[1], rec[2]),
        drawnWorld: [p.x, p.y, p.z], recordedWorld: rec,
        toTarget: p.distanceTo(target),
        rodEnd: [half.x, half.y, half.z], flange: [flange.x, flange.y, flange.z],
        pathEnd: [pos.getX(K - 1), pos.getY(K - 1), pos.getZ(K - 1)],
        pathDrawn: v.path.geometry.drawRange.count,
        canvas: [v.renderer.domElement.width, v.renderer.domElement.height],
    };
}"""

#: For every frame, the marker colours drawn against the recorded flags.
_COLOURS = """() => {
    const v = window.servocellReplay.viewers[0];
    const want = (f) => f === 3 ? 0x1a9e3a : (f === 0 ? 0xd62728 : 0xf0a020);
    const out = {frames: 0, unseen: 0, seen: 0, mismatches: []};
    for (let k = 0; k < v.clip.t_s.length; k++) {
        v.setFrame(k);
        out.frames++;
        const check = (meshes, flags, kind) => meshes.forEach((m, i) => {
            const f = flags[k][i];
            if (f === 0) out.unseen++; else out.seen++;
            if (m.material.color.getHex() !== want(f)) out.mismatches.push([kind, k, i, f]);
        });
        check(v.referenceMarkers, v.clip.reference_seen, 'reference');
        check(v.toolMarkers, v.clip.tool_seen, 'tool');
    }
    return out;
}"""

_LINKS = """() => {
    const v = window.servocellReplay.viewers[0];
    return {frame: v.frame, label: v.root.querySelector('.replay-time').textContent,
            camera: v.links.camera.map(l => Array.from(l.matrixWorld.elements)),
            tool: v.links.tool.map(l => Array.from(l.matrixWorld.elements))};
}"""


@pytest.fixture
def offline_chromium():
    """A new, offline context of a headless Chromium (Playwright), closed after the test."""
    with _sync_playwright()() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            yield browser.new_context(offline=True)
        finally:
            browser.close()


def test_the_replay_plays_the_run_in_chromium_offline(short_run, offline_chromium):
    problems: list[str] = []
    requests: list[str] = []
    page = _open(offline_chromium, short_run, problems, requests)
    data = json.loads((short_run / "short-pipeline-replay.json").read_text())
    metrics = json.loads((short_run / "metrics.json").read_text())["short-pipeline"]
    assert page.evaluate("() => window.servocellReplay.viewers.length") == 1

    # the end of the replay: the drawn tool point on the recorded one, within 2 px
    tp = page.evaluate(_TOOL_POINT)
    assert tp["frame"] == tp["K"] - 1 == len(data["clips"][0]["t_s"]) - 1
    assert tp["recordedWorld"] == data["clips"][0]["final_tool_position_m"]
    gap = np.hypot(*(np.subtract(tp["drawn"], tp["recorded"])))
    assert gap < 2.0, tp
    # it is where the run said it ended: the recorded error to the target (0.1 mm)
    assert tp["toTarget"] == pytest.approx(metrics["stage3_tool_position_error_m"], abs=1e-4)
    # drawn along the chain: the tool's rod runs from the flange joint to the tool point
    assert np.allclose(tp["rodEnd"], tp["drawnWorld"], atol=1e-6)
    assert np.linalg.norm(np.subtract(tp["flange"], tp["drawnWorld"])) > 0.01
    assert np.allclose(tp["pathEnd"], tp["drawnWorld"], atol=1e-6)
    assert tp["pathDrawn"] == tp["K"]
    x, y = tp["drawn"]
    assert 0 <= x <= tp["canvas"][0] and 0 <= y <= tp["canvas"][1]  # on the canvas

    # markers: drawn as the run recorded them, frame by frame
    colours = page.evaluate(_COLOURS)
    assert colours["mismatches"] == []
    assert colours["unseen"] > 0 and colours["seen"] > 0  # both kinds were checked

    # the slider moves the scene (and stops a play)
    slider = page.locator(".replay-slider")
    slider.fill("0")
    first = page.evaluate(_LINKS)
    canvas = page.locator(".replay-canvas canvas")
    shot0 = canvas.screenshot()
    slider.fill(str(tp["K"] // 2))
    middle = page.evaluate(_LINKS)
    assert first["frame"] == 0 and middle["frame"] == tp["K"] // 2
    assert first["label"] != middle["label"]
    assert not np.allclose(first["camera"], middle["camera"])
    assert canvas.screenshot() != shot0
    # what the camera saw: the stage's images beside the 3-D view; a click on one
    # moves the replay to its instant
    shots = page.evaluate(
        """() => Array.from(document.querySelectorAll('.replay-side [data-replay-t]')).map(
            d => ({t: Number(d.dataset.replayT), ok: d.querySelector('img').complete
                   && d.querySelector('img').naturalWidth > 0}))"""
    )
    times = [s["t_s"] for s in data["snapshots"]]
    assert [s["t"] for s in shots] == pytest.approx(times, rel=1e-5) and len(times) == 4
    assert all(s["ok"] for s in shots)
    assert len(list(short_run.glob("short-pipeline-camera-*.png"))) == 4
    page.locator(".replay-side [data-replay-t]").last.click()
    t_shown = page.evaluate(
        "() => { const v = window.servocellReplay.viewers[0]; return v.clip.t_s[v.frame]; }"
    )
    assert t_shown == pytest.approx(times[-1], abs=1e-4)
    # the camera figures are shown there, not again among the stage's figures
    assert page.locator("#stage-short-pipeline img[alt*='camera-']").count() == 0
    assert page.locator("#stage-short-pipeline img").count() == 2  # timeline, stage 1

    # play advances the frames
    slider.fill("0")
    page.locator(".replay-play").click()
    page.wait_for_function("() => window.servocellReplay.viewers[0].frame > 5", timeout=10_000)

    assert problems == []
    page_url = (short_run / "report.html").as_uri()
    assert [u for u in requests if u != page_url and not u.startswith("data:")] == []


def test_servocell_report_rebuilds_the_replay_from_a_copied_folder(short_run, tmp_path):
    """The replay is the folder's data: a copy elsewhere rebuilds the same page section."""
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(short_run, copy)
    (copy / "report.html").unlink()
    result = CliRunner().invoke(app, ["report", "--out", str(copy)])
    assert result.exit_code == 0, result.output
    page = (copy / "report.html").read_text(encoding="utf-8")
    data = json.loads((short_run / "short-pipeline-replay.json").read_text())
    tag = '<script type="application/json" id="replay-data-0">'
    embedded = re.search(re.escape(tag) + "(.*?)</script>", page)
    assert embedded and json.loads(embedded.group(1)) == data
    assert page.count("var THREE=") == 1 and 'id="replay"' in page
    assert page.count('data-replay-t="') == 4  # the camera images beside the view
