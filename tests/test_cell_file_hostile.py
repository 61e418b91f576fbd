"""Hostile cell and sweep files: deep TOML, the noise study's 20 frame counts, and the
vs_6dof camera timings refused before anything is written."""

import pytest
from typer.testing import CliRunner

from servocell.cli import app
from servocell.config import ConfigError, load_cell
from servocell.errors import InputError
from servocell.io import MAX_TOML_DEPTH
from servocell.sweep.config import load_sweep, parse_sweep

runner = CliRunner()

DEEP = {
    "inline arrays": "a = " + "[" * 5000 + "]" * 5000 + "\n",
    "inline tables": "a = " + "{b = " * 5000 + "1" + "}" * 5000 + "\n",
    # tomllib parses this without recursing; the validators after it recursed
    "dotted header": "[" + ".".join(["a"] * 5000) + "]\n",
}


@pytest.mark.parametrize("kind", DEEP)
def test_a_cell_file_5000_levels_deep_is_a_clean_config_error(tmp_path, kind):
    p = tmp_path / "deep.toml"
    p.write_text(DEEP[kind])
    with pytest.raises(ConfigError) as err:
        load_cell(p)
    assert err.value.field == "CONFIG" and f"at most {MAX_TOML_DEPTH} levels" in err.value.expected
    assert str(p) in str(err.value.got)


@pytest.mark.parametrize("kind", DEEP)
def test_a_deep_sweep_file_and_settings_cell_are_refused(tmp_path, kind):
    p = tmp_path / "deep.toml"
    p.write_text(DEEP[kind])
    with pytest.raises(InputError) as err:
        load_sweep(p)
    assert err.value.field == "SWEEP.toml" and "levels deep" in err.value.expected
    data = {
        "name": "s",
        "scenario": "cell",
        "samples": 2,
        "seed": 1,
        "settings": {"cell": str(p), "stage": "camera_adjustment"},
        "parameters": {"control.wn_rad_s": {"distribution": "uniform", "low": 6.0, "high": 14.0}},
    }
    with pytest.raises(InputError) as err:
        parse_sweep(data)
    assert err.value.field == "settings.cell" and "levels deep" in err.value.expected


def test_a_cell_nested_as_deep_as_a_cell_is_read():
    # the limit leaves every real file alone: a cell file is 4 levels deep
    from servocell.io import _depth

    assert _depth({"a": {"b": [[1.0, 2.0]]}}) == 4
    assert _depth(1.0) == 0


# --- the noise study compares up to the schema's 20 frame counts -------------------------


@pytest.mark.parametrize("count", [11, 20])
def test_a_noise_study_of_up_to_20_frame_counts_runs(tmp_path, count):
    frames = ", ".join(str(i) for i in range(1, count + 1))
    p = tmp_path / "cell.toml"
    p.write_text(
        'stages = ["camera_adjustment", "tool_manipulation"]\n'
        "[camera_adjustment]\nhorizon_s = 0.2\nzetas = [1.0]\nzeta_sweep = [1.0]\n"
        f"noise_study_frames = [{frames}]\n"
        '[tool_manipulation]\nhorizon_s = 0.2\nzetas = [1.0]\ncontrollers = ["feedback_only"]\n'
        f"noise_study_frames = [{frames}]\n"
    )
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(p), "--out", str(out), "--quiet"])
    assert result.exit_code == 0, result.output
    assert (out / "cell-camera-adjustment-noise.png").is_file()
    # the user's value is what ran, not a shortened copy
    assert load_cell(out / "config.toml").camera_adjustment.noise_study_frames == tuple(
        range(1, count + 1)
    )


# --- vs_6dof's camera timing: any rate and latency pass the preflight (they run) --------


def test_the_timings_it_can_simulate_pass_the_preflight():
    from servocell.config import parse_cell
    from servocell.preflight import preflight
    from servocell.scenarios.cell_stages import stage_params

    # a long mean of frames or a long latency may destabilise a law: a result (an
    # unstable run), not a refusal (tests/scenarios/test_vs_6dof_unstable.py); a rate
    # whose period is no whole number of 1 ms steps runs on a shorter step
    for camera in (
        {},
        {"frames_averaged": 1000},
        {"frame_rate_hz": 1000.0, "frames_averaged": 1000, "latency_frames": 1},
        {"frame_rate_hz": 2000.0},
        {"frame_rate_hz": 30.0},
        {"frame_rate_hz": 15.0, "latency_frames": 10},
    ):
        cell = parse_cell({"stages": ["vs_6dof"], "camera": camera})
        preflight(cell)  # refuses by raising
        # the stage runs with the camera's timing, not a replacement
        params = stage_params(cell, "vs_6dof")
        assert params["latency_frames"] == cell.camera.latency_frames, camera
        assert params["frames_averaged"] == cell.camera.frames_averaged, camera


def test_a_hand_eye_path_too_long_is_not_blamed_on_out(tmp_path):
    p = tmp_path / "cell.toml"
    p.write_text(f'stages = ["pipeline"]\n[hand_eye]\nfile = "{"a" * 10_000}"\n')
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(p), "--out", str(out), "--quiet"])
    assert result.exit_code == 2, result.output
    assert "hand_eye.file: expected" in result.output and "--out" not in result.output
    assert not out.exists()
