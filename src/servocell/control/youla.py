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

Modules: the design is here (:func:`design`, :func:`controller`); the polynomial
work in :mod:`servocell.control.polynomials`; the paper's plants and closed
loops in :mod:`servocell.control.plants`; the image-geometry gains ``C1`` of the
camera and tool loops in :mod:`servocell.control.linearization_gains`. Their
names are importable from here too (``youla.t_double_integrator`` ...).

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
``P = C1 (3 tau_in_s s + 1)/(tau_in_s s + 1)^3`` has only left-half-plane poles and
zeros, so there is no interpolation condition; ``T = wn^2/(s^2 + 2 zeta wn s + wn^2)``
(relative degree 2 = that of ``P``, so ``Y`` is proper).
``S = s (s + 2 zeta wn)/(s^2 + 2 zeta wn s + wn^2)`` and
``G = (tau_in_s s + 1)^3 wn^2 / (C1 (3 tau_in_s s + 1) s (s + 2 zeta wn))``:
printed Eqs. 68, 69 and 74 are right (proper, degree 3 over 3).

Units: time constants in s, frequencies in rad/s; the transfer functions are
in the Laplace variable ``s`` (1/s).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import control as ct
import numpy as np

from servocell.control.linearization_gains import (
    camera_linearization_gain,
    tool_linearization_gain,
)
from servocell.control.plants import (
    camera_linearized_plant,
    double_integrator,
    double_integrator_controller,
    inner_loop,
    t_double_integrator,
    t_second_order,
)
from servocell.control.polynomials import (
    AXIS_RTOL,
    Poly,
    as_siso_tf,
    cancel_common,
    deflate,
    degree,
    derivative_at,
    fmt_complex,
    frequency_scale,
    pad,
    positive_lead,
    root_clusters,
    roots_factor,
    term_size,
    tf_polys,
    trim_lead,
    unstable,
    unstable_roots,
)
from servocell.errors import DesignError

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

# --- numerical tolerances of the design (relative; see the module docstring) --
# An interpolation condition f^(k)(p) = 0 is accepted when |f^(k)(p)| is below
# this fraction of the size of the terms that cancel in it (sum of |c_i p^i|):
# ~1e8 ulps of slack for rounding, far below any genuine violation. What is
# left over is dropped by the deflation, which moves T's poles by a relative
# amount of the same order (see `design`). The other tolerances (root
# clusters, matching, the imaginary axis, leading residue) are those of
# :mod:`servocell.control.polynomials`.
_INTERP_RTOL = 1e-8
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
        n_p, d_p = tf_polys(self.plant)
        n_s, d_s = tf_polys(self.S)
        n_ps, d_ps = cancel_common(np.polymul(n_p, n_s), np.polymul(d_p, d_s))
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
    n_p, d_p = cancel_common(*tf_polys(as_siso_tf("plant", plant)))
    n_t, d_t = cancel_common(*tf_polys(as_siso_tf("T", T)))
    scale = frequency_scale(n_p, d_p, n_t, d_t)

    if not np.any(n_t):
        raise DesignError("T is identically zero: the output would not follow the reference")
    if degree(n_t) > degree(d_t):
        raise DesignError(
            f"T is improper: numerator degree {degree(n_t)} > denominator degree {degree(d_t)}"
        )
    for r, m in root_clusters(d_t, scale):
        if unstable(r, scale):
            raise DesignError(
                f"T is not stable: pole at s = {fmt_complex(r)} (multiplicity {m}) has Re >= 0"
            )
    # Y = T/P is proper iff T rolls off at least as fast as P (zeros at infinity).
    rel_t = degree(d_t) - degree(n_t)
    rel_p = degree(d_p) - degree(n_p)
    if rel_t < rel_p:
        raise DesignError(
            f"Y = T/P is improper: T has relative degree {rel_t} but the plant has "
            f"{rel_p}; choose a T that rolls off at least as fast as the plant"
        )

    # Zeros of P in the closed RHP: T must vanish there to multiplicity m.
    zeros = unstable_roots(n_p, scale)
    for z, m in zeros:
        on_axis = abs(z.real) <= AXIS_RTOL * max(abs(z), scale)
        where = " on the imaginary axis" if on_axis else ""
        for k in range(m):
            value = derivative_at(n_t, k, z)
            if abs(value) > _INTERP_RTOL * term_size(n_t, k, z):
                raise DesignError(
                    f"interpolation condition fails at the plant zero s = {fmt_complex(z)}{where} "
                    f"(multiplicity {m}): {_must_vanish('T', m)} there so that Y = T/P "
                    f"is stable, but {_deriv_name('T', k, z)} = "
                    f"{fmt_complex(value / np.polyval(d_t, z))}"
                )
    zero_factor = roots_factor(zeros)
    # Rebuild N_T with the exact factor: the T the loop will actually give.
    n_t_red = deflate(n_t, zero_factor)
    n_t = np.polymul(zero_factor, n_t_red)
    n_p_red = deflate(n_p, zero_factor)

    # Sensitivity numerator; drop the leading residue when T(inf) = 1.
    n_s = trim_lead(np.polysub(d_t, n_t), np.polyadd(np.abs(d_t), np.abs(pad(n_t, len(d_t)))))
    if not np.any(n_s):
        raise DesignError("T = 1: S = 1 - T is zero and G = Y/S does not exist")

    # Poles of P in the closed RHP: S must vanish there to multiplicity m.
    poles = unstable_roots(d_p, scale)
    for p, m in poles:
        for k in range(m):
            value = derivative_at(n_s, k, p)
            size = term_size(d_t, k, p) + term_size(n_t, k, p)
            if abs(value) > _INTERP_RTOL * size:
                s_k = value / np.polyval(d_t, p)
                t_k = (1.0 - s_k) if k == 0 else -s_k
                raise DesignError(
                    f"interpolation condition fails at the plant pole s = {fmt_complex(p)} "
                    f"(multiplicity {m}): {_must_vanish('S = 1 - T', m)} there so that "
                    f"P S is stable, but {_deriv_name('S', k, p)} = {fmt_complex(s_k)} "
                    f"({_deriv_name('T', k, p)} = {fmt_complex(t_k)})"
                )
    pole_factor = roots_factor(poles)
    n_s_red = deflate(n_s, pole_factor)
    d_p_red = deflate(d_p, pole_factor)

    # Y = T/P = N_T D_P / (D_T N_P), unstable zero factor of P cancelled.
    n_y, d_y = positive_lead(*cancel_common(np.polymul(n_t_red, d_p), np.polymul(d_t, n_p_red)))
    for r, m in root_clusters(d_y, scale):
        if unstable(r, scale):
            raise DesignError(
                f"Y = T/P is not stable: pole at s = {fmt_complex(r)} (multiplicity {m})"
            )
    # G = N_T D_P / (N_P (D_T - N_T)) with both unstable factors cancelled.
    n_g, d_g = positive_lead(
        *cancel_common(np.polymul(n_t_red, d_p_red), np.polymul(n_p_red, n_s_red))
    )
    if degree(n_g) > degree(d_g):
        raise DesignError(
            f"G = Y/S is improper (numerator degree {degree(n_g)} > denominator degree "
            f"{degree(d_g)}) because T(inf) = 1; choose a strictly proper T"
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


def _verify(
    n_g: Poly, d_g: Poly, n_p: Poly, d_p: Poly, n_t: Poly, d_t: Poly, scale: float
) -> None:
    """Check the loop G, P is internally stable and closes to T (never expected to fail)."""
    char = np.polyadd(np.polymul(d_g, d_p), np.polymul(n_g, n_p))
    for r, m in root_clusters(char, scale):
        if unstable(r, scale):
            raise DesignError(
                f"internal check failed: the loop's characteristic polynomial has a root "
                f"at s = {fmt_complex(r)} (multiplicity {m}); the design is numerically unreliable"
            )
    mags = [abs(r) for p in (n_g, d_g, n_p, d_p, n_t, d_t) if degree(p) > 0 for r in np.roots(p)]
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
    at = fmt_complex(s0)
    if k == 0:
        return f"{name}({at})"
    if k <= 3:
        return f"{name}{chr(39) * k}({at})"
    return f"d^{k}{name}/ds^{k}({at})"
