"""The ``[settings]`` table of the ``camera-adjustment`` sweep (a pydantic model)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

__all__ = ["CameraSettings"]


class CameraSettings(BaseModel):
    """``[settings]`` of the ``camera-adjustment`` sweep.

    Attributes
    ----------
    horizon_s, dt_s, output_dt_s : float, s
        Simulated time, RK4 step and output spacing (metrics are taken on the outputs).
    camera : {"ideal", "averaging"}
        ``ideal``: noise-free camera, continuous mode. ``averaging``: frames at
        ``frame_rate_hz`` with white noise ``frame_noise_m``, the mean of ``frames``
        held (sampled-data mode).
    frame_rate_hz : float, Hz
    realization : {"auto", "minimal", "full"}
        ``auto``: ``minimal`` when ``tau_in_s`` and ``tau_in_design_s`` are neither
        swept nor different, else ``full``.
    band : float
        Settling band, fraction of the distance.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)

    horizon_s: float = Field(2.0, gt=0)
    dt_s: float = Field(5e-4, gt=0)
    output_dt_s: float = Field(1e-3, gt=0)
    camera: Literal["ideal", "averaging"] = "ideal"
    frame_rate_hz: float = Field(100.0, gt=0, le=1e5)
    realization: Literal["auto", "minimal", "full"] = "auto"
    band: float = Field(0.02, gt=0, lt=1)
