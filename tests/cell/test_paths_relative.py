"""Paths in a cell file are relative to that file; a sweep's ``settings.cell`` to the sweep.

Issue 27 item 2: as compilers, CMake and ROS launch files do. A cell built in Python
(no file) resolves against the working directory; absolute paths are unchanged; the
config copy a run leaves in its folder still parses (described, files not opened).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from servocell.config import ConfigError, load_cell, parse_cell
from servocell.config.file import resolve_paths
from servocell.config.record import cell_parameters

ROOT = Path(__file__).parents[2]
HAND_EYE = ROOT / "tests" / "camera" / "data" / "hand_eye.yml"
URDF = ROOT / "tests" / "robots" / "data" / "two_link.urdf"


@pytest.fixture
def elsewhere(tmp_path, monkeypatch):
    """A cell folder, and the working directory somewhere else."""
    cell_dir = tmp_path / "cells" / "mine"
    cell_dir.mkdir(parents=True)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    return cell_dir


def test_hand_eye_file_is_relative_to_the_cell_file(elsewhere):
    shutil.copy(HAND_EYE, elsewhere / "he.yml")
    (elsewhere / "cell.toml").write_text(
        'stages = ["pipeline"]\n[hand_eye]\nfile = "he.yml"\n', encoding="utf-8"
    )
    cell = load_cell(elsewhere / "cell.toml")
    assert cell.hand_eye.file == str((elsewhere / "he.yml").resolve())


def test_a_robot_file_is_relative_to_the_cell_file(elsewhere):
    (elsewhere / "robots").mkdir()
    shutil.copy(URDF, elsewhere / "robots" / "arm.urdf")
    (elsewhere / "cell.toml").write_text(
        'stages = ["joint_loop"]\n[tool_robot]\nmodel = "robots/arm.urdf"\n', encoding="utf-8"
    )
    cell = load_cell(elsewhere / "cell.toml")
    assert cell.tool_robot.model == str((elsewhere / "robots" / "arm.urdf").resolve())
    assert cell.camera_robot.model == "irb4600"  # a built-in name is no path


def test_a_relative_path_is_not_looked_up_in_the_working_directory(elsewhere):
    # the file is where the user runs from, not next to the cell: refused, naming the
    # path that was looked for
    shutil.copy(HAND_EYE, Path.cwd() / "he.yml")
    (elsewhere / "cell.toml").write_text(
        'stages = ["pipeline"]\n[hand_eye]\nfile = "he.yml"\n', encoding="utf-8"
    )
    with pytest.raises(ConfigError) as err:
        load_cell(elsewhere / "cell.toml")
    assert err.value.field == "hand_eye.file"
    assert str(elsewhere / "he.yml") in str(err.value)


def test_absolute_paths_are_unchanged(elsewhere):
    (elsewhere / "cell.toml").write_text(
        f'stages = ["pipeline"]\n[hand_eye]\nfile = "{HAND_EYE}"\n', encoding="utf-8"
    )
    assert load_cell(elsewhere / "cell.toml").hand_eye.file == str(HAND_EYE)


def test_a_cell_without_a_file_resolves_against_the_working_directory(elsewhere):
    shutil.copy(HAND_EYE, Path.cwd() / "he.yml")
    cell = parse_cell({"stages": ["pipeline"], "hand_eye": {"file": "he.yml"}})
    assert cell.hand_eye.file == "he.yml"  # as written: the working directory's


def test_resolve_paths_touches_only_path_fields(tmp_path):
    data = {
        "name": "x.toml",
        "camera": {"file": "c.yaml", "fu_m": 3e-3},
        "stereo": {"file": "/abs/s.yml"},
        "camera_robot": {"model": "ur5"},
        "tool_robot": {"model": "arm.urdf"},
        "hand_eye": {"file": 7},  # not a string: left for the schema to refuse
    }
    out = resolve_paths(data, tmp_path)
    assert out["camera"] == {"file": str(tmp_path / "c.yaml"), "fu_m": 3e-3}
    assert out["stereo"]["file"] == "/abs/s.yml"
    assert out["camera_robot"]["model"] == "ur5"
    assert out["tool_robot"]["model"] == str(tmp_path / "arm.urdf")
    assert out["hand_eye"]["file"] == 7 and out["name"] == "x.toml"
    assert data["camera"]["file"] == "c.yaml"  # the caller's tables are not changed


def test_a_sweeps_cell_is_relative_to_the_sweep_file(elsewhere):
    from servocell.sweep import load_sweep

    shutil.copy(ROOT / "examples" / "paper_cell.toml", elsewhere / "base.toml")
    (elsewhere / "sweep.toml").write_text(
        'scenario = "cell"\nsamples = 2\n[settings]\ncell = "base.toml"\n'
        'stage = "camera_adjustment"\n'
        '[parameters."camera.frame_noise_m"]\ndistribution = "uniform"\n'
        "low = 5e-7\nhigh = 4e-6\n",
        encoding="utf-8",
    )
    cfg = load_sweep(elsewhere / "sweep.toml")
    assert Path(cfg.settings["cell"]) == (elsewhere / "base.toml").resolve()


def test_the_example_sweep_loads_from_anywhere(elsewhere):
    from servocell.sweep import load_sweep

    cfg = load_sweep(ROOT / "examples" / "cell_noise_sweep.toml")
    assert Path(cfg.settings["cell"]) == (ROOT / "examples" / "paper_cell.toml").resolve()


def test_a_sweeps_base_cell_paths_are_relative_to_the_base_cell(elsewhere):
    from servocell.sweep import load_sweep

    (elsewhere / "cells").mkdir()
    shutil.copy(HAND_EYE, elsewhere / "cells" / "he.yml")
    text = (ROOT / "examples" / "paper_cell.toml").read_text(encoding="utf-8")
    (elsewhere / "cells" / "base.toml").write_text(
        text + '\n[hand_eye]\nfile = "he.yml"\n'
        if "[hand_eye]" not in text
        else text.replace("[hand_eye]", '[hand_eye]\nfile = "he.yml"', 1),
        encoding="utf-8",
    )
    (elsewhere / "sweep.toml").write_text(
        'scenario = "cell"\nsamples = 2\n[settings]\ncell = "cells/base.toml"\n'
        'stage = "camera_adjustment"\n'
        '[parameters."camera.frame_noise_m"]\ndistribution = "uniform"\n'
        "low = 5e-7\nhigh = 4e-6\n",
        encoding="utf-8",
    )
    cfg = load_sweep(elsewhere / "sweep.toml")  # the base cell is checked: its hand-eye file found
    base = Path(cfg.settings["cell"])
    assert base == (elsewhere / "cells" / "base.toml").resolve()
    assert Path(load_cell(base).hand_eye.file) == (elsewhere / "cells" / "he.yml").resolve()


def test_the_config_copy_of_a_run_still_parses(elsewhere, tmp_path):
    """The copy (byte for byte) in an output folder elsewhere: described, nothing opened."""
    shutil.copy(HAND_EYE, elsewhere / "he.yml")
    text = 'stages = ["pipeline"]\n[hand_eye]\nfile = "he.yml"\n'
    (elsewhere / "cell.toml").write_text(text, encoding="utf-8")
    load_cell(elsewhere / "cell.toml")
    params = cell_parameters(text.encode("utf-8"))
    assert params.cell.hand_eye.file == "he.yml"  # shown as written


def test_servocell_run_from_elsewhere_with_a_camera_file_and_its_report(elsewhere):
    """A cell folder with its calibration files, run from another directory: runs, and the
    report (re-read from the folder's copy, files not opened) is written."""
    import json

    from typer.testing import CliRunner

    from servocell.cli import app

    shutil.copy(ROOT / "tests" / "camera" / "data" / "camera_info.yaml", elsewhere / "cam.yaml")
    (elsewhere / "cell.toml").write_text(
        'name = "rel"\nstages = ["camera_adjustment"]\n'
        '[camera]\nfile = "cam.yaml"\npixel_pitch_m = 7.4e-6\nframe_rate_hz = 15.0\n'
        "[camera_adjustment]\nzetas = [1.0]\nzeta_sweep = [1.0]\nhorizon_s = 0.5\n"
        "noise_study_frames = [1]\n",
        encoding="utf-8",
    )
    out = Path.cwd() / "out"
    result = CliRunner().invoke(
        app, ["run", str(elsewhere / "cell.toml"), "--out", str(out), "--quiet"]
    )
    assert result.exit_code == 0, result.output
    assert (out / "report.html").is_file()
    manifest = json.loads((out / "manifest.json").read_text(encoding="utf-8"))
    params = manifest["scenarios"]["rel-camera-adjustment"]["params"]
    # the file's fx (380.25 px) at the pitch: the stage ran on the file's camera
    assert any(
        isinstance(v, float) and abs(v - 380.25 * 7.4e-6) < 1e-15 for v in params.values()
    ), params
