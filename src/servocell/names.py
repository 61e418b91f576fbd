"""Names that were retired, and the one name each quantity keeps.

A quantity keeps one name from the cell file to the block that uses it (the file
key, the :class:`~servocell.cell.Cell` field, the stage's parameter, the block's
parameter and the metric). The names it had before are listed here, old -> new: a
user's file (a sweep's ``[parameters.*]``, ``[nominal]`` or ``[settings]``) that still uses one is
refused with a message naming the new one, and ``tests/test_names.py`` fails when a
retired name comes back into the source.
"""

from __future__ import annotations

__all__ = ["RENAMED", "renamed_hint"]

#: Retired identifier -> the name the quantity keeps.
RENAMED: dict[str, str] = {
    # the camera's per-frame feature noise std, m on the image plane
    "noise_frame_sigma_m": "frame_noise_m",
    "frame_sigma_m": "frame_noise_m",
    "frame_sigma": "frame_noise_m",
    "lay_sigma": "frame_noise_m",
    # the inner joint loop's time constant, s (the cell's control.tau_in_s)
    "tau_in": "tau_in_s",
    "tau_s": "tau_in_s",
    "tau_in_design": "tau_in_design_s",
    # the lighting's parameters, as the cell's [lighting] names them (rad, grey levels)
    "lamp_az_el_deg": "lamp_direction_rad",
    "noise_at_lamp_grey": "noise_near_lamp_grey",
    "range_grey": "noise_range_grey",
}


def renamed_hint(name: str) -> str:
    """``" (renamed to NEW)"`` for a retired ``name``, else ``""`` (for error messages)."""
    new = RENAMED.get(name)
    return f" (renamed to {new})" if new else ""
