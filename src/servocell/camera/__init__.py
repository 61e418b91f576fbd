"""Camera models: pinhole (Eq. 14 with skew), stereo (Eqs. 1-2), distortion, mounting.

Two tiers: pure ndarray functions (:mod:`~servocell.camera.pinhole`,
:mod:`~servocell.camera.stereo`, :mod:`~servocell.camera.distortion`,
:mod:`~servocell.camera.mounting`) and frozen-dataclass objects on top
(:mod:`~servocell.camera.models`). Cameras from calibration files (OpenCV, ROS):
:func:`load_calibration`, :func:`load_stereo_calibration` (general relative pose).

Camera frame: z along the optical axis, x right, y down. Image origin at the
upper-left corner. Lengths in m; image coordinates in the camera's image units
(m on the metric image plane, or px); angles in rad.
"""

from servocell.camera.calibrated import CalibratedCamera, CalibratedStereo
from servocell.camera.calibration_file import load_calibration
from servocell.camera.distortion import distort, distortion_jacobian, undistort
from servocell.camera.models import MountedCamera, PinholeCamera, StereoCamera, paper_camera
from servocell.camera.mounting import camera_pose, camera_to_world, world_to_camera
from servocell.camera.pinhole import (
    in_image,
    in_view,
    intrinsic_matrix,
    normalize,
    project,
    undistort_points,
)
from servocell.camera.stereo import project_stereo, triangulate
from servocell.camera.stereo_file import load_stereo_calibration

__all__ = [
    "CalibratedCamera",
    "CalibratedStereo",
    "MountedCamera",
    "PinholeCamera",
    "StereoCamera",
    "camera_pose",
    "camera_to_world",
    "distort",
    "distortion_jacobian",
    "in_image",
    "in_view",
    "intrinsic_matrix",
    "load_calibration",
    "load_stereo_calibration",
    "normalize",
    "paper_camera",
    "project",
    "project_stereo",
    "triangulate",
    "undistort",
    "undistort_points",
    "world_to_camera",
]
