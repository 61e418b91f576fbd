"""Kinematic calibration: identifiability, accuracy against the noise, determinism.

Acceptance criterion, derived rather than tuned. With white noise sigma per axis,
p identified parameters and N measured poses (3N scalar measurements), the linear
least-squares estimate has covariance sigma^2 (J^T J)^-1, so the expected squared
3-D error of the corrected model at a fresh pose is
sigma^2 tr(J_new (J^T J)^-1 J_new^T), on average about sigma^2 p / N: RMS ~ sigma
sqrt(p / N) = 0.58 sigma for p = 20, N = 60. ``predicted_rms_m`` computes that exact
figure; the held-out RMS of one fit is one draw of a quadratic form with ~p degrees
of freedom, relative spread ~ 1 / sqrt(2 p) = 16 %, so we ask for 0.5x..2x of the
prediction (over 4 standard deviations) and, as a plain bound, for no more than the
3-D RMS of one measurement's own noise, sqrt(3) sigma.
"""

import numpy as np
import pytest

from servocell.errors import InputError
from servocell.robots import calibration as cal
from servocell.robots import irb4600
from servocell.scenarios import get

NOISE = 1e-4
NOMINAL = irb4600()


def _case(seed, poses=60):
    rng = np.random.default_rng(seed)
    true = cal.perturbed(NOMINAL, rng)
    q = cal.random_configurations(NOMINAL, poses, rng)
    q_val = cal.random_configurations(NOMINAL, 100, rng)
    return true, q, q_val, cal.measure(true, q, NOISE, rng)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_calibration_reaches_the_noise_level(seed):
    true, q, q_val, measured = _case(seed)
    res = cal.calibrate(NOMINAL, q, measured)
    before = cal.rms_position_error(NOMINAL, true, q_val)
    after = cal.rms_position_error(res.robot, true, q_val)
    predicted = res.predicted_rms_m(q_val, NOISE)
    assert res.success
    assert before > 20 * after
    assert after <= np.sqrt(3.0) * NOISE
    assert 0.5 * predicted <= after <= 2.0 * predicted
    # the fit residual is the noise: 3-D RMS sqrt(3) sigma, less the p fitted dof
    dof = 1.0 - res.identifiability.rank / (3 * len(q))
    assert res.residual_rms_m == pytest.approx(np.sqrt(3.0 * dof) * NOISE, rel=0.25)


def test_identified_errors_match_the_true_ones_within_their_std():
    true, q, _, measured = _case(4)
    res = cal.calibrate(NOMINAL, q, measured)
    std = res.parameter_std(NOISE)
    for name in ("a2", "alpha2", "offset2", "beta2", "d4", "offset1", "a6", "d6"):
        err = res.error(name) - cal.parameter_table(true).flat[cal.parameter_names(6).index(name)]
        err += cal.parameter_table(NOMINAL).flat[cal.parameter_names(6).index(name)]
        assert abs(err) < 5 * std[name], name


def test_identifiability_of_the_irb4600_from_positions():
    q = cal.random_configurations(NOMINAL, 60, 0)
    J, names = cal.identification_jacobian(NOMINAL, q)
    assert "d2" not in names and "beta2" in names  # Hayati on the parallel pair 2-3
    rep = cal.identifiability(J, names)
    assert rep.rank == 20
    assert set(rep.unidentifiable) == {"alpha5", "offset5", "alpha6", "offset6"}
    assert rep.condition_number < 100
    # plain DH: d2 and d3 are the same column, and nothing can tilt axis 3 about y2
    Jp, names_p = cal.identification_jacobian(NOMINAL, q, hayati=False)
    rep_p = cal.identifiability(Jp, names_p)
    assert rep_p.rank == 19 and "d3" in rep_p.unidentifiable
    assert cal.parallel_links(NOMINAL) == (1,)


def test_plain_dh_cannot_follow_a_tilted_axis_3():
    true, q, q_val, measured = _case(5)
    hay = cal.rms_position_error(cal.calibrate(NOMINAL, q, measured).robot, true, q_val)
    plain = cal.rms_position_error(
        cal.calibrate(NOMINAL, q, measured, hayati=False).robot, true, q_val
    )
    assert plain > 5 * hay


def test_noise_free_data_recover_the_true_positions():
    rng = np.random.default_rng(6)
    true = cal.perturbed(NOMINAL, rng)
    q = cal.random_configurations(NOMINAL, 40, rng)
    res = cal.calibrate(NOMINAL, q, cal.tool_positions(true, q))
    q_val = cal.random_configurations(NOMINAL, 50, rng)
    # only the first-order equivalence of d2 into d3 is left (~mm x mrad)
    assert cal.rms_position_error(res.robot, true, q_val) < 2e-6


def test_corrected_robot_has_beta_and_numeric_ik():
    _, q, _, measured = _case(7)
    robot = cal.calibrate(NOMINAL, q, measured).robot
    assert robot.beta[1] != 0.0
    q0 = np.deg2rad([30.0, 60.0, -45.0, 15.0, 45.0, 90.0])
    S = robot.ikine(robot.fkine(q0), q_ref=NOMINAL.ikine(robot.fkine(q0), q_ref=q0)[0])
    np.testing.assert_allclose(robot.fkine(S[0]), robot.fkine(q0), atol=1e-9)


@pytest.fixture(scope="module")
def scenario_metrics():
    return get("robot-calibration")().metrics


def test_scenario_metrics(scenario_metrics):
    m = scenario_metrics
    for key in (
        "rms_error_before_m",
        "rms_error_after_m",
        "measurement_noise_m",
        "seed",
        "poses",
        "jacobian_rank",
        "condition_number",
        "parameters",
    ):
        assert key in m
    assert m["poses"] >= 50
    assert m["rms_error_after_m"] <= np.sqrt(3.0) * m["measurement_noise_m"]
    assert m["rms_error_before_m"] > 20 * m["rms_error_after_m"]
    rows = {(r["joint"], r["parameter"]): r for r in m["parameters"]}
    assert {"true", "identified"} <= set(rows[(2, "beta")])
    assert not rows[(2, "d")]["identifiable"]  # fixed by Hayati


def test_scenario_is_deterministic_for_a_seed(scenario_metrics):
    again = get("robot-calibration")(validation_poses=200)
    assert again.metrics == scenario_metrics
    other = get("robot-calibration")(seed=1, validation_poses=20)
    assert other.metrics["rms_error_before_m"] != scenario_metrics["rms_error_before_m"]
    assert other.metrics["seed"] == 1


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda: cal.calibrate(NOMINAL, np.zeros((5, 6)), np.zeros((4, 3))), "measured"),
        (lambda: cal.calibrate(NOMINAL, np.zeros((5, 5)), np.zeros((5, 3))), "q"),
        (lambda: cal.calibrate(NOMINAL, np.zeros((3, 6)), np.zeros((3, 3))), "q"),
        (lambda: cal.random_configurations(NOMINAL, 0, 1), "count"),
        (lambda: cal.random_configurations(NOMINAL, 5, "x"), "seed"),
        (lambda: cal.measure(NOMINAL, np.zeros((2, 6)), -1.0, 1), "noise_std"),
        (lambda: cal.perturbed(NOMINAL, 1, length_std=-1.0), "length_std"),
        (lambda: cal.identifiability(np.zeros((6, 2)), ["a"]), "J"),
    ],
)
def test_bad_inputs_name_the_argument(call, field):
    with pytest.raises(InputError) as err:
        call()
    assert err.value.field == field


def test_the_jacobian_is_tool_positions_central_differences_bit_for_bit():
    # the chain up to the moved link and the other links are formed once: the same
    # factors in the same order as tool_positions, so the same numbers exactly
    true = cal.perturbed(NOMINAL, 5)  # Hayati betas on the parallel links too
    q = cal.random_configurations(NOMINAL, 9, 6)
    tp, P, h = (0.01, -0.02, 0.15), cal.parameter_table(true), 1e-7
    idx = list(range(P.size))
    want = []
    for k in idx:
        Pp, Pm = P.copy(), P.copy()
        Pp.flat[k] += h
        Pm.flat[k] -= h
        d = cal.tool_positions(true, q, tp, Pp) - cal.tool_positions(true, q, tp, Pm)
        want.append(d.ravel() / (2 * h))
    assert cal._jacobian(true, q, tp, P, idx, h).tobytes() == np.column_stack(want).tobytes()
