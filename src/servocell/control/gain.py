"""Gains of the visual-servoing laws: constant, adaptive, and the smooth start.

Every law in :mod:`servocell.control` (IBVS, PBVS, 2.5D) has the task-function form
``v = -lambda(e1) e1`` with ``e1 = L^+ e`` (the error mapped to a camera twist, m and
rad). This module holds what the laws share:

- :class:`AdaptiveGain`, ViSP's ``vpAdaptiveGain``
  ``lambda(x) = (g0 - g_inf) exp(-s0 x / (g0 - g_inf)) + g_inf``: large near the goal
  (fast final convergence) and small far from it (moderate initial speeds);
- :func:`gain_value`, a float or an :class:`AdaptiveGain` evaluated at
  ``x = ||e1||_inf``;
- :func:`control_law`, ViSP's ``vpServo::computeControlLaw(t)`` with its continuous
  sequencing (Mansard & Chaumette, IEEE T-RO 23(1), 2007)::

      v(t) = -lambda(e1) e1(t) + lambda(e1) e1(0) exp(-mu t)

  which starts from ``v(0) = 0`` instead of a velocity step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from servocell._validate import as_array, positive
from servocell.errors import InputError

__all__ = ["AdaptiveGain", "Gain", "check_gain", "check_mu", "control_law", "gain_value"]


@dataclass(frozen=True)
class AdaptiveGain:
    """ViSP's adaptive gain ``lambda(x) = a exp(-b x) + c``.

    With ``a = gain_zero - gain_inf``, ``b = slope_zero / a`` and ``c = gain_inf``:
    ``lambda(0) = gain_zero``, ``lambda(inf) = gain_inf`` and
    ``lambda'(0) = -slope_zero``. Constant (``gain_zero``) when
    ``gain_zero == gain_inf``.

    Parameters
    ----------
    gain_zero : float
        Gain at ``x = 0`` (at the goal), 1/s, > 0.
    gain_inf : float
        Gain as ``x -> inf`` (far from the goal), 1/s, ``0 < gain_inf <= gain_zero``.
    slope_zero : float
        ``-dlambda/dx`` at 0, 1/s per unit of ``x`` (m or rad for ``||e1||_inf``),
        > 0 (ignored when the gain is constant).
    """

    gain_zero: float
    gain_inf: float
    slope_zero: float

    def __post_init__(self) -> None:
        g0 = positive("gain_zero", self.gain_zero)
        gi = positive("gain_inf", self.gain_inf)
        if gi > g0:
            # a < 0 would make b < 0 and lambda(x) -> -inf: a growing gain that
            # turns negative, which no law wants.
            raise InputError("gain_inf", f"a gain <= gain_zero = {g0!r} (1/s)", gi)
        s0 = float(self.slope_zero)
        if not (math.isfinite(s0) and (s0 > 0.0 or g0 == gi)):
            raise InputError("slope_zero", "a finite slope > 0 (1/s per unit of x)", s0)
        object.__setattr__(self, "gain_zero", g0)
        object.__setattr__(self, "gain_inf", gi)
        object.__setattr__(self, "slope_zero", s0)

    @property
    def constant(self) -> bool:
        """True when ``gain_zero == gain_inf`` (the gain does not depend on ``x``)."""
        return self.gain_zero == self.gain_inf

    def __call__(self, x: float | np.ndarray) -> float | np.ndarray:
        """``lambda(x)`` for ``x >= 0`` (scalar or array), 1/s."""
        xa = np.asarray(x, dtype=float)
        if not np.all(np.isfinite(xa)) or np.any(xa < 0.0):
            raise InputError("x", "finite values >= 0 (a norm)", x)
        if self.constant:
            out = np.full_like(xa, self.gain_zero)
        else:
            a = self.gain_zero - self.gain_inf
            out = a * np.exp(-(self.slope_zero / a) * xa) + self.gain_inf
        return float(out) if out.ndim == 0 else out


Gain = float | AdaptiveGain


def check_gain(gain: object, name: str = "gain") -> float | AdaptiveGain:
    """A validated gain: a float > 0 (1/s) or an :class:`AdaptiveGain`."""
    if isinstance(gain, AdaptiveGain):
        return gain
    if isinstance(gain, bool) or not isinstance(gain, int | float | np.integer | np.floating):
        raise InputError(name, "a float > 0 (1/s) or an AdaptiveGain", gain)
    return positive(name, gain)


def check_mu(mu: object, name: str = "smooth_start_mu") -> float | None:
    """A validated smooth-start rate: None (off) or a float > 0, 1/s."""
    if mu is None:
        return None
    if isinstance(mu, bool) or not isinstance(mu, int | float | np.integer | np.floating):
        raise InputError(name, "None or a float > 0 (1/s)", mu)
    return positive(name, mu)


def gain_value(gain: float | AdaptiveGain, e1: np.ndarray) -> float:
    """The gain, 1/s, for the twist-space error ``e1`` (6,): ``lambda(||e1||_inf)``."""
    if isinstance(gain, AdaptiveGain):
        return float(gain(float(np.max(np.abs(e1)))))
    return float(gain)


def control_law(
    e1: np.ndarray,
    gain: float | AdaptiveGain,
    smooth_start_mu: float | None = None,
    t: float = 0.0,
    e1_initial: np.ndarray | None = None,
) -> np.ndarray:
    """Camera twist ``-lambda(e1) e1 [+ lambda(e1) e1(0) exp(-mu t)]`` (6,), m/s, rad/s.

    Parameters
    ----------
    e1 : (6,) array_like
        ``L^+ e``: the feature error mapped to the twist space, m and rad.
    gain : float or AdaptiveGain
        ``lambda``, 1/s (an adaptive gain is evaluated at ``||e1||_inf``).
    smooth_start_mu : float, optional
        ``mu`` > 0, 1/s, of the smooth start; None for the plain law.
    t : float
        Time since the start of the task, s, >= 0 (only used with a smooth start).
    e1_initial : (6,) array_like, optional
        ``e1(0)``, stored by the caller at ``t = 0``. With a smooth start it is
        required for ``t > 0``; at ``t == 0`` it defaults to ``e1`` (``v(0) = 0``).
    """
    e1 = as_array("e1", e1, (6,))
    if smooth_start_mu is None:
        return control_law_unchecked(e1, gain)
    t = float(t)
    if not (math.isfinite(t) and t >= 0.0):
        raise InputError("t", "a time >= 0 (s)", t)
    if e1_initial is None:
        if t != 0.0:
            raise InputError(
                "e1_initial",
                "e1(0) (6,) stored at t = 0 (the smooth start needs it for t > 0)",
                None,
            )
        e1_initial = e1
    return control_law_unchecked(
        e1, gain, smooth_start_mu, t, as_array("e1_initial", e1_initial, (6,))
    )


def control_law_unchecked(
    e1: np.ndarray,
    gain: float | AdaptiveGain,
    smooth_start_mu: float | None = None,
    t: float = 0.0,
    e1_initial: np.ndarray | None = None,
) -> np.ndarray:
    """:func:`control_law` of checked arguments (``e1_initial`` given with a smooth
    start): no checks, what a law calls per frame on the arrays it built."""
    lam = gain_value(gain, e1)
    v = -lam * e1
    if smooth_start_mu is None:
        return v
    return v + lam * e1_initial * math.exp(-smooth_start_mu * t)
