"""The SISO camera-adjustment loops (Section 6) against independent references."""

from pathlib import Path

import control as ct
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from servocell import sim
from servocell.control import youla
from servocell.errors import InputError
from servocell.loops.camera_siso import (
    CameraArm,
    ModelLinearizationDesign,
    averaged_model_linearization_diagram,
    feedback_linearization_diagram,
    model_linearization_controller,
    model_linearization_diagram,
)

D2R = np.pi / 180.0
FU = 2.8e-3
OLD = np.load(Path(__file__).with_name("reference") / "camera_loops_old.npz")


def _run(diagram, t_final=2.0, output_dt=1e-3, **kw):
    return sim.simulate(diagram, t_final, 5e-4, output_dt=output_dt, **kw)


def test_linearized_design_gives_t_out_for_small_motions():
    """Near the linearization point the nonlinear loop is the designed second order."""
    phi = np.full(3, 1e-4)  # a tiny step keeps tan linear to ~1e-8 relative
    zetas = np.array([0.5, 1.0, 2.0])
    traj = _run(
        model_linearization_diagram(ModelLinearizationDesign(CameraArm(phi, 0.0), 10.0, zetas))
    )
    u0 = FU * np.tan(1e-4)
    for b, z in enumerate(zetas):
        step = ct.step_response(youla.t_second_order(10.0, z), traj.t).outputs
        expected = u0 * (1.0 - step)
        assert np.max(np.abs(traj.outputs["u"][b] - expected)) < 1e-6 * u0


def _dop853(phi, d, wn, zeta, t, target=0.0):
    """The loop's ODE in python-control's own realizations, integrated by DOP853."""
    t_in = ct.tf2ss(youla.inner_loop(0.01))
    g = ct.tf2ss(model_linearization_controller(FU / np.cos(phi) ** 2, 0.01, wn, zeta))
    n = t_in.nstates

    def rhs(_t, x):
        xi, xc = x[:n], x[n:]
        e = target - FU * np.tan(phi + (t_in.C @ xi)[0] + d)
        q_R = (g.C @ xc)[0] + g.D[0, 0] * e
        return np.r_[t_in.A @ xi + t_in.B[:, 0] * q_R, g.A @ xc + g.B[:, 0] * e]

    x0 = np.zeros(n + g.nstates)
    ref = solve_ivp(rhs, (0.0, t[-1]), x0, method="DOP853", rtol=1e-12, atol=1e-15, t_eval=t)
    return FU * np.tan(phi + (t_in.C @ ref.y[:n])[0] + d)


def test_nonlinear_run_matches_dop853():
    phi, d = np.array([20.0, 60.0, 20.0]) * D2R, np.array([0.0, 0.0, -60.0]) * D2R
    zeta = np.array([0.7, 0.5, 1.0])
    traj = _run(
        model_linearization_diagram(ModelLinearizationDesign(CameraArm(phi, d), 10.0, zeta))
    )
    for b in range(3):
        u_ref = _dop853(phi[b], d[b], 10.0, zeta[b], traj.t)
        assert np.max(np.abs(traj.outputs["u"][b] - u_ref)) < 1e-7  # metres


def test_wn_per_run_is_each_run_its_own_design():
    """Per-run wn (the ibvs-siso wn sweep): each run is its own design (DOP853 reference)."""
    wn, zeta = np.array([5.0, 10.0, 20.0]), np.array([0.7, 1.0, 1.5])
    arm = CameraArm(np.full(3, 20 * D2R), 0.0)
    traj = _run(model_linearization_diagram(ModelLinearizationDesign(arm, wn, zeta)), 1.5)
    for b in range(3):
        u_ref = _dop853(20 * D2R, 0.0, wn[b], zeta[b], traj.t)
        assert np.max(np.abs(traj.outputs["u"][b] - u_ref)) < 1e-7


def test_feedback_linearization_is_exact_without_disturbance():
    """With d = 0 the output follows T = (3 tau s + 1)/(tau s + 1)^3 with tau_out exactly."""
    traj = _run(feedback_linearization_diagram(CameraArm(np.array([20.0 * D2R]), 0.0), 0.1))
    assert traj.engine in ("c", "interpreter")
    u0 = FU * np.tan(20.0 * D2R)
    step = ct.step_response(youla.t_double_integrator(0.1), traj.t).outputs
    assert np.max(np.abs(traj.outputs["u"][0] - u0 * (1.0 - step))) < 1e-9


def test_feedback_linearization_equals_the_recorded_loop_class():
    """fig17-19's cases against the deleted FeedbackLinearizationLoop (reference/)."""
    arm = CameraArm(np.array([60.0, 0.0, 20.0]) * D2R, np.array([0.0, 5.0, -60.0]) * D2R)
    traj = _run(feedback_linearization_diagram(arm, 0.1), output_dt=1e-2)
    np.testing.assert_array_equal(traj.stable, OLD["fl_stable"])
    np.testing.assert_array_equal(traj.diverged_at, OLD["fl_diverged_at"])
    for b in range(3):
        ok = traj.t < traj.diverged_at[b] - 0.01
        scale = np.max(np.abs(OLD["fl_u"][b, ok]))
        err = np.max(np.abs(traj.outputs["u"][b, ok] - OLD["fl_u"][b, ok]))
        assert err < 1e-11 * scale, b


def test_disturbance_breaks_feedback_linearization_but_not_the_linear_design():
    arm = CameraArm(np.zeros(1), np.array([5.0 * D2R]))
    assert not _run(feedback_linearization_diagram(arm, 0.1)).stable[0]
    traj = _run(model_linearization_diagram(ModelLinearizationDesign(arm, 10.0, 1.0)), 3.0)
    assert traj.stable[0] and abs(traj.outputs["u"][0, -1]) < 1e-9  # integral action


def test_leaving_the_view_is_flagged():
    # target near the edge of the 120 deg view and an underdamped design overshoot past it
    target = FU * np.tan(58.0 * D2R)
    design = ModelLinearizationDesign(
        CameraArm(np.zeros(2), 0.0), 10.0, np.array([0.3, 2.0]), target, linearize_at=np.zeros(2)
    )
    traj = _run(model_linearization_diagram(design), 3.0)
    assert traj.outputs["in_view"].min(axis=1).tolist() == [0.0, 1.0]


def test_noise_free_averaging_camera_equals_the_recorded_loop_class():
    """The averaging cascade against the deleted AveragedModelLinearizationLoop (reference/)."""
    arm = CameraArm(np.array([20.0, -30.0, 50.0]) * D2R, np.array([5.0, 0.0, -10.0]) * D2R)
    design = ModelLinearizationDesign(arm, 10.0, np.array([0.7, 1.0, 0.3]))
    diagram = averaged_model_linearization_diagram(design, 100.0, [1, 4, 16], 0.0)
    traj = _run(diagram, 1.0, output_dt=1e-2, seed=np.arange(3))
    for key in ("u", "measured"):
        scale = np.max(np.abs(OLD[f"avg_ml_{key}"]))
        np.testing.assert_allclose(
            traj.outputs[key], OLD[f"avg_ml_{key}"], rtol=0, atol=1e-12 * scale, err_msg=key
        )


def test_bad_arguments_name_the_field():
    with pytest.raises(InputError, match="fu"):
        CameraArm(np.zeros(1), np.zeros(1), fu=0.0)
    with pytest.raises(InputError, match="d"):
        CameraArm(np.zeros(3), np.zeros(2))
    with pytest.raises(InputError, match=r"^wn"):
        ModelLinearizationDesign(CameraArm(np.zeros(2), 0.0), [10.0, -1.0], 1.0)
    with pytest.raises(InputError, match=r"^tau_out"):
        feedback_linearization_diagram(CameraArm(np.zeros(1), 0.0), 0.0)
