"""A hand-eye calibration result from an OpenCV file, and the cell's use of it."""

from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from servocell.camera.hand_eye_file import load_hand_eye
from servocell.config import ConfigError, parse_cell
from servocell.errors import InputError
from servocell.pipeline.scene import cell_scene

DATA = Path(__file__).parent / "data"
# what the files hold (written by cv2.FileStorage from these numbers)
R_REF = Rotation.from_euler("xyz", [0.5, -0.3, 1.0], degrees=True).as_matrix()
T_REF = np.array([0.001, -0.002, 0.081])


@pytest.mark.parametrize("name", ["hand_eye.yml", "hand_eye_T.xml"])
def test_both_layouts_give_the_written_pose(name):
    T = load_hand_eye(DATA / name)
    assert np.allclose(T[:3, :3], R_REF, atol=1e-15) and np.allclose(T[:3, 3], T_REF, atol=1e-15)
    assert np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0])


def test_a_matrix_that_is_no_rotation_is_refused(tmp_path):
    path = tmp_path / "bad.yml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("R_cam2gripper", 2.0 * np.eye(3))
    fs.write("t_cam2gripper", np.zeros((3, 1)))
    fs.release()
    with pytest.raises(InputError, match="R_cam2gripper: expected a rotation"):
        load_hand_eye(path)
    with pytest.raises(InputError, match="no such file"):
        load_hand_eye(tmp_path / "none.yml")


def test_the_cell_mounts_the_camera_as_the_file_says():
    cell = parse_cell({"stages": ["pipeline"], "hand_eye": {"file": str(DATA / "hand_eye.yml")}})
    assert np.allclose(cell_scene(cell).T_flange_camera, load_hand_eye(DATA / "hand_eye.yml"))
    with pytest.raises(ConfigError) as err:
        parse_cell(
            {
                "stages": ["pipeline"],
                "hand_eye": {"file": str(DATA / "hand_eye.yml"), "xyz_m": [0.0, 0.0, 0.1]},
            }
        )
    assert err.value.field == "hand_eye.file" and "not both" in err.value.expected
    with pytest.raises(ConfigError) as err:
        parse_cell({"stages": ["pipeline"], "hand_eye": {"file": "missing.yml"}})
    assert err.value.field == "hand_eye.file"
