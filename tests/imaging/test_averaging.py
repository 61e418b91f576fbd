"""Eq. 9 (images required), the centroid-precision mapping, and averaging frames."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from imaging.imaging_scenes import marker_scene
from servocell.errors import InputError
from servocell.imaging import (
    add_noise,
    average_images,
    centroid_std,
    find_markers,
    images_required,
    images_required_for_centroid,
    mean_of_noisy_frames,
    quantize,
    weighted_centroid,
)


@pytest.mark.parametrize(
    ("sigma", "threshold", "n"),
    [(2.0, 1.0, 4), (3.0, 1.0, 9), (0.3, 0.1, 9), (1.0, 1.0, 1), (0.5, 1.0, 1), (0.0, 1.0, 1),
     (10.0, 3.0, 12), (1.0, 0.1, 100), (1.01, 1.0, 2)],
)  # fmt: skip
def test_images_required_values(sigma, threshold, n):
    assert images_required(sigma, threshold) == n


@given(st.floats(0.0, 1e3, allow_nan=False), st.floats(1e-3, 1e3, allow_nan=False))
def test_images_required_meets_threshold_minimally(sigma, threshold):
    n = images_required(sigma, threshold)
    assert isinstance(n, int) and n >= 1
    assert sigma / np.sqrt(n) <= threshold * (1 + 1e-12)
    if n > 1:
        assert sigma / np.sqrt(n - 1) > threshold * (1 - 1e-12)


@pytest.mark.parametrize("threshold", [0.0, -1.0, np.nan, np.inf])
def test_images_required_bad_threshold(threshold):
    with pytest.raises(InputError, match="threshold") as info:
        images_required(1.0, threshold)
    assert info.value.field == "threshold"


@pytest.mark.parametrize("sigma", [-0.1, np.nan])
def test_images_required_bad_sigma(sigma):
    with pytest.raises(InputError) as info:
        images_required(sigma, 1.0)
    assert info.value.field == "sigma"


def test_average_images_law():
    # the std of the mean of N frames of white noise is sigma / sqrt(N) (Eq. 9)
    rng = np.random.default_rng(0)
    flat = np.full((64, 64), 100.0)
    for n in (1, 4, 16):
        stack = add_noise(flat, 4.0, rng, size=n, bits=None)
        avg = average_images(stack)
        assert avg.shape == (64, 64) and avg.dtype == np.float64
        assert np.std(avg) == pytest.approx(4.0 / np.sqrt(n), rel=0.05)


def test_average_images_errors():
    with pytest.raises(InputError, match="stack"):
        average_images(np.zeros((4, 4)))
    with pytest.raises(InputError, match="stack"):
        average_images(np.zeros((0, 4, 4)))
    assert average_images([np.zeros((2, 2)), np.ones((2, 2))]).tolist() == [[0.5, 0.5]] * 2


def test_centroid_std_matches_simulation():
    # a synthetic disc in a window: the measured scatter of the weighted centroid over
    # many seeds matches the linearized formula (2000 trials: std known to ~2 %)
    h, r, contrast, sigma = 10, 5.0, 120.0, 6.0
    y, x = np.mgrid[-h : h + 1, -h : h + 1]
    clean = 30.0 + contrast * (x**2 + y**2 <= r**2)
    area = float(np.sum(x**2 + y**2 <= r**2))
    r_eq = np.sqrt(area / np.pi)
    rng = np.random.default_rng(1)
    crops = clean + sigma * rng.standard_normal((2000, *clean.shape))
    kw = {"half_window": h, "support_radius": r + 2.5}
    for flat in (False, True):
        cen, S, b = weighted_centroid(crops, r + 2.5, flat_field=flat)
        predicted = centroid_std(sigma, contrast, r_eq, background=30.0 if flat else None, **kw)
        assert np.std(cen[:, 0]) == pytest.approx(predicted, rel=0.06)
        assert np.std(cen[:, 1]) == pytest.approx(predicted, rel=0.06)
        assert np.mean(S) == pytest.approx(contrast * area, rel=0.01)
        assert np.mean(b) == pytest.approx(30.0, abs=0.1)
    # flat-fielding a bright marker on a dark background costs precision
    assert centroid_std(sigma, contrast, r_eq, background=30.0, **kw) > centroid_std(
        sigma, contrast, r_eq, **kw
    )


def test_centroid_std_on_rendered_markers():
    # the full pipeline (detection, window placement, distortion, vignetting) on a
    # rendered frame follows the same formula
    scene = marker_scene()
    sigma = 5.0
    errs = []
    for seed in range(150):
        noisy = add_noise(scene.image, sigma, seed, bits=None)
        ms = find_markers(noisy, scene.centres, scene.names)
        errs.append([m.centroid for m in ms])
    errs = np.array(errs) - scene.centroids
    clean = find_markers(scene.image, scene.centres, scene.names)
    for k, m in enumerate(clean):
        contrast = m.signal / (np.pi * scene.radii_px[k] ** 2)
        offset = m.centroid - np.rint(m.centroid)
        predicted = centroid_std(
            sigma,
            contrast,
            scene.radii_px[k],
            background=m.background,
            half_window=m.half_window,
            offset=offset,
        )
        # 150 trials: the sample std is within ~6 % (1 sd) of the truth; allow 20 %
        assert np.std(errs[:, k, 0]) == pytest.approx(predicted, rel=0.2)
        assert np.std(errs[:, k, 1]) == pytest.approx(predicted, rel=0.2)


def test_centroid_std_scaling_and_threshold():
    base = centroid_std(4.0, 160.0, 10.0)
    assert centroid_std(8.0, 160.0, 10.0) == pytest.approx(2 * base)
    assert centroid_std(4.0, 320.0, 10.0) == pytest.approx(base / 2)
    assert centroid_std(4.0, 160.0, 10.0, offset=(0.5, 0.0)) > base
    # the plane fit costs precision against a known background: sum((x - cx)^2) alone
    sup = 12.5
    y, x = np.mgrid[-17:18, -17:18]
    known = 4.0 * np.sqrt(np.sum(x[np.hypot(x, y) <= sup] ** 2)) / (160.0 * np.pi * 100.0)
    assert known < base < 1.5 * known
    n = images_required_for_centroid(4.0, base / 3, 160.0, 10.0)
    assert n == 9
    with pytest.raises(InputError, match="contrast"):
        centroid_std(1.0, 0.0, 5.0)
    with pytest.raises(InputError, match="half_window"):
        centroid_std(1.0, 10.0, 5.0, half_window=3)


@pytest.mark.parametrize(
    ("frames", "trials", "shape", "bits"),
    [(1, 25, (35, 35), 8), (64, 3, (35, 35), 8), (7, 40, (20, 30), 8), (5, 6, (9, 13), 16)],
)
def test_mean_of_noisy_frames_is_the_quantized_average(frames, trials, shape, bits):
    # the reference: one whole draw, quantize, average_images per trial
    image = np.random.default_rng(3).uniform(-5.0, 260.0, shape)  # clipping both ends
    ref_rng, rng = np.random.default_rng(11), np.random.default_rng(11)
    noise = ref_rng.standard_normal((trials, frames, *shape), dtype=np.float32)
    stack = quantize(image + 6.0 * noise, bits)
    want = np.stack([average_images(s) for s in stack])
    got = mean_of_noisy_frames(image, 6.0, frames, trials, rng, bits=bits)
    assert got.dtype == np.float64 and got.shape == (trials, *shape)
    assert np.array_equal(got, want)  # bit for bit
    # the same draws: both generators continue alike
    assert np.array_equal(rng.standard_normal(4), ref_rng.standard_normal(4))


def test_mean_of_noisy_frames_errors():
    rng = np.random.default_rng(0)
    img = np.full((8, 8), 100.0)
    for kwargs, field in (
        ({"image": np.ones(8)}, "image"),
        ({"sigma": -1.0}, "sigma"),
        ({"frames": 0}, "frames"),
        ({"trials": 2.5}, "trials"),
        ({"rng": 3}, "rng"),
        ({"bits": 12}, "bits"),
    ):
        args = {"image": img, "sigma": 2.0, "frames": 2, "trials": 2, "rng": rng} | kwargs
        with pytest.raises(InputError, match=field):
            mean_of_noisy_frames(**args)
