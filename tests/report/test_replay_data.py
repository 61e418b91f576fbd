"""The 3-D replay's data: written at run time, read back through the folder's checks."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from servocell import replay as rp
from servocell import transforms as tr
from servocell.cell import Cell
from servocell.folder import FolderFileRefused
from servocell.pipeline.run import run_pipeline
from servocell.pipeline.scene import cell_scene
from servocell.replay import MAX_REPLAY_BYTES, read_replay
from servocell.scenarios import pipeline
from servocell.scenarios.cell_stages import stage_spec

#: A pipeline short enough for a unit test (stages 2 and 3 a few tenths of a second).
SHORT = {"pipeline.stage2_horizon_s": 0.3, "pipeline.stage3_settle_s": 0.3}


@pytest.fixture(scope="module")
def cell():
    return Cell().replace(**SHORT)


@pytest.fixture(scope="module")
def run(cell):
    spec = stage_spec(cell, "pipeline")
    scene = cell_scene(cell)
    return run_pipeline(
        scene,
        spec.seed,
        stage2_horizon_s=spec.stage2_horizon_s,
        stage3_settle_s=spec.stage3_settle_s,
    )


@pytest.fixture(scope="module")
def data(run):
    return json.loads(rp.encode(rp.pipeline_replay(run)))


def _T(row12) -> np.ndarray:
    T = np.eye(4)
    T[:3, :4] = np.asarray(row12, float).reshape(3, 4)
    return T


def test_round_trip_through_the_folder(tmp_path, data):
    path = tmp_path / "c-pipeline-replay.json"
    path.write_bytes(rp.encode(data))
    assert read_replay(tmp_path, path.name) == data


def test_the_chain_ends_at_the_runs_recorded_tool_point(run, data):
    """The last link frame composed with the tool offset is the run's own final tool point."""
    clip = data["clips"][0]
    flange = _T(clip["links"]["tool"][-1][-1])
    tool = flange @ _T(data["robots"]["tool"]["tool_in_flange"])
    recorded = np.asarray(run.stage3.final_tool_pose)[:3, 3]
    assert np.allclose(clip["final_tool_position_m"], recorded, atol=1e-5)
    # rounding to 10 um and 1e-5 in each rotation entry: within 0.1 mm
    assert np.linalg.norm(tool[:3, 3] - recorded) < 1e-4
    # and it is where the run said: its final error to the target
    target = _T(data["target"])[:3, 3]
    err = np.linalg.norm(tool[:3, 3] - target)
    assert err == pytest.approx(run.stage3.final_position_error_m, abs=1e-4)


def test_visibility_flags_are_the_camera_models_own(run, data):
    scene = run.scene
    clip = data["clips"][0]
    for k in (0, len(clip["t_s"]) // 2, len(clip["t_s"]) - 1):
        T_cam = _T(clip["camera_pose"][k])
        both = scene.stereo.in_view(tr.apply(tr.invert(T_cam), scene.reference_points))
        flags = np.asarray(clip["reference_seen"][k])
        assert np.array_equal(flags == 3, both)
    # stage 3: where the run's flag says every tool marker is seen by both cameras, the
    # recorded per-marker flags agree (the flag is one frame old, so compare where the
    # flag holds over two samples in a row)
    flag = np.array([f if f is not None else -1 for f in clip["tool_in_view"]])
    seen_all = np.all(np.asarray(clip["tool_seen"]) == 3, axis=1)
    steady = (flag[1:] == 1) & (flag[:-1] == 1)
    assert steady.any()
    assert np.all(seen_all[1:][steady])


def test_frames_are_subsampled_and_the_file_small(data):
    clip = data["clips"][0]
    K = len(clip["t_s"])
    assert K <= sum(rp.PIPELINE_PHASE_FRAMES) <= rp.MAX_FRAMES
    assert len(rp.encode(data)) < 600_000
    assert np.all(np.diff(clip["t_s"]) >= 0)


@given(st.integers(0, 5000), st.integers(2, 400))
def test_subsample_keeps_first_and_last_and_at_most_max(n, k):
    idx = rp.subsample(n, k)
    assert len(idx) <= min(n, k)
    if n:
        assert idx[0] == 0 and idx[-1] == n - 1
        assert np.all(np.diff(idx) > 0)


def test_the_replay_does_not_change_the_metrics(cell, run):
    """The same seed with and without the replay: the same metrics, to the last digit."""
    with_replay = pipeline.run_on(stage_spec(cell, "pipeline"), cell_scene(cell), replay=True)
    assert set(with_replay.files) == {rp.REPLAY_FILE}
    assert json.dumps(run.metrics, sort_keys=True, default=repr) == json.dumps(
        with_replay.metrics, sort_keys=True, default=repr
    )


def _chain_tool_points(data, clip) -> np.ndarray:
    """The tool point at each frame, from the recorded chain and the tool offset."""
    tool = _T(data["robots"]["tool"]["tool_in_flange"])
    return np.array([(_T(f[-1]) @ tool)[:3, 3] for f in clip["links"]["tool"]])


@pytest.mark.parametrize(
    ("stage", "short"),
    [
        ("vs_6dof", {"vs_6dof.horizon_s": 0.3}),
        (
            "iso9283",
            {"iso9283.cells": 1, "iso9283.cycles": 2, "iso9283.stage3_settle_s": 0.2},
        ),
    ],
)
def test_vs_6dof_and_iso9283_replays_keep_the_metrics_and_end_where_the_runs_did(stage, short):
    from servocell.scenarios import iso9283, vs_6dof

    cell = Cell().replace(**short)
    p = stage_spec(cell, stage)
    run = {
        "vs_6dof": lambda replay: vs_6dof.compare_laws(p, scene=cell_scene(cell), replay=replay),
        "iso9283": lambda replay: iso9283.run_on(p, cell_scene(cell), replay=replay),
    }[stage]
    plain, with_replay = run(False), run(True)
    assert plain.files == {}
    assert json.dumps(plain.metrics, sort_keys=True, default=repr) == json.dumps(
        with_replay.metrics, sort_keys=True, default=repr
    )
    data = rp.decode(with_replay.files[rp.REPLAY_FILE])
    moving = [c for c in data["clips"] if c["tool_in_view"][0] is not None]
    assert moving  # the tool robot's runs (vs_6dof's stage 3, every iso9283 cycle)
    for clip in moving:
        ends = _chain_tool_points(data, clip)[-1]
        assert np.linalg.norm(ends - clip["final_tool_position_m"]) < 1e-4, clip["name"]
        assert len(clip["t_s"]) <= rp.MAX_FRAMES
    if stage == "vs_6dof":  # every law's run of both stages, its rotations included
        names = {c["name"] for c in data["clips"]}
        expected = {
            f"stage {r['stage']}: {r['law']}"
            + ("" if r["start"] == "offset" else f" from {r['start']}")
            for r in with_replay.metrics["runs"]
            if "diverged_at_s" not in r  # a run whose joints went non-finite is left out
        }
        assert names == expected
        assert any(" from rot" in n for n in names)
    else:  # one cycle per pose of the cube, each with its own target
        assert len(data["clips"]) >= 5 and all("target" in c for c in data["clips"])


# --- the folder's checks ---------------------------------------------------------------


def _broken(data, change):
    bad = json.loads(json.dumps(data))
    change(bad)
    return json.dumps(bad).encode()


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        (lambda d: d.update(format="other"), "not a servocell-replay file"),
        (lambda d: d.update(version=2), "of version 1"),
        (lambda d: d["clips"][0]["t_s"].pop(), "links.camera: shape"),
        (lambda d: d["clips"][0]["tool_seen"][0].__setitem__(0, 7), "flags other than 0-3"),
        (lambda d: d["clips"][0]["tool_in_view"].__setitem__(-1, 0.5), "flags other than 0"),
        (lambda d: d["camera"].update(fu_px=-1.0), "camera.fu_px: not positive"),
        (lambda d: d["robots"].pop("tool"), "robots: expected"),
        (lambda d: d.update(clips=[]), "clips: expected 1 to 64"),
        (lambda d: d["clips"][0]["links"]["tool"][0].pop(), "links.tool: not an array"),
        (
            lambda d: d["clips"][0]["links"].update(tool=d["clips"][0]["links"]["tool"][:-1]),
            "links.tool: shape",
        ),
        (
            lambda d: d["clips"][0]["links"].update(
                tool=[f[:1] for f in d["clips"][0]["links"]["tool"]]
            ),
            "1 frames, expected 2-64",
        ),
    ],
)
def test_a_broken_replay_is_refused_with_the_reason(tmp_path, data, change, reason):
    (tmp_path / "r.json").write_bytes(_broken(data, change))
    with pytest.raises(FolderFileRefused, match="not a replay file") as err:
        read_replay(tmp_path, "r.json")
    assert reason in err.value.reason


def test_nan_and_non_json_are_refused(tmp_path, data):
    text = json.dumps(data).replace('"depth_m":', '"depth_m":NaN,"x":', 1)
    (tmp_path / "nan.json").write_text(text)
    (tmp_path / "bin.json").write_bytes(b"\xff\x00")
    (tmp_path / "deep.json").write_text("[" * 200_000 + "]" * 200_000)
    for name in ("nan.json", "bin.json", "deep.json"):
        with pytest.raises(FolderFileRefused, match="not a replay file"):
            read_replay(tmp_path, name)
    with pytest.raises(rp.ReplayError, match="expected a finite number"):
        rp.encode({**data, "camera": {**data["camera"], "depth_m": float("nan")}})


def test_the_folder_rules_hold_for_replays(tmp_path, data):
    outside = tmp_path / "outside.json"
    outside.write_bytes(rp.encode(data))
    folder = tmp_path / "run"
    folder.mkdir()
    os.symlink(outside, folder / "x-replay.json")
    with pytest.raises(FolderFileRefused, match="outside the folder"):
        read_replay(folder, "x-replay.json")
    for name in ("../outside.json", str(outside), ""):
        with pytest.raises(FolderFileRefused, match="plain file name"):
            read_replay(folder, name)
    big = folder / "big-replay.json"
    with open(big, "wb") as fh:
        fh.truncate(MAX_REPLAY_BYTES + 1)
    with pytest.raises(FolderFileRefused, match="larger than"):
        read_replay(folder, big.name)


#: The three 6-DOF stages, each just long enough that every frame cap is reached.
AT_THE_CAPS = """
name = "caps"
seed = 7
stages = ["pipeline", "vs_6dof", "iso9283"]
[pipeline]
stage2_horizon_s = 0.8
stage3_settle_s = 1.0
[vs_6dof]
horizon_s = 0.8
[iso9283]
cells = 1
cycles = 2
stage3_settle_s = 0.4
"""


def test_the_report_stays_small_with_every_6dof_stage_at_its_frame_caps(tmp_path):
    """The subsampling bounds the page: each run's frames stop at their cap.

    The paper cell with all six stages (examples/paper_cell.toml) takes minutes; its
    6-DOF stages write the same number of frames per run as these (the caps), with
    at most 5 more iso9283 cycles (lost ones): docs/configuration.md states its size.
    """
    from typer.testing import CliRunner

    from servocell.cli import app
    from servocell.scenarios import iso9283, vs_6dof
    from servocell.scenarios._vs_6dof_replay import REPLAY_FRAMES

    cfg = tmp_path / "caps.toml"
    cfg.write_text(AT_THE_CAPS)
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["run", str(cfg), "--out", str(out), "--jobs", "1"])
    assert result.exit_code == 0, result.output
    caps = {
        "caps-pipeline": [sum(rp.PIPELINE_PHASE_FRAMES)],
        "caps-vs-6dof": [REPLAY_FRAMES] * 2 * len(vs_6dof.LAWS),  # the first ones
        "caps-iso9283": [iso9283.REPLAY_FRAMES] * 5,
    }
    for sid, frames in caps.items():
        data = read_replay(out, f"{sid}-{rp.REPLAY_FILE}")
        assert [len(c["t_s"]) for c in data["clips"]][: len(frames)] == frames, sid
    size = (out / "report.html").stat().st_size
    assert size < 10_000_000, f"{size:,} bytes"  # the paper cell, six stages: 8.5 MB
    page = (out / "report.html").read_text(encoding="utf-8")
    assert page.count("var THREE=") == 1  # three.js once, however many stages


def test_a_diverged_run_keeps_its_metrics_and_has_no_replay(data):
    bad = json.loads(json.dumps(data))
    bad["clips"][0]["t_s"][3] = float("nan")
    with pytest.warns(rp.ReplayWarning, match="no 3-D replay recorded"):
        assert rp.replay_files(lambda: bad) == {}


def test_the_page_shows_a_refused_replay_as_a_note(tmp_path, data):
    """A replay linked from outside the folder is not embedded; the page says why."""
    import warnings

    from servocell.folder import SkippedFileWarning
    from servocell.report.replay_section import replay_section

    outside = tmp_path / "elsewhere.json"
    outside.write_bytes(rp.encode(data))
    folder = tmp_path / "run"
    folder.mkdir()
    os.symlink(outside, folder / f"c-pipeline-{rp.REPLAY_FILE}")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        html = replay_section(folder, ["c-pipeline"], {})
    assert "replay <code>c-pipeline-replay.json</code> skipped" in html
    assert "servocell-replay" not in html and "<script" not in html
    assert any(issubclass(w.category, SkippedFileWarning) for w in caught)


def test_without_the_bundled_three_js_the_page_says_so(tmp_path, data, monkeypatch):
    from servocell.report import replay_section as section

    (tmp_path / f"c-pipeline-{rp.REPLAY_FILE}").write_bytes(rp.encode(data))
    real = section._asset
    monkeypatch.setattr(section, "_asset", lambda n: None if n.startswith("vendor/") else real(n))
    html = section.replay_section(tmp_path, ["c-pipeline"], {})
    assert "The 3-D viewer is not installed" in html and "make js" in html
    assert "var THREE=" not in html
    monkeypatch.setattr(section, "_asset", real)
    html = section.replay_section(tmp_path, ["c-pipeline"], {})
    assert html.count("var THREE=") == 1 and "Permission is hereby granted" in html
