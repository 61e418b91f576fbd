"""The hardware-in-the-loop camera (imaging.hil) and fig16-hil (its loop: tests/loops)."""

import math

import numpy as np
import pytest

import servocell.loops.camera_siso as siso_mod
from servocell.errors import InputError
from servocell.imaging import MarkerNotFoundError
from servocell.imaging.hil import (
    HILCamera,
    disc_centre_tangent,
    siso_camera,
    siso_camera_pose,
    siso_reference_marker,
)

FU = 2.8e-3
PHI = math.radians(20.0)
# (phi, q_vf): bearings phi + q_vf from -50 to +50 deg, camera turned or not
POSES = [(0.0, 0.0), (PHI, 0.0), (PHI, -PHI), (PHI, 0.25), (-0.6, -0.27), (0.5, 0.37)]


def noise_free() -> HILCamera:
    return HILCamera(sigma_grey=0.0, bits=None)


@pytest.fixture(scope="module")
def tracked() -> HILCamera:
    """The scenario's sensor: 4 grey levels, 8-bit, 160 x 120 readout window."""
    return HILCamera(sigma_grey=4.0, readout_px=(160, 120))


# ------------------------------------------------------------------ geometry


def test_siso_camera_spans_the_angle_of_view():
    cam = siso_camera()
    px = cam.to_pixels()
    assert px.image_size == pytest.approx((640.0, 480.0))
    assert px.fu == pytest.approx(320.0 / math.tan(math.radians(60.0)))
    assert cam.pixel_pitch * px.fu == pytest.approx(FU)
    assert (px.u0, px.v0) == pytest.approx((319.5, 239.5))


@pytest.mark.parametrize(("phi", "q"), POSES)
def test_pose_reproduces_the_math_model(phi, q):
    """Projection of the marker's centre is fu tan(phi + q_vf), v = v0 (Eq. 41)."""
    cam = siso_camera()
    px = cam.to_pixels()
    mk = siso_reference_marker(phi, 1.3)
    T = siso_camera_pose(q)
    p_cam = T[:3, :3] @ np.array(mk.centre) + T[:3, 3]
    uv = px.project(p_cam[None])[0]
    assert (uv[0] - px.u0) * cam.pixel_pitch == pytest.approx(
        siso_mod.camera_feature(phi + q, FU), abs=1e-15
    )
    assert uv[1] == pytest.approx(px.v0, abs=1e-9)


def test_disc_centre_tangent_inverts_the_ellipse_centre():
    t = np.tan(np.linspace(-1.2, 1.2, 41))
    a = 0.04
    x_m = t * (1 + a * a) / (1 - t * t * a * a)
    np.testing.assert_allclose(disc_centre_tangent(x_m, a), t, rtol=0, atol=1e-14)
    np.testing.assert_allclose(disc_centre_tangent(t, 0.0), t, rtol=0, atol=0)


def test_readout_window_renders_the_same_pixels():
    cam = HILCamera(readout_px=(160, 120))
    pred = cam.u_to_px(FU * math.tan(0.3))
    win = cam.readout_window(pred)
    c0, r0, w, h = win
    assert c0 % 4 == 0 and r0 % 4 == 0 and (w, h) == (160, 120)
    full = cam.render(0.3, 0.0)
    part = cam.render(0.3, 0.0, win)
    np.testing.assert_allclose(part, full[r0 : r0 + h, c0 : c0 + w], atol=1e-3)
    # kept inside the sensor near the border
    assert cam.readout_window(np.array([635.0, 2.0]))[:2] == (480, 0)


# ------------------------------------------------------------ static accuracy


@pytest.mark.parametrize(("phi", "q"), POSES)
def test_noise_free_estimate_is_the_true_feature(phi, q):
    """Noise-free: within 0.01 px (0.15 um on the image plane) of fu tan(phi + q_vf)."""
    cam = noise_free()
    rng = np.random.default_rng(0)
    u_true = siso_mod.camera_feature(phi + q, FU)
    # prediction off by 3 px, as a previous estimate would be
    pred = cam.u_to_px(u_true) + np.array([3.0, -1.0])
    est = cam.measure(phi, q, 1, rng, pred)
    assert abs(est.u - u_true) / cam.pixel_pitch < 0.01
    # without the perspective correction the bias is the ellipse-centre offset
    raw = HILCamera(sigma_grey=0.0, bits=None, perspective_correction=False)
    t = math.tan(phi + q)
    offset_px = cam.pixel.fu * t * (1 + t * t) * cam.tan_alpha**2
    got = (raw.measure(phi, q, 1, rng, pred).u - u_true) / cam.pixel_pitch
    assert got == pytest.approx(offset_px, abs=0.01)


@pytest.mark.parametrize(("frames", "n_avg"), [(1, 150), (4, 60)])
def test_noisy_estimate_std_follows_centroid_std(tracked, frames, n_avg):
    """std of u is centroid_std / sqrt(M) (Eq. 9), bias within the sampling error."""
    phi, q = PHI, -0.1
    rng = np.random.default_rng(7)
    u_true = siso_mod.camera_feature(phi + q, FU)
    pred = tracked.u_to_px(u_true)
    u = np.array([tracked.measure(phi, q, frames, rng, pred).u for _ in range(n_avg)])
    predicted = tracked.feature_std(phi, q, frames)
    assert np.std(u, ddof=1) == pytest.approx(predicted, rel=0.3)
    assert (
        abs(np.mean(u) - u_true) < 4 * predicted / math.sqrt(n_avg) + 0.005 * tracked.pixel_pitch
    )
    # the per-frame std is a few hundredths of a pixel
    assert 0.005 < tracked.feature_std(phi, q, 1) / tracked.pixel_pitch < 0.05


def test_noise_level_is_estimated_from_one_frame(tracked):
    frame = tracked.frame(PHI, 0.0, np.random.default_rng(3))
    assert tracked.noise_sigma(frame) == pytest.approx(
        math.hypot(4.0, math.sqrt(1 / 12)), rel=0.05
    )


def test_marker_outside_the_gate_is_not_found(tracked):
    rng = np.random.default_rng(1)
    image = tracked.frame(PHI, 0.0, rng)
    far = tracked.u_to_px(FU * math.tan(PHI)) + np.array([60.0, 0.0])
    with pytest.raises(MarkerNotFoundError):
        tracked.estimate(image, far)
    u, _m = tracked.estimate(image, far, acquisition=True)  # the wide gate finds it
    assert u == pytest.approx(FU * math.tan(PHI), abs=0.1 * tracked.pixel_pitch)


def test_hil_camera_input_errors():
    with pytest.raises(InputError):
        HILCamera(camera=siso_camera().to_pixels())
    with pytest.raises(InputError):
        HILCamera(readout_px=(8, 8))
    for ss in (0, 2.5, True):
        with pytest.raises(InputError, match="supersample"):
            HILCamera(supersample=ss)


def test_hil_frames_are_render_markers_frames():
    # the sensor renders without render_markers' checks and with kept window
    # cameras: the same images as the public renderer through a shifted camera
    import dataclasses

    from servocell.imaging import render_markers
    from servocell.imaging.hil import siso_camera_pose, siso_reference_marker

    cam = HILCamera(sigma_grey=4.0, readout_px=(160, 120))
    for q in (-0.3, -0.05, 0.2):
        window = cam.readout_window(cam.u_to_px(FU * math.tan(PHI + q)))
        c0, r0, w, h = window
        px = dataclasses.replace(
            cam.pixel, u0=cam.pixel.u0 - c0, v0=cam.pixel.v0 - r0, image_size=(w, h)
        )
        marker = siso_reference_marker(PHI, cam.distance_m, cam.marker_radius_m)
        ref = render_markers(
            px,
            siso_camera_pose(q),
            [marker],
            background=cam.background,
            foreground=cam.foreground,
            vignetting=0.0,
            supersample=cam.supersample,
        ).image
        ref = ref * cam._illumination[r0 : r0 + h, c0 : c0 + w]
        for _ in range(2):  # the second time through the kept window camera
            assert np.array_equal(cam.render(PHI, q, window), ref)


# ------------------------------------------------------------------ scenario


def test_fig16_hil_scenario_reports_three_camera_models():
    import servocell.scenarios.camera_hil  # noqa: F401  registers fig16-hil
    from servocell.scenarios import get

    res = get("fig16-hil")(horizon_s=1.2, steady_window_s=0.4, zetas=[1.0])
    runs = res.metrics["runs"]
    assert sorted({r["camera"] for r in runs}) == ["hil", "math", "math_noisy"]
    keys = {
        "camera", "zeta", "frames", "frame_rate_hz", "sigma_grey", "overshoot_pct",
        "settling_time_s", "rise_time_s", "final_error_m", "stable", "left_view",
        "estimate_error_std_m", "estimate_error_mean_m",
    }  # fmt: skip
    for r in runs:
        assert keys <= set(r)
        assert r["stable"] and not r["left_view"]
    by = {(r["camera"], r["frames"]): r for r in runs}
    for m in (1, 4):
        h, n = by["hil", m], by["math_noisy", m]
        assert h["settling_time_s"] == pytest.approx(n["settling_time_s"], abs=0.02)
        assert h["estimate_error_std_m"] == pytest.approx(n["estimate_error_std_m"], rel=0.5)
    assert res.metrics["modes"] == {
        "math": "continuous",
        "math_noisy": "sampled",
        "hil": "sampled",
    }
    assert set(res.figures) == {"", "error"}


def test_a_zero_d_array_bearing_renders_as_its_float_and_a_list_is_refused():
    # the marker kept per bearing is looked up by phi: a 0-d array (unhashable) is
    # its float, as siso_reference_marker takes it, and a list an InputError
    cam = noise_free()
    np.testing.assert_array_equal(cam.render(np.array(PHI), 0.0), cam.render(PHI, 0.0))
    with pytest.raises(InputError, match=r"^phi: "):
        cam.render([PHI], 0.0)
