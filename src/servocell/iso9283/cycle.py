"""The ISO 9283 test cycle: which pose, from where, how often, how fast (ISO 9283:1998, 6.7-6.10).

- Pose accuracy and repeatability: ``n = 30`` cycles, each ``P1, P5, P4, P3, P2``
  (:data:`servocell.iso9283.cube.ISO_ORDER`); with the order fixed each pose is
  approached from the same pose, hence from the same direction, every cycle
  (unidirectional).
- Multidirectional pose accuracy variation ``vAP`` (optional): each pose approached
  from three mutually perpendicular directions parallel to the cube's axes: from a
  pre-pose at ``approach_distance`` along +x, +y and +z of the cube's axes (moving
  towards -x, -y, -z).
- Stabilization time and overshoot: 3 cycles, the largest value reported.
- Test conditions: rated load, and 100 %, 50 % and 10 % of the rated speed.

The plan is data; a study (:mod:`servocell.iso9283.robot_alone`) runs it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from servocell._validate import positive, whole
from servocell.errors import InputError
from servocell.iso9283.cube import ISO_ORDER, TestCube

__all__ = ["CyclePlan", "Leg", "cycle_plan"]


@dataclass(frozen=True)
class Leg:
    """One move of the cycle.

    Attributes
    ----------
    cycle : int
        0-based cycle number.
    pose : int
        0-based index of the pose reached (0 = P1).
    start : (3,) ndarray, m
        Where the move starts (the previous pose, or the vAP pre-pose).
    direction : str
        ``"cycle"`` for the standard sequence, ``"+x"``, ``"+y"``, ``"+z"`` for a vAP
        approach from that side.
    """

    cycle: int
    pose: int
    start: np.ndarray
    direction: str


@dataclass(frozen=True)
class CyclePlan:
    """An ISO 9283 test plan on a cube.

    Attributes
    ----------
    cube : TestCube
    cycles : int
        Cycles for AP and RP (standard: 30).
    order : tuple of int
        Poses of one cycle (0-based).
    speed_fractions : tuple of float
        Fractions of rated speed to test (standard: 1.0, 0.5, 0.1).
    multidirectional : bool
        Also plan the vAP approaches.
    approach_distance : float
        Distance of the vAP pre-poses, m.
    stabilization_cycles : int
        Cycles for PSt and PSo (standard: 3).
    load : str
        Label of the load condition (the standard's: rated load).
    """

    cube: TestCube
    cycles: int = 30
    order: tuple[int, ...] = ISO_ORDER
    speed_fractions: tuple[float, ...] = (1.0, 0.5, 0.1)
    multidirectional: bool = False
    approach_distance: float = 0.1
    stabilization_cycles: int = 3
    load: str = "rated"

    def legs(self) -> list[Leg]:
        """The unidirectional legs, in order: ``cycles * len(order)`` moves."""
        P = self.cube.positions
        out = []
        prev = self.order[-1]  # the cycle is closed: P1 is reached from P2
        for c in range(self.cycles):
            for k in self.order:
                out.append(Leg(c, k, P[prev].copy(), "cycle"))
                prev = k
        return out

    def multidirectional_legs(self) -> list[Leg]:
        """The vAP legs: for each cycle and pose, one approach from +x, +y and +z."""
        if not self.multidirectional:
            return []
        P = self.cube.positions
        A = self.cube.axes
        out = []
        for c in range(self.cycles):
            for k in self.order:
                for j, name in enumerate(("+x", "+y", "+z")):
                    out.append(Leg(c, k, P[k] + self.approach_distance * A[:, j], name))
        return out


def cycle_plan(
    cube: TestCube,
    cycles: int = 30,
    *,
    speed_fractions=(1.0, 0.5, 0.1),
    multidirectional: bool = False,
    approach_distance: float = 0.1,
    stabilization_cycles: int = 3,
) -> CyclePlan:
    """An ISO 9283 plan on ``cube`` (module docstring); arguments as :class:`CyclePlan`."""
    for name, value in (("cycles", cycles), ("stabilization_cycles", stabilization_cycles)):
        whole(name, value, 2, "an int >= 2")
    fr = tuple(float(f) for f in np.atleast_1d(speed_fractions))
    if not fr or any(not (0.0 < f <= 1.0) for f in fr):
        raise InputError("speed_fractions", "fractions of rated speed in (0, 1]", speed_fractions)
    return CyclePlan(
        cube=cube,
        cycles=int(cycles),
        speed_fractions=fr,
        multidirectional=bool(multidirectional),
        approach_distance=positive("approach_distance", approach_distance),
        stabilization_cycles=int(stabilization_cycles),
    )
