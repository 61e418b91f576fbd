"""``stereo.file``: an OpenCV ``stereoCalibrate`` result sets the cell's rig (issue 27 item 2).

The files are real calibrations: ``cv2.calibrateCamera`` and ``cv2.stereoCalibrate``
run on synthetic chessboard corners (projected by ``cv2.projectPoints``, 0.05 px of
noise) and saved with ``cv2.FileStorage``. The cell holds two alike cameras with
parallel axes ``baseline_m`` apart: the file's ``|T|`` becomes the baseline, the mean
of its two cameras the camera; a rig the cell cannot hold (a rotation between the
cameras, a vertical offset, cameras that differ) is refused naming the file, the
quantity and its figure.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from servocell.camera.cell_calibration import (
    STEREO_FOCAL_TOLERANCE,
    STEREO_ROTATION_TOLERANCE_RAD,
)
from servocell.config import ConfigError, load_cell, parse_cell
from servocell.config.file import to_file_dict

W, H = 1280, 1024
PITCH = 3.45e-6
K_TRUE = np.array([[1100.0, 0.0, 641.0], [0.0, 1101.0, 509.0], [0.0, 0.0, 1.0]])
D_TRUE = np.array([-0.21, 0.06, 0.0005, -0.0003, 0.0])
BASELINE = 0.12


def _rvec(deg_xyz) -> np.ndarray:
    return np.radians(np.asarray(deg_xyz, float)).reshape(3, 1)


def _corners(K, D, rvec_cam, tvec_cam, obj, rvec_board, tvec_board):
    """Pixels of the board's corners in a camera at (rvec_cam, tvec_cam) from camera 1."""
    R_b, _ = cv2.Rodrigues(rvec_board)
    R_c, _ = cv2.Rodrigues(rvec_cam)
    R = R_c @ R_b
    t = R_c @ tvec_board + tvec_cam
    px, _ = cv2.projectPoints(obj, cv2.Rodrigues(R)[0], t, K, D)
    return px


def _stereo_calibration(
    path: Path,
    *,
    rotation_deg=(0.1, -0.15, 0.05),
    T=(-BASELINE, 0.0005, -0.0003),
    K2=K_TRUE,
    lens2=D_TRUE,
    keys=("M1", "D1", "M2", "D2"),
) -> Path:
    """Calibrate a synthetic stereo rig with OpenCV and write its result with FileStorage."""
    rng = np.random.default_rng(27)
    grid = np.mgrid[0:9, 0:6].T.reshape(-1, 2) * 0.03
    obj = np.column_stack([grid - grid.mean(axis=0), np.zeros(len(grid))]).astype(np.float32)
    rvec2, tvec2 = _rvec(rotation_deg), np.asarray(T, float).reshape(3, 1)
    objs, left, right = [], [], []
    while len(objs) < 24:  # boards over the whole image, as a careful calibration
        z = rng.uniform(0.45, 0.9)
        rvec_b = _rvec(rng.uniform(-25, 25, 3))
        tvec_b = np.array([[rng.uniform(-0.3, 0.3) * z], [rng.uniform(-0.25, 0.25) * z], [z]])
        p1 = _corners(K_TRUE, D_TRUE, _rvec((0, 0, 0)), np.zeros((3, 1)), obj, rvec_b, tvec_b)
        p2 = _corners(K2, lens2, rvec2, tvec2, obj, rvec_b, tvec_b)
        inside = [np.all((p >= 0) & (p <= (W, H))) for p in (p1.reshape(-1, 2), p2.reshape(-1, 2))]
        if not all(inside):
            continue
        objs.append(obj)
        left.append((p1 + rng.normal(0, 0.05, p1.shape)).astype(np.float32))
        right.append((p2 + rng.normal(0, 0.05, p2.shape)).astype(np.float32))
    _, M1, D1, _, _ = cv2.calibrateCamera(objs, left, (W, H), None, None)
    _, M2, D2, _, _ = cv2.calibrateCamera(objs, right, (W, H), None, None)
    _, M1, D1, M2, D2, R, T_est, E, F = cv2.stereoCalibrate(
        objs, left, right, M1, D1, M2, D2, (W, H), flags=cv2.CALIB_FIX_INTRINSIC
    )
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", W)
    fs.write("image_height", H)
    for key, value in zip(keys, (M1, D1, M2, D2), strict=True):
        fs.write(key, value)
    fs.write("R", R)
    fs.write("T", T_est)
    fs.write("E", E)
    fs.write("F", F)
    fs.release()
    return path


def _cell(folder: Path, stereo: dict, camera: dict | None = None) -> Path:
    lines = ['stages = ["pipeline"]', "[stereo]"]
    lines += [f"{k} = {v!r}".replace("'", '"') for k, v in stereo.items()]
    lines += ["[camera]", f"pixel_pitch_m = {PITCH!r}"]
    lines += [f"{k} = {v!r}".replace("'", '"') for k, v in (camera or {}).items()]
    path = folder / "cell.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def calibration(tmp_path_factory) -> Path:
    return _stereo_calibration(tmp_path_factory.mktemp("stereo") / "stereo.yml")


def _read(path: Path, key: str) -> np.ndarray:
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    try:
        return fs.getNode(key).mat()
    finally:
        fs.release()


def test_a_stereo_calibration_sets_the_rig_and_the_camera(calibration):
    cell = load_cell(_cell(calibration.parent, {"file": calibration.name}))
    T = _read(calibration, "T").ravel()
    M1, M2 = _read(calibration, "M1"), _read(calibration, "M2")
    D1, D2 = _read(calibration, "D1").ravel(), _read(calibration, "D2").ravel()
    assert cell.stereo.file == str(calibration.resolve())
    assert cell.stereo.baseline_m == pytest.approx(float(np.linalg.norm(T)), rel=1e-15)
    assert cell.stereo.baseline_m == pytest.approx(BASELINE, rel=1e-2)  # the rig's truth
    cam = cell.camera
    assert cam.resolution_px == (W, H)
    assert cam.fu_m == pytest.approx((M1[0, 0] + M2[0, 0]) / 2 * PITCH, rel=1e-14)
    assert cam.fv_m == pytest.approx((M1[1, 1] + M2[1, 1]) / 2 * PITCH, rel=1e-14)
    assert cam.principal_point_px == pytest.approx(
        ((M1[0, 2] + M2[0, 2]) / 2, (M1[1, 2] + M2[1, 2]) / 2), rel=1e-14
    )
    assert cam.distortion == pytest.approx(tuple((D1 + D2) / 2), rel=1e-12, abs=1e-15)
    assert cam.file is None  # the stereo file gave the camera


def test_opencv_k1_k2_spelling(tmp_path):
    path = _stereo_calibration(tmp_path / "rig.xml", keys=("K1", "D1", "K2", "D2"))
    cell = load_cell(_cell(tmp_path, {"file": path.name}))
    assert cell.stereo.baseline_m == pytest.approx(BASELINE, rel=1e-2)


def test_a_rotated_rig_is_refused_with_its_angle(tmp_path):
    path = _stereo_calibration(tmp_path / "toed_in.yml", rotation_deg=(0.0, 5.0, 0.0))
    with pytest.raises(ConfigError) as err:
        load_cell(_cell(tmp_path, {"file": path.name}))
    e = err.value
    assert e.field == "stereo.file"
    assert "toed_in.yml: R" in e.expected
    assert f"{np.degrees(STEREO_ROTATION_TOLERANCE_RAD):g} deg" in e.expected
    angle = float(str(e.got).split(" deg")[0].split()[-1])
    assert angle == pytest.approx(5.0, abs=0.05)


def test_a_vertical_offset_is_refused(tmp_path):
    path = _stereo_calibration(tmp_path / "stacked.yml", T=(-0.06, 0.1, 0.0))
    with pytest.raises(ConfigError) as err:
        load_cell(_cell(tmp_path, {"file": path.name}))
    assert err.value.field == "stereo.file"
    assert "stacked.yml: T" in err.value.expected


def test_cameras_that_differ_are_refused(tmp_path):
    K2 = K_TRUE.copy()
    K2[0, 0] = K2[1, 1] = 1100.0 * (1 + 3 * STEREO_FOCAL_TOLERANCE)
    path = _stereo_calibration(tmp_path / "unlike.yml", K2=K2)
    with pytest.raises(ConfigError) as err:
        load_cell(_cell(tmp_path, {"file": path.name}))
    e = err.value
    assert e.field == "stereo.file"
    assert "unlike.yml: M2" in e.expected and "focal" in e.expected


def test_lenses_that_differ_are_refused(tmp_path):
    path = _stereo_calibration(tmp_path / "lenses.yml", lens2=D_TRUE * np.array([1.5, 1, 1, 1, 1]))
    with pytest.raises(ConfigError) as err:
        load_cell(_cell(tmp_path, {"file": path.name}))
    e = err.value
    assert e.field == "stereo.file"
    assert "lenses.yml: D2" in e.expected and "px" in str(e.got)


@pytest.mark.parametrize(
    "stereo, camera, named",
    [
        ({"baseline_m": 0.2}, {}, "stereo.baseline_m"),
        ({}, {"file": "cam.yaml"}, "camera.file"),
        ({}, {"distortion": [0.0, 0.0, 0.0, 0.0, 0.0]}, "camera.distortion"),
    ],
)
def test_a_value_in_the_file_and_beside_it_is_refused_naming_both(
    calibration, stereo, camera, named
):
    with pytest.raises(ConfigError) as err:
        load_cell(_cell(calibration.parent, {"file": calibration.name, **stereo}, camera))
    assert err.value.field == "stereo.file"
    assert named in err.value.expected


def test_a_nan_translation_is_refused(tmp_path):
    path = tmp_path / "nan.yml"
    text = (_stereo_calibration(tmp_path / "ok.yml")).read_text(encoding="utf-8")
    head, tail = text.split("\nT: ", 1)
    data_at = tail.index("data: [")
    end = tail.index("]", data_at)
    path.write_text(
        head + "\nT: " + tail[:data_at] + "data: [ .Nan, 0., 0. " + tail[end:],
        encoding="utf-8",
    )
    with pytest.raises(ConfigError) as err:
        load_cell(_cell(tmp_path, {"file": path.name}))
    assert err.value.field == "stereo.file" and "nan.yml: T" in err.value.expected


def test_the_stereo_file_round_trips(calibration):
    cell = load_cell(_cell(calibration.parent, {"file": calibration.name}))
    table = to_file_dict(cell)
    assert "baseline_m" not in table["stereo"] and "distortion" not in table["camera"]
    assert parse_cell(table) == cell
