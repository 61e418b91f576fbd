"""A calibration or hand-eye file's text: size-capped, UTF-8, named in the messages.

What every camera file reader (:mod:`servocell.camera.calibration_file`,
:mod:`servocell.camera.stereo_file`, :mod:`servocell.camera.hand_eye_file`) reads
first: :func:`read_text` refuses a missing, unreadable, oversized or non-UTF-8 file
naming it (:func:`shown`) before any parser sees it.
"""

from __future__ import annotations

import errno
from pathlib import Path

from servocell.errors import Described, InputError
from servocell.io import read_regular

__all__ = ["MAX_FILE_BYTES", "read_text", "shown"]


#: Largest calibration or hand-eye file read, bytes: such files are a few kB; the size
#: is checked before the file is read, so a huge file costs nothing.
MAX_FILE_BYTES = 4 * 1024 * 1024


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
