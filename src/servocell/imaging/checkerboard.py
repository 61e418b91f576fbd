"""A planar checkerboard calibration target and its rendered image.

What a camera of :mod:`servocell.camera` sees of the target (pinhole, skew, OpenCV
lens distortion), in pixels, traced pixel by pixel and anti-aliased by
:mod:`servocell.imaging.raster` (whose conventions hold). Grey levels are floats on
the 8-bit scale; :mod:`servocell.imaging.calibration` finds the corners.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from servocell._validate import positive
from servocell.camera.models import PinholeCamera
from servocell.errors import InputError
from servocell.imaging.raster import (
    blur,
    check_pose,
    corner_planes,
    frame_size,
    illumination,
    pixel_box,
    pixel_camera,
    supersample_box,
)

__all__ = ["Checkerboard", "render_checkerboard"]


@dataclass(frozen=True)
class Checkerboard:
    """A planar checkerboard target on a white panel.

    Board frame: origin at the outer corner of the first square, x along the
    ``squares[0]`` squares, y along the ``squares[1]`` ones, z = 0 on the board
    (its normal ``+z`` points away from the printed side's viewer, as OpenCV's).
    Square ``(i, j)`` (column, row) is black when ``i + j`` is even. The panel extends
    ``margin`` squares beyond the pattern on each side.

    Parameters
    ----------
    squares : (int, int)
        Squares along x and y; the inner corners OpenCV looks for are
        ``pattern_size = (squares[0] - 1, squares[1] - 1)``.
    square : float
        Side of a square, m.
    margin : float
        White border, in squares.
    """

    squares: tuple[int, int] = (10, 7)
    square: float = 0.03
    margin: float = 1.0

    def __post_init__(self) -> None:
        sq = tuple(int(s) for s in self.squares)
        if len(sq) != 2 or min(sq) < 3:
            raise InputError("squares", "two counts >= 3", self.squares)
        object.__setattr__(self, "squares", sq)
        object.__setattr__(self, "square", positive("square", self.square))

    @property
    def pattern_size(self) -> tuple[int, int]:
        """Inner corners ``(columns, rows)``, as OpenCV's ``patternSize``."""
        return (self.squares[0] - 1, self.squares[1] - 1)

    def object_points(self) -> np.ndarray:
        """Inner corners (P, 3) in the board frame, m, row by row (OpenCV's order)."""
        nx, ny = self.pattern_size
        j, i = np.mgrid[1 : ny + 1, 1 : nx + 1]
        pts = np.column_stack([i.ravel(), j.ravel(), np.zeros(i.size)]) * self.square
        return pts

    def outline(self) -> np.ndarray:
        """Corners (4, 3) of the white panel in the board frame, m."""
        m = self.margin * self.square
        w, h = self.squares[0] * self.square, self.squares[1] * self.square
        return np.array([[-m, -m, 0.0], [w + m, -m, 0.0], [w + m, h + m, 0.0], [-m, h + m, 0.0]])


def _even(k: np.ndarray) -> np.ndarray:
    """``k % 2 == 0`` for whole-number floats ``k``, without ``np.remainder``'s cost.

    ``floor(k / 2) * 2 == k`` is exact for whole numbers below 2**53 (halving and
    doubling are exact); NaN gives False as ``%`` does (infinities, True, are never
    inside the pattern where the caller uses the answer).
    """
    return np.floor(k * 0.5) * 2.0 == k


def render_checkerboard(
    camera: PinholeCamera,
    T_camera_board: np.ndarray,
    board: Checkerboard,
    *,
    black: float = 30.0,
    white: float = 220.0,
    background: float = 110.0,
    vignetting: float = 0.25,
    supersample: int = 4,
    blur_px: float = 0.0,
) -> np.ndarray:
    """Render a checkerboard target on its white panel.

    Parameters
    ----------
    camera : PinholeCamera
        Camera with ``image_size``.
    T_camera_board : (4, 4) array_like
        Board-to-camera transform (board frame of :class:`Checkerboard`), m.
    board : Checkerboard
        The target.
    black, white, background : float
        Grey levels (8-bit scale) of the black squares, the white squares and panel,
        and the scene behind the panel.
    vignetting : float
        Relative illumination fall-off at the image corners.
    supersample : int
        Samples per pixel side on boundary pixels.
    blur_px : float
        Standard deviation of a Gaussian lens blur, px; 0: none. Real optics blur
        a little; sub-pixel corner detectors (``cv2.cornerSubPix``) are biased by
        several hundredths of a pixel on perfectly sharp, box-filtered corners and
        less on slightly blurred ones (0.7 px halves it).

    Returns
    -------
    (H, W) ndarray of float32
        Noise-free grey levels, 8-bit scale.
    """
    cam = pixel_camera(camera)
    T = check_pose("T_camera_board", T_camera_board)
    w, h = frame_size(cam)
    image = np.full((h, w), background, np.float64)
    R, t = T[:3, :3], T[:3, 3]
    n = R[:, 2]
    ex, ey = R[:, 0], R[:, 1]
    sq = board.square
    nx, ny = board.squares
    m = board.margin * sq
    # panel outline, densely sampled so distortion is followed
    s = np.linspace(0.0, 1.0, 25)
    o = board.outline()
    rim = np.concatenate([o[i] + s[:, None] * (o[(i + 1) % 4] - o[i]) for i in range(4)])
    box, _ = pixel_box(cam, rim @ R.T + t)
    if box is not None:
        tex, tey = float(t @ ex), float(t @ ey)
        levels = np.array([background, white, black], dtype=np.float64)

        nt = float(n @ t)
        lo, hi_x, hi_y = -m, nx * sq + m, ny * sq + m
        w_x, w_y = nx * sq, ny * sq

        def shade(x, y):
            # ray_param and ray_dot's operations, into three buffers instead of a fresh
            # array per operation (the corner grid is a whole image's worth)
            s, bx, by = np.multiply(x, n[0]), np.multiply(x, ex[0]), np.multiply(x, ey[0])
            tmp = np.multiply(y, n[1])
            s += tmp
            s += n[2]
            with np.errstate(divide="ignore", invalid="ignore"):
                np.divide(nt, s, out=s)
                for b, e, off in ((bx, ex, tex), (by, ey, tey)):
                    np.multiply(y, e[1], out=tmp)
                    b += tmp
                    b += e[2]
                    b *= s
                    b -= off
            flag = np.empty(x.shape, bool)
            panel = s > 0
            for b, lower, upper in ((bx, lo, hi_x), (by, lo, hi_y)):
                panel &= np.greater_equal(b, lower, out=flag)
                panel &= np.less_equal(b, upper, out=flag)
            pattern = np.greater_equal(bx, 0, out=np.empty(x.shape, bool))
            pattern &= np.less(bx, w_x, out=flag)
            pattern &= np.greater_equal(by, 0, out=flag)
            pattern &= np.less(by, w_y, out=flag)
            with np.errstate(invalid="ignore"):
                k = np.floor(np.divide(bx, sq, out=bx), out=bx)
                k += np.floor(np.divide(by, sq, out=by), out=by)
                pattern &= _even(k)
            # 0 background, 1 white (panel), 2 black: the levels of the nested where
            code = panel.astype(np.uint8)
            code += panel & pattern
            return levels.take(code)

        val, _, _ = supersample_box(
            corner_planes(cam), box, shade, int(supersample), False, dilate=False
        )
        r0, r1, c0, c1 = box
        image[r0:r1, c0:c1] = val
    image = blur(image.astype(np.float32), blur_px)
    image *= illumination(cam, float(vignetting))
    return image
