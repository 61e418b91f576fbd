"""Forward kinematics, Eq. 6, Jacobian and joint limits of the DH model."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from servocell.errors import InputError
from servocell.robots import DHLink, DHRobot, dh_transform, irb4600
from servocell.robots.models.irb4600 import DH_TABLE
from servocell.transforms import rotz

Q_R = np.deg2rad([30.0, 60.0, -45.0, 15.0, 45.0, 90.0])
LIM = irb4600().qlim


def _q_strategy():
    return st.tuples(*(st.floats(float(lo), float(hi), allow_nan=False) for lo, hi in LIM)).map(
        np.array
    )


def test_fk_at_q_r_matches_the_paper():
    T = irb4600().fkine(Q_R)
    np.testing.assert_allclose(T[:3, 3], [1.7157, 1.0191, 0.7518], atol=1e-4)
    # the paper prints n, s, a (the columns of R) as the rows of its matrix
    printed = np.array([[-0.425, 0.87, 0.25], [0.8361, 0.2714, 0.4767], [0.3469, 0.4116, -0.8428]])
    np.testing.assert_allclose(T[:3, :3].T, printed, atol=1e-3)


def test_fk_at_zero_and_base_placement():
    np.testing.assert_allclose(irb4600().fkine(np.zeros(6))[:3, 3], [1.27, 0, 1.57], atol=1e-12)
    base = np.eye(4)
    base[:3, :3] = rotz(0.3)
    base[:3, 3] = [1.0, -2.0, 0.5]
    np.testing.assert_allclose(irb4600(base).fkine(Q_R), base @ irb4600().fkine(Q_R), atol=1e-14)


def test_fk_is_batched():
    q = np.random.default_rng(3).uniform(LIM[:, 0], LIM[:, 1], (4, 5, 6))
    T = irb4600().fkine(q)
    assert T.shape == (4, 5, 4, 4)
    np.testing.assert_allclose(T[2, 3], irb4600().fkine(q[2, 3]), atol=1e-15)
    assert irb4600().jacobian(q).shape == (4, 5, 6, 6)


def test_eq6_inverse_transform():
    r = irb4600()
    T, Tinv = r.fkine(Q_R), r.fkine_inverse(Q_R)
    np.testing.assert_allclose(Tinv @ T, np.eye(4), atol=1e-14)
    np.testing.assert_allclose(Tinv, np.linalg.inv(T), atol=1e-13)


def test_joint_axes_match_the_ros_i_xacro():
    """Axes at q = 0 as in irb4600_60_205_macro.xacro: z, y, y, x, y, x."""
    frames = irb4600().fkine_all(np.zeros(6))
    axes = frames[:6, :3, 2]
    want = np.array([[0, 0, 1], [0, 1, 0], [0, 1, 0], [1, 0, 0], [0, 1, 0], [1, 0, 0]])
    np.testing.assert_allclose(axes, want, atol=1e-12)
    # a positive q2 leans forward, a positive q3 tilts the forearm down (ABB and xacro)
    up = irb4600().fkine(np.array([0, 0.2, 0, 0, 0, 0]))[:3, 3]
    down = irb4600().fkine(np.array([0, 0, 0.2, 0, 0, 0]))[:3, 3]
    assert up[0] > 1.27 and down[2] < 1.57
    lims = {row[4:] for row in DH_TABLE}
    assert (-90.0, 150.0) in lims and (-180.0, 75.0) in lims and (-125.0, 120.0) in lims


@settings(max_examples=40, deadline=None)
@given(_q_strategy())
def test_jacobian_matches_finite_differences(q):
    r = irb4600()
    J = r.jacobian(q)
    h = 1e-6
    T0 = r.fkine(q)
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = h
        Tp, Tm = r.fkine(q + dq), r.fkine(q - dq)
        v = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        dR = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h) @ T0[:3, :3].T  # skew(omega)
        w = np.array([dR[2, 1], dR[0, 2], dR[1, 0]])
        np.testing.assert_allclose(J[:3, i], v, atol=1e-8)
        np.testing.assert_allclose(J[3:, i], w, atol=1e-8)


def test_jacobian_with_a_tool_and_base():
    tool = np.eye(4)
    tool[:3, 3] = [0.05, 0.0, 0.2]
    base = np.eye(4)
    base[:3, :3] = rotz(1.0)
    r = DHRobot(irb4600().links, base=base, tool=tool)
    h = 1e-6
    J = r.jacobian(Q_R)
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = h
        v = (r.fkine(Q_R + dq)[:3, 3] - r.fkine(Q_R - dq)[:3, 3]) / (2 * h)
        np.testing.assert_allclose(J[:3, i], v, atol=1e-8)


def test_limits_checks():
    r = irb4600()
    assert r.within_limits(Q_R)
    q = Q_R.copy()
    q[2] = np.deg2rad(80.0)
    assert not r.within_limits(q)
    np.testing.assert_array_equal(r.within_limits(np.stack([Q_R, q])), [True, False])
    with pytest.raises(InputError, match="joint 3"):
        r.check_limits(q)
    r.check_limits(Q_R)


def test_hayati_beta_is_a_final_y_rotation():
    T = dh_transform(0.3, 0.1, 0.5, 0.2, beta=0.05)
    c, s = np.cos(0.05), np.sin(0.05)
    Ry = np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1]])
    np.testing.assert_allclose(T, dh_transform(0.3, 0.1, 0.5, 0.2) @ Ry, atol=1e-15)
    r = irb4600()
    links = list(r.links)
    lk = links[1]
    links[1] = DHLink(lk.d, lk.a, lk.alpha, lk.offset, lk.qlim, beta=0.01)
    rb = r.with_links(links)
    assert rb.beta[1] == 0.01 and rb.with_dh(rb.dh_array()).beta[1] == 0.01
    assert not np.allclose(rb.fkine(Q_R), r.fkine(Q_R))


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda r: r.fkine(np.zeros(5)), "q"),
        (lambda r: r.fkine([0, 0, np.nan, 0, 0, 0]), "q"),
        (lambda r: r.jacobian(np.zeros((2, 7))), "q"),
        (lambda r: r.fkine_inverse(np.zeros((2, 6))), "q"),
        (lambda r: irb4600(base=np.eye(3)), "base"),
        (lambda r: r.with_links(r.links[:5]), "links"),
    ],
)
def test_bad_inputs_name_the_argument(call, field):
    with pytest.raises(InputError) as err:
        call(irb4600())
    assert err.value.field == field
