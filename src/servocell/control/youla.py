r"""Youla-parameterized SISO controller design (paper Sections 5, 6.3 and 7.2).

The design picks a closed loop ``T`` for a plant ``P`` and derives everything
else from it:

.. math::

    Y = T / P, \qquad S = 1 - T, \qquad G = Y / S = \frac{T}{P\,(1 - T)} .

With ``T = N_T / D_T`` and ``P = N_P / D_P`` (coprime pairs),

.. math::

    G = \frac{N_T\, D_P}{N_P\, (D_T - N_T)} .

The loop ``G, P`` is internally stable (the four maps ``T, S, P S, G S = Y``
stable) if and only if ``T`` is stable and the interpolation conditions hold:

* at each pole ``p`` of ``P`` with ``Re(p) >= 0`` (imaginary axis included,
  e.g. the double integrator's ``s = 0``) of multiplicity ``m``:
  ``S(p) = S'(p) = ... = S^{(m-1)}(p) = 0``, i.e. ``(s - p)^m`` divides
  ``D_T - N_T``; then ``P S`` is stable;
* at each zero ``z`` of ``P`` with ``Re(z) >= 0`` of multiplicity ``m``:
  ``T(z) = ... = T^{(m-1)}(z) = 0``, i.e. ``(s - z)^m`` divides ``N_T``; then
  ``Y = T / P`` is stable. The paper states this for right-half-plane zeros;
  zeros on the imaginary axis need it too (else ``Y`` has a pole there), so the
  same check is applied to them.

When the conditions hold, the unstable factors are *exact* common factors of
the numerator and denominator of ``G`` and are removed by polynomial division
(deflation), not by matching numerically computed roots; see :func:`design`.

Derivation for the joint loop (paper Eqs. 27-35)
-------------------------------------------------
``P = 1/s^2`` (Eq. 27) and ``T = (3 tau s + 1)/(tau s + 1)^3`` (Eq. 32).
Interpolation at the double pole ``s = 0``: ``T(0) = 1``;
``T'(s) = 3 tau/(tau s+1)^3 - 3 tau (3 tau s+1)/(tau s+1)^4`` so
``T'(0) = 3 tau - 3 tau = 0``. Both hold. Then

* ``Y = T/P = s^2 (3 tau s + 1)/(tau s + 1)^3``. Printed Eq. 33 has
  ``3 tau^2 s + 1``: an exponent typo (``Y P`` would not be ``T``).
* ``S = 1 - T = [tau^3 s^3 + 3 tau^2 s^2 + 3 tau s + 1 - 3 tau s - 1]/(tau s+1)^3
  = s^2 (tau^3 s + 3 tau^2)/(tau s + 1)^3``. Printed Eq. 34 is right.
* ``G = Y/S = (3 tau s + 1)/(tau^3 s + 3 tau^2) = (3 tau s + 1)/(tau^2 (tau s + 3))``:
  a lead compensator (zero at ``-1/(3 tau)``, pole at ``-3/tau``), *no*
  integrator: the plant's double integrator already gives type 2. Printed
  Eqs. 35-36 (and 56, with ``tau_out``) have ``3 tau^2 s + 1`` in the
  numerator; with that controller the characteristic polynomial is
  ``tau^3 s^3 + 3 tau^2 s^2 + 3 tau^2 s + 1``, which by Routh is stable only
  for ``tau > 1/9`` s: at ``tau = 0.01`` s its poles are ``-309.5`` and
  ``4.74 +- 56.6j`` (unstable). The derived ``G`` gives
  ``tau^3 s^3 + 3 tau^2 s^2 + 3 tau s + 1 = (tau s + 1)^3`` exactly.

Derivation for the model-linearization outer loop (Eqs. 65-69)
----------------------------------------------------------------
``P = C1 (3 tau_in s + 1)/(tau_in s + 1)^3`` has only left-half-plane poles and
zeros, so there is no interpolation condition; ``T = wn^2/(s^2 + 2 zeta wn s + wn^2)``
(relative degree 2 = that of ``P``, so ``Y`` is proper).
``S = s (s + 2 zeta wn)/(s^2 + 2 zeta wn s + wn^2)`` and
``G = (tau_in s + 1)^3 wn^2 / (C1 (3 tau_in s + 1) s (s + 2 zeta wn))``:
printed Eqs. 68, 69 and 74 are right (proper, degree 3 over 3).

Units: time constants in s, frequencies in rad/s; the transfer functions are
in the Laplace variable ``s`` (1/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import control as ct
import numpy as np
from numpy.typing import NDArray

from servocell._validate import finite_float, positive
from servocell.errors import DesignError, InputError

__all__ = [
    "YoulaDesign",
    "camera_linearization_gain",
    "camera_linearized_plant",
    "controller",
    "design",
    "double_integrator",
    "double_integrator_controller",
    "inner_loop",
    "t_double_integrator",
    "t_second_order",
    "tool_linearization_gain",
]

Poly = NDArray[np.float64]

# --- numerical tolerances (all relative; see the module docstring) -----------
# A root of multiplicity m computed by np.roots from rounded coefficients is
# scattered over a radius of about eps**(1/m) (6e-6 for m = 3, 1e-4 for m = 4)
# times its magnitude, so roots closer than this are grouped as one multiple
# root, represented by the cluster mean (which is accurate to ~eps).
_CLUSTER_RTOL = 1e-3
# Two cluster means (from *different* polynomials) closer than this are the
# same root: a stable common factor that is cancelled to keep G minimal.
_MATCH_RTOL = 1e-7
# An interpolation condition f^(k)(p) = 0 is accepted when |f^(k)(p)| is below
# this fraction of the size of the terms that cancel in it (sum of |c_i p^i|):
# ~1e8 ulps of slack for rounding, far below any genuine violation. What is
# left over is dropped by the deflation, which moves T's poles by a relative
# amount of the same order (see `design`).
_INTERP_RTOL = 1e-8
# A root r counts as unstable (closed right half-plane) when
# Re(r) >= -_AXIS_RTOL * max(|r|, floor): poles on the imaginary axis that
# rounding pushed to Re = -1e-17 are still on the axis.
_AXIS_RTOL = 1e-9
# Leading coefficients of D_T - N_T smaller than this fraction of the terms
# that cancel are rounding residue (T(inf) = 1 exactly) and are dropped.
_LEAD_RTOL = 1e-12
# Closed loop rebuilt from G must match T to this (|T + S| = 1 sets the scale).
_VERIFY_ATOL = 1e-7


@dataclass(frozen=True, eq=False)
class YoulaDesign:
    """Every piece of a Youla design, for inspection.

    Attributes
    ----------
    plant : control.TransferFunction
        The SISO plant ``P`` (common factors removed).
    T : control.TransferFunction
        The chosen closed loop (complementary sensitivity), minimal.
    Y : control.TransferFunction
        The Youla parameter ``Y = T / P`` (stable, proper), minimal.
    S : control.TransferFunction
        The sensitivity ``S = 1 - T``.
    G : control.TransferFunction
        The controller ``G = Y / S`` (proper), minimal.
    """

    plant: ct.TransferFunction
    T: ct.TransferFunction
    Y: ct.TransferFunction
    S: ct.TransferFunction
    G: ct.TransferFunction

    def gang_of_four(self) -> dict[str, ct.TransferFunction]:
        """The four closed-loop maps of the loop ``G, P``, minimal.

        Returns
        -------
        dict
            ``"T"`` (reference to output), ``"S"`` (output disturbance to
            output), ``"PS"`` (input disturbance to output) and ``"GS"``
            (reference to control, equal to ``Y``). The loop is internally
            stable when all four are stable, which `design` guarantees.
        """
        n_p, d_p = _tf_polys(self.plant)
        n_s, d_s = _tf_polys(self.S)
        n_ps, d_ps = _cancel_common(np.polymul(n_p, n_s), np.polymul(d_p, d_s))
        return {"T": self.T, "S": self.S, "PS": ct.tf(n_ps, d_ps), "GS": self.Y}


def design(plant: Any, T: Any) -> YoulaDesign:
    """Youla design of a controller that makes the loop with ``plant`` equal ``T``.

    Parameters
    ----------
    plant : control.TransferFunction or control.StateSpace
        SISO continuous-time plant ``P``.
    T : control.TransferFunction or control.StateSpace
        SISO continuous-time closed loop wanted from reference to output.

    Returns
    -------
    YoulaDesign
        ``plant``, ``T``, ``Y = T/P``, ``S = 1 - T`` and ``G = Y/S``.

    Raises
    ------
    InputError
        If an argument is not a SISO continuous-time LTI system.
    DesignError
        If ``T`` is not proper or not stable, or equals 1 (then ``S = 0``);
        if an interpolation condition fails (``S`` and its first ``m - 1``
        derivatives must vanish at each closed-right-half-plane pole of
        multiplicity ``m`` of ``P``; ``T`` and its first ``m - 1`` derivatives
        at each closed-right-half-plane zero); if ``Y`` is not proper (``T``'s
        relative degree below ``P``'s); or if ``G`` is improper.

    Notes
    -----
    An improper ``G`` is refused rather than returned: it cannot be built
    (it differentiates the error) and every design in the paper gives a proper
    one. It happens only when ``T(inf) = 1`` (then ``S`` is strictly proper).

    ``G = N_T D_P / (N_P (D_T - N_T))``. The unstable factors of ``D_P`` divide
    ``D_T - N_T`` and those of ``N_P`` divide ``N_T`` once the interpolation
    conditions hold, so they are removed by polynomial division with the exact
    factor ``(s - p)^m`` (for a conjugate pair, the real quadratic), whose
    roots are cluster means of ``np.roots`` and accurate to about machine
    precision. Dropping the division remainder (below ``1e-8`` relative by the
    checks) is the same as replacing ``T`` by the nearest closed loop that
    meets the conditions exactly: the closed-loop poles are then the roots of
    ``D_T`` minus that remainder, so they stay stable and within ~1e-8 of
    ``T``'s. Other (stable) common factors, e.g. a plant zero that ``T`` keeps,
    are cancelled when their roots agree to ``1e-7`` relative. The result is
    checked at the end: the loop's characteristic polynomial
    ``D_G D_P + N_G N_P`` must be stable and ``G P/(1 + G P)`` must equal
    ``T`` to ``1e-7`` over the frequency range of the poles and zeros.
    """
    n_p, d_p = _cancel_common(*_tf_polys(_as_siso_tf("plant", plant)))
    n_t, d_t = _cancel_common(*_tf_polys(_as_siso_tf("T", T)))
    scale = _frequency_scale(n_p, d_p, n_t, d_t)

    if not np.any(n_t):
        raise DesignError("T is identically zero: the output would not follow the reference")
    if _degree(n_t) > _degree(d_t):
        raise DesignError(
            f"T is improper: numerator degree {_degree(n_t)} > denominator degree {_degree(d_t)}"
        )
    for r, m in _root_clusters(d_t, scale):
        if _unstable(r, scale):
            raise DesignError(
                f"T is not stable: pole at s = {_fmt(r)} (multiplicity {m}) has Re >= 0"
            )
    # Y = T/P is proper iff T rolls off at least as fast as P (zeros at infinity).
    rel_t = _degree(d_t) - _degree(n_t)
    rel_p = _degree(d_p) - _degree(n_p)
    if rel_t < rel_p:
        raise DesignError(
            f"Y = T/P is improper: T has relative degree {rel_t} but the plant has "
            f"{rel_p}; choose a T that rolls off at least as fast as the plant"
        )

    # Zeros of P in the closed RHP: T must vanish there to multiplicity m.
    zero_factor = np.ones(1)
    for z, m in _upper_half(_root_clusters(n_p, scale)):
        if not _unstable(z, scale):
            continue
        on_axis = abs(z.real) <= _AXIS_RTOL * max(abs(z), scale)
        where = " on the imaginary axis" if on_axis else ""
        for k in range(m):
            value = _derivative_at(n_t, k, z)
            if abs(value) > _INTERP_RTOL * _term_size(n_t, k, z):
                raise DesignError(
                    f"interpolation condition fails at the plant zero s = {_fmt(z)}{where} "
                    f"(multiplicity {m}): {_must_vanish('T', m)} there so that Y = T/P "
                    f"is stable, but {_deriv_name('T', k, z)} = "
                    f"{_fmt(value / np.polyval(d_t, z))}"
                )
        zero_factor = np.polymul(zero_factor, _real_factor(z, m))
    # Rebuild N_T with the exact factor: the T the loop will actually give.
    n_t_red = _deflate(n_t, zero_factor)
    n_t = np.polymul(zero_factor, n_t_red)
    n_p_red = _deflate(n_p, zero_factor)

    # Sensitivity numerator; drop the leading residue when T(inf) = 1.
    n_s = _trim_lead(np.polysub(d_t, n_t), np.polyadd(np.abs(d_t), np.abs(_pad(n_t, len(d_t)))))
    if not np.any(n_s):
        raise DesignError("T = 1: S = 1 - T is zero and G = Y/S does not exist")

    # Poles of P in the closed RHP: S must vanish there to multiplicity m.
    pole_factor = np.ones(1)
    for p, m in _upper_half(_root_clusters(d_p, scale)):
        if not _unstable(p, scale):
            continue
        for k in range(m):
            value = _derivative_at(n_s, k, p)
            size = _term_size(d_t, k, p) + _term_size(n_t, k, p)
            if abs(value) > _INTERP_RTOL * size:
                s_k = value / np.polyval(d_t, p)
                t_k = (1.0 - s_k) if k == 0 else -s_k
                raise DesignError(
                    f"interpolation condition fails at the plant pole s = {_fmt(p)} "
                    f"(multiplicity {m}): {_must_vanish('S = 1 - T', m)} there so that "
                    f"P S is stable, but {_deriv_name('S', k, p)} = {_fmt(s_k)} "
                    f"({_deriv_name('T', k, p)} = {_fmt(t_k)})"
                )
        pole_factor = np.polymul(pole_factor, _real_factor(p, m))
    n_s_red = _deflate(n_s, pole_factor)
    d_p_red = _deflate(d_p, pole_factor)

    # Y = T/P = N_T D_P / (D_T N_P), unstable zero factor of P cancelled.
    n_y, d_y = _positive_lead(*_cancel_common(np.polymul(n_t_red, d_p), np.polymul(d_t, n_p_red)))
    for r, m in _root_clusters(d_y, scale):
        if _unstable(r, scale):
            raise DesignError(f"Y = T/P is not stable: pole at s = {_fmt(r)} (multiplicity {m})")
    # G = N_T D_P / (N_P (D_T - N_T)) with both unstable factors cancelled.
    n_g, d_g = _positive_lead(
        *_cancel_common(np.polymul(n_t_red, d_p_red), np.polymul(n_p_red, n_s_red))
    )
    if _degree(n_g) > _degree(d_g):
        raise DesignError(
            f"G = Y/S is improper (numerator degree {_degree(n_g)} > denominator degree "
            f"{_degree(d_g)}) because T(inf) = 1; choose a strictly proper T"
        )

    _verify(n_g, d_g, n_p, d_p, n_t, d_t, scale)
    return YoulaDesign(
        plant=ct.tf(n_p, d_p),
        T=ct.tf(n_t, d_t),
        Y=ct.tf(n_y, d_y),
        S=ct.tf(n_s, d_t),
        G=ct.tf(n_g, d_g),
    )


def controller(plant: Any, T: Any) -> ct.TransferFunction:
    """Youla controller ``G = (T/P)/(1 - T)`` for a SISO plant, minimal.

    Parameters
    ----------
    plant : control.TransferFunction or control.StateSpace
        SISO continuous-time plant ``P``.
    T : control.TransferFunction or control.StateSpace
        SISO continuous-time closed loop wanted.

    Returns
    -------
    control.TransferFunction
        The controller ``G``; ``control.feedback(G * plant, 1)`` equals ``T``.

    Raises
    ------
    DesignError
        When ``T`` violates the interpolation conditions of ``plant`` or a
        piece of the design is unstable or improper; see :func:`design`.
    """
    return design(plant, T).G


# --- the plants and closed loops of the paper ---------------------------------


def double_integrator() -> ct.TransferFunction:
    """Feedback-linearized joint, ``P = 1/s^2`` (paper Eqs. 24, 27, 54).

    Returns
    -------
    control.TransferFunction
        From virtual input ``v`` (rad/s^2) to joint angle ``q`` (rad).
    """
    return ct.tf([1.0], [1.0, 0.0, 0.0])


def t_double_integrator(tau: float) -> ct.TransferFunction:
    """Closed loop ``T = (3 tau s + 1)/(tau s + 1)^3`` for ``1/s^2`` (paper Eq. 32).

    It is the lowest-order ``T`` with a triple pole at ``-1/tau`` that meets
    the interpolation conditions of the double pole at 0 (``T(0) = 1``,
    ``T'(0) = 0``): write ``T = (a s + 1)/(tau s + 1)^3``, then
    ``T'(0) = a - 3 tau = 0`` gives ``a = 3 tau``. The paper's "bandwidth"
    is ``1/tau`` (100 rad/s: ``tau = 0.01`` s). See the module docstring for
    ``Y``, ``S`` and ``G`` and the errata in Eqs. 33, 35, 36 and 56.

    Parameters
    ----------
    tau : float
        Time constant of the triple closed-loop pole, s (> 0).

    Returns
    -------
    control.TransferFunction
    """
    tau = positive("tau", tau)
    return ct.tf([3.0 * tau, 1.0], [tau**3, 3.0 * tau**2, 3.0 * tau, 1.0])


def double_integrator_controller(tau: float) -> ct.TransferFunction:
    """Closed form of the Youla controller for ``1/s^2`` and Eq. 32's ``T``.

    ``G = (3 tau s + 1)/(tau^3 s + 3 tau^2)``: the corrected Eqs. 35, 36
    (and 56 with ``tau = tau_out``); the printed numerator ``3 tau^2 s + 1``
    is a typo. Equal to ``controller(double_integrator(), t_double_integrator(tau))``.

    Parameters
    ----------
    tau : float
        Closed-loop time constant, s (> 0).

    Returns
    -------
    control.TransferFunction
        From joint error (rad) to virtual input (rad/s^2).
    """
    tau = positive("tau", tau)
    return ct.tf([3.0 * tau, 1.0], [tau**3, 3.0 * tau**2])


def inner_loop(tau: float) -> ct.TransferFunction:
    """Closed inner joint loop seen by an outer loop (paper Eq. 42).

    The Youla design makes the loop equal its ``T`` exactly, so this is
    ``t_double_integrator(tau)``: from joint target ``q_R`` to joint angle
    ``q``, both rad.

    Parameters
    ----------
    tau : float
        Inner-loop time constant ``tau_in``, s (> 0).

    Returns
    -------
    control.TransferFunction
    """
    return t_double_integrator(tau)


def t_second_order(wn: float, zeta: float) -> ct.TransferFunction:
    """Second-order closed loop ``wn^2/(s^2 + 2 zeta wn s + wn^2)`` (Eqs. 67, 76).

    The paper calls it a Butterworth filter; it is one only for
    ``zeta = 1/sqrt(2)``, and the paper varies ``zeta``.

    Parameters
    ----------
    wn : float
        Natural frequency, rad/s (> 0).
    zeta : float
        Damping ratio (> 0).

    Returns
    -------
    control.TransferFunction
    """
    wn = positive("wn", wn)
    zeta = positive("zeta", zeta)
    return ct.tf([wn**2], [1.0, 2.0 * zeta * wn, wn**2])


def camera_linearized_plant(C1: float, tau_in: float) -> ct.TransferFunction:
    """Outer-loop plant ``C1 (3 tau_in s + 1)/(tau_in s + 1)^3`` (paper Eq. 65).

    The inner joint loop (Eq. 42) followed by the camera model linearized
    about its operating point (Eq. 64, offset ``C2`` removed).

    Parameters
    ----------
    C1 : float
        Slope of the image coordinate in the joint angle, image units/rad
        (m/rad on the metric image plane, px/rad in pixels); finite, nonzero.
        See :func:`camera_linearization_gain` and :func:`tool_linearization_gain`.
    tau_in : float
        Inner-loop time constant, s (> 0).

    Returns
    -------
    control.TransferFunction
        From joint target (rad) to image coordinate (image units).
    """
    c1 = finite_float("C1", C1)
    if c1 == 0.0:
        raise InputError("C1", "a finite nonzero number", C1)
    return c1 * inner_loop(positive("tau_in", tau_in))


def camera_linearization_gain(fu: float, phi: float) -> float:
    """``C1 = fu / cos^2(phi)``, slope of ``u = fu tan(phi + q)`` at ``q = 0`` (Eq. 63).

    Parameters
    ----------
    fu : float
        Focal length, m on the metric image plane (or px) (> 0).
    phi : float
        Bearing of the observed point, rad, ``|phi| < pi/2``.

    Returns
    -------
    float
        Image units per rad.
    """
    fu = positive("fu", fu)
    phi = finite_float("phi", phi)
    if not abs(phi) < math.pi / 2:
        raise InputError("phi", "an angle in (-pi/2, pi/2) rad", phi)
    return fu / math.cos(phi) ** 2


def tool_linearization_gain(fu: float, L: float, L_t: float, q_v: float) -> float:
    """Slope ``C1`` of the tool image coordinate (Eq. 72) at ``q_mf = 0`` (Eq. 75).

    With ``Q(q) = L_t sin q/(L - L_t cos q)`` and
    ``u_T = fu (Q + t)/(1 - Q t)``, ``t = tan(q_v)``:
    ``du_T/dQ = fu (1 + t^2)/(1 - Q t)^2`` and
    ``dQ/dq = L_t (L cos q - L_t)/(L - L_t cos q)^2``, so at ``q = 0``
    (``Q = 0``) ``C1 = fu (1 + tan^2 q_v) L_t/(L - L_t)``. Printed Eq. 75,
    ``fu (1 + (tan q_v)^2 (L L_t - L_t^2)/(L - L_t)^2``, misses a closing
    parenthesis: read as ``fu (1 + tan^2 q_v) (L L_t - L_t^2)/(L - L_t)^2``
    it equals this (``L L_t - L_t^2 = L_t (L - L_t)``).

    Parameters
    ----------
    fu : float
        Focal length, m on the metric image plane (or px) (> 0).
    L : float
        Distance between the two robot bases, m (> 0).
    L_t : float
        Tool length, m (> 0, != L).
    q_v : float
        Camera angle, rad, ``|q_v| < pi/2``.

    Returns
    -------
    float
        Image units per rad of tool angle.
    """
    fu = positive("fu", fu)
    L = positive("L", L)
    L_t = positive("L_t", L_t)
    q_v = finite_float("q_v", q_v)
    if L_t == L:
        raise InputError("L_t", "a tool length different from L", L_t)
    if not abs(q_v) < math.pi / 2:
        raise InputError("q_v", "an angle in (-pi/2, pi/2) rad", q_v)
    return fu * (1.0 + math.tan(q_v) ** 2) * L_t / (L - L_t)


# --- polynomial helpers (coefficients highest power first, as numpy) ---------


def _as_siso_tf(name: str, sys: Any) -> ct.TransferFunction:
    """Check ``sys`` is a continuous-time SISO LTI system; return it as a TF."""
    if isinstance(sys, ct.StateSpace):
        sys = ct.tf(sys)
    if not isinstance(sys, ct.TransferFunction):
        raise InputError(name, "a control.TransferFunction or control.StateSpace", type(sys))
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise InputError(name, "a SISO system", f"{sys.noutputs}x{sys.ninputs}")
    if sys.dt not in (0, None):
        raise InputError(name, "a continuous-time system (dt = 0)", f"dt = {sys.dt}")
    return sys


def _tf_polys(sys: ct.TransferFunction) -> tuple[Poly, Poly]:
    """Numerator and denominator of a SISO TF, leading zeros stripped."""
    num = np.trim_zeros(np.atleast_1d(np.asarray(sys.num[0][0], dtype=float)), "f")
    den = np.trim_zeros(np.atleast_1d(np.asarray(sys.den[0][0], dtype=float)), "f")
    if den.size == 0:
        raise InputError("transfer function", "a nonzero denominator", "0")
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise InputError("transfer function", "finite coefficients", (num, den))
    if num.size == 0:
        return np.zeros(1), den
    return _trim_residue(num, den), den


def _trim_residue(num: Poly, den: Poly) -> Poly:
    """Drop leading numerator coefficients that are rounding residue.

    A state-space to transfer-function conversion leaves e.g. ``-3e-13 s^2``
    on top of ``3e4 s + 1e6`` over ``s^3 + 300 s^2 + ...``; kept, it would be a
    spurious zero near 1e17 rad/s. Each term is weighed at the frequency scale
    ``w0`` of the denominator (geometric mean of its nonzero root magnitudes)
    against the largest denominator term there.
    """
    nz = np.flatnonzero(den)
    lo = nz[-1]  # index of the lowest-order nonzero coefficient
    n_den = len(den) - 1
    order = n_den - lo  # number of nonzero roots
    w0 = abs(den[lo] / den[0]) ** (1.0 / order) if order > 0 else 1.0
    den_size = float(np.max(np.abs(den) * w0 ** np.arange(n_den, -1, -1)))
    powers = np.arange(len(num) - 1, -1, -1)
    k = 0
    while k < len(num) - 1 and abs(num[k]) * w0 ** powers[k] <= _LEAD_RTOL * den_size:
        k += 1
    return num[k:]


def _degree(p: Poly) -> int:
    return len(np.trim_zeros(p, "f")) - 1


def _pad(p: Poly, n: int) -> Poly:
    return np.concatenate([np.zeros(max(n - len(p), 0)), p])


def _trim_lead(p: Poly, size: Poly) -> Poly:
    """Drop leading coefficients that are rounding residue of a cancellation."""
    size = _pad(size, len(p))[-len(p) :]
    k = 0
    while k < len(p) - 1 and abs(p[k]) <= _LEAD_RTOL * size[k]:
        k += 1
    out = p[k:].copy()
    if len(out) == 1 and abs(out[0]) <= _LEAD_RTOL * size[-1]:
        out[0] = 0.0
    return out


def _frequency_scale(*polys: Poly) -> float:
    """Largest root magnitude of the problem (1 if none): the floor of tolerances."""
    mags = [abs(r) for p in polys if _degree(p) > 0 for r in np.roots(p)]
    mags = [m for m in mags if m > 0]
    return max(mags) if mags else 1.0


def _root_clusters(p: Poly, scale: float) -> list[tuple[complex, int]]:
    """Roots of ``p`` grouped into (mean, multiplicity) clusters.

    The absolute floor ``sqrt(eps) * scale`` groups roots that rounding
    scattered around 0 (a double integrator computed with noisy coefficients).
    """
    if _degree(p) < 1:
        return []
    roots = list(np.roots(p))
    floor = math.sqrt(np.finfo(float).eps) * scale
    clusters: list[tuple[complex, int]] = []
    while roots:
        seed = roots.pop(0)
        members = [seed]
        keep = []
        for r in roots:
            if abs(r - seed) <= _CLUSTER_RTOL * max(abs(seed), floor):
                members.append(r)
            else:
                keep.append(r)
        roots = keep
        c = complex(np.mean(members))
        if abs(c.imag) <= _CLUSTER_RTOL * max(abs(c), floor):
            c = complex(c.real, 0.0)
        clusters.append((c, len(members)))
    return clusters


def _upper_half(clusters: list[tuple[complex, int]]) -> list[tuple[complex, int]]:
    """One representative per real root or conjugate pair."""
    return [(r, m) for r, m in clusters if r.imag >= 0.0]


def _real_factor(r: complex, m: int) -> Poly:
    """``(s - r)^m``, times ``(s - conj r)^m`` when ``r`` is complex: real coefficients."""
    base = np.array([1.0, -r.real]) if r.imag == 0.0 else np.array([1.0, -2 * r.real, abs(r) ** 2])
    out = np.ones(1)
    for _ in range(m):
        out = np.polymul(out, base)
    return out


def _deflate(p: Poly, factor: Poly) -> Poly:
    """Quotient of ``p`` by an exact factor; the (rounding-size) remainder is dropped."""
    if len(factor) == 1:
        return p / factor[0]
    q, _ = np.polydiv(p, factor)
    return np.atleast_1d(q)


def _unstable(r: complex, scale: float) -> bool:
    floor = math.sqrt(np.finfo(float).eps) * scale
    return r.real >= -_AXIS_RTOL * max(abs(r), floor)


def _derivative_at(p: Poly, k: int, s0: complex) -> complex:
    q = p
    for _ in range(k):
        q = np.polyder(q) if len(q) > 1 else np.zeros(1)
    return complex(np.polyval(q, s0))


def _term_size(p: Poly, k: int, s0: complex) -> float:
    """Size of the terms summed in ``p^(k)(s0)``: the scale of its rounding error."""
    q = p
    for _ in range(k):
        q = np.polyder(q) if len(q) > 1 else np.zeros(1)
    return float(np.polyval(np.abs(q), abs(s0)))


def _cancel_common(num: Poly, den: Poly) -> tuple[Poly, Poly]:
    """Remove the (stable or not) common factors of ``num`` and ``den``."""
    num = np.trim_zeros(np.asarray(num, dtype=float), "f")
    den = np.trim_zeros(np.asarray(den, dtype=float), "f")
    if num.size == 0:
        return np.zeros(1), np.ones(1)
    scale = _frequency_scale(num, den)
    floor = math.sqrt(np.finfo(float).eps) * scale
    zeros = _upper_half(_root_clusters(num, scale))
    poles = dict(enumerate(_upper_half(_root_clusters(den, scale))))
    common = np.ones(1)
    for z, mz in zeros:
        for i, (p, mp) in poles.items():
            if abs(z - p) <= _MATCH_RTOL * max(abs(z), abs(p), floor) and (
                (z.imag == 0.0) == (p.imag == 0.0)
            ):
                # Cancel with the mean of the two estimates.
                r = 0.5 * (z + p)
                if z.imag == 0.0:
                    r = complex(r.real, 0.0)
                common = np.polymul(common, _real_factor(r, min(mz, mp)))
                del poles[i]
                break
    if len(common) == 1:
        return num, den
    return _deflate(num, common), _deflate(den, common)


def _verify(
    n_g: Poly, d_g: Poly, n_p: Poly, d_p: Poly, n_t: Poly, d_t: Poly, scale: float
) -> None:
    """Check the loop G, P is internally stable and closes to T (never expected to fail)."""
    char = np.polyadd(np.polymul(d_g, d_p), np.polymul(n_g, n_p))
    for r, m in _root_clusters(char, scale):
        if _unstable(r, scale):
            raise DesignError(
                f"internal check failed: the loop's characteristic polynomial has a root "
                f"at s = {_fmt(r)} (multiplicity {m}); the design is numerically unreliable"
            )
    mags = [abs(r) for p in (n_g, d_g, n_p, d_p, n_t, d_t) if _degree(p) > 0 for r in np.roots(p)]
    mags = [m for m in mags if m > 1e-12 * scale] or [1.0]
    w = 1j * np.logspace(np.log10(min(mags)) - 2, np.log10(max(mags)) + 2, 400)
    t_loop = np.polyval(np.polymul(n_g, n_p), w) / np.polyval(char, w)
    t_want = np.polyval(n_t, w) / np.polyval(d_t, w)
    err = float(np.max(np.abs(t_loop - t_want)))
    if err > _VERIFY_ATOL:
        raise DesignError(
            f"internal check failed: G P/(1 + G P) differs from T by {err:.3g} "
            "on the imaginary axis; the design is numerically unreliable"
        )


def _must_vanish(name: str, m: int) -> str:
    if m == 1:
        return f"{name} must be 0"
    return f"{name} and its derivatives up to order {m - 1} must be 0"


def _deriv_name(name: str, k: int, s0: complex) -> str:
    at = _fmt(s0)
    if k == 0:
        return f"{name}({at})"
    if k <= 3:
        return f"{name}{chr(39) * k}({at})"
    return f"d^{k}{name}/ds^{k}({at})"


def _positive_lead(num: Poly, den: Poly) -> tuple[Poly, Poly]:
    """Sign convention: the denominator's leading coefficient is positive."""
    return (-num, -den) if den[0] < 0 else (num, den)


def _fmt(z: complex) -> str:
    z = complex(z)
    if z.imag == 0.0:
        return f"{z.real:.6g}"
    return f"{z.real:.6g}{z.imag:+.6g}j"
