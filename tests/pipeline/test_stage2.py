"""Stage 2: the image-space loop over the real joint loops removes an injected joint error."""

from __future__ import annotations

import math

import numpy as np
import pytest

from servocell import transforms as tr
from servocell.pipeline.cascade import outer_controller
from servocell.pipeline.scene import default_scene, true_mounting, viewpoint_pose
from servocell.pipeline.stage2 import image_jacobian, run_stage2, run_stage2_batch

_DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def setup():
    sc = default_scene()
    T = viewpoint_pose(sc.square_centre, sc.cell.pipeline.sphere_radius_m, 180 * _DEG, 45 * _DEG)
    q_v = sc.camera_robot.ikine(T @ tr.invert(sc.T_flange_camera), q_ref=sc.camera_home)[0]
    return sc, q_v


def test_outer_controller_gives_second_order_loop():
    # G_out on T_in closes to wn^2/(s^2 + 2 zeta wn s + wn^2): poles -10, -10
    import control as ct

    from servocell.control import youla

    G = outer_controller(0.01, 10.0, 1.0)
    T = ct.feedback(G * youla.inner_loop(0.01), 1)
    target = youla.t_second_order(10.0, 1.0)
    w = np.logspace(-1, 3, 50)
    resp = T(1j * w)
    assert np.allclose(resp, target(1j * w), rtol=1e-5, atol=1e-8)
    # every closed-loop pole is stable (the cancelled ones at -1/tau and -1/(3 tau))
    assert np.all(np.real(ct.poles(T)) < 0)


def test_removes_injected_joint_error_noise_free(setup):
    sc, q_v = setup
    delta = np.array([0.1, -0.1, 0.08, -0.05, 0.1, -0.1]) * _DEG
    r = run_stage2(sc, q_v, 1, 2.0, sc.T_flange_camera, None, noise=False, compliance=delta)
    assert r.initial_position_error_mm > 1.0
    assert r.final_position_error_mm < 1e-3 * r.initial_position_error_mm
    assert r.final_orientation_error_deg < 1e-3 * r.initial_orientation_error_deg
    assert r.final_reference_error_px < 1e-3
    # the final commanded joints compensate the compliance
    assert np.allclose(r.q_camera, q_v - delta, atol=1e-6)


def test_removes_hand_eye_error_too(setup):
    sc, q_v = setup
    X = true_mounting(
        sc.with_cell(**{"hand_eye.error_m": 1e-3, "hand_eye.error_rad": np.radians(0.1)}),
        np.random.default_rng(2),
    )
    r = run_stage2(sc, q_v, 1, 2.0, X, None, noise=False, compliance=np.zeros(6))
    assert r.initial_position_error_mm > 0.5
    assert r.final_position_error_mm < 1e-3


@pytest.mark.parametrize("both", [True, False])
def test_noisy_adjustment_reaches_budget_level(setup, both):
    sc, q_v = setup
    X = true_mounting(sc, np.random.default_rng(3))
    # numpy engine: a structure of its own (M = 3) would cost a compile here
    r = run_stage2(
        sc, q_v, 3, 4.0, X, np.random.default_rng(4), use_both_images=both, engine="numpy"
    )
    assert r.engine == "numpy" and r.inner_loop == "joints"
    assert r.features_used == (16 if both else 8)
    assert r.final_position_error_mm < 0.2
    assert r.final_orientation_error_deg < 0.03
    assert r.final_position_error_mm < 0.2 * r.initial_position_error_mm


def test_jacobian_shapes_and_rank(setup):
    sc, q_v = setup
    J = image_jacobian(sc, q_v)
    assert J.shape == (16, 6)
    assert np.linalg.matrix_rank(J) == 6
    left = J[[0, 1, 4, 5, 8, 9, 12, 13]]
    # both images: larger smallest singular value (less noise per feature)
    assert np.linalg.svd(J, compute_uv=False)[-1] > np.linalg.svd(left, compute_uv=False)[-1]


def test_real_joint_loops_with_exact_model_equal_the_designed_loop(setup):
    # feedback linearization with the exact model makes each joint loop T_in, so
    # the cascade over the robot plant and over T_in give the same camera motion
    sc, q_v = setup
    delta = np.array([0.1, -0.1, 0.08, -0.05, 0.1, -0.1]) * _DEG
    kw = {"noise": False, "compliance": delta, "horizon_s": 1.0}
    real = run_stage2(sc, q_v, 1, 2.0, sc.T_flange_camera, None, engine="numpy", **kw)
    ideal = run_stage2(
        sc, q_v, 1, 2.0, sc.T_flange_camera, None, inner="designed", engine="numpy", **kw
    )
    assert real.inner_loop == "joints" and ideal.inner_loop == "designed"
    scale = real.initial_position_error_mm
    assert np.max(np.abs(real.position_error_mm - ideal.position_error_mm)) < 1e-6 * scale


def test_link_mass_errors_are_rejected_by_the_visual_loop(setup):
    # a 20 % heavier true robot: the joint loops alone sag under the gravity error,
    # the outer loop removes it; the transient differs from the exact model's
    sc, q_v = setup
    delta = np.array([0.1, -0.1, 0.08, -0.05, 0.1, -0.1]) * _DEG
    scales = np.stack([np.ones((2, 6)), np.full((2, 6), 1.2)])
    exact, heavy = run_stage2_batch(
        sc,
        np.stack([q_v, q_v]),
        [1, 1],
        [2.0, 2.0],
        np.stack([sc.T_flange_camera] * 2),
        np.stack([delta, delta]),
        [0, 0],
        scales=scales,
        noise=False,
    )
    assert heavy.engine in ("c", "interpreter")
    assert heavy.final_position_error_mm < 1e-3 * heavy.initial_position_error_mm
    gap = np.max(np.abs(heavy.position_error_mm - exact.position_error_mm))
    assert gap > 1e-3 * heavy.initial_position_error_mm


def test_bad_model_error_and_inner_loop_raise_input_error(setup):
    from servocell.errors import InputError

    sc, q_v = setup
    with pytest.raises(InputError, match="link_mass_error"):
        run_stage2(
            sc.with_cell(**{"disturbances.link_mass_error": 1.5}),
            q_v,
            1,
            2.0,
            sc.T_flange_camera,
            None,
            compliance=np.zeros(6),
        )
    with pytest.raises(InputError, match="inner"):
        run_stage2(
            sc, q_v, 1, 2.0, sc.T_flange_camera, None, compliance=np.zeros(6), inner="ideal"
        )


def test_stage_draws_are_the_stream_in_order_and_name_the_missing_input():
    """One home of the stages' draws: error, link factors, seed, from one stream in order."""
    from servocell.errors import InputError
    from servocell.pipeline.stage2 import stage_draws

    sc = default_scene().with_cell(**{"disturbances.link_mass_error": 0.1})
    error, scales, seed = stage_draws(sc, np.random.default_rng(5), 0.002)
    ref = np.random.default_rng(5)  # the same draws written out by hand
    np.testing.assert_array_equal(error, ref.uniform(-1.0, 1.0, 6) * 0.002)
    np.testing.assert_array_equal(scales, 1.0 + 0.1 * ref.uniform(-1.0, 1.0, (2, 6)))
    assert seed == int(ref.integers(2**63 - 1))
    given = np.arange(6.0)
    error, scales, seed = stage_draws(sc, None, 0.002, given)
    np.testing.assert_array_equal(error, given)
    np.testing.assert_array_equal(scales, np.ones((2, 6)))
    assert seed == 0
    with pytest.raises(InputError, match=r"rng.*no disturbance is given"):
        stage_draws(sc, None, 0.002, None, "disturbance")
