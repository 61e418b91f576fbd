"""Hostile calibration and hand-eye files: every number in the cell's inline range,
resource and nesting limits as clean refusals naming the file and the key."""

import math
import textwrap

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from servocell.camera import load_calibration, load_stereo_calibration
from servocell.camera.calibration_ranges import file_ranges
from servocell.camera.calibration_text import MAX_FILE_BYTES
from servocell.camera.hand_eye_file import load_hand_eye
from servocell.cell import model as m
from servocell.cell.quantity import declared_range
from servocell.config import ConfigError, parse_cell
from servocell.errors import InputError

K = np.array([[612.5, 0.0, 318.2], [0.0, 610.1, 242.7], [0.0, 0.0, 1.0]])
PLUMB = np.array([-0.28, 0.07, 0.0008, -0.0012, -0.01])


def _opencv(path, K=K, D=PLUMB, size=(640, 480)):
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", int(size[0]))
    fs.write("image_height", int(size[1]))
    fs.write("camera_matrix", np.asarray(K, float))
    fs.write("distortion_coefficients", np.asarray(D, float).reshape(1, -1))
    fs.release()
    return path


def _hand_eye(path, t=(0.0, 0.0, 0.08)):
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("R_cam2gripper", np.eye(3))
    fs.write("t_cam2gripper", np.asarray(t, float).reshape(3, 1))
    fs.release()
    return path


def _stereo(path, T):
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for i in (1, 2):
        fs.write(f"M{i}", K)
        fs.write(f"D{i}", PLUMB.reshape(1, -1))
    fs.write("R", np.eye(3))
    fs.write("T", np.asarray(T, float).reshape(3, 1))
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.release()
    return path


HUGE = textwrap.dedent(
    """\
    %YAML:1.0
    ---
    {key}: !!opencv-matrix
       rows: 1000000000
       cols: 1000000000
       dt: d
       data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
    """
)


# --- resource limits: no cv2.error, no RecursionError, no TypeError ---------------------


def test_a_huge_declared_matrix_is_refused_before_opencv_allocates_it(tmp_path):
    # OpenCV allocates rows x cols (8e18 bytes) whatever the data holds
    p = tmp_path / "he.yml"
    p.write_text(HUGE.format(key="R_cam2gripper"))
    with pytest.raises(InputError) as err:
        load_hand_eye(p)
    assert err.value.field == f"{p}: R_cam2gripper" and "3x3" in err.value.expected
    p = tmp_path / "cam.yml"
    p.write_text(HUGE.format(key="camera_matrix"))
    with pytest.raises(InputError) as err:
        load_calibration(p)
    assert err.value.field == f"{p}: camera_matrix"


def test_a_huge_distortion_vector_and_a_bad_header_are_refused(tmp_path):
    p = tmp_path / "cam.yml"
    text = _opencv(p).read_text()
    # the distortion vector's header says 1 x 10^9 (the data is 5 values)
    bad = text.replace("rows: 1\n   cols: 5", "rows: 1\n   cols: 1000000000")
    assert bad != text
    p.write_text(bad)
    with pytest.raises(InputError) as err:
        load_calibration(p)
    assert err.value.field == f"{p}: distortion_coefficients"
    p.write_text(text.replace("rows: 1\n   cols: 5", "rows: 1\n   cols: -5"))
    with pytest.raises(InputError) as err:
        load_calibration(p)
    assert err.value.field == f"{p}: distortion_coefficients"


def test_a_file_over_the_size_cap_is_refused_before_it_is_read(tmp_path):
    p = _opencv(tmp_path / "cam.yml")
    with p.open("a") as fh:
        fh.write("#" * (MAX_FILE_BYTES + 1) + "\n")
    with pytest.raises(InputError, match="at most 4 MiB") as err:
        load_calibration(p)
    assert err.value.field == str(p)


def test_deep_ros_yaml_is_a_clean_refusal(tmp_path):
    p = tmp_path / "deep.yaml"
    p.write_text("image_width: " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(InputError, match="nested at most 64 levels") as err:
        load_calibration(p)
    assert err.value.field == str(p)
    p.write_text("image_width: " + "{a: " * 5000 + "1" + "}" * 5000 + "\n")
    with pytest.raises(InputError, match="nested at most 64 levels"):
        load_calibration(p)


def _ros1(model="plumb_bob", name="narrow_stereo"):
    return textwrap.dedent(
        f"""\
        image_width: 640
        image_height: 480
        camera_name: {name}
        camera_matrix: {{rows: 3, cols: 3, data: {K.ravel().tolist()}}}
        distortion_model: {model}
        distortion_coefficients: {{rows: 1, cols: 5, data: {PLUMB.tolist()}}}
        """
    )


@pytest.mark.parametrize(
    ("old", "new", "key", "expected"),
    [
        ("distortion_model: plumb_bob", "distortion_model: [1, 2]", "distortion_model", "string"),
        ("distortion_model: plumb_bob", "distortion_model: {a: 1}", "distortion_model", "string"),
        ("camera_name: narrow_stereo", "camera_name: [1, 2]", "camera_name", "string"),
        ("{rows: 3, cols: 3,", "{rows: [3], cols: 3,", "camera_matrix.rows", "whole number"),
    ],
)
def test_ros_keys_of_the_wrong_type_are_refused_naming_the_key(tmp_path, old, new, key, expected):
    text = _ros1()
    assert old in text
    p = tmp_path / "cam.yaml"
    p.write_text(text.replace(old, new, 1))
    with pytest.raises(InputError) as err:
        load_calibration(p)
    assert err.value.field == f"{p}: {key}" and expected in err.value.expected


def test_a_byte_order_mark_does_not_make_an_opencv_file_ros_yaml(tmp_path):
    src = _opencv(tmp_path / "cam.yml")
    p = tmp_path / "bom.yml"
    p.write_bytes(b"\xef\xbb\xbf" + src.read_bytes())
    assert np.array_equal(load_calibration(p).K, load_calibration(src).K)
    he = _hand_eye(tmp_path / "he.yml")
    bom = tmp_path / "he_bom.yml"
    bom.write_bytes(b"\xef\xbb\xbf" + he.read_bytes())
    assert np.array_equal(load_hand_eye(bom), load_hand_eye(he))


def test_a_path_too_long_is_refused_as_the_file(tmp_path):
    long = "a" * 10_000
    with pytest.raises(InputError) as err:
        load_hand_eye(long)
    assert "readable hand-eye" in err.value.expected and len(str(err.value)) < 600
    with pytest.raises(ConfigError) as err:
        parse_cell({"stages": ["pipeline"], "hand_eye": {"file": long}})
    assert err.value.field == "hand_eye.file"


# --- the inline ranges -------------------------------------------------------------------


@pytest.mark.parametrize(
    ("K_", "D", "size", "key"),
    [
        (
            [[1e300, 0, 320], [0, 1e300, 240], [0, 0, 1]],
            PLUMB,
            (640, 480),
            "camera_matrix (fx, fy)",
        ),
        (K, [1e200, 0, 0, 0, 0], (640, 480), "distortion_coefficients"),
        ([[600, 0, 1e6], [0, 600, -1e6], [0, 0, 1]], PLUMB, (640, 480), "camera_matrix (cx, cy)"),
        (K, PLUMB, (10**9, 10**9), "image_width/image_height"),
        ([[600, 1e9, 320], [0, 600, 240], [0, 0, 1]], PLUMB, (640, 480), "camera_matrix (skew)"),
    ],
)
def test_silent_nonsense_of_a_calibration_file_is_refused(tmp_path, K_, D, size, key):
    p = _opencv(tmp_path / "cam.yml", K=K_, D=D, size=size)
    with pytest.raises(InputError) as err:
        load_calibration(p)
    assert err.value.field == f"{p}: {key}"


def test_a_stereo_baseline_of_1e300_is_refused(tmp_path):
    p = _stereo(tmp_path / "st.yml", [1e300, 0.0, 0.0])
    with pytest.raises(InputError) as err:
        load_stereo_calibration(p)
    assert err.value.field == f"{p}: T" and "stereo.baseline_m" in err.value.expected
    assert load_stereo_calibration(_stereo(tmp_path / "ok.yml", [-0.12, 0, 0])).baseline == 0.12


def test_the_hand_eye_file_gets_the_range_of_hand_eye_xyz_m(tmp_path):
    p = _hand_eye(tmp_path / "far.yml", (1e300, 0.0, 0.0))
    with pytest.raises(InputError) as err:
        load_hand_eye(p)
    assert err.value.field == f"{p}: t_cam2gripper" and "hand_eye.xyz_m" in err.value.expected
    with pytest.raises(ConfigError) as err:
        parse_cell({"stages": ["pipeline"], "hand_eye": {"file": str(p)}})
    assert err.value.field == "hand_eye.file" and "hand_eye.xyz_m" in err.value.expected
    # inline, 1,000 m was refused already: the file now gets the same answer
    with pytest.raises(ConfigError):
        parse_cell({"stages": ["pipeline"], "hand_eye": {"xyz_m": [1000.0, 0.0, 0.0]}})
    with pytest.raises(ConfigError):
        parse_cell({"stages": ["pipeline"], "hand_eye": {"file": str(_hand_eye(p, (1e3, 0, 0)))}})


def test_the_ranges_are_the_cells_declarations():
    r = file_ranges()
    hand_eye = declared_range(m.HandEye, "xyz_m", "hand_eye")
    assert (r["mounting_m"].lo, r["mounting_m"].hi) == (hand_eye.lo, hand_eye.hi) == (-2, 2)
    fu, pitch = (declared_range(m.Camera, n, "camera") for n in ("fu_m", "pixel_pitch_m"))
    assert r["focal_px"].lo == fu.lo / pitch.hi and r["focal_px"].hi == fu.hi / pitch.lo
    baseline = declared_range(m.Stereo, "baseline_m", "stereo")
    assert (r["baseline_m"].lo, r["baseline_m"].hi) == (baseline.lo, baseline.hi)
    assert math.nan not in r["distortion"]


_FAST = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
_finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@_FAST
@given(x=_finite)
def test_any_finite_hand_eye_translation_is_refused_exactly_outside_the_inline_range(tmp_path, x):
    p = _hand_eye(tmp_path / "he.yml", (0.0, x, 0.0))
    inside = -2.0 <= x <= 2.0
    if inside:
        assert load_hand_eye(p)[1, 3] == x
    else:
        with pytest.raises(InputError, match="t_cam2gripper"):
            load_hand_eye(p)


@_FAST
@given(k=_finite)
def test_any_finite_distortion_coefficient_is_refused_exactly_outside_the_inline_range(
    tmp_path, k
):
    D = PLUMB.copy()
    D[1] = k
    p = _opencv(tmp_path / "cam.yml", D=D)
    if -10.0 <= k <= 10.0:
        assert load_calibration(p).distortion[1] == k
    else:
        with pytest.raises(InputError, match="distortion_coefficients"):
            load_calibration(p)


@_FAST
@given(f=st.floats(min_value=1e-3, max_value=1e9, allow_nan=False))
def test_any_focal_length_is_refused_exactly_outside_the_derived_range(tmp_path, f):
    K_ = K.copy()
    K_[0, 0] = f
    p = _opencv(tmp_path / "cam.yml", K=K_)
    if 0.1 <= f <= 1e7:
        assert load_calibration(p).K[0, 0] == f
    else:
        with pytest.raises(InputError, match="fx, fy"):
            load_calibration(p)


def test_a_rational_model_with_large_coefficients_is_a_real_calibration(tmp_path):
    """The review's wrong refusal: the rational model's k1 and k4 both near 27."""
    D = np.array([26.8, 9.5, 0.0004, -0.0002, 0.3, 27.2, 20.3, 1.4])
    cam = load_calibration(_opencv(tmp_path / "cam.yml", D=D))
    np.testing.assert_array_equal(cam.distortion, D)
    D[5] = 1e200
    with pytest.raises(InputError, match="distortion_coefficients"):
        load_calibration(_opencv(tmp_path / "bad.yml", D=D))


def test_a_calibration_file_is_checked_on_the_descriptor_it_is_read_from(tmp_path, monkeypatch):
    """No check by name then a second open (the review's TOCTOU): one os.open, non-blocking,
    so a FIFO is refused at once instead of blocking."""
    import os

    fifo = tmp_path / "hand_eye.yml"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match="not a regular file"):
        load_hand_eye(fifo)
    opened = []
    real_open = os.open

    def spy(path, flags, *args, **kwargs):
        opened.append((str(path), flags))
        return real_open(path, flags, *args, **kwargs)

    monkeypatch.setattr(os, "open", spy)
    good = _hand_eye(tmp_path / "good.yml")
    load_hand_eye(good)
    mine = [flags for path, flags in opened if path == str(good)]
    assert len(mine) == 1 and mine[0] & os.O_NONBLOCK
