"""Joint reference generators: ``q_R(t)`` for a batch of runs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from servocell._validate import as_array, positive
from servocell.geometry import quintic_blend


@dataclass(frozen=True, eq=False)
class StepReference:
    """A constant target ``q_R`` from ``t = 0``.

    Attributes
    ----------
    target : (B, n) ndarray, rad
    """

    target: np.ndarray

    def __call__(self, t: float) -> np.ndarray:
        """``q_R(t)``, (B, n), rad."""
        return self.target


@dataclass(frozen=True, eq=False)
class QuinticReference:
    """Quintic (rest-to-rest, zero end velocity and acceleration) move over ``duration`` s.

    Attributes
    ----------
    start, target : (B, n) ndarray, rad
    duration : float, s
    """

    start: np.ndarray
    target: np.ndarray
    duration: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", as_array("start", self.start))
        object.__setattr__(self, "target", as_array("target", self.target))
        object.__setattr__(self, "duration", positive("duration", self.duration))

    def __call__(self, t: float) -> np.ndarray:
        """``q_R(t)``, (B, n), rad."""
        s = min(max(t / self.duration, 0.0), 1.0)
        blend = quintic_blend(s)
        return self.start + (self.target - self.start) * blend

    def peak_speed(self) -> np.ndarray:
        """Largest reference speed per joint, (B, n), rad/s (1.875 |dq| / T at mid-move)."""
        return 1.875 * np.abs(self.target - self.start) / self.duration
