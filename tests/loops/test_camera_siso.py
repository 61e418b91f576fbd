"""The SISO camera-adjustment loops (Section 6) against independent references."""

import control as ct
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from servocell.control import youla
from servocell.errors import InputError
from servocell.loops.camera_siso import (
    AveragedModelLinearizationLoop,
    CameraArm,
    FeedbackLinearizationLoop,
    ModelLinearizationLoop,
)
from servocell.sim.integrate import simulate

D2R = np.pi / 180.0
FU = 2.8e-3


def test_linearized_design_gives_t_out_for_small_motions():
    """Near the linearization point the nonlinear loop is the designed second order."""
    phi = np.full(3, 1e-4)  # a tiny step keeps tan linear to ~1e-8 relative
    zetas = np.array([0.5, 1.0, 2.0])
    loop = ModelLinearizationLoop(CameraArm(phi, np.zeros(3)), 10.0, zetas)
    traj = simulate(loop, loop.initial_state(), 2.0, 5e-4, output_dt=1e-3)
    u0 = FU * np.tan(1e-4)
    for b, z in enumerate(zetas):
        step = ct.step_response(youla.t_second_order(10.0, z), traj.t).outputs
        expected = u0 * (1.0 - step)
        assert np.max(np.abs(traj.outputs["u"][b] - expected)) < 1e-6 * u0


def test_nonlinear_run_matches_dop853():
    arm = CameraArm(np.array([20.0, 60.0, 20.0]) * D2R, np.array([0.0, 0.0, -60.0]) * D2R)
    loop = ModelLinearizationLoop(arm, 10.0, np.array([0.7, 0.5, 1.0]))
    x0 = loop.initial_state()
    traj = simulate(loop, x0, 2.0, 5e-4, output_dt=1e-3)
    for b in range(3):
        one = ModelLinearizationLoop(
            CameraArm(arm.phi[b : b + 1], arm.d[b : b + 1]), 10.0, loop.zeta[b : b + 1]
        )
        ref = solve_ivp(
            lambda t, x, o=one: o.derivatives(t, x[None])[0],
            (0.0, 2.0),
            x0[b],
            method="DOP853",
            rtol=1e-12,
            atol=1e-15,
            t_eval=traj.t,
        )
        u_ref = one.outputs(0.0, ref.y.T)["u"]
        assert np.max(np.abs(traj.outputs["u"][b] - u_ref)) < 1e-7  # metres


def test_feedback_linearization_is_exact_without_disturbance():
    """With d = 0 the output follows T = (3 tau s + 1)/(tau s + 1)^3 with tau_out exactly."""
    fl = FeedbackLinearizationLoop(CameraArm(np.array([20.0 * D2R]), np.zeros(1)), 0.1)
    traj = simulate(fl, fl.initial_state(), 2.0, 5e-4, output_dt=1e-3)
    u0 = FU * np.tan(20.0 * D2R)
    step = ct.step_response(youla.t_double_integrator(0.1), traj.t).outputs
    assert np.max(np.abs(traj.outputs["u"][0] - u0 * (1.0 - step))) < 1e-9


def test_disturbance_breaks_feedback_linearization_but_not_the_linear_design():
    arm = CameraArm(np.zeros(1), np.array([5.0 * D2R]))
    fl = FeedbackLinearizationLoop(arm, 0.1)
    assert not simulate(fl, fl.initial_state(), 2.0, 5e-4).stable[0]
    ml = ModelLinearizationLoop(arm, 10.0, np.array([1.0]))
    traj = simulate(ml, ml.initial_state(), 3.0, 5e-4)
    assert traj.stable[0] and abs(traj.outputs["u"][0, -1]) < 1e-9  # integral action


def test_leaving_the_view_is_flagged():
    # target near the edge of the 120 deg view and an underdamped design overshoot past it
    arm = CameraArm(np.zeros(2), np.zeros(2))
    target = FU * np.tan(58.0 * D2R)
    loop = ModelLinearizationLoop(
        arm, 10.0, np.array([0.3, 2.0]), target, linearize_at=np.zeros(2)
    )
    traj = simulate(loop, loop.initial_state(), 3.0, 5e-4)
    in_view = traj.outputs["in_view"].min(axis=1)
    assert in_view.tolist() == [0.0, 1.0]


def test_averaging_camera_measurement_std_is_sigma_over_sqrt_m():
    n, m, sigma = 4000, 4, 1e-6
    arm = CameraArm(np.zeros(n), np.zeros(n))
    cam = AveragedModelLinearizationLoop(
        ModelLinearizationLoop(arm, 10.0, np.ones(n)), 100.0, np.full(n, m), sigma, seed=3
    )
    x0, z = cam.initial_state()
    for k in range(m):
        z = cam.update(k * 0.01, x0, z)
    assert np.all(z[:, 1] == 0.0)  # published and reset after M frames
    # the std of a 4000-sample std estimate is ~1.1 %: 5 % is a 4.5-sigma band
    assert np.std(z[:, 2]) == pytest.approx(sigma / np.sqrt(m), rel=0.05)
    with pytest.raises(InputError, match="frames"):
        AveragedModelLinearizationLoop(cam.loop, 100.0, np.full(n, 0.5), sigma)


def test_bad_arguments_name_the_field():
    with pytest.raises(InputError, match="fu"):
        CameraArm(np.zeros(1), np.zeros(1), fu=0.0)
    with pytest.raises(InputError, match="d"):
        CameraArm(np.zeros(3), np.zeros(2))
