"""The unit of a parameter or metric, read from its name's suffix (``tau_in_s`` -> s)."""

from __future__ import annotations

#: suffix -> unit, longest suffixes first (``_rad_s`` before ``_s``, ``_mm`` before ``_m``)
SUFFIX_UNITS: tuple[tuple[str, str], ...] = (
    ("_rad_s", "rad/s"),
    ("_deg_s", "deg/s"),
    ("_m_s", "m/s"),
    ("_m_s2", "m/s\u00b2"),
    ("_nm", "N\u00b7m"),
    ("_mm", "mm"),
    ("_um", "\u00b5m"),
    ("_deg", "deg"),
    ("_rad", "rad"),
    ("_hz", "Hz"),
    ("_px", "px"),
    ("_kg", "kg"),
    ("_j", "J"),
    ("_pct", "%"),
    ("_grey", "grey levels (8-bit)"),
    ("_m", "m"),
    ("_s", "s"),
)

#: names without a unit suffix whose unit is still known
NAMED_UNITS = {
    "zeta": "1 (damping ratio)",
    "zetas": "1 (damping ratios)",
    "zeta_sweep": "1 (damping ratios)",
    "noise_zeta": "1 (damping ratio)",
    "noise_zetas": "1 (damping ratios)",
    "seed": "1 (seed)",
    "cells": "cells",
    "cycles": "cycles per pose",
    "noise_frames": "frames averaged",
    "noise_study_frames": "frames averaged",
    "frames_to_average": "frames averaged",
    "frames_averaged": "frames averaged",
    "latency_frames": "frames",
    "sigma_grey": "grey levels (8-bit)",
    "encoder_counts_per_rev": "counts/rev",
    "torque_limit_factor": "1 (x rated torque)",
    "link_mass_error": "1 (fraction)",
    "weight_time": "1/s",
    "weight_energy": "1/J",
}


def unit_of(key: str) -> str:
    """The unit of a dotted name's last part, ``""`` when its name does not say.

    Parameters
    ----------
    key : str
        A parameter or metric name, e.g. ``"tau_in_s"`` or ``"budget.goal_position_mm"``.

    Returns
    -------
    str
        ``"s"``, ``"rad/s"``, ... from the suffix; a known dimensionless name
        (``zeta``, ``seed``) says so; otherwise ``""`` (a name, a flag or a number
        whose unit the name does not carry).
    """
    name = key.rsplit(".", 1)[-1].lower()
    if name in NAMED_UNITS:
        return NAMED_UNITS[name]
    for suffix, unit in SUFFIX_UNITS:
        if name.endswith(suffix) and len(name) > len(suffix):
            return unit
    return ""
