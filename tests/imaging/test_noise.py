"""Noise model and single-image noise estimation."""

import numpy as np
import pytest

from imaging.imaging_scenes import CAMERA, looking_down, marker_scene
from servocell.errors import InputError
from servocell.imaging import (
    QUANTIZATION_SIGMA,
    Checkerboard,
    NoiseField,
    add_noise,
    apply_noise,
    estimate_noise_sigma,
    laplacian_noise_sigma,
    quantize,
    render_checkerboard,
)

SIGMAS = (0.5, 1.0, 2.0, 5.0, 10.0, 20.0)
SEEDS = (1, 2, 3)


@pytest.fixture(scope="module")
def big_markers():
    """Large markers (25 mm and 15 mm at 0.6 m: radii 15-26 px): many edge pixels."""
    return marker_scene(0.025, 0.015).image


@pytest.fixture(scope="module")
def small_markers():
    return marker_scene().image


@pytest.mark.parametrize("sigma", SIGMAS)
def test_estimate_within_5_percent_float(big_markers, small_markers, sigma):
    # float images: the true noise is exactly sigma (no quantization to account for)
    for image in (big_markers, small_markers):
        for seed in SEEDS:
            noisy = add_noise(image, sigma, seed, bits=None)
            est = estimate_noise_sigma(noisy)
            assert abs(est / sigma - 1.0) < 0.05, (sigma, seed, est)


@pytest.mark.parametrize("sigma", (0.5, 2.0, 20.0))
def test_estimate_within_5_percent_16bit(big_markers, sigma):
    # 16 bits: the rounding step is 1/257 grey level, its noise is negligible
    for seed in SEEDS:
        noisy = add_noise(big_markers, sigma, seed, bits=16)
        est = estimate_noise_sigma(noisy) / 257.0
        assert abs(est / sigma - 1.0) < 0.05, (sigma, seed, est)


def test_plain_immerkaer_is_biased_by_edges(big_markers):
    # why the edge mask is needed: at low noise the marker edges dominate
    noisy = add_noise(big_markers, 0.5, 7, bits=None)
    assert laplacian_noise_sigma(noisy) > 1.2 * 0.5
    assert abs(estimate_noise_sigma(noisy) / 0.5 - 1.0) < 0.05


def test_checkerboard_within_5_percent():
    board = Checkerboard()
    from servocell import transforms

    T = transforms.homogeneous(transforms.rotx(0.3) @ transforms.roty(0.2), [-0.15, -0.1, 0.6])
    image = render_checkerboard(CAMERA, T, board)
    for sigma in (0.5, 5.0, 20.0):
        est = estimate_noise_sigma(add_noise(image, sigma, 11, bits=None))
        assert abs(est / sigma - 1.0) < 0.05


def test_wavelet_estimator_recorded_beside(big_markers):
    # scikit-image's wavelet (MAD of the finest diagonal sub-band) estimator on the same
    # images: recorded, asserted loosely (it is biased upwards by edges at low sigma)
    pytest.importorskip("pywt")
    from skimage.restoration import estimate_sigma

    rows = []
    for sigma in SIGMAS:
        noisy = add_noise(big_markers, sigma, 5, bits=None)
        ours = estimate_noise_sigma(noisy) / sigma - 1.0
        wav = float(estimate_sigma(noisy)) / sigma - 1.0
        rows.append((sigma, ours, wav))
        assert abs(ours) < 0.05
        assert abs(wav) < 0.25
    print("sigma, our rel. error, skimage rel. error:", rows)


@pytest.mark.parametrize("sigma", (1.0, 2.0, 5.0))
def test_8bit_adds_quantization_noise(small_markers, sigma):
    # documented effect: an 8-bit frame carries sqrt(sigma^2 + 1/12) of noise
    est = estimate_noise_sigma(add_noise(small_markers, sigma, 3, bits=8))
    expected = np.hypot(sigma, QUANTIZATION_SIGMA)
    assert abs(est / expected - 1.0) < 0.03


def test_noise_free_image_gives_small_estimate(small_markers):
    assert estimate_noise_sigma(small_markers) < 0.05


def test_mask_keeps_flat_regions_and_drops_edges(big_markers):
    sigma, mask = estimate_noise_sigma(add_noise(big_markers, 2.0, 1, bits=None), return_mask=True)
    assert sigma == pytest.approx(2.0, rel=0.05)
    assert mask.shape == big_markers.shape
    assert 0.9 < mask.mean() < 0.995
    assert not mask[240, 0]  # the image border cannot carry the 3x3 mask


def test_add_noise_is_seeded_and_shaped(small_markers):
    a = add_noise(small_markers, 3.0, 42)
    b = add_noise(small_markers, 3.0, np.random.default_rng(42))
    assert a.dtype == np.uint8 and np.array_equal(a, b)
    assert not np.array_equal(a, add_noise(small_markers, 3.0, 43))
    stack = add_noise(small_markers, 3.0, 1, size=4, bits=16)
    assert stack.shape == (4, 480, 640) and stack.dtype == np.uint16


def test_one_noise_level_gives_the_bits_of_the_per_pixel_map(small_markers):
    # the scalar-sigma path against the general one (a full (H, W) map, float64 input)
    img = small_markers.astype(np.float32)
    level = np.full(img.shape, 1.7)
    for bits, size in ((8, None), (None, None), (16, 3)):
        fast = add_noise(img, 1.7, 9, bits=bits, size=size)
        general = add_noise(img.astype(np.float64), level, 9, bits=bits, size=size)
        assert fast.dtype == general.dtype and np.array_equal(fast, general)
    noisy = add_noise(img, 1.7, 9)
    assert estimate_noise_sigma(noisy) == estimate_noise_sigma(noisy.astype(np.float32))
    bad = img.copy()
    bad[3, 4] = np.nan
    with pytest.raises(InputError, match="image"):
        add_noise(bad, 1.0, 0)


def test_shot_noise_variance():
    flat = np.full((200, 200), 100.0)
    noisy = add_noise(flat, 1.0, 0, shot_gain=0.25, bits=None)
    assert np.std(noisy) == pytest.approx(np.sqrt(1.0 + 0.25 * 100.0), rel=0.02)


def test_quantize_clips():
    q = quantize(np.array([-3.0, 0.4, 254.6, 300.0]))
    assert q.tolist() == [0, 0, 255, 255]
    assert quantize(np.array([255.0]), 16).tolist() == [65535]
    with pytest.raises(InputError, match="bits"):
        quantize(np.zeros(3), 12)


def test_add_noise_errors(small_markers):
    with pytest.raises(InputError, match="sigma"):
        add_noise(small_markers, -1.0, 0)
    with pytest.raises(InputError, match="image"):
        add_noise(np.zeros((2, 3, 4)), 1.0, 0)
    with pytest.raises(InputError, match="image"):
        estimate_noise_sigma(np.zeros((4, 4)))


def test_noise_field_is_smooth_and_calibrated():
    field = NoiseField(read_sigma=2.0, lamp_position=(0.0, 0.0, 2.0), reference_distance=1.0)
    # at the reference distance from the lamp and the reference height: read_sigma
    assert field.sigma(np.array([0.0, 0.0, 1.0])) == pytest.approx(2.0)
    # farther from the lamp: less light, more gain, more noise
    assert field.sigma(np.array([1.5, 0.0, 1.0])) > 2.0
    # pose input uses the position; batches work
    poses = np.stack([np.linalg.inv(looking_down(x=x)) for x in np.linspace(-1, 1, 21)])
    s = field.sigma(poses)
    assert s.shape == (21,) and np.all(np.isfinite(s))
    assert np.max(np.abs(np.diff(s, 2))) < 0.05 * s.max()  # smooth
    with pytest.raises(InputError, match="read_sigma"):
        NoiseField(read_sigma=0.0)


def test_public_contract_types(small_markers):
    # DESIGN.md section 4: estimate_noise_sigma(image) -> float
    import servocell.imaging as imaging

    est = imaging.estimate_noise_sigma(add_noise(small_markers, 2.0, 0))
    assert type(est) is float
    assert type(imaging.images_required(est, 0.5)) is int


@pytest.mark.parametrize("bits", [8, 16, None])
@pytest.mark.parametrize("per_pixel, shot_gain", [(False, 0.0), (True, 0.0), (False, 0.05)])
def test_add_noise_is_the_written_formula_on_its_draws(small_markers, bits, per_pixel, shot_gain):
    # add_noise = draws from the stream, then apply_noise: the same bits as the formula
    # img + sqrt(sigma^2 + gain * img) * z, rounded and clipped, in float32
    img = small_markers.astype(np.float32)
    sigma = np.linspace(1.0, 3.0, img.size).reshape(img.shape) if per_pixel else 2.5
    z = np.random.default_rng(11).standard_normal((2, *img.shape), dtype=np.float32)
    std = np.sqrt(np.asarray(sigma) ** 2 + shot_gain * np.clip(img.astype(float), 0, None))
    ref = img + std.astype(np.float32) * z
    if bits == 8:
        ref = np.clip(np.rint(ref), 0, 255).astype(np.uint8)
    elif bits == 16:
        ref = np.clip(np.rint(ref * 257.0), 0, 65535).astype(np.uint16)
    got = add_noise(img, sigma, 11, shot_gain=shot_gain, bits=bits, size=2)
    assert got.dtype == ref.dtype and np.array_equal(got, ref)
    drawn = apply_noise(img, sigma, z.copy(), shot_gain=shot_gain, bits=bits)
    assert np.array_equal(drawn, ref)
