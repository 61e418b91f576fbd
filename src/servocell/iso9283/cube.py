"""The ISO 9283 test cube and its five test poses (ISO 9283:1998, 6.8).

Layout (ISO 9283:1998, section 6.8 "Definitions of poses to be tested", as the
standard's figures lay it out; section numbers from the standard's table of contents):

- a cube in the part of the workspace most used, its edges parallel to the robot's
  base axes (here: the axes of ``axes``, by default the base frame's);
- corners numbered ``C1 (-,-,-)``, ``C2 (+,-,-)``, ``C3 (+,+,-)``, ``C4 (-,+,-)``,
  ``C5 (-,-,+)``, ``C6 (+,-,+)``, ``C7 (+,+,+)``, ``C8 (-,+,+)`` in the cube's
  axes, so that the standard's four measuring planes ``C1-C2-C7-C8`` (the default),
  ``C2-C3-C8-C5``, ``C3-C4-C5-C6`` and ``C4-C1-C6-C7`` are its four diagonal planes
  (each holds two opposite edges);
- ``P1`` at the cube's centre (the crossing of the plane's diagonals); ``P2``-``P5`` on
  the plane's two diagonals, each at ``fraction`` (standard: (10 +- 2) %) of the
  diagonal's length from a corner. We put ``P2, P3, P4, P5`` near the plane's
  corners in the order its name lists them (``C1, C2, C7, C8`` by default); check the
  assignment against your copy of the standard's figure if a report must match it
  point by point: AP and RP per pose do not depend on it, the visiting order does;
- every pose has the same commanded orientation (``orientation``);
- the cycle visits ``P1, P5, P4, P3, P2`` and back to ``P1`` (:data:`ISO_ORDER`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from servocell._validate import as_array, positive
from servocell.errors import InputError, UnreachablePoseError
from servocell.robots.interface import Robot

__all__ = ["ISO_ORDER", "MEASURING_PLANES", "TestCube", "corners", "test_cube"]

#: Corner signs (8, 3) in the cube's axes, C1..C8.
_CORNER_SIGNS = np.array(
    [
        [-1, -1, -1],
        [1, -1, -1],
        [1, 1, -1],
        [-1, 1, -1],
        [-1, -1, 1],
        [1, -1, 1],
        [1, 1, 1],
        [-1, 1, 1],
    ],
    dtype=float,
)

#: The standard's four measuring planes, as 1-based corner numbers.
MEASURING_PLANES: dict[str, tuple[int, int, int, int]] = {
    "C1-C2-C7-C8": (1, 2, 7, 8),
    "C2-C3-C8-C5": (2, 3, 8, 5),
    "C3-C4-C5-C6": (3, 4, 5, 6),
    "C4-C1-C6-C7": (4, 1, 6, 7),
}

#: Visiting order of one cycle (0-based indices of P1..P5): P1, P5, P4, P3, P2.
ISO_ORDER: tuple[int, ...] = (0, 4, 3, 2, 1)


def corners(centre, size: float, axes=None) -> np.ndarray:
    """The eight corners C1..C8 (8, 3) m of a cube of edge ``size`` m about ``centre``."""
    centre = as_array("centre", centre, (3,))
    size = positive("size", size)
    A = np.eye(3) if axes is None else as_array("axes", axes, (3, 3))
    return centre + (0.5 * size * _CORNER_SIGNS) @ A.T


@dataclass(frozen=True)
class TestCube:
    """The five ISO 9283 test poses.

    Attributes
    ----------
    centre : (3,) ndarray, m
    size : float
        Edge length, m.
    plane : str
        Measuring plane, e.g. ``"C1-C2-C7-C8"``.
    fraction : float
        Distance of P2-P5 from the plane's corners, as a fraction of its diagonal.
    corners : (8, 3) ndarray, m
        C1..C8.
    positions : (5, 3) ndarray, m
        P1..P5 (row k is P(k+1)).
    orientation : (3, 3) ndarray
        Commanded orientation of every pose.
    axes : (3, 3) ndarray
        The cube's edge directions (columns), world.
    """

    __test__ = False  # not a pytest class, despite the name

    centre: np.ndarray
    size: float
    plane: str
    fraction: float
    corners: np.ndarray
    positions: np.ndarray
    orientation: np.ndarray
    axes: np.ndarray

    @property
    def poses(self) -> np.ndarray:
        """Commanded poses (5, 4, 4) of P1..P5."""
        T = np.tile(np.eye(4), (5, 1, 1))
        T[:, :3, :3] = self.orientation
        T[:, :3, 3] = self.positions
        return T

    @property
    def names(self) -> tuple[str, ...]:
        return ("P1", "P2", "P3", "P4", "P5")

    @property
    def diagonal(self) -> float:
        """Length of the measuring plane's diagonal (= the cube's space diagonal), m."""
        return float(np.sqrt(3.0) * self.size)

    def joint_solutions(self, robot: Robot, q_ref=None) -> np.ndarray:
        """One joint solution (5, n) rad per pose, each nearest the previous (or ``q_ref``).

        Raises
        ------
        UnreachablePoseError
            Naming the pose that ``robot`` cannot reach inside its joint limits.
        """
        out = []
        ref = q_ref
        for name, T in zip(self.names, self.poses, strict=True):
            try:
                q = robot.ikine(T, q_ref=ref)[0]
            except UnreachablePoseError as exc:
                raise UnreachablePoseError(
                    f"test cube pose {name} at {np.round(T[:3, 3], 4).tolist()} m: {exc}"
                ) from None
            out.append(q)
            ref = q
        return np.array(out)


def test_cube(
    centre,
    size: float,
    orientation=None,
    *,
    plane: str = "C1-C2-C7-C8",
    fraction: float = 0.1,
    axes=None,
) -> TestCube:
    """The ISO 9283 test cube and poses P1..P5 (module docstring for the layout).

    Parameters
    ----------
    centre : (3,) array_like, m
        Cube centre = P1.
    size : float, m
        Edge length.
    orientation : (3, 3) array_like, optional
        Commanded orientation of every pose (default identity).
    plane : str
        One of :data:`MEASURING_PLANES`.
    fraction : float
        Distance of P2-P5 from the corners along the diagonals, fraction of the
        diagonal; the standard allows 0.08 to 0.12.
    axes : (3, 3) array_like, optional
        Edge directions (columns); default the world axes. Pass the robot base's
        rotation for a cube parallel to its base frame.
    """
    if plane not in MEASURING_PLANES:
        raise InputError("plane", f"one of {sorted(MEASURING_PLANES)}", plane)
    fraction = positive("fraction", fraction)
    if not 0.08 <= fraction <= 0.12:
        raise InputError(
            "fraction", "a fraction of the diagonal in [0.08, 0.12] (ISO: 10 +- 2 %)", fraction
        )
    A = np.eye(3) if axes is None else as_array("axes", axes, (3, 3))
    if np.abs(A.T @ A - np.eye(3)).max() > 1e-9:
        raise InputError("axes", "an orthonormal (3, 3) matrix", axes)
    R = np.eye(3) if orientation is None else as_array("orientation", orientation, (3, 3))
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-9 or np.linalg.det(R) < 0:
        raise InputError("orientation", "a rotation matrix", orientation)
    C = corners(centre, size, A)
    centre = np.asarray(centre, float)
    plane_corners = C[[k - 1 for k in MEASURING_PLANES[plane]]]
    # each corner's diagonal runs through the centre to the opposite corner
    P = [centre] + [c + fraction * 2.0 * (centre - c) for c in plane_corners]
    return TestCube(
        centre=centre.copy(),
        size=float(size),
        plane=plane,
        fraction=fraction,
        corners=C,
        positions=np.array(P),
        orientation=R.copy(),
        axes=A.copy(),
    )


test_cube.__test__ = False  # type: ignore[attr-defined]  # a builder, not a pytest test
