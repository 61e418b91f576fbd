"""Imaging: rendered camera images, noise, averaging, marker features, calibration.

Two tiers as elsewhere: pure ndarray functions, small frozen dataclasses on top.

- :mod:`~servocell.imaging.render`: what a :class:`~servocell.camera.PinholeCamera`
  sees of light circular markers on a dark background;
  :mod:`~servocell.imaging.checkerboard`: a checkerboard target and its image;
  both traced per pixel and anti-aliased, with smooth vignetting, by
  :mod:`~servocell.imaging.raster`;
- :mod:`~servocell.imaging.noise`: seeded sensor noise (read noise varying with the
  pose, shot noise, 8/16-bit quantization) and :func:`estimate_noise_sigma`;
- :mod:`~servocell.imaging.averaging`: Eq. 9 (:func:`images_required`), the pixel
  noise to centroid precision mapping (:func:`centroid_std`), :func:`average_images`,
  :func:`mean_of_noisy_frames`;
- :mod:`~servocell.imaging.features`: sub-pixel marker centroids, identification,
  camera pose by PnP;
- :mod:`~servocell.imaging.calibration`: Zhang's planar calibration, stereo
  baseline and hand-eye calibration with OpenCV.

Grey levels are floats on the 8-bit scale (0..255) unless stated; image positions in
px with pixel centres at integer coordinates (OpenCV's convention).
"""

from servocell.imaging.averaging import (
    average_images,
    centroid_std,
    images_required,
    images_required_for_centroid,
    mean_of_noisy_frames,
)
from servocell.imaging.calibration import (
    CameraCalibration,
    calibrate_camera,
    detect_corners,
    hand_eye,
    look_at,
    stereo_baseline,
)
from servocell.imaging.checkerboard import Checkerboard, render_checkerboard
from servocell.imaging.draw_ahead import DrawAhead
from servocell.imaging.features import (
    MarkerMeasurement,
    MarkerNotFoundError,
    detect_blobs,
    estimate_pose,
    find_markers,
    refine_centroids,
    weighted_centroid,
)
from servocell.imaging.noise import (
    QUANTIZATION_SIGMA,
    NoiseField,
    add_noise,
    apply_noise,
    estimate_noise_sigma,
    laplacian_noise_sigma,
    quantize,
)
from servocell.imaging.render import (
    Marker,
    Rendering,
    markers_window,
    reference_markers,
    render_markers,
    tool_fiducials,
)

__all__ = [
    "QUANTIZATION_SIGMA",
    "CameraCalibration",
    "Checkerboard",
    "DrawAhead",
    "Marker",
    "MarkerMeasurement",
    "MarkerNotFoundError",
    "NoiseField",
    "Rendering",
    "add_noise",
    "apply_noise",
    "average_images",
    "calibrate_camera",
    "centroid_std",
    "detect_blobs",
    "detect_corners",
    "estimate_noise_sigma",
    "estimate_pose",
    "find_markers",
    "hand_eye",
    "images_required",
    "images_required_for_centroid",
    "laplacian_noise_sigma",
    "look_at",
    "markers_window",
    "mean_of_noisy_frames",
    "quantize",
    "reference_markers",
    "refine_centroids",
    "render_checkerboard",
    "render_markers",
    "stereo_baseline",
    "tool_fiducials",
    "weighted_centroid",
]
