"""The marker renderer's unblurred fast path (servocell.imaging.render).

Reference: the full-frame path (shade the whole cover, then illuminate), reached
through a blur whose kernel is the identity (checked on a delta first).
"""

import numpy as np
from imaging_scenes import CAMERA, looking_down, markers

from servocell.imaging import Marker, render_markers
from servocell.imaging.render import _blur

NO_BLUR = 1e-6  # px: a one-tap Gaussian kernel, so the general path applies no blur


def test_the_box_path_is_the_full_frame_picture():
    delta = np.zeros((9, 9), np.float32)
    delta[4, 4] = 1.0
    assert np.array_equal(_blur(delta, NO_BLUR), delta)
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
