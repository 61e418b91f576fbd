"""The plants and closed loops of the paper, as python-control transfer functions.

The feedback-linearized joint ``1/s^2`` (Eqs. 24, 27), the closed loop the
Youla design gives it (Eq. 32) and its controller in closed form (corrected
Eqs. 35-36), that loop seen as the inner loop of the camera and tool loops
(Eq. 42), the second-order outer closed loop (Eqs. 67, 76) and the outer-loop
plant of the model-linearization design (Eq. 65). Time constants in s,
frequencies in rad/s; the derivations are in :mod:`servocell.control.youla`.
"""

from __future__ import annotations

import control as ct

from servocell._validate import finite_float, positive
from servocell.errors import InputError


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
    is ``1/tau`` (100 rad/s: ``tau = 0.01`` s). See :mod:`servocell.control.youla` for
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
        Inner-loop time constant ``tau_in_s``, s (> 0).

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


def camera_linearized_plant(C1: float, tau_in_s: float) -> ct.TransferFunction:
    """Outer-loop plant ``C1 (3 tau_in_s s + 1)/(tau_in_s s + 1)^3`` (paper Eq. 65).

    The inner joint loop (Eq. 42) followed by the camera model linearized
    about its operating point (Eq. 64, offset ``C2`` removed).

    Parameters
    ----------
    C1 : float
        Slope of the image coordinate in the joint angle, image units/rad
        (m/rad on the metric image plane, px/rad in pixels); finite, nonzero.
        See :mod:`servocell.control.linearization_gains`.
    tau_in_s : float
        Inner-loop time constant, s (> 0).

    Returns
    -------
    control.TransferFunction
        From joint target (rad) to image coordinate (image units).
    """
    c1 = finite_float("C1", C1)
    if c1 == 0.0:
        raise InputError("C1", "a finite nonzero number", C1)
    return c1 * inner_loop(positive("tau_in_s", tau_in_s))
