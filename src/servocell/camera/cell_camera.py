"""The cell's camera section as a camera model (one of the stereo pair).

Every stage that needs the cell's camera builds it here, so all of them see the same
focal lengths, principal point, skew and pixel pitch.
"""

from __future__ import annotations

from servocell.camera.models import PinholeCamera
from servocell.cell.model import Camera
from servocell.cell.scene import angle_of_view, pixel_pitch

__all__ = ["camera_model"]


def camera_model(cam: Camera) -> PinholeCamera:
    """One camera of the pair on the metric image plane (``unit="m"``); ``.to_pixels()`` for px.

    Distortion is not part of this model (the stages that use it apply it to
    their true images: :mod:`servocell.scenarios.vs_6dof`).
    """
    pitch = pixel_pitch(cam)
    w, h = cam.resolution_px
    u0, v0 = (w / 2.0, h / 2.0) if cam.principal_point_px is None else cam.principal_point_px
    kwargs = {}
    if cam.skew:
        kwargs["skew"] = cam.skew * pitch
    return PinholeCamera(
        fu=cam.fu_m,
        fv=cam.fu_m if cam.fv_m is None else cam.fv_m,
        u0=u0 * pitch,
        v0=v0 * pitch,
        angle_of_view=angle_of_view(cam),
        image_size=(w * pitch, h * pitch),
        unit="m",
        pixel_pitch=pitch,
        **kwargs,
    )
