"""The built-in UR5: FK, Jacobian and dynamics against roboticstoolbox; closed-form IK."""

import json
from pathlib import Path

import numpy as np
import pytest

from servocell.errors import InputError, UnreachablePoseError
from servocell.robots import ikine_all, ikine_multistart, irb4600, ur5
from servocell.robots.dynamics import Actuator, DynamicParams, Dynamics, LinkInertia
from servocell.robots.ikine_ur import ikine_ur
from servocell.robots.models.ur5 import ur5_dynamic_params, ur5_dynamics

REF = json.loads(
    (Path(__file__).parent / "reference" / "ur5_rtb_reference.json").read_text(encoding="utf-8")
)
ROBOT = ur5()


def test_fkine_matches_roboticstoolbox():
    q = np.array(REF["q"])
    np.testing.assert_allclose(ROBOT.fkine(q), np.array(REF["fkine"]), rtol=0, atol=1e-12)


def test_jacobian_matches_roboticstoolbox():
    q = np.array(REF["q"])
    np.testing.assert_allclose(ROBOT.jacobian(q), np.array(REF["jacob0"]), rtol=0, atol=1e-12)


@pytest.fixture(scope="module")
def rtb_dynamics():
    """Our Pinocchio dynamics with the reference's masses, coms and inertias, bare drives."""
    links = tuple(
        LinkInertia(m, c, inertia)
        for m, c, inertia in zip(REF["mass_kg"], REF["com_m"], REF["inertia_kg_m2"], strict=True)
    )
    params = DynamicParams(links, tuple(Actuator(1.0) for _ in links), REF["gravity_m_s2"])
    return Dynamics(ROBOT, params)


def test_dynamics_match_roboticstoolbox_newton_euler(rtb_dynamics):
    dyn = rtb_dynamics
    for k, q in enumerate(np.array(REF["q"])):
        np.testing.assert_allclose(dyn.M(q), REF["inertia_matrix"][k], rtol=0, atol=1e-10)
        np.testing.assert_allclose(dyn.gravity(q), REF["gravload"][k], rtol=0, atol=1e-10)
        qd, qdd = np.array(REF["qd"][k]), np.array(REF["qdd"][k])
        np.testing.assert_allclose(dyn.inverse(q, qd, qdd), REF["rne"][k], rtol=0, atol=1e-10)


def test_published_masses_and_model_parameters():
    p = ur5_dynamic_params()
    # UR's published masses and centres of mass are the ones in the model
    assert [lk.mass for lk in p.links] == REF["mass_kg"]
    np.testing.assert_array_equal([lk.com for lk in p.links], REF["com_m"])
    np.testing.assert_allclose(np.rad2deg(p.rated_speed), 180.0)
    loaded = ur5_dynamic_params(payload_kg=5.0)
    assert loaded.total_mass == pytest.approx(p.total_mass + 5.0)
    # q = 0: the arm stretched along -x, the flange at (a2 + a3, -(d4 + d6), d1 - d5)
    np.testing.assert_allclose(
        ROBOT.fkine(np.zeros(6))[:3, 3], [-0.81725, -0.19145, 0.089159 - 0.09465], atol=1e-15
    )
    # holding the stretched arm: shoulder torque = sum of m g x-lever (independent sum)
    dyn = ur5_dynamics()
    frames = ROBOT.fkine_all(np.zeros(6))
    lever = sum(
        m * (frames[i + 1][:3, :3] @ c + frames[i + 1][:3, 3])[0]
        for i, (m, c) in enumerate(zip(REF["mass_kg"], REF["com_m"], strict=True))
        if i >= 1
    )
    # joint 2 turns about z1 = (0, -1, 0) through the origin's x = 0: gravity's moment
    # z1 . sum(r x m g) = -g sum(m x), which the holding torque cancels: +g sum(m x)
    assert dyn.gravity(np.zeros(6))[1] == pytest.approx(9.81 * lever, rel=1e-12)


def _wrapped_distance(A, B):
    """Max joint difference modulo 2 pi between each row of A and each row of B."""
    d = np.angle(np.exp(1j * (A[:, None, :] - B[None, :, :])))
    return np.max(np.abs(d), axis=2)


@pytest.mark.parametrize("seed", range(4))
def test_every_ik_solution_maps_back_and_the_set_is_complete(seed):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, 6)
    T = ROBOT.fkine(q)
    S = ikine_ur(ROBOT, T, all_turns=False)
    assert 1 <= len(S) <= 8
    F = ROBOT.fkine(S)
    np.testing.assert_allclose(F, np.broadcast_to(T, F.shape), rtol=0, atol=1e-9)
    assert _wrapped_distance(q[None], S).min() < 1e-9  # the generating q is one of them
    # completeness: a numeric search from many starts finds nothing the closed form lacks
    N = ikine_multistart(ROBOT, T, starts=40, seed=seed)
    assert np.all(_wrapped_distance(N, S).min(axis=1) < 1e-6)


def test_generic_pose_has_eight_solutions_and_their_turns():
    q = np.deg2rad([20.0, -70.0, 80.0, -60.0, 50.0, 30.0])
    T = ROBOT.fkine(q)
    S8 = ikine_ur(ROBOT, T, all_turns=False)
    assert len(S8) == 8
    assert _wrapped_distance(S8, S8)[~np.eye(8, dtype=bool)].min() > 1e-3  # distinct
    # +-360 deg on every joint: each configuration has 2 copies per joint inside the limits
    S = ROBOT.ikine(T, q_ref=q)
    assert len(S) == 8 * 2**6
    np.testing.assert_allclose(S[0], q, atol=1e-9)  # nearest q_ref first
    assert np.all(ROBOT.within_limits(S))
    F = ROBOT.fkine(S)
    np.testing.assert_allclose(F, np.broadcast_to(T, F.shape), rtol=0, atol=1e-9)


def test_singular_wrist_holds_q6():
    q = np.deg2rad([10.0, -80.0, 70.0, 20.0, 0.0, 40.0])
    T = ROBOT.fkine(q)
    ref = q.copy()
    S = ikine_ur(ROBOT, T, q_ref=ref, all_turns=False)
    F = ROBOT.fkine(S)
    np.testing.assert_allclose(F, np.broadcast_to(T, F.shape), rtol=0, atol=1e-9)
    singular = np.abs(np.sin(S[:, 4])) < 1e-8
    assert singular.any()
    np.testing.assert_allclose(S[singular, 5], ref[5], atol=1e-12)


def test_ik_refusals():
    with pytest.raises(UnreachablePoseError, match="out of reach"):
        T = np.eye(4)
        T[:3, 3] = [2.0, 0.0, 0.3]
        ikine_ur(ROBOT, T)
    with pytest.raises(InputError, match=r"^robot: expected a UR-type arm"):
        ikine_ur(irb4600(), np.eye(4))
    with pytest.raises(InputError, match=r"^T: "):
        ikine_ur(ROBOT, 2 * np.eye(4))


def test_ikine_all_says_how_it_solved():
    q = np.deg2rad([20.0, -70.0, 80.0, -60.0, 50.0, 30.0])
    res = ikine_all(ROBOT, ROBOT.fkine(q))
    assert res.method == "analytic-ur" and res.complete and len(res) == 512
    irb = irb4600()
    qi = np.deg2rad([30.0, 60.0, -45.0, 15.0, 45.0, 90.0])
    res = ikine_all(irb, irb.fkine(qi))
    assert res.method == "analytic-spherical-wrist" and res.complete
    table = ROBOT.dh_array()
    table[1, 2] += 0.01  # axes 2 and 3 no longer parallel: neither closed form applies
    bent = ROBOT.with_dh(table)
    res = ikine_all(bent, bent.fkine(q), q_ref=q + 0.05)
    assert res.method == "numeric-multistart" and not res.complete and res.starts == 24
    F = bent.fkine(res.q)
    np.testing.assert_allclose(F, np.broadcast_to(bent.fkine(q), F.shape), atol=1e-9)


def test_dynamics_functions_of_the_built_in_models():
    """Both ``*_dynamics`` come from ``build.model_dynamics``: payload, base, own params."""
    import pickle

    from servocell.robots.models.irb4600 import irb4600_dynamic_params, irb4600_dynamics

    base = np.eye(4)
    base[:3, 3] = [0.5, -0.2, 0.1]
    for fn, kin, params in (
        (ur5_dynamics, ur5, ur5_dynamic_params),
        (irb4600_dynamics, irb4600, irb4600_dynamic_params),
    ):
        assert fn.__name__ == f"{kin.__name__}_dynamics" and "payload_kg" in fn.__doc__
        assert pickle.loads(pickle.dumps(fn)) is fn  # workers receive it by reference
        q = np.linspace(-0.5, 0.5, 6)
        dyn = fn(2.0, base=base)
        np.testing.assert_array_equal(dyn.robot.fkine(q), kin(base).fkine(q))
        # the model's own parameters with the payload, which changes the gravity torque
        ref = Dynamics(kin(base), params(2.0)).gravity(q)
        np.testing.assert_array_equal(dyn.gravity(q), ref)
        assert not np.allclose(dyn.gravity(q), fn(base=base).gravity(q))
        own = params(7.0)
        np.testing.assert_array_equal(
            fn(2.0, params=own).gravity(q), Dynamics(kin(), own).gravity(q)
        )
