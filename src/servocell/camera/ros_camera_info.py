"""ROS ``camera_info`` YAML calibration files (ROS 1 and ROS 2) and the camera of one.

- ROS 1 (``camera_calibration``'s output): ``image_width``, ``image_height``,
  ``camera_name``, ``camera_matrix`` and ``distortion_coefficients`` as
  ``{rows, cols, data}``, ``distortion_model``;
- ROS 2 ``sensor_msgs/CameraInfo``: lowercase ``width``, ``height``, ``k``, ``d``,
  ``distortion_model``.

:func:`load_ros_camera` makes the camera of one; :func:`ros_rectification` reads
the rectification and projection matrices a stereo pair's files hold. The YAML is
read with PyYAML's safe loader, nested at most :data:`MAX_YAML_DEPTH` levels.
"""

from __future__ import annotations

import functools
import re
from pathlib import Path
from typing import Any

import numpy as np

from servocell.camera.calibrated import MODEL_SIZES, CalibratedCamera
from servocell.camera.calibration_ranges import check_in_range, checked_camera
from servocell.camera.calibration_text import read_text, shown
from servocell.errors import Described, InputError
from servocell.io import TOO_LONG, is_too_long_number

__all__ = ["MAX_YAML_DEPTH", "load_ros_camera", "ros_rectification"]


#: Deepest YAML nesting read: a camera_info file is 3 levels deep, and PyYAML's
#: composer recurses once per level (5,000 levels raise RecursionError).
MAX_YAML_DEPTH = 64


def _ros_matrix(path: Path, data: dict, key: str, n: int | None) -> np.ndarray:
    field = f"{shown(path)}: {key}"
    if key not in data:
        raise InputError(field, "a value (the key is required)", "nothing")
    value = data[key]
    if isinstance(value, dict):  # ROS 1: {rows, cols, data}
        if "data" not in value:
            raise InputError(f"{field}.data", "a list of numbers (the key is required)", "nothing")
        for dim in ("rows", "cols"):
            if dim in value and not _is_whole(value[dim]):
                raise InputError(f"{field}.{dim}", "a whole number", value[dim])
        rows, cols = value.get("rows"), value.get("cols")
        value = value["data"]
        if rows is not None and cols is not None and isinstance(value, list):
            if rows * cols != len(value):
                raise InputError(
                    f"{field}.data", f"rows x cols = {rows * cols} values", len(value)
                )
        field = f"{field}.data"
    if not isinstance(value, list) or not all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in value
    ):
        raise InputError(field, "a list of numbers", value)
    try:
        arr = np.asarray(value, dtype=float)
    except OverflowError:  # an integer beyond a double
        raise InputError(field, "finite numbers", value) from None
    if n is not None and arr.size != n:
        raise InputError(field, f"{n} numbers", f"{arr.size}")
    if not np.all(np.isfinite(arr)):
        raise InputError(field, "finite numbers", value)
    return arr


def _is_whole(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _ros_int(path: Path, data: dict, key: str) -> int:
    if key not in data:
        raise InputError(
            f"{shown(path)}: {key}", "a whole number of pixels (the key is required)", "nothing"
        )
    value = data[key]
    if not _is_whole(value) or value <= 0:
        raise InputError(f"{shown(path)}: {key}", "a positive whole number of pixels", value)
    return value


def _ros_string(path: Path, data: dict, key: str, example: str) -> str | None:
    """A string value (``None`` when absent): YAML may give a list or a map anywhere."""
    value = data.get(key)
    if value is not None and not isinstance(value, str):
        raise InputError(f"{shown(path)}: {key}", f"a string such as {example}", value)
    return value


def load_ros_camera(path: Path, text: str) -> CalibratedCamera:
    data = _ros_yaml(path, text)
    ros2 = "k" in data or "K" in data
    kkey, dkey = ("k", "d") if "k" in data else ("K", "D")
    if ros2:
        K = _ros_matrix(path, data, kkey, 9).reshape(3, 3)
        D = _ros_matrix(path, data, dkey, None)
        wkey, hkey = "width", "height"
    else:
        kkey, dkey = "camera_matrix", "distortion_coefficients"
        K = _ros_matrix(path, data, kkey, 9).reshape(3, 3)
        D = _ros_matrix(path, data, dkey, None)
        wkey, hkey = "image_width", "image_height"
    size = (_ros_int(path, data, wkey), _ros_int(path, data, hkey))
    model = _ros_string(path, data, "distortion_model", "plumb_bob")
    if model is None and D.size:
        raise InputError(
            f"{shown(path)}: distortion_model",
            "plumb_bob or rational_polynomial (the key is required)",
            "nothing",
        )
    if model is not None and model not in MODEL_SIZES:
        raise InputError(
            f"{shown(path)}: distortion_model", "plumb_bob or rational_polynomial", model
        )
    # camera_calibration writes rational_polynomial with 8 values and plumb_bob with 5;
    # trailing zeros beyond the model's count carry no information.
    if (
        model is not None
        and D.size > max(MODEL_SIZES[model])
        and not np.any(D[max(MODEL_SIZES[model]) :])
    ):
        D = D[: max(MODEL_SIZES[model])]
    name = _ros_string(path, data, "camera_name", "narrow_stereo") or path.stem
    keys = {
        "K": kkey,
        "distortion": dkey,
        "distortion_model": "distortion_model",
        "image_size": f"{wkey}/{hkey}",
    }
    return checked_camera(K, D, size, model, name, lambda key: f"{shown(path)}: {key}", keys)


def _ros_yaml(path: Path, text: str | None = None) -> dict:
    import yaml

    if text is None:
        text = read_text(path, "calibration")
    try:
        data = yaml.load(text, Loader=_loader_class())  # a SafeLoader
    except yaml.YAMLError as exc:
        raise InputError(
            shown(path), "a YAML camera_info file", str(exc).splitlines()[0]
        ) from None
    except (_TooDeep, RecursionError):
        raise InputError(
            shown(path),
            f"a YAML camera_info file nested at most {MAX_YAML_DEPTH} levels deep",
            Described("deeper nesting"),
        ) from None
    except ValueError as exc:  # PyYAML's int() of a number over Python's digit limit
        got = TOO_LONG if is_too_long_number(exc) else str(exc)
        raise InputError(shown(path), "a YAML camera_info file", Described(got)) from None
    if not isinstance(data, dict):
        raise InputError(shown(path), "a YAML map of camera_info fields", type(data).__name__)
    return data


class _TooDeep(Exception):
    """A YAML document nested deeper than :data:`MAX_YAML_DEPTH`."""


@functools.cache
def _loader_class() -> type:
    """PyYAML's ``SafeLoader`` with a depth limit (built on first use: yaml is imported lazily)."""
    import yaml

    class Loader(yaml.SafeLoader):
        """PyYAML's safe loader, refusing nesting deeper than :data:`MAX_YAML_DEPTH`.

        Its composer recurses once per level (and the constructor after it), so the
        depth is counted there, before either runs out of stack.
        """

        _depth = 0

        def compose_node(self, parent, index):
            self._depth += 1
            try:
                if self._depth > MAX_YAML_DEPTH:
                    raise _TooDeep
                return super().compose_node(parent, index)
            finally:
                self._depth -= 1

    # YAML 1.2 floats (``1e-06``, no dot), as ROS's yaml-cpp and OpenCV write and read
    # them: PyYAML's YAML 1.1 resolver would make them strings and refuse the file
    Loader.add_implicit_resolver(
        "tag:yaml.org,2002:float",
        re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
        list("-+0123456789"),
    )
    return Loader


def ros_rectification(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """The ``R`` (3, 3) and ``P`` (3, 4) of a ROS camera_info file."""
    data = _ros_yaml(path)
    lower = "k" in data
    rkey, pkey = ("r", "p") if lower else ("rectification_matrix", "projection_matrix")
    R = _ros_matrix(path, data, rkey, 9).reshape(3, 3)
    P = _ros_matrix(path, data, pkey, 12).reshape(3, 4)
    if np.max(np.abs(R.T @ R - np.eye(3))) > 1e-6 or np.linalg.det(R) < 0:
        raise InputError(
            f"{shown(path)}: {rkey}", "a rotation matrix (orthonormal, det +1)", R.tolist()
        )
    if P[0, 0] <= 0 or P[1, 1] <= 0 or np.any(P[2] != [0.0, 0.0, 1.0, 0.0]):
        raise InputError(
            f"{shown(path)}: {pkey}",
            "[[fx', 0, cx', Tx], [0, fy', cy', Ty], [0, 0, 1, 0]]",
            P.tolist(),
        )
    check_in_range(
        f"{shown(path)}: {pkey} (fx', fy')", [P[0, 0], P[1, 1]], "focal_px", "focal lengths"
    )
    return R, P
