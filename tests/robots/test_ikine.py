"""Inverse kinematics: round trips, limits, 2 pi copies, singular wrist, errors."""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from servocell.errors import InputError, UnreachablePoseError
from servocell.robots import analytic_geometry, ikine_analytic, ikine_numeric, irb4600
from servocell.transforms import rotz

Q_R = np.deg2rad([30.0, 60.0, -45.0, 15.0, 45.0, 90.0])
ROBOT = irb4600()
LIM = ROBOT.qlim


def _pose_errors(robot, S, T):
    F = robot.fkine(S)
    dp = np.linalg.norm(F[:, :3, 3] - T[:3, 3], axis=1)
    # ||R_a - R_b||_F = 2 sqrt(2) sin(angle / 2): exact to rounding at small angles,
    # where an arccos of the trace (transforms.rotation_angle) only resolves ~1e-8 rad
    dr = np.linalg.norm(F[:, :3, :3] - T[:3, :3], axis=(1, 2)) / np.sqrt(2.0)
    return dp, dr


def _check_round_trip(robot, q):
    T = robot.fkine(q)
    S = robot.ikine(T)
    assert S.ndim == 2 and S.shape[1] == 6 and len(S) >= 1
    dp, dr = _pose_errors(robot, S, T)
    assert dp.max() < 1e-9 and dr.max() < 1e-9
    assert np.all(robot.within_limits(S))
    assert np.min(np.max(np.abs(S - q), axis=1)) < 1e-9  # the start is among them
    # distinct solutions
    diff = np.max(np.abs(S[:, None] - S[None]), axis=2) + np.eye(len(S))
    assert diff.min() > 1e-9
    return S


def test_q_r_is_among_the_solutions():
    S = _check_round_trip(ROBOT, Q_R)
    # q4 and q6 span +-400 deg: every wrist solution shows its 2 pi copies too
    assert len(S) == 20
    best = S[np.argmin(np.max(np.abs(S - Q_R), axis=1))]
    np.testing.assert_allclose(best, Q_R, atol=1e-12)


@settings(max_examples=300, deadline=None)
@given(st.tuples(*(st.floats(float(lo), float(hi), allow_nan=False) for lo, hi in LIM)))
def test_round_trip_random_configurations(q):
    q = np.array(q)
    # at |sin q5| -> 0 q4 alone is undefined (tested separately)
    assume(abs(np.sin(q[4])) > 1e-4)
    # with the wrist centre on axis 1 q1 alone is undefined (tested separately)
    assume(_wrist_centre_radius(ROBOT, q) > 1e-6)
    _check_round_trip(ROBOT, q)


def _wrist_centre_radius(robot, q) -> float:
    """Distance of the wrist centre from the joint-1 axis, m."""
    T = robot.fkine(q)
    w = T[:3, 3] - robot.links[5].d * T[:3, 2]
    return float(np.hypot(w[0], w[1]))


def test_the_shoulder_singularity_gives_poses_that_reproduce_it():
    # q2 = 0, q3 = -pi/2 puts the wrist centre on axis 1 (found by the random round
    # trip): q1 trades off against q4 and q6, so the start need not be among the
    # solutions, but every solution reaches the pose, within the limits
    q = np.array([1.0, 0.0, -np.pi / 2, 0.0, 1.0, 0.0])
    assert _wrist_centre_radius(ROBOT, q) < 1e-12
    T = ROBOT.fkine(q)
    S = ROBOT.ikine(T)
    assert len(S) >= 1
    dp, dr = _pose_errors(ROBOT, S, T)
    assert dp.max() < 1e-9 and dr.max() < 1e-9
    assert np.all(ROBOT.within_limits(S))


def test_round_trip_seeded_batch_with_a_base():
    base = np.eye(4)
    base[:3, :3] = rotz(-0.7)
    base[:3, 3] = [2.0, 0.5, 0.2]
    robot = irb4600(base)
    qs = np.random.default_rng(11).uniform(LIM[:, 0], LIM[:, 1], (200, 6))
    counts = [len(_check_round_trip(robot, q)) for q in qs]
    assert min(counts) >= 1


def test_solutions_sorted_by_distance_to_q_ref():
    q = np.deg2rad([-20.0, 30.0, 10.0, 200.0, -60.0, -300.0])
    S = ROBOT.ikine(ROBOT.fkine(q), q_ref=q)
    np.testing.assert_allclose(S[0], q, atol=1e-10)
    dist = np.linalg.norm(S - q, axis=1)
    assert np.all(np.diff(dist) >= 0)


@pytest.mark.parametrize("q4_ref", [0.0, 1.0, -5.0])
def test_singular_wrist_holds_q4_and_reproduces_the_pose(q4_ref):
    q = np.deg2rad([15.0, 20.0, -30.0, 70.0, 0.0, 40.0])
    T = ROBOT.fkine(q)
    ref = q.copy()
    ref[3] = q4_ref
    S = ROBOT.ikine(T, q_ref=ref)
    assert np.all(np.isfinite(S))
    dp, dr = _pose_errors(ROBOT, S, T)
    assert dp.max() < 1e-9 and dr.max() < 1e-9
    assert np.all(ROBOT.within_limits(S))
    flat = S[np.abs(np.sin(S[:, 4])) < 1e-9]
    assert len(flat) and np.all(flat[:, 3] == q4_ref)
    # q4 + q6 is what the pose fixes, up to turns
    assert np.allclose(np.cos(flat[:, 3] + flat[:, 5]), np.cos(q[3] + q[5]), atol=1e-9)


def test_singular_wrist_without_reference_uses_q4_zero():
    T = ROBOT.fkine(np.deg2rad([0.0, 10.0, 5.0, 30.0, 0.0, 0.0]))
    S = ROBOT.ikine(T)
    flat = S[np.abs(np.sin(S[:, 4])) < 1e-9]
    assert len(flat) and np.all(flat[:, 3] == 0.0)
    assert _pose_errors(ROBOT, S, T)[0].max() < 1e-9


def test_unreachable_pose_raises():
    T = np.eye(4)
    T[:3, 3] = [3.0, 0.0, 1.0]
    with pytest.raises(UnreachablePoseError, match="out of reach"):
        ROBOT.ikine(T)


def test_pose_whose_solutions_all_break_limits_raises():
    q = np.deg2rad([-106.8, -85.6, 90.1, 0.0, -5.3, 173.1])  # q3 beyond +75 deg
    with pytest.raises(UnreachablePoseError, match="joint limit"):
        ROBOT.ikine(ROBOT.fkine(q))


def test_non_rigid_pose_is_rejected():
    with pytest.raises(InputError) as err:
        ROBOT.ikine(2.0 * np.eye(4))
    assert err.value.field == "T"
    with pytest.raises(InputError) as err:
        ROBOT.ikine(np.eye(3))
    assert err.value.field == "T"
    with pytest.raises(InputError) as err:
        ROBOT.ikine(ROBOT.fkine(Q_R), q_ref=np.zeros(3))
    assert err.value.field == "q_ref"


def test_numerical_ik_for_a_non_analytic_robot():
    # perturb alpha2: axes 2 and 3 no longer parallel, the analytic pattern breaks
    table = ROBOT.dh_array()
    table[1, 2] += 1e-3
    bent = ROBOT.with_dh(table)
    assert analytic_geometry(bent) is not None
    with pytest.raises(InputError):
        ikine_analytic(bent, bent.fkine(Q_R))
    # several starts (issue 16): every solution found maps back, nearest q_ref first
    S = bent.ikine(bent.fkine(Q_R), q_ref=Q_R + 0.05)
    assert S.ndim == 2 and S.shape[1] == 6 and len(S) >= 1
    F = bent.fkine(S)
    np.testing.assert_allclose(F, np.broadcast_to(bent.fkine(Q_R), F.shape), atol=1e-9)
    np.testing.assert_allclose(S[0], Q_R, atol=1e-6)
    with pytest.raises(UnreachablePoseError):
        T = np.eye(4)
        T[:3, 3] = [3.0, 0.0, 1.0]
        ikine_numeric(bent, T, Q_R, max_iter=30)
