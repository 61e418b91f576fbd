"""Classical IBVS on the SISO camera arm, and the ``ibvs-siso`` scenario."""

import json
from pathlib import Path

import control as ct
import numpy as np
import pytest

from servocell import sim
from servocell.camera.models import PinholeCamera
from servocell.control import youla
from servocell.control.ibvs import interaction_matrix
from servocell.errors import InputError
from servocell.loops.camera_siso import (
    CameraArm,
    ModelLinearizationDesign,
    averaged_model_linearization_diagram,
    camera_feature,
)
from servocell.loops.ibvs_siso import (
    JOINT_AXIS_CAMERA,
    IBVSDesign,
    averaged_ibvs_diagram,
    ibvs_diagram,
    linearized_loop,
    siso_interaction,
    stability_limit,
)
from servocell.scenarios import ibvs_siso as scenario  # registers "ibvs-siso"

OLD = np.load(Path(__file__).with_name("reference") / "camera_loops_old.npz")

D2R = np.pi / 180.0
FU = 2.8e-3


@pytest.fixture(scope="module")
def result(scenario_result):
    return scenario_result("ibvs-siso")


def test_interaction_entry_matches_finite_differences_of_the_camera():
    theta = np.deg2rad(np.array([-55.0, -20.0, 0.0, 5.0, 20.0, 59.0]))
    u = camera_feature(theta, FU)
    h = 1e-6
    fd = (camera_feature(theta + h, FU) - camera_feature(theta - h, FU)) / (2 * h)
    L_q = siso_interaction(u, FU)
    np.testing.assert_allclose(L_q, fd, rtol=1e-8)
    np.testing.assert_allclose(L_q, FU / np.cos(theta) ** 2, rtol=1e-12)
    # the sign made explicit: the joint turns the camera about its -y axis
    L = interaction_matrix(np.column_stack([u, 0 * u]), 1.0, PinholeCamera(FU, FU))
    np.testing.assert_allclose(L_q, -L[0::2, 4], rtol=1e-14)
    np.testing.assert_array_equal(JOINT_AXIS_CAMERA, [0.0, -1.0, 0.0])
    # the loop's fast quadratic form is the same entry
    loop = IBVSDesign(CameraArm(np.zeros(theta.size), np.zeros(theta.size)), 1.0)
    np.testing.assert_allclose(loop.entry(u), L_q, rtol=1e-12)


def test_interaction_choices_and_errors():
    arm = CameraArm(np.full(3, 20 * D2R), np.zeros(3))
    loop = IBVSDesign(arm, 2.0, 0.0, ("current", "desired", "mean"))
    u = np.full(3, 1e-3)
    Lu, L0 = siso_interaction(u, FU), siso_interaction(np.zeros(3), FU)
    np.testing.assert_allclose(loop.entry(u), [Lu[0], L0[1], 0.5 * (Lu[2] + L0[2])])
    np.testing.assert_allclose(loop.rate_command(u), -2.0 * u / loop.entry(u))
    with pytest.raises(InputError):
        IBVSDesign(arm, -1.0)
    with pytest.raises(InputError):
        IBVSDesign(arm, 1.0, interaction="nearest")
    with pytest.raises(InputError):
        IBVSDesign(arm, 1.0, interaction=("current", "mean"))


@pytest.mark.parametrize("phi_deg", [1e-3, 20.0])
def test_fast_inner_loop_gives_the_first_order_response(phi_deg):
    """With the current entry and an ideal inner loop, u_dot = -lambda u exactly.

    The fast inner loop's transient leaves a pointwise error of O(lambda tau) at the
    start; T_in = 1 - 3 tau^2 s^2 + ... has no first-order term, so the decay rate
    itself is lambda to O((lambda tau)^2).
    """
    gains = np.array([1.0, 2.0, 5.0])
    arm = CameraArm(np.full(3, phi_deg * D2R), np.zeros(3), tau_in_s=1e-3)
    traj = sim.simulate(ibvs_diagram(IBVSDesign(arm, gains)), 1.0, 2e-4, output_dt=1e-3)
    u0 = FU * np.tan(phi_deg * D2R)
    for b, lam in enumerate(gains):
        expected = np.exp(-lam * traj.t)
        y = traj.outputs["u"][b] / u0
        assert np.max(np.abs(y - expected)) < 2 * lam * 1e-3
        i, j = np.searchsorted(traj.t, [0.5, 1.0])
        rate = -np.log(y[j] / y[i]) / (traj.t[j] - traj.t[i])
        assert rate == pytest.approx(lam, rel=10 * (lam * 1e-3) ** 2 + 1e-6)


def test_stability_limit_is_the_gain_margin_of_t_in_over_s():
    tau = 0.01
    lim, w = stability_limit(tau)
    L = linearized_loop(tau)
    # closed-loop poles cross the imaginary axis at the limit, at the phase crossover
    assert np.max(ct.feedback(0.99 * lim * L, 1).poles().real) < 0
    assert np.max(ct.feedback(1.01 * lim * L, 1).poles().real) > 0
    poles = ct.feedback(lim * L, 1).poles()
    assert np.min(np.abs(poles - 1j * w)) < 1e-3 * w
    # the limit scales as 1/tau (T_in(s)/s in tau s is scale-free)
    assert stability_limit(2 * tau)[0] == pytest.approx(lim / 2, rel=1e-6)
    np.testing.assert_allclose(
        ct.frequency_response(youla.inner_loop(tau), [w]).magnitude.ravel() * lim / w,
        1.0,
        rtol=1e-6,
    )


def test_simulated_stability_agrees_with_the_linear_limit(result):
    m = result.metrics
    lim = m["theoretical_max_stable_gain"]
    assert m["max_stable_gain"] < lim < m["min_unstable_gain"]
    assert m["max_stable_gain_fine"] < lim < m["min_unstable_gain_fine"]


def test_scenario_metrics_are_complete_and_consistent(result):
    m = result.metrics
    json.dumps(m)  # JSON-ready
    for key in (
        "runs",
        "max_stable_gain",
        "youla_settling_time_s",
        "ibvs_best_settling_time_s",
        "verdict",
        "equal_effort",
        "equal_settling",
        "noise_runs",
    ):
        assert key in m
    runs = m["runs"]
    assert len(runs) >= 8
    gains = [r["gain"] for r in runs]
    assert gains == sorted(gains)
    for r in runs:
        for key in ("gain", "stable", "overshoot_pct", "settling_time_s", "final_error_m"):
            assert key in r
        if not r["stable"]:
            assert r["settling_time_s"] is None and r["overshoot_pct"] is None
            assert not r["settled"]
    assert runs[0]["stable"] and not runs[-1]["stable"]  # from slow to unstable
    assert m["max_stable_gain"] == max(r["gain"] for r in runs if r["stable"])
    # the best IBVS run is the fastest settled one within the overshoot criterion
    pool = [r for r in runs + m["ibvs_fine_sweep"] if r["stable"] and r["settling_time_s"]]
    ok = [r for r in pool if r["overshoot_pct"] <= m["best_max_overshoot_pct"]]
    assert m["ibvs_best_settling_time_s"] == min(r["settling_time_s"] for r in ok)
    # Youla at zeta_opt: the wn = 10 row of the per-run-wn batch is the same loop
    row = next(r for r in m["youla_wn_sweep"] if r["wn_rad_s"] == scenario.PARAMS["wn_rad_s"])
    assert row["settling_time_s"] == pytest.approx(m["youla_settling_time_s"], rel=1e-9)
    assert m["youla_zeta_opt"] in scenario.PARAMS["zeta_sweep"]
    assert m["youla_overshoot_pct"] <= m["best_max_overshoot_pct"]
    ee = m["equal_effort"]
    assert ee["ibvs_peak_joint_speed_rad_s"] == pytest.approx(
        ee["youla_peak_joint_speed_rad_s"], rel=0.01
    )
    es = m["equal_settling"]
    assert es["ibvs_settling_time_s"] == pytest.approx(es["youla_settling_time_s"], rel=0.01)
    assert m["same_noise_realization"]
    assert all(r["steady_std_m"] is not None for r in m["noise_runs"])
    assert m["mode"] == "continuous" and m["noise_mode"] == "sampled"
    assert isinstance(m["verdict"], str) and len(m["verdict"]) > 40
    assert set(result.figures) == {"", "effort"}


def test_loop_equals_the_recorded_loop_class():
    """The cascade against the deleted IBVSLoop / AveragedIBVSLoop (tests/loops/reference/)."""
    cases = [(20.0, 0.0, 10.0, "current"), (20.0, -10.0, 100.0, "desired")]
    cases += [(-30.0, 5.0, 40.0, "mean"), (20.0, 0.0, 190.0, "current")]
    phi, d, gain, choice = (np.array(c) for c in zip(*cases, strict=True))
    design = IBVSDesign(CameraArm(phi * D2R, d * D2R), gain, 1e-4, tuple(choice))
    traj = sim.simulate(ibvs_diagram(design), 2.0, 5e-4, output_dt=1e-2)
    np.testing.assert_array_equal(traj.stable, OLD["ibvs_stable"])
    for key in ("u", "q_R", "joint_speed"):
        ref = OLD[f"ibvs_{key}"]
        scale = np.max(np.abs(ref), axis=1, keepdims=True)
        assert np.max(np.abs(traj.outputs[key] - ref) / scale) < 1e-12, key
    design = IBVSDesign(CameraArm(np.full(3, 20 * D2R), np.zeros(3)), 10.0)
    cam = averaged_ibvs_diagram(design, 100.0, [1, 4, 16], 0.0)
    traj = sim.simulate(cam, 1.0, 5e-4, output_dt=1e-2, seed=np.arange(3))
    for key in ("u", "measured", "joint_speed"):
        ref = OLD[f"avg_ibvs_{key}"]
        scale = np.max(np.abs(ref), axis=1, keepdims=True)
        assert np.max(np.abs(traj.outputs[key] - ref) / scale) < 1e-12, key


FRAMES, SIGMA = np.array([1, 4, 1, 4]), np.r_[1e-6, 1e-6, 0, 0]


def _noisy_ibvs(seed):
    design = IBVSDesign(CameraArm(np.full(4, 20 * D2R), np.zeros(4)), 10.0)
    cam = averaged_ibvs_diagram(design, 100.0, FRAMES, SIGMA)
    return sim.simulate(cam, 0.3, 5e-4, output_dt=1e-3, seed=seed)


def test_noisy_loop_is_deterministic_with_its_seed_and_shares_the_youla_noise():
    seeds = np.array([7, 8, 9, 10])
    a, b, c = _noisy_ibvs(seeds), _noisy_ibvs(seeds), _noisy_ibvs(seeds + 10)
    np.testing.assert_array_equal(a.outputs["u"], b.outputs["u"])
    assert not np.array_equal(a.outputs["u"], c.outputs["u"])
    # the same seeds give the Youla camera the same noise on every frame
    ml = ModelLinearizationDesign(CameraArm(np.full(4, 20 * D2R), np.zeros(4)), 10.0, 0.8)
    cam = averaged_model_linearization_diagram(ml, 100.0, FRAMES, SIGMA)
    y = sim.simulate(cam, 0.3, 5e-4, output_dt=1e-3, seed=seeds)
    frames = np.arange(0, a.t.size, 10)  # one sample per camera frame (M = 1 run)
    err_i = a.outputs["measured"][0, frames] - a.outputs["u"][0, frames]
    err_y = y.outputs["measured"][0, frames] - y.outputs["u"][0, frames]
    assert np.all(np.abs(err_i) > 0)
    np.testing.assert_allclose(err_i, err_y, rtol=1e-9, atol=1e-18)
    # noise-free twins see no noise
    assert np.all(a.outputs["measured"][2, frames] == a.outputs["u"][2, frames])


def test_scenario_is_deterministic_in_its_noise(result):
    p = dict(scenario.PARAMS)
    again = scenario._noise(
        p,
        result.metrics["youla_zeta_opt"],
        {"ibvs_equal_settling": result.metrics["equal_settling"]["ibvs_gain"]},
    )
    first = {
        (r["label"], r["frames"]): r["steady_std_m"]
        for r in result.metrics["noise_runs"]
        if r["label"] in ("youla_zeta_opt", "ibvs_equal_settling")
    }
    for r in again["runs"]:
        assert r["steady_std_m"] == first[(r["label"], r["frames"])]
