"""Tests of the Youla design against references independent of its algebra.

References: python-control's own loop algebra (``feedback``, ``poles``,
``step_response``, ``stability_margins``), polynomials written out by hand,
frequency responses evaluated point by point, and finite differences.

A root of multiplicity m is only determined to about eps**(1/m) by its
polynomial's coefficients (6e-6 relative for the triple pole of Eq. 32), so
multiple poles are compared through their characteristic polynomial and their
mean, which are well conditioned, and individually with that looser bound.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from servocell.control import youla
from servocell.errors import DesignError, InputError

s = ct.tf("s")
TAU = 0.01  # the paper's inner loop: "bandwidth 100 rad/s" = 1/tau


def _num_den(sys):
    return np.asarray(sys.num[0][0], float), np.asarray(sys.den[0][0], float)


def _freq(sys, w):
    n, d = _num_den(sys)
    return np.polyval(n, 1j * w) / np.polyval(d, 1j * w)


def _closed_loop(G, P):
    """G P/(1 + G P) from python-control, no cancellation."""
    return ct.feedback(G * P, 1)


def _monic(p):
    p = np.trim_zeros(np.asarray(p, float), "f")
    return p / p[0]


def _assert_same_poles(sys, expected, rtol=1e-6):
    """Poles of ``sys`` equal the multiset ``expected``.

    Characteristic polynomials are compared coefficient by coefficient
    (relative to the expected coefficient sizes), then each pole is matched to
    its nearest expected pole within ``rtol * eps**(1/m - 1)``-style slack for
    multiple poles (the conditioning of a root of multiplicity m).
    """
    expected = np.asarray(expected, complex)
    got = np.asarray(sys.poles(), complex)
    assert got.size == expected.size
    want_poly = np.real(np.poly(expected))
    got_poly = _monic(_num_den(sys)[1])
    size = np.abs(np.poly(-np.abs(expected)))  # coefficient magnitudes of the cancelling sums
    np.testing.assert_array_less(np.abs(got_poly - want_poly), 1e-9 * size + 1e-300)
    remaining = list(expected)
    for p in got:
        i = int(np.argmin([abs(p - q) for q in remaining]))
        q = remaining.pop(i)
        mult = int(np.sum(np.abs(expected - q) <= 1e-9 * max(abs(q), 1.0)))
        tol = rtol if mult == 1 else max(rtol, 10 * np.finfo(float).eps ** (1 / mult))
        assert abs(p - q) <= tol * max(abs(q), 1.0), (p, q, mult)


def _designs():
    """(label, plant, T) triples covering every plant class the module handles."""
    c1 = youla.tool_linearization_gain(2.8e-3, 1.0, 0.135, math.radians(5.0))
    return [
        ("joint", youla.double_integrator(), youla.t_double_integrator(TAU)),
        ("outer-fl", youla.double_integrator(), youla.t_double_integrator(0.1)),
        (
            "outer-ml",
            youla.camera_linearized_plant(c1, TAU),
            youla.t_second_order(10.0, 0.7),
        ),
        ("unstable", 1 / (s - 1), (5 * s + 4) / (s + 2) ** 2),
        ("nmp", (1 - s) / (s + 1) ** 2, (1 - s) * (2 * s + 1) / (s + 1) ** 3),
        ("oscillator", 1 / (s**2 + 4), youla_oscillator_T()),
    ]


def youla_oscillator_T():
    """T for P = 1/(s^2 + 4): T(2j) = 1 and T(0) = 1, poles at -2 (four).

    T = (a s^3 + b s^2 + c s + 16)/(s + 2)^4 with S's numerator divisible by
    s (s^2 + 4): (s + 2)^4 - N_T = s^4 + (8 - a) s^3 + (24 - b) s^2 + (32 - c) s
    = s (s^2 + 4)(s + k) gives k = 8 - a, 4 + k (... ) solved by hand:
    s (s^2 + 4)(s + k) = s^4 + k s^3 + 4 s^2 + 4 k s, so 24 - b = 4, 32 - c = 4 k.
    Take k = 8 (a = 0): b = 20, c = 0.
    """
    return (20 * s**2 + 16) / (s + 2) ** 4


DESIGNS = _designs()
IDS = [d[0] for d in DESIGNS]


# --- the joint-loop design (Eqs. 27-36) ------------------------------------------


def test_joint_loop_pieces_match_hand_derivation():
    d = youla.design(youla.double_integrator(), youla.t_double_integrator(TAU))
    t = TAU
    # Y = s^2 (3 tau s + 1)/(tau s + 1)^3
    ny, dy = _num_den(d.Y)
    np.testing.assert_allclose(ny / dy[0], np.array([3 * t, 1, 0, 0]) / t**3, rtol=1e-12)
    np.testing.assert_allclose(dy / dy[0], [1, 3 / t, 3 / t**2, 1 / t**3], rtol=1e-12)
    # S = s^2 (tau^3 s + 3 tau^2)/(tau s + 1)^3
    ns, ds = _num_den(d.S)
    np.testing.assert_allclose(ns / ds[0], np.array([t**3, 3 * t**2, 0, 0]) / t**3, rtol=1e-12)
    # G = (3 tau s + 1)/(tau^3 s + 3 tau^2): first order, no integrator
    ng, dg = _num_den(d.G)
    assert len(ng) == 2 and len(dg) == 2
    np.testing.assert_allclose(ng / dg[0], np.array([3 * t, 1]) / t**3, rtol=1e-12)
    np.testing.assert_allclose(dg / dg[0], [1, 3 / t], rtol=1e-12)
    g_closed = youla.double_integrator_controller(TAU)
    w = np.logspace(-2, 5, 200)
    np.testing.assert_allclose(_freq(d.G, w), _freq(g_closed, w), rtol=1e-12)
    assert youla.controller(youla.double_integrator(), youla.t_double_integrator(TAU)) is not None


def test_joint_loop_closed_loop_has_the_triple_pole():
    P = youla.double_integrator()
    G = youla.controller(P, youla.t_double_integrator(TAU))
    cl = _closed_loop(G, P)
    _assert_same_poles(cl, [-1 / TAU] * 3)
    assert np.mean(cl.poles()) == pytest.approx(-1 / TAU, rel=1e-12)
    # numerator of the loop is T's: 3 tau s + 1 (up to the common scale)
    n, dd = _num_den(cl)
    np.testing.assert_allclose(n / dd[0], np.array([3 * TAU, 1]) / TAU**3, rtol=1e-12)


def test_printed_eq35_controller_is_an_erratum():
    """Printed G = (3 tau^2 s + 1)/(tau^3 s + 3 tau^2) does not give Eq. 32's T."""
    P = youla.double_integrator()
    t = TAU
    printed = (3 * t**2 * s + 1) / (t**3 * s + 3 * t**2)
    cl = _closed_loop(printed, P)
    # Its characteristic polynomial is tau^3 s^3 + 3 tau^2 s^2 + 3 tau^2 s + 1,
    # stable by Routh only if 9 tau^4 > tau^3, i.e. tau > 1/9 s.
    np.testing.assert_allclose(_monic(_num_den(cl)[1]), [1, 3 / t, 3 / t, 1 / t**3], rtol=1e-12)
    poles = np.sort_complex(cl.poles())
    assert np.max(poles.real) > 4.0  # 4.736 +- 56.65j: unstable at tau = 0.01 s
    np.testing.assert_allclose(poles[0], -309.472, rtol=1e-5)
    assert not np.allclose(poles, -1 / t, rtol=1e-2)
    w = np.logspace(0, 4, 50)
    assert np.max(np.abs(_freq(cl, w) - _freq(youla.t_double_integrator(t), w))) > 0.5
    # Routh boundary: stable just above tau = 1/9, unstable just below.
    for tau, stable in [(0.12, True), (0.1, False)]:
        g = (3 * tau**2 * s + 1) / (tau**3 * s + 3 * tau**2)
        assert bool(np.all(_closed_loop(g, P).poles().real < 0)) is stable
    # The derived controller gives T exactly: (tau s + 1)^3 over 3 tau s + 1.
    derived = youla.double_integrator_controller(t)
    cl_ok = _closed_loop(derived, P)
    np.testing.assert_allclose(
        _monic(_num_den(cl_ok)[1]), [1, 3 / t, 3 / t**2, 1 / t**3], rtol=1e-12
    )
    np.testing.assert_allclose(
        _freq(cl_ok, w), _freq(youla.t_double_integrator(t), w), rtol=1e-10, atol=1e-13
    )


def test_integrator_form_of_g_is_not_the_design():
    """G = (3 tau s + 1)/(tau^2 s (tau s + 3)) (an extra integrator) is not Y/S.

    Its loop has characteristic polynomial tau^3 s^4 + 3 tau^2 s^3 + 3 tau s + 1
    (no s^2 term), which cannot be stable.
    """
    t = TAU
    wrong = (3 * t * s + 1) / (t**2 * s * (t * s + 3))
    cl = _closed_loop(wrong, youla.double_integrator())
    assert len(cl.poles()) == 4
    assert np.max(cl.poles().real) > 0


def test_printed_eq33_and_eq34():
    """Eq. 33 (Y) has the same exponent typo as Eq. 35; Eq. 34 (S) is right."""
    t = TAU
    P = youla.double_integrator()
    T = youla.t_double_integrator(t)
    w = np.logspace(-1, 4, 100)
    y_printed = s**2 * (3 * t**2 * s + 1) / (t * s + 1) ** 3
    assert np.max(np.abs(_freq(y_printed * P, w) - _freq(T, w))) > 0.5
    y_derived = s**2 * (3 * t * s + 1) / (t * s + 1) ** 3
    np.testing.assert_allclose(_freq(y_derived * P, w), _freq(T, w), rtol=1e-10)
    s_printed = s**2 * (t**3 * s + 3 * t**2) / (t * s + 1) ** 3
    np.testing.assert_allclose(_freq(s_printed, w), 1 - _freq(T, w), rtol=1e-9, atol=1e-12)


def test_inner_loop_is_the_closed_joint_loop():
    P = youla.double_integrator()
    G = youla.controller(P, youla.t_double_integrator(TAU))
    w = np.logspace(-1, 5, 200)
    np.testing.assert_allclose(
        _freq(ct.minreal(_closed_loop(G, P), verbose=False), w),
        _freq(youla.inner_loop(TAU), w),
        rtol=1e-9,
        atol=1e-14,
    )


def test_joint_loop_margins():
    """L = G P crosses 0 dB at exactly 1/tau with PM = atan(3) - atan(1/3)."""
    G = youla.double_integrator_controller(TAU)
    gm, pm, sm, _wpc, wgc, _wms = ct.stability_margins(G * youla.double_integrator())
    assert math.isinf(gm)  # phase never reaches -180 deg for w > 0
    assert pm == pytest.approx(math.degrees(math.atan(3) - math.atan(1 / 3)), rel=1e-6)
    assert pm == pytest.approx(53.130, abs=1e-3)
    assert wgc == pytest.approx(1 / TAU, rel=1e-6)
    assert sm == pytest.approx(0.7698, abs=1e-4)


# --- every design: invariants -----------------------------------------------------


@pytest.mark.parametrize(("label", "P", "T"), DESIGNS, ids=IDS)
def test_s_plus_t_is_one(label, P, T):
    d = youla.design(P, T)
    w = np.logspace(-3, 5, 400)
    np.testing.assert_allclose(_freq(d.S, w) + _freq(d.T, w), 1.0, rtol=0, atol=1e-12)
    # and as polynomials: N_S + N_T = D_T
    ns, ds = _num_den(d.S)
    nt, dt = _num_den(d.T)
    np.testing.assert_allclose(ds, dt, rtol=0, atol=0)
    np.testing.assert_allclose(np.polyadd(ns, nt), dt, rtol=1e-12, atol=1e-12 * np.max(np.abs(dt)))


@pytest.mark.parametrize(("label", "P", "T"), DESIGNS, ids=IDS)
def test_closed_loop_equals_T(label, P, T):
    d = youla.design(P, T)
    cl = _closed_loop(d.G, P)
    w = np.logspace(-3, 5, 400)
    np.testing.assert_allclose(_freq(cl, w), _freq(T, w), rtol=1e-8, atol=1e-12)
    # Y = T/P and G = Y/S, checked pointwise
    np.testing.assert_allclose(_freq(d.Y, w) * _freq(P, w), _freq(T, w), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(_freq(d.G, w) * _freq(d.S, w), _freq(d.Y, w), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(("label", "P", "T"), DESIGNS, ids=IDS)
def test_step_response_equals_T(label, P, T):
    d = youla.design(P, T)
    t = np.linspace(0.0, 10.0 / min(abs(T.poles())), 2000)
    y_loop = ct.step_response(_closed_loop(d.G, P), t).outputs
    y_T = ct.step_response(T, t).outputs
    np.testing.assert_allclose(y_loop, y_T, rtol=0, atol=1e-7 * max(1.0, np.max(np.abs(y_T))))


@pytest.mark.parametrize(("label", "P", "T"), DESIGNS, ids=IDS)
def test_internal_stability(label, P, T):
    d = youla.design(P, T)
    G = d.G
    # python-control's loop maps keep every mode of the loop (no cancellation):
    # T = GP/(1+GP), S = 1/(1+GP), PS = P/(1+GP), GS = G/(1+GP).
    maps = {
        "T": ct.feedback(G * P, 1),
        "S": ct.feedback(ct.tf(1, 1), G * P),
        "PS": ct.feedback(P, G),
        "GS": ct.feedback(G, P),
    }
    for name, m in maps.items():
        assert np.all(m.poles().real < 0), (name, m.poles())
    for name, m in d.gang_of_four().items():
        assert np.all(m.poles().real < 0), (name, m.poles())
    # the pieces the design returns are proper
    for piece in (d.Y, d.G, d.S, d.T):
        n, dd = _num_den(piece)
        assert len(np.trim_zeros(n, "f")) <= len(dd)


def test_gang_of_four_matches_python_control():
    P = 1 / (s - 1)
    d = youla.design(P, (5 * s + 4) / (s + 2) ** 2)
    w = np.logspace(-2, 3, 100)
    np.testing.assert_allclose(
        _freq(d.gang_of_four()["PS"], w), _freq(ct.feedback(P, d.G), w), rtol=1e-10
    )
    np.testing.assert_allclose(
        _freq(d.gang_of_four()["GS"], w), _freq(ct.feedback(d.G, P), w), rtol=1e-10
    )


# --- unstable and non-minimum-phase plants ----------------------------------------


def test_unstable_plant_gives_pi_controller():
    """P = 1/(s-1), T = (5s+4)/(s+2)^2 (T(1) = 1): G = (5s+4)/s by hand."""
    P = 1 / (s - 1)
    G = youla.controller(P, (5 * s + 4) / (s + 2) ** 2)
    ng, dg = _num_den(G)
    np.testing.assert_allclose(ng / dg[0], [5, 4], rtol=1e-12)
    np.testing.assert_allclose(dg / dg[0], [1, 0], atol=1e-12)
    _assert_same_poles(_closed_loop(G, P), [-2, -2])


def test_unstable_plant_refuses_t_without_interpolation():
    with pytest.raises(DesignError, match=r"plant pole s = 1 .*S\(1\) = 0\.5"):
        youla.controller(1 / (s - 1), 1 / (s + 1))


def test_refuses_t_breaking_the_derivative_condition():
    """T = 1/(tau s + 1)^2 has T(0) = 1 but T'(0) = -2 tau != 0."""
    with pytest.raises(DesignError, match=r"plant pole s = 0 \(multiplicity 2\).*S'\(0\) = 0\.02"):
        youla.controller(youla.double_integrator(), 1 / (TAU * s + 1) ** 2)


def test_refuses_t_not_vanishing_at_rhp_zero():
    with pytest.raises(DesignError, match=r"plant zero s = 1 .*T\(1\) = 0\.25"):
        youla.controller((1 - s) / (s + 1) ** 2, 1 / (s + 1) ** 2)


def test_nmp_plant_keeps_the_rhp_zero_in_T():
    P = (1 - s) / (s + 1) ** 2
    T = (1 - s) * (2 * s + 1) / (s + 1) ** 3
    d = youla.design(P, T)
    # G = (2s+1)(s+1)^2 / (s (s^2 + 5 s + 2)) by hand: the RHP zero is gone.
    ng, dg = _num_den(d.G)
    np.testing.assert_allclose(ng / dg[0], [2, 5, 4, 1], rtol=1e-12)
    np.testing.assert_allclose(dg / dg[0], [1, 5, 2, 0], atol=1e-12)
    # the closed loop keeps T's RHP zero and P's poles, cancelled by G's zeros
    _assert_same_poles(_closed_loop(d.G, P), [-1, -1, -1, -1, -1])


def test_imaginary_axis_zero_must_be_kept_in_T():
    """A zero of P at s = 0 makes Y = T/P unstable unless T(0) = 0."""
    with pytest.raises(DesignError, match=r"plant zero s = 0 on the imaginary axis"):
        youla.controller(s / (s + 1) ** 2, 1 / (s + 1) ** 2)
    G = youla.controller(s / (s + 1) ** 2, s / (s + 1) ** 2)
    assert np.all(ct.feedback(G * s / (s + 1) ** 2, 1).poles().real < 0)


def test_oscillating_plant():
    P = 1 / (s**2 + 4)
    G = youla.controller(P, youla_oscillator_T())
    _assert_same_poles(_closed_loop(G, P), [-2] * 4)
    with pytest.raises(DesignError, match=r"plant pole s = 0\+2j"):
        youla.controller(P, 16 / (s + 2) ** 4)


# --- the model-linearization design (Eqs. 62-69, 74-76) ---------------------------


@pytest.mark.parametrize("zeta", [0.7, 1.0, 1.5, 2.0])
def test_model_linearization_design_matches_eq69(zeta):
    tau_in_s, wn = TAU, 10.0
    c1 = youla.camera_linearization_gain(2.8e-3, math.radians(10.0))
    P = youla.camera_linearized_plant(c1, tau_in_s)
    T = youla.t_second_order(wn, zeta)
    d = youla.design(P, T)
    eq69 = (
        (1 / c1)
        * (tau_in_s * s + 1) ** 3
        / (3 * tau_in_s * s + 1)
        * wn**2
        / (s**2 + 2 * zeta * wn * s)
    )
    w = np.logspace(-2, 5, 300)
    np.testing.assert_allclose(_freq(d.G, w), _freq(eq69, w), rtol=1e-10)
    eq68 = (s**2 + 2 * zeta * wn * s) / (s**2 + 2 * zeta * wn * s + wn**2)
    np.testing.assert_allclose(_freq(d.S, w), _freq(eq68, w), rtol=1e-10)
    # the loop gives T_out exactly; the other closed-loop modes are the plant's
    # poles (-1/tau_in_s, three) and zero (-1/(3 tau_in_s)) cancelled by G
    cl = _closed_loop(d.G, P)
    np.testing.assert_allclose(_freq(cl, w), _freq(T, w), rtol=1e-9, atol=1e-13)
    _assert_same_poles(
        cl, [*T.poles(), -1 / tau_in_s, -1 / tau_in_s, -1 / tau_in_s, -1 / (3 * tau_in_s)]
    )
    assert len(_num_den(d.G)[0]) == 4 and len(_num_den(d.G)[1]) == 4  # proper, 3 over 3


def test_tool_gain_is_the_derivative_of_eq72():
    """C1 of Eq. 75 = d u_T / d q_mf at q_mf = 0 (Eqs. 72-73), by central difference."""
    fu, L, Lt = 2.8e-3, 1.0, 0.135
    for qv_deg in (5.0, 65.0, -30.0):
        qv = math.radians(qv_deg)
        t = math.tan(qv)

        def u_T(q, t=t):
            Q = Lt * math.sin(q) / (L - Lt * math.cos(q))
            return fu * (Q + t) / (1 - Q * t)

        h = 1e-5
        fd = (u_T(h) - u_T(-h)) / (2 * h)
        c1 = youla.tool_linearization_gain(fu, L, Lt, qv)
        assert c1 == pytest.approx(fd, rel=1e-8)
        # Eq. 75 with the missing parenthesis after the square: the same
        assert c1 == pytest.approx(fu * (1 + t**2) * (L * Lt - Lt**2) / (L - Lt) ** 2, rel=1e-12)
        # Eq. 75 read literally (parenthesis closed at the end): wrong
        literal = fu * (1 + t**2 * (L * Lt - Lt**2) / (L - Lt) ** 2)
        assert abs(literal - fd) > 0.5 * abs(fd)


def test_camera_gain_is_the_derivative_of_eq43():
    fu, phi = 2.8e-3, math.radians(20.0)
    h = 1e-6
    fd = fu * (math.tan(phi + h) - math.tan(phi - h)) / (2 * h)
    assert youla.camera_linearization_gain(fu, phi) == pytest.approx(fd, rel=1e-8)


# --- refusals and input checks ----------------------------------------------------


def test_refuses_unstable_improper_or_trivial_T():
    P = youla.double_integrator()
    with pytest.raises(DesignError, match="T is not stable"):
        youla.controller(P, (3 * s + 1) / (s - 1) ** 3)
    with pytest.raises(DesignError, match="T is improper"):
        youla.controller(P, (s + 1) ** 2 / (s + 2))
    with pytest.raises(DesignError, match="identically zero"):
        youla.controller(P, ct.tf(0, 1))
    with pytest.raises(DesignError, match="T = 1"):
        youla.controller((s + 2) / (s + 1), ct.tf(1, 1))


def test_refuses_improper_Y_and_G():
    with pytest.raises(DesignError, match=r"Y = T/P is improper: T has relative degree 1"):
        youla.controller(youla.double_integrator(), 1 / (s + 1))
    # biproper plant and T(inf) = 1: S strictly proper, G would differentiate
    with pytest.raises(DesignError, match="G = Y/S is improper"):
        youla.controller((s + 2) / (s + 1), (s + 3) / (s + 4))


def test_common_factors_in_inputs_are_cancelled():
    P = (s + 3) / ((s + 3) * s**2)
    T = youla.t_double_integrator(TAU) * (s + 5) / (s + 5)
    G = youla.controller(P, T)
    assert len(_num_den(G)[1]) == 2  # first order, as for the minimal inputs


def test_accepts_state_space():
    G = youla.controller(ct.ss(youla.double_integrator()), ct.ss(youla.t_double_integrator(TAU)))
    w = np.logspace(-1, 4, 50)
    np.testing.assert_allclose(
        _freq(G, w), _freq(youla.double_integrator_controller(TAU), w), rtol=1e-8
    )


def test_rejects_bad_systems():
    with pytest.raises(InputError, match="plant"):
        youla.controller("1/s^2", youla.t_double_integrator(TAU))
    with pytest.raises(InputError, match="SISO"):
        youla.controller(ct.tf([[[1], [1]]], [[[1, 0, 0], [1, 1]]]), youla.t_double_integrator(1))
    with pytest.raises(InputError, match="continuous-time"):
        youla.controller(ct.tf([1], [1, -1], 0.1), youla.t_double_integrator(1))


@pytest.mark.parametrize("bad", [0.0, -0.01, math.nan, math.inf, "x"])
def test_helpers_validate_arguments(bad):
    with pytest.raises(InputError, match="tau"):
        youla.t_double_integrator(bad)
    with pytest.raises(InputError, match="tau"):
        youla.inner_loop(bad)
    with pytest.raises(InputError, match="wn"):
        youla.t_second_order(bad, 0.7)
    with pytest.raises(InputError, match="zeta"):
        youla.t_second_order(10.0, bad)
    with pytest.raises(InputError, match="tau_in_s"):
        youla.camera_linearized_plant(1.0, bad)


def test_gain_helpers_validate_arguments():
    with pytest.raises(InputError, match="C1"):
        youla.camera_linearized_plant(0.0, TAU)
    with pytest.raises(InputError, match="phi"):
        youla.camera_linearization_gain(2.8e-3, math.pi / 2)
    with pytest.raises(InputError, match="L_t"):
        youla.tool_linearization_gain(2.8e-3, 1.0, 1.0, 0.0)
    with pytest.raises(InputError, match="q_v"):
        youla.tool_linearization_gain(2.8e-3, 1.0, 0.1, 2.0)


# --- property test ----------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(
    tau=st.floats(1e-3, 10.0),
    wn_factor=st.floats(0.01, 0.5),
    zeta=st.floats(0.1, 5.0),
    c1=st.floats(1e-4, 1e3),
)
def test_designs_hold_over_random_parameters(tau, wn_factor, zeta, c1):
    # joint loop: the closed form, and the closed loop is T
    P = youla.double_integrator()
    T = youla.t_double_integrator(tau)
    G = youla.controller(P, T)
    w = np.logspace(-2, 2, 60) / tau
    np.testing.assert_allclose(
        _freq(G, w), _freq(youla.double_integrator_controller(tau), w), rtol=1e-9
    )
    cl = _closed_loop(G, P)
    np.testing.assert_allclose(_monic(_num_den(cl)[1]), _monic(_num_den(T)[1]), rtol=1e-9)
    # model-linearization outer loop, outer bandwidth below the inner one
    wn = wn_factor / tau
    P2 = youla.camera_linearized_plant(c1, tau)
    T2 = youla.t_second_order(wn, zeta)
    d = youla.design(P2, T2)
    w2 = np.logspace(-2, 2, 60) * wn
    np.testing.assert_allclose(
        _freq(_closed_loop(d.G, P2), w2), _freq(T2, w2), rtol=1e-7, atol=1e-12
    )
    np.testing.assert_allclose(_freq(d.S, w2) + _freq(d.T, w2), 1.0, atol=1e-12)
    assert np.all(ct.feedback(P2, d.G).poles().real < 0)


@settings(max_examples=40, deadline=None)
@given(a=st.floats(0.01, 100.0), ratio=st.floats(0.2, 50.0))
def test_unstable_first_order_plant_over_random_parameters(a, ratio):
    """P = 1/(s - a), a > 0; T = ((a + 2w) s + w^2)/(s + w)^2 has T(0) = T(a) = 1.

    By hand: S = s (s - a)/(s + w)^2, so G = ((a + 2w) s + w^2)/s (a PI
    controller) and the closed loop has a double pole at -w.
    """
    w = ratio * a
    P = 1 / (s - a)
    T = ((a + 2 * w) * s + w**2) / (s + w) ** 2
    G = youla.controller(P, T)
    ng, dg = _num_den(G)
    np.testing.assert_allclose(ng / dg[0], [a + 2 * w, w**2], rtol=1e-9)
    np.testing.assert_allclose(dg / dg[0], [1, 0], atol=1e-9 * w)
    _assert_same_poles(_closed_loop(G, P), [-w, -w])
    assert np.all(ct.feedback(P, G).poles().real < 0)
