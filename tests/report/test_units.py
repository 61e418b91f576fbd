"""Units from a name's suffix, longest suffix first."""

import pytest

from servocell.report.units import unit_of


@pytest.mark.parametrize(
    ("key", "unit"),
    [
        ("tau_in_s", "s"),
        ("wn_rad_s", "rad/s"),
        ("L_m", "m"),
        ("hand_eye_error_mm", "mm"),
        ("angle_of_view_deg", "deg"),
        ("frame_rate_hz", "Hz"),
        ("feature_threshold_px", "px"),
        ("camera_payload_kg", "kg"),
        ("budget.goal_position_mm", "mm"),  # the last part of a dotted name
        ("zetas", "1 (damping ratios)"),
        ("controllers", ""),  # a list of names: no unit, and "s" alone is no suffix
        ("_s", ""),
    ],
)
def test_unit_of_reads_the_suffix(key, unit):
    assert unit_of(key) == unit
