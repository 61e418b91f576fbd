"""The marker renderer's unblurred fast path (servocell.imaging.render).

Reference: the full-frame path (shade the whole cover, then illuminate), reached
through a blur whose kernel is the identity (checked on a delta first).
"""

import numpy as np

from imaging.imaging_scenes import CAMERA, IDEAL, looking_down, markers
from servocell.camera import PinholeCamera
from servocell.imaging import Marker, render_markers
from servocell.imaging.checkerboard import _even
from servocell.imaging.raster import blur, project_in_front
from servocell.imaging.render import _cross, render_markers_unchecked

NO_BLUR = 1e-6  # px: a one-tap Gaussian kernel, so the general path applies no blur


def test_the_box_path_is_the_full_frame_picture():
    delta = np.zeros((9, 9), np.float32)
    delta[4, 4] = 1.0
    assert np.array_equal(blur(delta, NO_BLUR), delta)
    mk = list(markers())
    # two overlapping discs and one cut by the image border
    mk += [Marker((0.021, 0.01, 0.0), 0.006, "overlap"), Marker((0.37, 0.0, 0.0), 0.02, "edge")]
    for x, kw in (
        (0.03, {}),
        (-0.1, {"background": 12.0, "foreground": 250.0, "vignetting": 0.4}),
    ):
        fast = render_markers(CAMERA, looking_down(x, -0.02, 0.6, 0.15), mk, **kw)
        full = render_markers(CAMERA, looking_down(x, -0.02, 0.6, 0.15), mk, blur_px=NO_BLUR, **kw)
        assert fast.image.dtype == np.float32
        assert np.array_equal(fast.image, full.image)
        assert np.array_equal(fast.centroids, full.centroids, equal_nan=True)
    # the border case was exercised: drawn in part, not wholly in view
    assert not fast.visible[-1] and np.isfinite(fast.centroids[-1]).all()


def test_without_truth_the_image_and_radii_are_the_same():
    mk = (*markers(), Marker((0.37, 0.0, 0.0), 0.02, "edge"))
    T = looking_down(0.03, -0.02, 0.6, 0.15)
    full = render_markers(CAMERA, T, mk, supersample=8)
    lean = render_markers_unchecked(CAMERA, T, mk, 40.0, 200.0, 0.25, 8, 0.0, truth=False)
    assert np.array_equal(lean.image, full.image)
    assert np.array_equal(lean.radii_px, full.radii_px, equal_nan=True)
    assert np.array_equal(lean.visible, full.visible)
    assert np.isnan(lean.centroids).all() and np.isnan(lean.centres).all()
    assert np.isfinite(full.centroids[:-1]).all()


def test_the_renderers_unchecked_helpers_are_the_checked_ones():
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(-0.3, 0.3, (50, 2)), rng.uniform(0.2, 2.0, 50)])
    skewed = PinholeCamera(600.0, 590.0, 320.0, 240.0, skew=1.5, image_size=(640, 480))
    for cam in (CAMERA, IDEAL, skewed):
        assert project_in_front(cam, pts).tobytes() == cam.project(pts).tobytes()
    # bit for bit, signed zeros included (the renderer's unit vectors have zeros)
    cases = [*zip(rng.normal(size=(50, 3)), rng.normal(size=(50, 3)), strict=True)]
    cases += [(np.array([0.3, -0.0, 0.9]), np.array([1.0, 0.0, 0.0])),
              (np.array([-0.0, 0.0, -1.0]), np.array([0.0, 1.0, 0.0]))]  # fmt: skip
    for a, b in cases:
        assert _cross(a, b).tobytes() == np.cross(a, b).tobytes()


def test_the_checkerboards_parity_is_the_remainders():
    k = np.concatenate([np.arange(-3000.0, 3000.0), [2.0**52, 2.0**52 + 1, -(2.0**52) - 1]])
    assert np.array_equal(_even(k), k % 2 == 0)
    with np.errstate(invalid="ignore"):
        assert not _even(np.array([np.nan]))[0]


def test_a_boxs_corner_planes_are_the_whole_frames():
    # the renderer computes only its boxes' pixel corners; they are the cached whole
    # frame's: the same bits without distortion, the same rays to 1e-12 through a lens
    # (the lens's Newton iteration may stop earlier on fewer points, within its tolerance)
    from servocell.imaging.raster import box_planes, corner_planes, pixel_camera

    for cam, tol in ((IDEAL, 0.0), (CAMERA, 1e-12)):
        cam = pixel_camera(cam)
        whole = corner_planes(cam)
        for box in ((0, 480, 0, 640), (100, 131, 200, 257), (0, 9, 630, 640)):
            r0, r1, c0, c1 = box
            for got, ref in zip(box_planes(cam, box), whole, strict=True):
                assert got.shape == (r1 - r0 + 1, c1 - c0 + 1) and got.flags.c_contiguous
                np.testing.assert_allclose(got, ref[r0 : r1 + 1, c0 : c1 + 1], rtol=0, atol=tol)


def test_supersampling_on_a_boxs_planes_is_on_the_whole_frames():
    from servocell.imaging.raster import box_planes, corner_planes, pixel_camera, supersample_box

    cam = pixel_camera(IDEAL)
    box = (200, 241, 300, 351)

    def shade(x, y):  # a disc of radius 0.03 about the axis, in normalized coordinates
        return (x * x + y * y) <= 0.03**2

    whole = supersample_box(corner_planes(cam), box, shade, 4, True)
    own = supersample_box(box_planes(cam, box), box, shade, 4, True, origin=(200, 300))
    assert 0.0 < float(whole[0].sum()) < whole[0].size  # the disc's rim is in the box
    np.testing.assert_array_equal(own[0], whole[0])
    assert own[1:] == whole[1:]


def test_the_markers_region_is_that_part_of_the_whole_frame():
    # margin 0 cuts the markers' boxes (drawn at 1.02 radii) at the window's edge,
    # 40 px keeps them, a margin past every edge is the whole frame; the blurred path
    # crops its whole-frame picture
    from servocell.imaging import markers_window

    mk = (*markers(), Marker((0.021, 0.01, 0.0), 0.006, "overlap"))
    T = looking_down(0.03, -0.02, 0.6, 0.15)
    for blur_px in (0.0, 0.5):
        full = render_markers(CAMERA, T, mk, blur_px=blur_px)
        for margin in (0, 40, 10_000):
            part = render_markers(CAMERA, T, mk, blur_px=blur_px, margin_px=margin)
            r0, r1, c0, c1 = markers_window(full.centres, full.radii_px, (480, 640), margin)
            assert part.origin == (r0, c0)
            assert np.array_equal(part.image, full.image[r0:r1, c0:c1])
            assert np.array_equal(part.centroids, full.centroids, equal_nan=True)
            assert np.array_equal(part.radii_px, full.radii_px, equal_nan=True)
    assert part.image.shape == (480, 640) and (r1 - r0, c1 - c0) == (480, 640)
    small = render_markers(CAMERA, T, mk, margin_px=0).image.shape
    assert small[0] < 480 and small[1] < 640  # the region is smaller than the frame


def test_a_margin_is_a_whole_number_of_pixels():
    import pytest

    from servocell.errors import InputError

    for bad in (-1, 2.5, True, "8"):
        with pytest.raises(InputError, match="margin_px"):
            render_markers(CAMERA, looking_down(), markers(), margin_px=bad)
