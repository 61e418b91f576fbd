"""The 6-DOF cascade of paper Figures 7 and 8: inner joint loops, decoupled outer loops.

Every joint ``j`` has

- an inner joint loop, taken as its designed closed loop
  ``T_in = (3 tau s + 1) / (tau s + 1)^3`` (paper Eq. 42; the simplification the
  paper's Section 6 makes: the feedback-linearized Youla joint loop equals its T);
- an outer controller ``G_out``: the model-linearization Youla design (Eqs. 62-69)
  with ``C1 = 1`` on the plant ``T_in``, for ``T_out = wn^2/(s^2 + 2 zeta wn s +
  wn^2)``. ``C1 = 1`` because the outer error is already expressed in joint
  coordinates: the stage maps its image-space (or pose-space) error through the
  inverse of the linearized sensor model (an image Jacobian), which decouples the
  6-DOF loop into six identical SISO loops (:func:`outer_controller`).

The joint reference is ``q_R = q_ff(t) + G_out e`` (feedforward plus feedback).
The error ``e`` (6,) in joint coordinates is a *sampled* signal: a stage computes
it from the camera at each frame (``measure``) and it is held until the next
frame (sampled-data mode of :func:`servocell.sim.integrate.simulate`); the
continuous parts (inner loops, controllers) are integrated with RK4.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import control as ct
import numpy as np

from servocell.control import youla
from servocell.sim.lti import LTIBlock

__all__ = ["Cascade", "outer_controller", "time_grid"]


def outer_controller(tau_in: float, wn: float, zeta: float) -> ct.TransferFunction:
    """Per-channel ``G_out`` (joint error rad -> joint reference rad), Youla, C1 = 1."""
    return youla.controller(
        youla.camera_linearized_plant(1.0, tau_in), youla.t_second_order(wn, zeta)
    )


def time_grid(
    period: float, dt: float, output_dt: float, horizon: float
) -> tuple[float, float, float]:
    """Step, output spacing and horizon (s) adjusted so each is a multiple of the last.

    ``simulate`` needs the frame period to be a multiple of the step, and the
    horizon and output spacing multiples of the step: the step is shrunk to
    ``period / ceil(period / dt)`` (any frame rate works), the output spacing and
    horizon rounded to whole steps (the horizon up).
    """
    n = max(1, math.ceil(period / dt - 1e-9))
    dt = period / n
    every = max(1, round(output_dt / dt))
    out = every * dt
    horizon = math.ceil(horizon / out - 1e-9) * out
    return dt, out, horizon


@dataclass(eq=False)
class Cascade:
    """Six decoupled cascades as a sampled-data system for ``simulate`` (batch 1).

    Attributes
    ----------
    tau_in, wn, zeta : float
        Inner time constant (s), outer natural frequency (rad/s) and damping.
    period : float
        Camera frame period, s: ``measure`` is called once per period.
    q0 : (6,) ndarray
        Joint angles (model, i.e. without the stage's disturbance) at rest at t = 0, rad.
    q_ff : callable ``t -> (6,)``
        Feedforward joint reference, rad.
    measure : callable ``(t, q_model (6,), q_R (6,)) -> e (6,)``
        The stage's sensor path: the joint-space error at a frame, rad.
    """

    tau_in: float
    wn: float
    zeta: float
    period: float
    q0: np.ndarray
    q_ff: Callable[[float], np.ndarray]
    measure: Callable[[float, np.ndarray, np.ndarray], np.ndarray]
    inner: LTIBlock = field(init=False)
    outer: LTIBlock = field(init=False)

    def __post_init__(self) -> None:
        self.inner = LTIBlock.from_tf(youla.inner_loop(self.tau_in))
        self.outer = LTIBlock.from_tf(outer_controller(self.tau_in, self.wn, self.zeta))
        self.q0 = np.asarray(self.q0, float)

    @property
    def nx(self) -> int:
        """Continuous states: 6 inner loops then 6 controllers."""
        return 6 * (self.inner.n + self.outer.n)

    nz = 6

    def initial_state(self) -> np.ndarray:
        """(1, nx): inner loops at rest at ``q0``, controllers at zero."""
        unit = self.inner.dc_state(1.0)[0]  # inner loop at rest for a unit reference
        xi = self.q0[:, None] * unit[None, :]
        return np.concatenate([xi.ravel(), np.zeros(6 * self.outer.n)])[None]

    def _split(self, x: np.ndarray):
        ni = 6 * self.inner.n
        return x[0, :ni].reshape(6, -1), x[0, ni:].reshape(6, -1)

    def joints(self, x: np.ndarray) -> np.ndarray:
        """Model joint angles (6,) rad (inner-loop outputs) of a state (1, nx)."""
        xi, _ = self._split(x)
        return xi @ self.inner.C[0]

    def reference(self, t: float, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Joint reference ``q_R`` (6,) rad."""
        _, xc = self._split(x)
        return self.q_ff(t) + self.outer.output(xc, z[0])

    def derivatives(self, t: float, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """State derivatives (1, nx) with the held error ``z`` (1, 6)."""
        xi, xc = self._split(x)
        q_R = self.reference(t, x, z)
        return np.concatenate(
            [self.inner.derivatives(xi, q_R).ravel(), self.outer.derivatives(xc, z[0]).ravel()]
        )[None]

    def update(self, t: float, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """A camera frame: the new held error (1, 6)."""
        return np.asarray(self.measure(t, self.joints(x), self.reference(t, x, z)), float)[None]

    def outputs(self, t: float, x: np.ndarray, z: np.ndarray) -> dict[str, np.ndarray]:
        """``q`` (model joints) and ``q_R``, (1, 6) each, rad; ``e`` the held error."""
        return {
            "q": self.joints(x)[None],
            "q_R": self.reference(t, x, z)[None],
            "e": z.copy(),
        }
