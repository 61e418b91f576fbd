"""Camera calibration files: OpenCV ``FileStorage`` (YAML/XML) and ROS ``camera_info`` YAML.

:func:`load_calibration` reads one camera:

- OpenCV (``cv2.FileStorage``, a ``%YAML:1.0`` or XML file, as ``calibrateCamera``
  samples write it): ``camera_matrix``, ``distortion_coefficients`` (4 or 5 values:
  plumb_bob; 8: rational_polynomial), ``image_width``, ``image_height``
  (:mod:`servocell.camera.opencv_file`);
- ROS 1 ``camera_info`` YAML (``camera_calibration``'s output): ``image_width``,
  ``image_height``, ``camera_name``, ``camera_matrix`` and ``distortion_coefficients``
  as ``{rows, cols, data}``, ``distortion_model``;
- ROS 2 ``sensor_msgs/CameraInfo`` YAML: lowercase ``width``, ``height``, ``k``,
  ``d``, ``distortion_model`` (both ROS forms: :mod:`servocell.camera.ros_camera_info`).

A stereo calibration is :mod:`servocell.camera.stereo_file`'s
(:func:`~servocell.camera.stereo_file.load_stereo_calibration`); a file as the
cell's camera fields :mod:`servocell.camera.cell_calibration`'s.

Distortion models other than ``plumb_bob`` and ``rational_polynomial`` (fisheye
``equidistant``, OpenCV's 12- and 14-coefficient thin-prism/tilted models) are
refused naming the key. Every malformed file raises
:class:`~servocell.errors.InputError` whose field is ``<file>: <key>``.
"""

from __future__ import annotations

from pathlib import Path

from servocell.camera.calibrated import CalibratedCamera
from servocell.camera.calibration_text import read_text
from servocell.camera.opencv_file import is_opencv, load_opencv_camera
from servocell.camera.ros_camera_info import load_ros_camera

__all__ = ["load_calibration"]


def load_calibration(path: Path | str) -> CalibratedCamera:
    """Read a camera calibration file (OpenCV YAML/XML or ROS 1/2 camera_info YAML).

    Every number is held to the range of the same value written inline in a cell
    (:func:`~servocell.camera.calibration_ranges.file_ranges`): the focal lengths,
    skew, principal point (inside the image), distortion coefficients and image size.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    CalibratedCamera
        ``project(points (N, 3)) -> (N, 2)`` pixels with the file's distortion;
        ``image_size``, ``angles_of_view``, ``to_pinhole()``.

    Raises
    ------
    InputError
        Missing, unreadable, over
        :data:`~servocell.camera.calibration_text.MAX_FILE_BYTES`, nested deeper than
        :data:`~servocell.camera.ros_camera_info.MAX_YAML_DEPTH`, malformed or
        out-of-range file, or an unsupported distortion model; the field is
        ``<file>: <key>`` (``path`` for a missing file).
    """
    path = Path(path)
    text = read_text(path, "calibration", missing_field="path")
    if is_opencv(path, text):
        return load_opencv_camera(path, text)
    return load_ros_camera(path, text)
