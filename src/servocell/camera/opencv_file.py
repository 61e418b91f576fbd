"""OpenCV ``FileStorage`` calibration files (``%YAML:1.0`` or XML) and the camera of one.

:class:`OpenCVFile` reads a file's keys with the file and key in its errors, each
matrix's declared size checked before OpenCV allocates it;
:func:`load_opencv_camera` makes the camera of a ``calibrateCamera``-style file
(``camera_matrix``, ``distortion_coefficients``: 4 or 5 values plumb_bob, 8
rational_polynomial; ``image_width``, ``image_height``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from servocell.camera.calibrated import CalibratedCamera, model_for
from servocell.camera.calibration_ranges import checked_camera
from servocell.camera.calibration_text import shown
from servocell.errors import Described, InputError

__all__ = [
    "MAX_DISTORTION_COEFFICIENTS",
    "OpenCVFile",
    "is_opencv",
    "load_opencv_camera",
    "read_distortion",
]


#: Most coefficients of OpenCV's distortion models (the tilted model has 14): a
#: matrix declaring more is refused before OpenCV allocates it.
MAX_DISTORTION_COEFFICIENTS = 14


def is_opencv(path: Path, text: str) -> bool:
    head = text[:256].lstrip()
    return head.startswith(("%YAML", "<?xml", "<opencv_storage")) or path.suffix == ".xml"


class OpenCVFile:
    """Keys of a ``cv2.FileStorage`` file, each read with the file and key in its errors.

    Parsed from its text (read by :func:`~servocell.camera.calibration_text.read_text`:
    size-capped, byte-order mark removed, which ``cv2.FileStorage`` itself cannot
    parse).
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
    return checked_camera(K, D, size, model, name, lambda key: f"{shown(path)}: {key}", keys)


def _check_count(field: str, D: np.ndarray) -> None:
    if model_for(D.size) is None:
        raise InputError(
            field,
            "4 or 5 coefficients (plumb_bob) or 8 (rational_polynomial)",
            f"{D.size} coefficients (OpenCV's thin-prism/tilted models are not supported)",
        )


def read_distortion(f: OpenCVFile, key: str) -> np.ndarray:
    D = f.matrix(key, None, most=MAX_DISTORTION_COEFFICIENTS).ravel()
    _check_count(f.field(key), D)
    return D


def load_opencv_camera(path: Path, text: str) -> CalibratedCamera:
    f = OpenCVFile(path, text)
    K = f.matrix("camera_matrix", (3, 3))
    D = read_distortion(f, "distortion_coefficients")
    size = (f.integer("image_width"), f.integer("image_height"))
    return _camera(path, "", K, D, size, name=path.stem)
