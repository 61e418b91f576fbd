"""Homogeneous transforms."""

import numpy as np
import pytest

from servocell.transforms import apply, homogeneous, invert, rotation_angle, rotx, roty, rotz


@pytest.mark.parametrize("angle", [1e-10, 1e-4, 0.3, 2.0, np.pi - 1e-6])
def test_rotation_angle_is_exact_from_tiny_to_near_pi(angle):
    R = rotz(0.4) @ rotx(-0.2)
    axis_turn = roty(angle)
    assert rotation_angle(R, R @ axis_turn) == pytest.approx(angle, rel=1e-6)


def test_invert_and_apply_round_trip():
    T = homogeneous(rotz(0.3) @ rotx(1.1), [0.1, -2.0, 0.5])
    pts = np.random.default_rng(0).normal(size=(5, 3))
    np.testing.assert_allclose(apply(invert(T), apply(T, pts)), pts, atol=1e-14)
    np.testing.assert_allclose(invert(T) @ T, np.eye(4), atol=1e-14)
