"""Shared fixtures: a seeded generator and points in front of the camera."""

import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)


@pytest.fixture
def points(rng):
    """200 camera-frame points within about 25 deg of the optical axis, m."""
    n = 200
    z = rng.uniform(0.3, 3.0, n)
    x = rng.uniform(-0.4, 0.4, n) * z
    y = rng.uniform(-0.3, 0.3, n) * z
    return np.column_stack([x, y, z])


@pytest.fixture
def dist():
    """A moderate barrel lens (k1, k2, p1, p2, k3), typical of a calibrated 640x480 camera."""
    return (-0.28, 0.07, 0.0008, -0.0012, -0.01)
