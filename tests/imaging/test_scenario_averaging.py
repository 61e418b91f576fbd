"""Scenario image-averaging (reduced trials to stay fast)."""

import numpy as np
import pytest

from servocell.scenarios import image_averaging
from servocell.scenarios.registry import get


@pytest.fixture(scope="module")
def result():
    return get("image-averaging")(trials=80, frames=[1, 4, 16, 64])


def test_registered():
    assert get("image-averaging") is image_averaging.run
    assert image_averaging.PARAMS["trials"] >= 200
    assert image_averaging.PARAMS["frames"] == [1, 2, 4, 8, 16, 32, 64]


def test_slope_and_theory(result):
    m = result.metrics
    assert m["centroid_std_slope"] == pytest.approx(-0.5, abs=0.06)
    ratio = np.array(m["centroid_std_px"]) / np.array(m["centroid_std_theory_px"])
    assert np.all(np.abs(ratio - 1.0) < 0.15)
    assert m["single_frame_sigma_estimate"] == pytest.approx(
        m["sigma_with_quantization"], rel=0.05
    )
    assert m["images_required"] >= 1
    for key in ("seed", "sigma", "centroid_std_theory_single_frame_px", "centroid_bias_rms_px"):
        assert key in m


def test_figures(result):
    assert set(result.figures) == {"", "figure2"}


def test_deterministic():
    a = get("image-averaging")(trials=10, frames=[1, 2])
    b = get("image-averaging")(trials=10, frames=[1, 2])
    assert a.metrics == b.metrics
    c = get("image-averaging")(trials=10, frames=[1, 2], seed=1)
    assert c.metrics["centroid_std_px"] != a.metrics["centroid_std_px"]
