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


def test_rotation_angles_is_rotation_angle_over_a_stack():
    from scipy.spatial.transform import Rotation

    from servocell.transforms import rotation_angle, rotation_angles

    rng = np.random.default_rng(2)
    R_a = Rotation.random(500, random_state=4).as_matrix()
    # angles from 1e-12 rad to pi: the small ones are where precision matters
    turn = Rotation.from_rotvec(
        rng.normal(size=(500, 3)) * 10.0 ** rng.uniform(-12.0, 0.5, (500, 1))
    )
    R_b = R_a @ turn.as_matrix()
    want = np.array([rotation_angle(a, b) for a, b in zip(R_a, R_b, strict=True)])
    np.testing.assert_allclose(rotation_angles(R_a, R_b), want, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(want, turn.magnitude(), rtol=1e-6, atol=1e-15)
    one = rotation_angles(R_a, R_b[0])  # a single rotation broadcasts
    assert one.shape == (500,) and one[0] == pytest.approx(want[0], abs=1e-15)
