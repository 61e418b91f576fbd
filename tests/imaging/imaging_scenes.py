"""Shared scenes for the imaging tests (a plain module: tests/imaging is no package)."""

import numpy as np

from servocell import transforms
from servocell.camera import PinholeCamera
from servocell.imaging import reference_markers, render_markers, tool_fiducials
from servocell.imaging.render import EXAMPLE_CAMERA

#: A 640x480 camera with a moderate lens, as a calibrated webcam-class camera.
CAMERA = EXAMPLE_CAMERA

#: The same without distortion.
IDEAL = PinholeCamera(600.0, 600.0, 320.0, 240.0, image_size=(640, 480), unit="px")


def looking_down(x=0.0, y=0.0, height=0.6, tilt=0.0):
    """``T_camera_world`` of a camera at (x, y, height) looking down at the world xy plane."""
    T_world_camera = transforms.homogeneous(
        transforms.rotx(np.pi) @ transforms.roty(tilt), [x, y, height]
    )
    return transforms.invert(T_world_camera)


def markers(radius=0.01, fiducial_radius=0.006):
    """Four reference points and three tool fiducials (7 markers)."""
    return reference_markers(radius=radius) + tool_fiducials(
        centre=(0.02, 0.01, 0.0), radius=fiducial_radius
    )


def marker_scene(radius=0.01, fiducial_radius=0.006, **kw):
    """Rendering of the 7 markers seen from a slightly tilted camera."""
    return render_markers(
        CAMERA, looking_down(0.03, -0.02, 0.6, 0.15), markers(radius, fiducial_radius), **kw
    )
