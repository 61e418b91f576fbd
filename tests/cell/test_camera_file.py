"""``camera.file``: a calibration file named in the cell sets the cell's camera (issue 27 item 2).

ROS 1 ``camera_info`` (``camera_calibration``'s ``camera_matrix`` / ``D`` / ``K``
spellings), ROS 2 (lowercase ``k`` / ``d``) and OpenCV ``FileStorage`` files (written
by ``cv2.FileStorage`` here) set resolution, focal lengths (px times
``camera.pixel_pitch_m``), principal point, skew and distortion; a field given both
in the file and beside it is refused naming both; hostile files are refused naming
the file, its key and ``camera.file``.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from servocell.cell import Cell
from servocell.config import ConfigError, load_cell, parse_cell
from servocell.config.fields import fields
from servocell.config.file import to_file_dict, with_files

PITCH = 3.45e-6
FX, FY, CX, CY, SKEW = 1000.5, 1001.25, 640.5, 510.75, 0.0
#: strong barrel distortion (k1 = -0.415), as the issue's camera
DIST = [-0.415, 0.18, 0.0012, -0.0008, -0.03]
W, H = 1280, 1024


def _ros1(path: Path, dist=DIST, model="plumb_bob", fx=FX) -> Path:
    data = ", ".join(map(repr, dist))
    path.write_text(
        f"image_width: {W}\nimage_height: {H}\ncamera_name: narrow_stereo\n"
        f"camera_matrix:\n  rows: 3\n  cols: 3\n  data: [{fx}, {SKEW}, {CX}, 0, {FY}, {CY}, "
        "0, 0, 1]\n"
        f"distortion_model: {model}\n"
        f"distortion_coefficients:\n  rows: 1\n  cols: {len(dist)}\n  data: [{data}]\n",
        encoding="utf-8",
    )
    return path


def _ros_message(path: Path, upper: bool) -> Path:
    """A ``sensor_msgs/CameraInfo`` as YAML: ROS 1's ``D``/``K`` or ROS 2's ``d``/``k``."""
    k, d = ("K", "D") if upper else ("k", "d")
    path.write_text(
        f"width: {W}\nheight: {H}\ndistortion_model: plumb_bob\n"
        f"{d}: [{', '.join(map(repr, DIST))}]\n"
        f"{k}: [{FX}, 0.0, {CX}, 0.0, {FY}, {CY}, 0.0, 0.0, 1.0]\n",
        encoding="utf-8",
    )
    return path


def _opencv(path: Path, dist=DIST) -> Path:
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", W)
    fs.write("image_height", H)
    fs.write("camera_matrix", np.array([[FX, SKEW, CX], [0, FY, CY], [0, 0, 1]], float))
    fs.write("distortion_coefficients", np.array(dist, float).reshape(1, -1))
    fs.release()
    return path


def _cell_file(folder: Path, camera: dict, name: str = "cell.toml") -> Path:
    lines = ['stages = ["pipeline"]', "[camera]"]
    for key, value in camera.items():
        lines.append(f"{key} = {value!r}".replace("'", '"'))
    path = folder / name
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _assert_camera_is_the_files(cell: Cell, file: Path) -> None:
    cam = cell.camera
    assert cam.file == str(file.resolve())
    assert cam.resolution_px == (W, H)
    assert cam.fu_m == pytest.approx(FX * PITCH, rel=1e-15)
    assert cam.fv_m == pytest.approx(FY * PITCH, rel=1e-15)
    assert cam.principal_point_px == (CX, CY)
    assert cam.skew == SKEW
    assert cam.distortion == pytest.approx(tuple(DIST), rel=1e-15)
    assert cam.pixel_pitch_m == PITCH


@pytest.mark.parametrize(
    "write",
    [
        lambda p: _ros1(p / "camera.yaml"),
        lambda p: _ros_message(p / "camera_info.yaml", upper=True),
        lambda p: _ros_message(p / "camera_info2.yaml", upper=False),
        lambda p: _opencv(p / "opencv.yaml"),
        lambda p: _opencv(p / "opencv.xml"),
    ],
    ids=["ros1-camera_calibration", "ros1-message-D-K", "ros2-d-k", "opencv-yaml", "opencv-xml"],
)
def test_camera_file_sets_the_camera(tmp_path, write):
    calib = write(tmp_path)
    cell = load_cell(_cell_file(tmp_path, {"file": calib.name, "pixel_pitch_m": PITCH}))
    _assert_camera_is_the_files(cell, calib)


def test_four_coefficients_are_plumb_bob_with_k3_zero(tmp_path):
    calib = _ros1(tmp_path / "four.yaml", dist=DIST[:4])
    cell = load_cell(_cell_file(tmp_path, {"file": calib.name, "pixel_pitch_m": PITCH}))
    assert cell.camera.distortion == (*DIST[:4], 0.0)


def test_rational_with_zero_extra_coefficients_is_held(tmp_path):
    calib = _ros1(tmp_path / "rat.yaml", dist=[*DIST, 0.0, 0.0, 0.0], model="rational_polynomial")
    cell = load_cell(_cell_file(tmp_path, {"file": calib.name, "pixel_pitch_m": PITCH}))
    assert cell.camera.distortion == pytest.approx(tuple(DIST), rel=1e-15)


def test_rational_with_nonzero_extra_coefficients_is_refused(tmp_path):
    calib = _ros1(
        tmp_path / "rat.yaml", dist=[*DIST, 0.02, 0.0, 0.001], model="rational_polynomial"
    )
    with pytest.raises(ConfigError) as err:
        load_cell(_cell_file(tmp_path, {"file": calib.name, "pixel_pitch_m": PITCH}))
    e = err.value
    assert e.field == "camera.file"
    assert "rat.yaml" in e.expected and "k4" in e.expected
    assert "rational_polynomial" in str(e.got) and "0.02" in str(e.got)


@pytest.mark.parametrize(
    "beside",
    [
        ("distortion", [0.0, 0.0, 0.0, 0.0, 0.0]),
        ("resolution_px", [640, 480]),
        ("fu_m", 3e-3),
        ("fv_m", 3e-3),
        ("principal_point_px", [600.0, 500.0]),
        ("skew", 0.5),
        ("angle_of_view_deg", 90.0),
    ],
)
def test_a_field_in_the_file_and_beside_it_is_refused_naming_both(tmp_path, beside):
    key, value = beside
    calib = _ros1(tmp_path / "camera.yaml")
    camera = {"file": calib.name, "pixel_pitch_m": PITCH, key: value}
    if key == "angle_of_view_deg":
        del camera["pixel_pitch_m"]
    with pytest.raises(ConfigError) as err:
        load_cell(_cell_file(tmp_path, camera))
    assert err.value.field == "camera.file"
    assert f"camera.{key}" in err.value.expected


def test_the_pitch_is_required_with_a_file(tmp_path):
    calib = _ros1(tmp_path / "camera.yaml")
    with pytest.raises(ConfigError) as err:
        load_cell(_cell_file(tmp_path, {"file": calib.name}))
    assert err.value.field == "camera.pixel_pitch_m"
    assert "camera.file" in err.value.expected


def test_a_focal_length_beyond_fu_m_at_the_pitch_is_refused(tmp_path):
    # 3e5 px is a valid pixel focal length at a 3.3e-6 m pitch, 1.035 m at 3.45e-6 m
    calib = _ros1(tmp_path / "long.yaml", fx=3.0e5)
    with pytest.raises(ConfigError) as err:
        load_cell(_cell_file(tmp_path, {"file": calib.name, "pixel_pitch_m": PITCH}))
    e = err.value
    assert e.field == "camera.file"
    assert "long.yaml" in e.expected and "camera.fu_m" in e.expected
    assert "camera.pixel_pitch_m" in e.expected


@pytest.mark.parametrize(
    "text, key",
    [
        (
            "image_width: 1280\nimage_height: 1024\ndistortion_model: plumb_bob\n"
            "camera_matrix: {rows: 3, cols: 3, data: [.nan, 0, 640, 0, 1000, 512, 0, 0, 1]}\n"
            "distortion_coefficients: {rows: 1, cols: 5, data: [0, 0, 0, 0, 0]}\n",
            "camera_matrix",
        ),
        (
            "image_width: 1280\nimage_height: 1024\ndistortion_model: plumb_bob\n"
            "camera_matrix: {rows: 3, cols: 3, data: [1e12, 0, 640, 0, 1000, 512, 0, 0, 1]}\n"
            "distortion_coefficients: {rows: 1, cols: 5, data: [0, 0, 0, 0, 0]}\n",
            "camera_matrix",
        ),
        (
            "image_width: 1280\nimage_height: 1024\ndistortion_model: plumb_bob\n"
            "camera_matrix: {rows: 3, cols: 3, data: [1000, 0, 640, 0, 1000, 512, 0, 0, 1]}\n"
            "distortion_coefficients: {rows: 1, cols: 5, data: [0, .nan, 0, 0, 0]}\n",
            "distortion_coefficients",
        ),
        (
            "width: 1280\nheight: 1024\ndistortion_model: equidistant\n"
            "k: [1000, 0, 640, 0, 1000, 512, 0, 0, 1]\nd: [0.1, 0.01, 0, 0]\n",
            "distortion_model",
        ),
    ],
    ids=["nan-focal", "focal-out-of-range", "nan-distortion", "fisheye"],
)
def test_hostile_files_are_refused_naming_the_file_and_the_key(tmp_path, text, key):
    (tmp_path / "bad.yaml").write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError) as err:
        load_cell(_cell_file(tmp_path, {"file": "bad.yaml", "pixel_pitch_m": PITCH}))
    e = err.value
    assert e.field == "camera.file"
    assert f"bad.yaml: {key}" in e.expected


def test_a_missing_file_is_refused_naming_the_field_and_the_resolved_path(tmp_path):
    with pytest.raises(ConfigError) as err:
        load_cell(_cell_file(tmp_path, {"file": "nowhere.yaml", "pixel_pitch_m": PITCH}))
    assert err.value.field == "camera.file"
    assert str(tmp_path / "nowhere.yaml") in err.value.expected


def test_the_file_values_reach_the_stages_camera(tmp_path):
    """The scene's camera (what every stage builds) is the file's, at the pitch."""
    from servocell.camera.cell_camera import camera_model

    calib = _ros1(tmp_path / "camera.yaml")
    cell = load_cell(_cell_file(tmp_path, {"file": calib.name, "pixel_pitch_m": PITCH}))
    px = camera_model(cell.camera).to_pixels()
    assert px.fu == pytest.approx(FX, rel=1e-12) and px.fv == pytest.approx(FY, rel=1e-12)
    assert px.u0 == pytest.approx(CX, rel=1e-12) and px.v0 == pytest.approx(CY, rel=1e-12)


def test_the_file_round_trips_and_the_copy_parses_without_it(tmp_path):
    calib = _ros1(tmp_path / "camera.yaml")
    cell = load_cell(_cell_file(tmp_path, {"file": calib.name, "pixel_pitch_m": PITCH}))
    table = to_file_dict(cell)["camera"]
    # the file gives these: written once (by the file), not twice
    assert table["file"] == str(calib.resolve())
    assert not {"resolution_px", "fu_m", "fv_m", "principal_point_px", "skew", "distortion"} & set(
        table
    )
    assert parse_cell(to_file_dict(cell)) == cell
    # described only (a received folder's copy): nothing opened, nothing refused
    calib.unlink()
    described = parse_cell(to_file_dict(cell), check_files=False)
    assert described.camera.file == str(calib.resolve())


def test_with_files_applies_a_python_cells_file(tmp_path):
    calib = _ros1(tmp_path / "camera.yaml")
    cell = Cell().replace(**{"camera.file": str(calib), "camera.pixel_pitch_m": PITCH})
    _assert_camera_is_the_files(with_files(cell), calib)
    plain = Cell()
    assert with_files(plain) is plain


def test_the_schema_describes_camera_file():
    (info,) = [f for f in fields() if f.path == "camera.file"]
    assert "camera_info" in info.doc and "pixel_pitch_m" in info.doc
    assert "relative to the cell file" in info.doc


def test_the_docs_describe_camera_file():
    text = (Path(__file__).parents[2] / "docs" / "configuration.md").read_text(encoding="utf-8")
    block = text.split("## Calibration files")[1].split("\n## ")[0]
    assert "**`camera.file`**" in block and "**`stereo.file`**" in block
    assert "pixel_pitch_m" in block and "rational_polynomial" in block
    paths = text.split("## Paths are relative to the file")[1].split("\n## ")[0]
    assert "`camera.file`" in paths and "`stereo.file`" in paths


@settings(max_examples=25, deadline=None)
@given(
    fx=st.floats(300.0, 5000.0),
    k1=st.floats(-1.0, 1.0),
    pitch=st.floats(1e-6, 1e-5),
)
def test_focal_lengths_are_the_files_times_the_pitch(tmp_path_factory, fx, k1, pitch):
    folder = tmp_path_factory.mktemp("cam")
    calib = folder / "c.yaml"
    _ros1(calib, dist=[k1, 0.0, 0.0, 0.0, 0.0], fx=fx)
    cell = load_cell(_cell_file(folder, {"file": "c.yaml", "pixel_pitch_m": pitch}))
    assert math.isclose(cell.camera.fu_m, fx * pitch, rel_tol=1e-15)
    assert cell.camera.distortion[0] == k1


def test_exponent_floats_without_a_dot_are_numbers(tmp_path):
    """``1e-06`` (YAML 1.2, as ROS's yaml-cpp writes it) is a number, not a string."""
    calib = _ros1(tmp_path / "camera.yaml", dist=[1e-06, -2e-05, 0.0, 0.0, 0.0])
    assert "1e-06" in calib.read_text(encoding="utf-8")
    cell = load_cell(_cell_file(tmp_path, {"file": calib.name, "pixel_pitch_m": PITCH}))
    assert cell.camera.distortion[:2] == (1e-06, -2e-05)


@pytest.mark.parametrize("section", ["camera", "stereo", "hand_eye"])
@pytest.mark.parametrize("path", ["a\x00b.yaml", ""])
def test_a_nul_or_empty_path_is_refused_naming_the_field(section, path):
    """A NUL character ended in Python's ValueError (a traceback) before."""
    data = {"stages": ["pipeline"], section: {"file": path}, "camera": {"pixel_pitch_m": PITCH}}
    if section == "camera":
        data["camera"]["file"] = path
    with pytest.raises(ConfigError) as err:
        parse_cell(data)
    assert err.value.field == f"{section}.file"
