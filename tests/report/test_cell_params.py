"""The report's table of every cell parameter, from the record the run wrote alone."""

import json
import math
import re
from pathlib import Path

import pytest

from servocell.config.fields import fields
from servocell.config.file import ConfigError
from servocell.config.record import write_parameter_record
from servocell.report.cell_params import cell_parameters_html

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

CONFIG = """name = "thirty"
stages = ["camera_adjustment"]
[camera]
frame_rate_hz = 30.0
fu_m = 8e-3
[camera_adjustment]
phi_deg = 10.0
[hand_eye]
error_mm = 0.5
"""


def _rows(page: str, section: str) -> dict[str, tuple[str, str, str]]:
    """key -> (value, unit, from) of one section's table."""
    block = page.split(f'id="cell-parameters-{section}"')[1].split("<h3 ")[0]
    rows = re.findall(
        r'<th class="key" title="[^"]*">([^<]+)</th><td[^>]*>([^<]*)</td>'
        r"<td[^>]*>([^<]*)</td><td[^>]*>([^<]*)</td>",
        block,
    )
    return {key: (value, unit, source) for key, value, unit, source in rows}


def _unset(text: str) -> float:
    """The number the stages use for an unset field (``"unset: 38.38"``; shown to 4 digits)."""
    assert text.startswith("unset: "), text
    return float(text.removeprefix("unset: "))


def _page(folder, config: str) -> str:
    """What the report shows of a run of ``config`` (the record written as the run does)."""
    write_parameter_record(folder, config.encode("utf-8"), "config.toml")
    return cell_parameters_html(folder)


@pytest.fixture
def page(tmp_path):
    return _page(tmp_path, CONFIG)


def test_every_key_of_the_schema_is_a_row(page):
    keys = re.findall(r'<th class="key" title="[^"]*">([^<]+)</th>', page)
    assert len(keys) == len(fields())
    assert f"6 of {len(fields())} set by the file" in page  # name, stages and 4 keys


def test_values_units_and_sources(page):
    camera = _rows(page, "camera")
    assert camera["frame_rate_hz"] == ("30", "Hz", "file")
    assert camera["fu_m"] == ("0.008", "m", "file")
    # unset: what the stages use instead; the paper's 120 deg lens over 1280 px at 2.8 mm
    pitch = 2 * 8e-3 * math.tan(math.radians(60)) / 1280
    assert camera["pixel_pitch_m"][1:] == ("m", "default")
    assert _unset(camera["pixel_pitch_m"][0]) == pytest.approx(pitch, rel=1e-3)
    assert camera["angle_of_view_deg"] == ("unset: 120", "deg", "default")
    assert camera["principal_point_px"] == ("unset: [640, 512]", "px", "default")
    # a _deg key goes to radians in the cell and back: the file's 10, not 9.999999999999998
    assert _rows(page, "camera_adjustment")["phi_deg"] == ("10", "deg", "file")
    hand_eye = _rows(page, "hand_eye")
    assert hand_eye["error_mm"] == ("0.5", "mm", "file")
    # the defaults are the paper's: hand-eye rotation error 0.015 deg, goal 0.1 mm / 0.05 deg
    assert hand_eye["error_deg"] == ("0.015", "deg", "default")
    goals = _rows(page, "goals")
    assert goals["position_mm"] == ("0.1", "mm", "default")
    assert goals["orientation_deg"] == ("0.05", "deg", "default")
    assert _rows(page, "top")["name"] == ("thirty", "\u2014", "file")
    assert "<code>[joint_loop]</code> (not run)" in page
    assert "<code>[camera_adjustment]</code> (not run)" not in page


def test_a_robot_file_is_shown_not_opened(tmp_path):
    """The model file is relative to where the run started; the report reads only its folder."""
    html = _page(tmp_path, CONFIG + '[tool_robot]\nmodel = "arms/my_arm.urdf"\n')
    assert _rows(html, "tool_robot")["model"] == ("arms/my_arm.urdf", "\u2014", "file")
    assert _rows(html, "camera")["fu_m"] == ("0.008", "m", "file")


def test_the_angle_of_view_of_a_given_pitch(tmp_path):
    """An 8 mm lens on 1920 px of 2.9 um (Sony IMX290): 2 atan(2.784 / 8) = 38.3758 deg."""
    extra = "resolution_px = [1920, 1080]\npixel_pitch_m = 2.9e-6\n"
    camera = _rows(_page(tmp_path, CONFIG.replace("[camera]\n", "[camera]\n" + extra)), "camera")
    assert camera["pixel_pitch_m"] == ("2.9e-6", "m", "file")
    assert camera["angle_of_view_deg"][1:] == ("deg", "default")
    aov = 2 * math.degrees(math.atan(1920 * 2.9e-6 / 2 / 8e-3))
    assert aov == pytest.approx(38.3758, abs=1e-4)
    assert _unset(camera["angle_of_view_deg"][0]) == pytest.approx(aov, rel=1e-3)


def test_a_missing_or_malformed_record_is_said_and_an_invalid_cell_never_recorded(tmp_path):
    assert "No record of the cell's parameters" in cell_parameters_html(tmp_path)
    # the record is written at run time from a valid cell only
    with pytest.raises(ConfigError, match=r"camera\.fu_m: expected"):
        write_parameter_record(
            tmp_path, CONFIG.replace("fu_m = 8e-3", "fu_m = -1.0").encode(), "config.toml"
        )
    assert not (tmp_path / "cell-parameters.json").exists()
    # a foreign folder's record is data: each shape is checked, nothing raised
    for bad in (
        {"format": "other"},
        {"format": "servocell-cell-parameters", "version": 2},
        {"format": "servocell-cell-parameters", "version": 1, "stages": [], "sections": 3},
        {"format": "servocell-cell-parameters", "version": 1, "stages": [],
         "sections": [{"section": "camera", "rows": [{"value": 1}]}]},
    ):  # fmt: skip
        (tmp_path / "cell-parameters.json").write_text(json.dumps(bad))
        html = cell_parameters_html(tmp_path)
        assert "cannot be shown" in html and '<th class="key"' not in html, bad
    (tmp_path / "cell-parameters.json").write_text("[1, 2]")
    assert "cannot be shown" in cell_parameters_html(tmp_path)


def test_a_calibration_file_gives_the_derived_values_the_run_used(tmp_path):
    """With the cell file the run read, an unset angle of view is the file camera's.

    The IMX290 file: 1920 px wide, fx = 2758.6 px, so 2 atan(960 / 2758.6) = 38.37 deg
    (the defaults' 2.8 mm on the pitch would give 67.08 deg).
    """
    import yaml

    from servocell.config.record import parameter_record

    cell_file = EXAMPLES / "urdf_camera_cell.toml"
    info = yaml.safe_load((EXAMPLES / "cameras" / "imx290_8mm.yaml").read_text())
    fx, width = info["camera_matrix"]["data"][0], info["image_width"]
    expected = 2 * math.degrees(math.atan(width / 2 / fx))
    record = parameter_record(cell_file.read_bytes(), "config.toml", cell_file)
    camera = next(s for s in record["sections"] if s["section"] == "camera")
    aov = next(r for r in camera["rows"] if r["key"] == "angle_of_view_deg")
    assert expected == pytest.approx(38.37, abs=0.01)
    assert aov["value"] is None and aov["derived"] == pytest.approx(expected, rel=1e-5)
