"""The hardware-in-the-loop camera (imaging.hil), its loop (loops.camera_hil), fig16-hil."""

import math

import numpy as np
import pytest

import servocell.imaging.hil as hil_mod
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
from servocell.loops.camera_hil import HILModelLinearizationLoop
from servocell.loops.camera_siso import (
    AveragedModelLinearizationLoop,
    CameraArm,
    ModelLinearizationLoop,
)
from servocell.sim.integrate import simulate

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


def math_loop(zetas, frames=None):
    n = len(zetas)
    arm = CameraArm(np.full(n, PHI), np.zeros(n), fu=FU)
    return ModelLinearizationLoop(arm, 10.0, np.array(zetas, dtype=float), 0.0)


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


def test_sensor_sees_only_images(monkeypatch, tracked):
    """The estimate survives removing every route to the true projection."""

    def forbidden(*args, **kwargs):
        raise AssertionError("the sensor read the true projection")

    real_render = hil_mod.render_markers

    def render_without_truth(*args, **kwargs):
        r = real_render(*args, **kwargs)
        r.centroids[:] = np.nan
        r.centres[:] = np.nan
        r.radii_px[:] = np.nan
        return r

    loop = HILModelLinearizationLoop(math_loop([1.0]), tracked, 100.0, 2, seed=5)
    x0, z0 = loop.initial_state()
    monkeypatch.setattr(siso_mod, "camera_feature", forbidden)
    monkeypatch.setattr(siso_mod.CameraArm, "feature", forbidden)
    monkeypatch.setattr(hil_mod, "render_markers", render_without_truth)
    rng = np.random.default_rng(2)
    u_true = FU * math.tan(PHI - 0.05)
    est = tracked.measure(PHI, -0.05, 2, rng, tracked.u_to_px(u_true) + np.array([2.0, 0.0]))
    z = z0
    for k in range(4):
        z = loop.update(k * 0.01, x0, z)
    monkeypatch.undo()
    assert abs(est.u - u_true) < 0.2 * tracked.pixel_pitch
    assert abs(z[0, 1] - FU * math.tan(PHI)) < 0.2 * tracked.pixel_pitch
    assert z[0, 4] == 0.0  # not lost


# ------------------------------------------------------------------ the loop


def test_same_controller_drives_both_camera_models(tracked):
    """Interchangeability: with the held estimate equal to the truth, the HIL loop's
    dynamics are the math loop's, through the same controller object."""
    ml = math_loop([1.0, 0.8])
    loop = HILModelLinearizationLoop(ml, tracked, 100.0, [1, 4], seed=1)
    assert loop.controller is ml.controller
    assert loop.nx == ml.nx
    x = np.random.default_rng(0).normal(scale=1e-2, size=(2, ml.nx))
    z = np.zeros((2, loop.nz))
    z[:, 1] = ml.arm.feature(x[:, : ml.arm.nx])
    np.testing.assert_allclose(loop.derivatives(0.0, x, z), ml.derivatives(0.0, x), rtol=1e-12)


@pytest.fixture(scope="module")
def runs(tracked):
    """HIL and math_noisy twins (zeta = 1, M = 1 and 4), and the continuous math loop."""
    horizon, dt = 2.0, 5e-4
    ml = math_loop([1.0])
    t_math = simulate(ml, ml.initial_state(), horizon, dt, output_dt=1e-3)
    std1 = tracked.feature_std(PHI, -PHI, 1)
    hil = HILModelLinearizationLoop(math_loop([1.0, 1.0]), tracked, 100.0, [1, 4], seed=11)
    x0, z0 = hil.initial_state()
    t_hil = simulate(hil, x0, horizon, dt, output_dt=1e-3, z0=z0)
    noisy = AveragedModelLinearizationLoop(math_loop([1.0, 1.0]), 100.0, [1, 4], std1, seed=11)
    x0, z0 = noisy.initial_state()
    t_noisy = simulate(noisy, x0, horizon, dt, output_dt=1e-3, z0=z0)
    return t_math, t_hil, t_noisy, std1


def test_hil_loop_converges_like_the_math_loop(runs, tracked):
    t_math, t_hil, t_noisy, std1 = runs
    assert t_hil.mode == "sampled" and t_hil.stable.all()
    assert not np.any(t_hil.outputs["lost"] > 0)
    u_hil = t_hil.outputs["u"]
    for b, m in enumerate([1, 4]):
        # final error within a few measurement stds of the target
        assert abs(u_hil[b, -1]) < 4 * std1 / math.sqrt(m) + 0.01 * tracked.pixel_pitch
        # the same response as the math model with equivalent noise (same sampling)
        dist = abs(t_math.outputs["u"][0, 0])
        assert np.max(np.abs(u_hil[b] - t_noisy.outputs["u"][b])) < 0.01 * dist
    # M = 1 at 100 Hz stays within 2 % of the continuous loop's response
    assert np.max(np.abs(u_hil[0] - t_math.outputs["u"][0])) < 0.02 * dist
    # steady-state estimate error: std near the prediction, no bias
    late = t_hil.t >= 1.3  # the hold lag of the moving feature has died out
    for b, m in enumerate([1, 4]):
        err = t_hil.outputs["measured"][b, late] - u_hil[b, late]
        assert np.std(err) == pytest.approx(std1 / math.sqrt(m), rel=0.4)
        assert abs(np.mean(err)) < 0.01 * tracked.pixel_pitch
    assert t_hil.outputs["sigma_est"][:, 0] == pytest.approx(4.01, rel=0.05)


def test_hil_loop_is_deterministic_with_a_seed(tracked):
    def run(seed):
        loop = HILModelLinearizationLoop(math_loop([1.0]), tracked, 100.0, 2, seed=seed)
        x0, z0 = loop.initial_state()
        return simulate(loop, x0, 0.1, 5e-4, z0=z0).outputs["measured"]

    a, b = run(3), run(3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, run(4))


def test_hil_loop_input_errors(tracked):
    with pytest.raises(InputError):
        HILModelLinearizationLoop(math_loop([1.0]), tracked, 100.0, 0)
    with pytest.raises(InputError):
        HILModelLinearizationLoop(math_loop([1.0]), tracked, -1.0, 1)
    other = HILCamera(camera=siso_camera(fu=4e-3))
    with pytest.raises(InputError, match="fu"):
        HILModelLinearizationLoop(math_loop([1.0]), other, 100.0, 1)
    with pytest.raises(InputError):
        HILCamera(camera=siso_camera().to_pixels())
    with pytest.raises(InputError):
        HILCamera(readout_px=(8, 8))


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
