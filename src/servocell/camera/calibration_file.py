"""Camera calibration files: OpenCV ``FileStorage`` (YAML/XML) and ROS ``camera_info`` YAML.

:func:`load_calibration` reads one camera:

- OpenCV (``cv2.FileStorage``, a ``%YAML:1.0`` or XML file, as ``calibrateCamera``
  samples write it): ``camera_matrix``, ``distortion_coefficients`` (4 or 5 values:
  plumb_bob; 8: rational_polynomial), ``image_width``, ``image_height``;
- ROS 1 ``camera_info`` YAML (``camera_calibration``'s output): ``image_width``,
  ``image_height``, ``camera_name``, ``camera_matrix`` and ``distortion_coefficients``
  as ``{rows, cols, data}``, ``distortion_model``;
- ROS 2 ``sensor_msgs/CameraInfo`` YAML: lowercase ``width``, ``height``, ``k``,
  ``d``, ``distortion_model``.

:func:`load_stereo_calibration` reads an OpenCV stereo file: both intrinsics
(``M1``/``D1``/``M2``/``D2`` as OpenCV's stereo sample names them, or ``K1``/``K2``),
``R``, ``T`` and ``image_width``/``image_height``; or the two ROS camera_info files of
a stereo calibration (pose from their rectification and projection matrices).

:func:`load_cell_camera` and :func:`load_cell_stereo` give a file as the cell's
camera fields (``camera.file``, ``stereo.file``; :func:`servocell.config.file.with_files`):
the cell's five-coefficient lens, and for a rig two alike cameras with parallel axes
within the ``STEREO_*`` tolerances (else refused naming the key and the figure).

Distortion models other than ``plumb_bob`` and ``rational_polynomial`` (fisheye
``equidistant``, OpenCV's 12- and 14-coefficient thin-prism/tilted models) are
refused naming the key. Every malformed file raises
:class:`~servocell.errors.InputError` whose field is ``<file>: <key>``.
"""

from __future__ import annotations

import errno
import functools
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from servocell.camera.calibrated import (
    MODEL_SIZES,
    CalibratedCamera,
    CalibratedStereo,
    distort_rational,
    model_for,
)
from servocell.errors import Described, InputError
from servocell.io import TOO_LONG, is_too_long_number, read_regular

if TYPE_CHECKING:
    from servocell.cell.quantity import Range

#: Largest calibration or hand-eye file read, bytes: such files are a few kB; the size
#: is checked before the file is read, so a huge file costs nothing.
MAX_FILE_BYTES = 4 * 1024 * 1024
#: Deepest YAML nesting read: a camera_info file is 3 levels deep, and PyYAML's
#: composer recurses once per level (5,000 levels raise RecursionError).
MAX_YAML_DEPTH = 64
#: Most coefficients of OpenCV's distortion models (the tilted model has 14): a
#: matrix declaring more is refused before OpenCV allocates it.
MAX_DISTORTION_COEFFICIENTS = 14
#: Largest coefficient of a distortion model longer than the cell's five (see
#: :func:`file_ranges`).
RATIONAL_DISTORTION_BOUND = 1e4


def shown(path: Path | str) -> str:
    """A path as error messages name it (a very long one shortened in the middle)."""
    text = str(path)
    return text if len(text) <= 200 else f"{text[:80]}...{text[-80:]} ({len(text)} characters)"


def read_text(path: Path, what: str, missing_field: str | None = None) -> str:
    """The UTF-8 text of a calibration file (a leading byte-order mark removed).

    Parameters
    ----------
    path : Path
    what : str
        What the file is, for the messages (``"calibration"``).
    missing_field : str, optional
        The field a missing file is reported under (default: the path).

    Raises
    ------
    InputError
        A missing, unreadable (a path too long, a folder, no permission), larger than
        :data:`MAX_FILE_BYTES` or not UTF-8 file, naming the file.
    """
    field = shown(path)
    if "\x00" in str(path):  # no system call takes it (Python raises ValueError)
        raise InputError(
            missing_field or field, f"a {what} file path", Described("a path with a NUL character")
        )
    try:
        # checked on the opened descriptor (io.read_regular): a FIFO cannot block the
        # open, /dev/zero is no regular file, and the file checked is the file read
        raw = read_regular(path, MAX_FILE_BYTES)
    except OSError as exc:  # ENAMETOOLONG, EACCES, ELOOP, EINVAL (not regular), EFBIG
        if exc.errno == errno.ENOENT:
            raise InputError(
                missing_field or field, f"an existing {what} file", Described("no such file")
            ) from None
        if exc.errno == errno.EFBIG:
            raise InputError(
                field, f"a {what} file of at most 4 MiB", Described(str(exc.strerror))
            ) from None
        if exc.errno == errno.EINVAL:
            raise InputError(
                field, f"an existing {what} file", Described("not a regular file")
            ) from None
        raise InputError(
            field, f"a readable {what} file", Described(exc.strerror or str(exc))
        ) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(field, f"a UTF-8 text {what} file", Described(str(exc))) from None
    return text.removeprefix("\ufeff")  # a byte-order mark is no syntax


def _is_opencv(path: Path, text: str) -> bool:
    head = text[:256].lstrip()
    return head.startswith(("%YAML", "<?xml", "<opencv_storage")) or path.suffix == ".xml"


class _OpenCVFile:
    """Keys of a ``cv2.FileStorage`` file, each read with the file and key in its errors.

    Parsed from its text (read by :func:`read_text`: size-capped, byte-order mark
    removed, which ``cv2.FileStorage`` itself cannot parse).
    """

    def __init__(self, path: Path, text: str) -> None:
        self.path = path
        text = text.lstrip()
        if text.startswith("<") and not text.startswith("<?xml"):
            # in memory OpenCV tells XML from YAML by the declaration only
            text = '<?xml version="1.0"?>\n' + text
        try:
            fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
        except (cv2.error, SystemError) as exc:
            # the binding sometimes wraps the parser's cv2.error in a SystemError
            cause = exc.__cause__ or exc.__context__ or exc
            msg = (str(cause).strip().splitlines() or ["unparsable"])[-1][:200]
            raise InputError(shown(path), "an OpenCV FileStorage YAML or XML file", msg) from None
        if not fs.isOpened():
            raise InputError(shown(path), "an OpenCV FileStorage YAML or XML file", "unreadable")
        self.fs = fs

    def field(self, key: str) -> str:
        return f"{shown(self.path)}: {key}"

    def has(self, key: str) -> bool:
        return not self.fs.getNode(key).empty()

    def matrix(self, key: str, shape: tuple[int, ...] | None, most: int = 0) -> np.ndarray:
        """The matrix under ``key``: of ``shape``, or (``shape`` None) of at most ``most`` values.

        The size an ``opencv-matrix`` declares (``rows`` x ``cols``, or ``sizes``) is
        checked before OpenCV reads it: OpenCV allocates what the header says (1e9 x
        1e9 doubles: 8e18 bytes) whatever the data holds.
        """
        node = self.fs.getNode(key)
        if node.empty():
            raise InputError(self.field(key), "a matrix (the key is required)", "nothing")
        want = int(np.prod(shape)) if shape is not None else most
        expected = f"a {'x'.join(map(str, shape))} matrix" if shape else f"at most {most} values"
        if node.isSeq():
            if node.size() > want:
                raise InputError(self.field(key), expected, Described(f"{node.size()} values"))
            items = [node.at(i) for i in range(node.size())]
            if not all(i.isReal() or i.isInt() for i in items):
                kinds = [_node_kind(i) for i in items]
                raise InputError(self.field(key), "a sequence of numbers", kinds)
            mat = np.array([i.real() for i in items])
        else:
            declared = _declared_size(node)
            if declared is not None and not declared <= want:
                raise InputError(
                    self.field(key), expected, Described(f"a matrix declaring {declared:g} values")
                )
            try:
                mat = node.mat()
            except (cv2.error, SystemError) as exc:  # the last line of defence
                cause = exc.__cause__ or exc.__context__ or exc
                msg = (str(cause).strip().splitlines() or ["unreadable"])[-1][:200]
                raise InputError(self.field(key), "an opencv-matrix", msg) from None
            if mat is None:
                raise InputError(self.field(key), "an opencv-matrix", f"a {_node_kind(node)}")
        mat = np.asarray(mat, dtype=float)
        if shape is not None and mat.size == int(np.prod(shape)):
            mat = mat.reshape(shape)
        if shape is not None and mat.shape != shape:
            raise InputError(self.field(key), expected, f"shape {mat.shape}")
        if not np.all(np.isfinite(mat)):
            raise InputError(self.field(key), "finite values", mat.tolist())
        return mat

    def integer(self, key: str) -> int:
        node = self.fs.getNode(key)
        if node.empty():
            raise InputError(
                self.field(key), "a whole number of pixels (the key is required)", "nothing"
            )
        if not (node.isInt() or node.isReal()):
            raise InputError(self.field(key), "a whole number of pixels", f"a {_node_kind(node)}")
        value = node.real()
        if not (math.isfinite(value) and value > 0 and value == int(value)):
            raise InputError(self.field(key), "a positive whole number of pixels", value)
        return int(value)


def _declared_size(node: Any) -> float | None:
    """The number of values an ``opencv-matrix`` (or ``opencv-nd-matrix``) map declares.

    Read from the header keys alone (``rows``, ``cols``, ``sizes``), never from the
    data; ``None`` for a node that declares no size (OpenCV refuses it itself). A
    non-numeric or negative entry counts as infinite.
    """
    if not node.isMap():
        return None
    keys = set(node.keys())
    if "sizes" in keys:
        sizes = node.getNode("sizes")
        dims = [sizes.at(i) for i in range(sizes.size())] if sizes.isSeq() else [sizes]
    elif {"rows", "cols"} <= keys:
        dims = [node.getNode("rows"), node.getNode("cols")]
    else:
        return None
    total = 1.0
    for d in dims:
        v = d.real() if (d.isInt() or d.isReal()) else math.inf
        total *= v if v >= 0 else math.inf
    return total


def _node_kind(node: Any) -> str:
    for test, name in (
        (node.isString, "string"),
        (node.isMap, "map"),
        (node.isSeq, "sequence"),
        (node.isReal, "number"),
        (node.isInt, "number"),
    ):
        if test():
            return name
    return "node"


@functools.cache
def file_ranges() -> dict[str, Range]:
    """The ranges of the values a calibration or hand-eye file gives, from the cell's.

    One range source: each is the range of the cell field holding the same value
    inline (:mod:`servocell.cell.model`); where the cell has no field for a file's
    quantity the bound is derived from the related fields, as said below.

    Returns
    -------
    dict
        ``focal_px``, ``skew_px``, ``principal_point_px``, ``distortion``,
        ``image_size_px``, ``baseline_m``, ``mounting_m``.
    """
    # lazy: servocell.cell imports the camera package
    from servocell.cell import model as m
    from servocell.cell.quantity import Range, declared_range

    fu = declared_range(m.Camera, "fu_m", "camera")
    pitch = declared_range(m.Camera, "pixel_pitch_m", "camera")
    return {
        # a file's fx, fy are px, the cell's fu_m, fv_m metres on a pitch: fx = fu_m /
        # pixel_pitch_m, so the range is fu_m's over pixel_pitch_m's (both inclusive)
        "focal_px": Range(
            fu.lo / pitch.hi,
            fu.hi / pitch.lo,
            unit="px",
            source="camera.fu_m / camera.pixel_pitch_m at their ranges",
        ),
        "skew_px": declared_range(m.Camera, "skew", "camera"),
        # and inside the image, as check_cell asks of camera.principal_point_px
        "principal_point_px": declared_range(m.Camera, "principal_point_px", "camera"),
        # the five-coefficient model, as the cell's camera.distortion holds it
        "distortion": declared_range(m.Camera, "distortion", "camera"),
        # a longer model (rational, thin prism, tilted) has no cell field: its numerator
        # and denominator coefficients can both be large while their ratio stays
        # moderate (k1 = 26.8 with k4 = 27.2 is a real calibration), so only nonsense
        # such as 1e200 is refused
        "distortion_long": Range(
            -RATIONAL_DISTORTION_BOUND,
            RATIONAL_DISTORTION_BOUND,
            source="a coefficient of a model longer than camera.distortion's five",
        ),
        "image_size_px": declared_range(m.Camera, "resolution_px", "camera"),
        # a general stereo pose's |T| is the parallel pair's baseline
        "baseline_m": declared_range(m.Stereo, "baseline_m", "stereo"),
        "mounting_m": declared_range(m.HandEye, "xyz_m", "hand_eye"),
    }


def check_in_range(field: str, values: Any, name: str, what: str = "values") -> None:
    """Refuse any of ``values`` outside ``file_ranges()[name]`` (NaN included).

    Raises
    ------
    InputError
        ``field``, expected ``what`` within the range (naming the cell field it comes
        from), got the values.
    """
    rng = file_ranges()[name]
    arr = np.atleast_1d(np.asarray(values, dtype=float))
    if not all(x in rng for x in arr.ravel()):
        got = arr.tolist() if arr.size > 1 else float(arr.ravel()[0])
        raise InputError(field, f"{what} {rng.describe()}", got)


def _check_camera(cam: CalibratedCamera, where: Callable[[str], str], keys: dict) -> None:
    """A loaded camera's numbers within the cell's ranges (the errors name the file's keys)."""
    K = np.asarray(cam.K)
    w, h = cam.image_size
    size_field = where(keys["image_size"])
    check_in_range(size_field, [w, h], "image_size_px", "an image width and height")
    kfield = where(keys["K"])
    check_in_range(f"{kfield} (fx, fy)", [K[0, 0], K[1, 1]], "focal_px", "focal lengths")
    check_in_range(f"{kfield} (skew)", K[0, 1], "skew_px", "a skew")
    cx, cy = K[0, 2], K[1, 2]
    if not (0 < cx < w and 0 < cy < h):
        raise InputError(
            f"{kfield} (cx, cy)",
            f"a principal point inside the {w} x {h} image (as camera.principal_point_px)",
            [float(cx), float(cy)],
        )
    D = np.atleast_1d(np.asarray(cam.distortion, dtype=float))
    name = "distortion" if D.size <= 5 else "distortion_long"
    check_in_range(where(keys["distortion"]), D, name, "coefficients")


def _camera(
    path: Path, key_prefix: str, K, D, size, model=None, name="camera"
) -> CalibratedCamera:
    """Build a camera, re-labelling its errors with the file and the file's key names."""
    keys = {
        "K": f"{key_prefix}camera_matrix",
        "distortion": f"{key_prefix}distortion_coefficients",
        "distortion_model": "distortion_model",
        "image_size": "image_width/image_height",
    }
    try:
        cam = CalibratedCamera(K, D, size, model, name)
    except InputError as err:
        raise InputError(
            f"{shown(path)}: {keys.get(err.field, err.field)}", err.expected, err.got
        ) from None
    _check_camera(cam, lambda key: f"{shown(path)}: {key}", keys)
    return cam


def _check_count(field: str, D: np.ndarray) -> None:
    if model_for(D.size) is None:
        raise InputError(
            field,
            "4 or 5 coefficients (plumb_bob) or 8 (rational_polynomial)",
            f"{D.size} coefficients (OpenCV's thin-prism/tilted models are not supported)",
        )


def _distortion(f: _OpenCVFile, key: str) -> np.ndarray:
    D = f.matrix(key, None, most=MAX_DISTORTION_COEFFICIENTS).ravel()
    _check_count(f.field(key), D)
    return D


def _load_opencv(path: Path, text: str) -> CalibratedCamera:
    f = _OpenCVFile(path, text)
    K = f.matrix("camera_matrix", (3, 3))
    D = _distortion(f, "distortion_coefficients")
    size = (f.integer("image_width"), f.integer("image_height"))
    return _camera(path, "", K, D, size, name=path.stem)


# --- ROS camera_info ------------------------------------------------------------------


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


def _load_ros(path: Path, text: str) -> CalibratedCamera:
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
    try:
        cam = CalibratedCamera(K, D, size, model, name)
    except InputError as err:
        raise InputError(
            f"{shown(path)}: {keys.get(err.field, err.field)}", err.expected, err.got
        ) from None
    _check_camera(cam, lambda key: f"{shown(path)}: {key}", keys)
    return cam


def load_calibration(path: Path | str) -> CalibratedCamera:
    """Read a camera calibration file (OpenCV YAML/XML or ROS 1/2 camera_info YAML).

    Every number is held to the range of the same value written inline in a cell
    (:func:`file_ranges`): the focal lengths, skew, principal point (inside the
    image), distortion coefficients and image size.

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
        Missing, unreadable, over :data:`MAX_FILE_BYTES`, nested deeper than
        :data:`MAX_YAML_DEPTH`, malformed or out-of-range file, or an unsupported
        distortion model; the field is ``<file>: <key>`` (``path`` for a missing file).
    """
    path = Path(path)
    text = read_text(path, "calibration", missing_field="path")
    if _is_opencv(path, text):
        return _load_opencv(path, text)
    return _load_ros(path, text)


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


def _ros_rectification(path: Path) -> tuple[np.ndarray, np.ndarray]:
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


def _ros_stereo(first: Path, second: Path) -> CalibratedStereo:
    """A stereo rig from the two camera_info files of a ROS stereo calibration.

    ROS stores each camera's rectification ``R_i`` (camera frame -> rectified frame)
    and rectified projection ``P_i = K' [I | t_i]`` with ``t_i = (Tx / fx', Ty / fy',
    0)``, the rectified frame of camera 1 being the stereo frame. So
    ``X_r2 = R_1 X1 + t_2 - t_1`` and ``X2 = R_2^T X_r2``: ``R = R_2^T R_1``,
    ``T = R_2^T (t_2 - t_1)``.
    """
    cams = [load_calibration(first), load_calibration(second)]
    (R1, P1), (R2, P2) = _ros_rectification(first), _ros_rectification(second)

    def shift(P: np.ndarray) -> np.ndarray:
        return np.array([P[0, 3] / P[0, 0], P[1, 3] / P[1, 1], 0.0])

    R = R2.T @ R1
    T = R2.T @ (shift(P2) - shift(P1))
    field = f"{shown(second)}: projection_matrix (Tx)"
    _check_baseline(field, T)
    try:
        return CalibratedStereo(cams[0], cams[1], R, T)
    except InputError as err:
        where = second if err.field == "T" else first
        raise InputError(
            f"{shown(where)}: projection_matrix (Tx)", err.expected, err.got
        ) from None


def _check_baseline(field: str, T: np.ndarray) -> None:
    """``|T|`` within the range of ``stereo.baseline_m`` (each component first: no overflow)."""
    rng = file_ranges()["baseline_m"]
    T = np.asarray(T, dtype=float).ravel()
    if T.size == 3 and np.all(np.abs(T) <= rng.hi) and float(np.linalg.norm(T)) in rng:
        return
    norm = float(np.linalg.norm(T)) if np.all(np.abs(T) <= rng.hi) else math.inf
    raise InputError(
        field,
        f"a translation of 3 values whose length (the baseline) is {rng.describe()}",
        Described(f"{T.tolist()} (length {norm:g} m)") if T.size <= 6 else T,
    )


def load_stereo_calibration(
    path: Path | str, second: Path | str | None = None
) -> CalibratedStereo:
    """Read a stereo calibration into a :class:`CalibratedStereo`.

    Two forms:

    - one OpenCV stereo file (``path``): ``M1``, ``D1``, ``M2``, ``D2`` (or ``K1``,
      ``K2`` for the camera matrices), ``R`` (3 x 3) and ``T`` (3 values) as
      ``cv2.stereoCalibrate`` returns them (``X2 = R X1 + T``), ``image_width`` and
      ``image_height`` (shared by both cameras);
    - the two ROS camera_info files of a stereo calibration (``path`` the left/first
      camera, ``second`` the right one): the relative pose is recovered from their
      rectification and projection matrices (``R = R2^T R1``, ``T = R2^T (t2 - t1)``
      with ``t_i = (Tx / fx', Ty / fy', 0)`` from ``P_i``).

    Each camera is held to the ranges :func:`load_calibration` applies, ``|T|`` to
    that of ``stereo.baseline_m``.

    Raises
    ------
    InputError
        Missing or malformed keys (the field is ``<file>: <key>``), ``R`` not a
        rotation, ``T`` zero or out of range.
    """
    if second is not None:
        return _ros_stereo(Path(path), Path(second))
    return _read_stereo(Path(path))[0]


def _read_stereo(path: Path) -> tuple[CalibratedStereo, tuple[str, str]]:
    """An OpenCV stereo file's rig and its two camera-matrix keys (``M1``/``K1``, ...)."""
    text = read_text(path, "stereo calibration", missing_field="path")
    if not _is_opencv(path, text):
        raise InputError(shown(path), "an OpenCV FileStorage YAML or XML file", "another format")
    f = _OpenCVFile(path, text)
    size = (f.integer("image_width"), f.integer("image_height"))
    cams, kkeys = [], []
    for i in (1, 2):
        kkey = f"M{i}" if f.has(f"M{i}") or not f.has(f"K{i}") else f"K{i}"
        kkeys.append(kkey)
        K = f.matrix(kkey, (3, 3))
        D = _distortion(f, f"D{i}")
        keys = {"K": kkey, "distortion": f"D{i}", "image_size": "image_width/image_height"}
        try:
            cam = CalibratedCamera(K, D, size, name=f"camera {i}")
        except InputError as err:
            raise InputError(
                f.field(keys.get(err.field, err.field)), err.expected, err.got
            ) from None
        _check_camera(cam, f.field, keys)
        cams.append(cam)
    R = f.matrix("R", (3, 3))
    T = f.matrix("T", None, most=3).ravel()
    _check_baseline(f.field("T"), T)
    try:
        return CalibratedStereo(cams[0], cams[1], R, T), (kkeys[0], kkeys[1])
    except InputError as err:
        raise InputError(f.field(err.field), err.expected, err.got) from None


# --- a calibration as the cell's camera and rig (camera.file, stereo.file) -----------

#: The cell's rig (:class:`servocell.cell.model.Stereo`) is two alike cameras with
#: parallel axes ``stereo.baseline_m`` apart along x; a stereo calibration is held to it
#: within these, else refused (a real rig's ``stereoCalibrate`` rotation is a few tenths
#: of a degree; 1 deg of toe-in shifts a disparity by ``fx * 0.017`` px).
STEREO_ROTATION_TOLERANCE_RAD = math.radians(1.0)
#: Largest angle between ``T`` and the x axis (the cameras side by side).
STEREO_AXIS_TOLERANCE_RAD = math.radians(2.0)
#: Largest relative difference of the two cameras' focal lengths.
STEREO_FOCAL_TOLERANCE = 0.02
#: Largest difference of the two principal points, as a fraction of the image width.
STEREO_PRINCIPAL_POINT_TOLERANCE = 0.02
#: Largest difference of the two lenses' distortion anywhere in the image: this many px,
#: or this fraction of the lens's own largest distortion if that is more (a wide lens's
#: polynomial is steep at the corners: 0.001 of k1 moves them 3 px at 118 deg).
STEREO_DISTORTION_TOLERANCE_PX = 3.0
STEREO_DISTORTION_TOLERANCE_RELATIVE = 0.05


@dataclass(frozen=True)
class CellCamera:
    """A calibration as the cell's camera fields hold it (pixels; see ``camera.file``).

    Attributes
    ----------
    resolution_px : (int, int)
        Image width and height, px.
    fx_px, fy_px : float
        Focal lengths, px (the cell's ``fu_m``, ``fv_m`` are these times the pitch).
    principal_point_px : (float, float)
        ``(cx, cy)``, px.
    skew_px : float
        ``K[0, 1]``, px.
    distortion : tuple of 5 floats
        ``(k1, k2, p1, p2, k3)``, as ``camera.distortion``.
    """

    resolution_px: tuple[int, int]
    fx_px: float
    fy_px: float
    principal_point_px: tuple[float, float]
    skew_px: float
    distortion: tuple[float, float, float, float, float]


@dataclass(frozen=True)
class CellStereo:
    """A stereo calibration as the cell's rig: one camera for both, and the baseline, m."""

    camera: CellCamera
    baseline_m: float


def _as_cell_camera(cam: CalibratedCamera, field: str) -> CellCamera:
    """The cell's fields of ``cam``; a lens beyond the cell's five coefficients refused."""
    c = np.asarray(cam.coefficients, dtype=float)
    if np.any(c[5:]):
        raise InputError(
            field,
            "the five coefficients (k1, k2, p1, p2, k3) camera.distortion holds: a "
            "rational_polynomial lens only with k4 = k5 = k6 = 0",
            Described(f"{cam.model} with k4, k5, k6 = {c[5:].tolist()}"),
        )
    check_in_range(field, c[:5], "distortion", "coefficients")
    K = np.asarray(cam.K)
    return CellCamera(
        resolution_px=cam.image_size,
        fx_px=float(K[0, 0]),
        fy_px=float(K[1, 1]),
        principal_point_px=(float(K[0, 2]), float(K[1, 2])),
        skew_px=float(K[0, 1]),
        distortion=tuple(float(x) for x in c[:5]),  # type: ignore[arg-type]
    )


def load_cell_camera(path: Path | str) -> CellCamera:
    """A camera calibration file (:func:`load_calibration`) as the cell's camera fields.

    Raises
    ------
    InputError
        What :func:`load_calibration` refuses, and a lens the cell's five-coefficient
        ``camera.distortion`` cannot hold (the field is ``<file>: <key>``).
    """
    path = Path(path)
    return _as_cell_camera(load_calibration(path), f"{shown(path)}: distortion coefficients")


def load_cell_stereo(path: Path | str) -> CellStereo:
    """An OpenCV stereo calibration (:func:`load_stereo_calibration`) as the cell's rig.

    The cell's rig is two alike cameras with parallel axes: the baseline is ``|T|``
    and the camera the mean of the two (matrices and distortion coefficients), after
    the rig is checked to be such a pair within the ``STEREO_*`` tolerances.

    Raises
    ------
    InputError
        What :func:`load_stereo_calibration` refuses; a rotation between the cameras
        over :data:`STEREO_ROTATION_TOLERANCE_RAD`, a ``T`` off the x axis, cameras
        that differ (focal lengths, principal points, lenses), each naming the file's
        key and the figure; a lens the cell cannot hold.
    """
    path = Path(path)
    rig, (_, second_key) = _read_stereo(path)
    _check_parallel_pair(rig, lambda key: f"{shown(path)}: {key}", second_key)
    first, second = rig.first, rig.second
    mean = CalibratedCamera(
        (np.asarray(first.K) + np.asarray(second.K)) / 2.0,
        (first.coefficients + second.coefficients) / 2.0,
        first.image_size,
        name="mean of cameras 1 and 2",
    )
    return CellStereo(_as_cell_camera(mean, f"{shown(path)}: D1, D2"), rig.baseline)


def _check_parallel_pair(rig: CalibratedStereo, where: Callable[[str], str], key2: str) -> None:
    """Refuse a rig the cell's parallel pair of alike cameras cannot stand for."""
    angle = float(np.linalg.norm(cv2.Rodrigues(np.asarray(rig.R))[0]))
    if angle > STEREO_ROTATION_TOLERANCE_RAD:
        raise InputError(
            where("R"),
            "cameras with parallel axes (the cell's rig), a rotation between them of at most "
            f"{math.degrees(STEREO_ROTATION_TOLERANCE_RAD):g} deg",
            Described(f"a rotation of {math.degrees(angle):.4g} deg"),
        )
    T = np.asarray(rig.T, dtype=float)
    off = math.acos(min(1.0, abs(T[0]) / float(np.linalg.norm(T))))
    if off > STEREO_AXIS_TOLERANCE_RAD:
        raise InputError(
            where("T"),
            "cameras side by side (the cell's rig): a translation within "
            f"{math.degrees(STEREO_AXIS_TOLERANCE_RAD):g} deg of the x axis",
            Described(f"{T.tolist()} m, {math.degrees(off):.3g} deg off the x axis"),
        )
    K1, K2 = np.asarray(rig.first.K), np.asarray(rig.second.K)
    f1, f2 = np.diag(K1)[:2], np.diag(K2)[:2]
    rel = float(np.max(np.abs(f2 - f1) / ((f1 + f2) / 2.0)))
    if rel > STEREO_FOCAL_TOLERANCE:
        raise InputError(
            where(key2),
            f"camera 2's focal lengths within {STEREO_FOCAL_TOLERANCE:.0%} of camera 1's "
            "(the cell's two cameras are alike)",
            Described(f"fx, fy {f2.tolist()} px against {f1.tolist()} px ({rel:.2%} apart)"),
        )
    limit = STEREO_PRINCIPAL_POINT_TOLERANCE * rig.first.width
    shift = float(np.max(np.abs(K2[:2, 2] - K1[:2, 2])))
    if shift > limit:
        raise InputError(
            where(f"{key2} (cx, cy)"),
            f"camera 2's principal point within {limit:g} px of camera 1's "
            f"({STEREO_PRINCIPAL_POINT_TOLERANCE:.0%} of the width)",
            Described(f"{K2[:2, 2].tolist()} px against {K1[:2, 2].tolist()} px"),
        )
    apart, own = _distortion_difference_px(rig.first, rig.second)
    limit = max(STEREO_DISTORTION_TOLERANCE_PX, STEREO_DISTORTION_TOLERANCE_RELATIVE * own)
    if apart > limit:
        raise InputError(
            where("D2"),
            f"camera 2's lens distortion within {limit:.3g} px of camera 1's across the "
            f"image ({STEREO_DISTORTION_TOLERANCE_PX:g} px or "
            f"{STEREO_DISTORTION_TOLERANCE_RELATIVE:.0%} of camera 1's largest distortion, "
            f"{own:.3g} px; the cell's two cameras are alike)",
            Described(f"{apart:.3g} px apart"),
        )


def _distortion_difference_px(
    first: CalibratedCamera, second: CalibratedCamera
) -> tuple[float, float]:
    """How far apart the two lenses put camera 1's rays, and camera 1's own distortion, px.

    A 9 x 9 grid of pixels (corners included) is undistorted by camera 1, and each
    ray distorted by both lenses at camera 1's focal lengths: a difference of
    coefficients that moves no pixel does not count. Returns the largest difference
    and the largest distortion of camera 1 (distorted against ideal pixel).
    """
    w, h = first.image_size
    u, v = np.meshgrid(np.linspace(0, w, 9), np.linspace(0, h, 9))
    rays = first.normalize(np.column_stack([u.ravel(), v.ravel()]))
    d1 = distort_rational(rays, first.coefficients)
    d2 = distort_rational(rays, second.coefficients)
    f = np.diag(np.asarray(first.K))[:2]
    return float(np.max(np.linalg.norm((d2 - d1) * f, axis=1))), float(
        np.max(np.linalg.norm((d1 - rays) * f, axis=1))
    )
