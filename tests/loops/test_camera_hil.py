"""The HIL image path as a measurement block (loops.camera_hil) and its cascade."""

import math

import numpy as np
import pytest

import servocell.imaging.hil as hil_mod
import servocell.loops.camera_siso as siso_mod
from servocell import sim
from servocell.errors import InputError
from servocell.imaging.hil import HILCamera, siso_camera
from servocell.loops.camera_hil import HILMeasurement, hil_model_linearization_diagram
from servocell.loops.camera_siso import (
    CameraArm,
    ModelLinearizationDesign,
    averaged_model_linearization_diagram,
    model_linearization_diagram,
)

FU = 2.8e-3
PHI = math.radians(20.0)


@pytest.fixture(scope="module")
def tracked() -> HILCamera:
    """The scenario's sensor: 4 grey levels, 8-bit, 160 x 120 readout window."""
    return HILCamera(sigma_grey=4.0, readout_px=(160, 120))


def math_loop(zetas):
    n = len(zetas)
    arm = CameraArm(np.full(n, PHI), np.zeros(n), fu=FU)
    return ModelLinearizationDesign(arm, 10.0, np.array(zetas, dtype=float), 0.0)


def _frames(block, q_vf, n, seed=0):
    """Feed ``n`` frames at a fixed pose straight through the block; the last z."""
    rng = np.random.default_rng(seed)
    z = np.zeros((1, block.nz))
    p = dict(block.params)
    for k in range(n):
        p["noise"] = rng.standard_normal((1, 2))
        out = block.output(k * block.period, None, z, {"q_vf": np.array([q_vf])}, p)
        z = block.update(k * block.period, None, z, {"q_vf": np.array([q_vf])}, p)
        assert out["y"][0] == z[0, 2]  # the output at a sample is the state it leaves
    return z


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

    block = HILMeasurement(tracked, 100.0, 2, PHI)
    monkeypatch.setattr(siso_mod, "camera_feature", forbidden)
    monkeypatch.setattr(hil_mod, "render_markers", render_without_truth)
    z = _frames(block, -0.05, 4)
    monkeypatch.undo()
    assert abs(z[0, 2] - FU * math.tan(PHI - 0.05)) < 0.2 * tracked.pixel_pitch
    assert z[0, 5] == 0.0  # not lost


def test_no_frame_is_lost_the_estimate_held_then_reacquired(tracked):
    """A frame without a pose (a diverged run) gives no image: the average is lost,
    the estimate held; the next one reads the full sensor with the acquisition gate."""
    block = HILMeasurement(tracked, 100.0, 1, PHI)
    z = _frames(block, 0.0, 2)
    held = z[0, 2]
    p = {**block.params, "noise": np.full((1, 2), 0.3)}
    out = block.output(0.02, None, z, {"q_vf": np.array([np.nan])}, p)
    assert out["lost"][0] == 1.0 and out["seen"][0] == 0.0
    assert out["y"][0] == held
    z = block.update(0.02, None, z, {"q_vf": np.array([np.nan])}, p)
    z = block.update(0.03, None, z, {"q_vf": np.array([-0.1])}, p)
    assert z[0, 5] == 0.0
    assert abs(z[0, 2] - FU * math.tan(PHI - 0.1)) < 0.2 * tracked.pixel_pitch


def test_noise_free_hil_loop_is_the_noise_free_sampled_loop():
    """With a noise-free sensor the HIL cascade follows the sampled math cascade
    (CameraMeasurement with sigma = 0) through the same controller: the image path
    adds only its sub-pixel estimation error."""
    clean = HILCamera(sigma_grey=0.0, bits=None, readout_px=(160, 120))
    hil = hil_model_linearization_diagram(math_loop([1.0]), clean, 100.0, 1)
    ref = averaged_model_linearization_diagram(math_loop([1.0]), 100.0, 1, 0.0)
    kw = {"output_dt": 1e-3, "seed": 3}
    t_hil = sim.simulate(hil, 1.0, 5e-4, **kw)
    t_ref = sim.simulate(ref, 1.0, 5e-4, **kw)
    dist = abs(t_ref.outputs["u"][0, 0])
    assert np.max(np.abs(t_hil.outputs["u"][0] - t_ref.outputs["u"][0])) < 1e-3 * dist
    pitch = clean.pixel_pitch
    err = t_hil.outputs["measured"][0] - t_ref.outputs["measured"][0]
    assert np.max(np.abs(err)) < 0.02 * pitch


@pytest.fixture(scope="module")
def runs(tracked):
    """HIL and math_noisy twins (zeta = 1, M = 1 and 4), and the continuous math loop."""
    horizon, dt, kw = 2.0, 5e-4, {"output_dt": 1e-3, "seed": np.array([11, 12])}
    t_math = sim.simulate(
        model_linearization_diagram(math_loop([1.0])), horizon, dt, output_dt=1e-3
    )
    std1 = tracked.feature_std(PHI, -PHI, 1)
    hil = hil_model_linearization_diagram(math_loop([1.0, 1.0]), tracked, 100.0, [1, 4])
    t_hil = sim.simulate(hil, horizon, dt, **kw)
    noisy = averaged_model_linearization_diagram(math_loop([1.0, 1.0]), 100.0, [1, 4], std1)
    t_noisy = sim.simulate(noisy, horizon, dt, **kw)
    return t_math, t_hil, t_noisy, std1


def test_hil_loop_converges_like_the_math_loop(runs, tracked):
    t_math, t_hil, t_noisy, std1 = runs
    assert t_hil.mode == "sampled" and t_hil.stable.all()
    assert not np.any(t_hil.outputs["lost"] > 0)
    u_hil = t_hil.outputs["u"]
    dist = abs(t_math.outputs["u"][0, 0])
    for b, m in enumerate([1, 4]):
        # final error within a few measurement stds of the target
        assert abs(u_hil[b, -1]) < 4 * std1 / math.sqrt(m) + 0.01 * tracked.pixel_pitch
        # the same response as the math model with equivalent noise (same sampling)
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


def test_a_run_depends_only_on_its_seed(tracked):
    def run(zetas, seeds):
        d = hil_model_linearization_diagram(math_loop(zetas), tracked, 100.0, 2)
        return sim.simulate(d, 0.1, 5e-4, seed=np.array(seeds)).outputs["measured"]

    both = run([1.0, 0.8], [3, 4])
    np.testing.assert_array_equal(both[1], run([0.8], [4])[0])  # whatever its batch
    np.testing.assert_array_equal(both[0], run([1.0], [3])[0])
    assert not np.array_equal(both[0], run([1.0], [5])[0])


def test_the_cache_changes_nothing(tracked):
    """Output and update evaluated once per sample give the numbers of twice."""
    ml = math_loop([1.0])
    got = []
    for cache in (True, False):
        d = hil_model_linearization_diagram(ml, tracked, 100.0, 2)
        d.blocks["camera"].blocks["hil"].cache = cache
        got.append(sim.simulate(d, 0.1, 5e-4, seed=7).outputs)
    for k in ("measured", "u", "lost"):
        np.testing.assert_array_equal(got[0][k], got[1][k])


def test_hil_measurement_input_errors(tracked):
    with pytest.raises(InputError):
        HILMeasurement(tracked, 100.0, 0, PHI)
    with pytest.raises(InputError):
        HILMeasurement(tracked, -1.0, 1, PHI)
    with pytest.raises(InputError):
        HILMeasurement(tracked, 100.0, 1, np.nan)
    with pytest.raises(InputError):
        HILMeasurement(tracked, 100.0, [1, 2], [PHI, PHI, PHI])
    with pytest.raises(InputError):
        HILMeasurement("camera", 100.0, 1, PHI)
    other = HILCamera(camera=siso_camera(fu=4e-3))
    with pytest.raises(InputError, match="fu"):
        hil_model_linearization_diagram(math_loop([1.0]), other, 100.0, 1)
