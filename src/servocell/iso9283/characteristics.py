"""ISO 9283:1998 pose characteristics from measured poses (section 7.2 of the standard).

Pure functions on arrays: a study of ``n`` attained poses at one commanded pose gives

- pose accuracy ``AP``: the distance from the commanded position to the barycentre of
  the attained positions, ``AP_p = |mean_j x_j - x_c|``, with its components
  ``AP_x, AP_y, AP_z`` (signed, m);
- pose repeatability ``RP_l = mean(l) + 3 S_l``, ``l_j = |x_j - mean|``, ``S_l`` the
  sample standard deviation of the ``l_j`` (``n - 1`` in the denominator), m;
- for orientations, the angles ``a, b, c`` (rad) of ``R_c^T R_j`` (attained relative to
  commanded, :func:`xyz_angles`): ``AP_a = mean(a_j)`` (and b, c) and
  ``RP_a = 3 S_a`` (the standard writes ``+-3 S_a``). Taking the angles of the relative
  rotation rather than differences of absolute angles means nothing wraps at
  +-180 deg, whatever the commanded orientation.

:func:`multidirectional_variation` is the multidirectional pose accuracy variation
``vAP`` (the largest distance between the barycentres reached from different approach
directions). :func:`expected_rp_isotropic` is the mean ``RP_l`` of a study whose
attained positions scatter as an isotropic Gaussian, derived in its docstring; the
tests check it against simulated studies.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from servocell._validate import as_array, positive, whole
from servocell.errors import InputError

__all__ = [
    "PoseCharacteristics",
    "expected_rp_gaussian",
    "expected_rp_isotropic",
    "multidirectional_variation",
    "pose_characteristics",
    "xyz_angles",
]


def xyz_angles(R) -> np.ndarray:
    """The x-y-z angles ``(a, b, c)`` (rad) of rotation(s) ``R`` (..., 3, 3).

    Convention: ``R = Rx(a) @ Ry(b) @ Rz(c)``, a rotation by ``a`` about x, then by
    ``b`` about the new y, then by ``c`` about the newest z (``scipy``'s intrinsic
    ``"XYZ"``). ``b`` is in [-pi/2, pi/2]; ``a`` and ``c`` in (-pi, pi]. Pose errors are
    small rotations, far from the gimbal lock at ``b = +-pi/2``.

    Returns
    -------
    (..., 3) ndarray, rad
    """
    R = np.asarray(R, dtype=float)
    if R.shape[-2:] != (3, 3):
        raise InputError("R", "rotation matrices of shape (..., 3, 3)", f"shape {R.shape}")
    a = np.arctan2(-R[..., 1, 2], R[..., 2, 2])
    b = np.arctan2(R[..., 0, 2], np.hypot(R[..., 1, 2], R[..., 2, 2]))
    c = np.arctan2(-R[..., 0, 1], R[..., 0, 0])
    return np.stack([a, b, c], axis=-1)


@dataclass(frozen=True)
class PoseCharacteristics:
    """ISO 9283 pose accuracy and repeatability at one commanded pose.

    Attributes
    ----------
    n : int
        Number of attained poses (cycles).
    AP_p : float
        Position accuracy, m: distance from the commanded position to the barycentre.
    AP_x, AP_y, AP_z : float
        Barycentre minus commanded position, per axis, m (signed).
    RP_l : float
        Position repeatability ``mean(l) + 3 S_l``, m.
    l_mean, S_l : float
        The two terms of ``RP_l``, m.
    AP_a, AP_b, AP_c : float or None
        Orientation accuracy, rad: mean x-y-z angles of ``R_c^T R_j``.
    RP_a, RP_b, RP_c : float or None
        Orientation repeatability ``3 S`` of those angles, rad (the ``+-`` band's
        half-width).
    """

    n: int
    AP_p: float
    AP_x: float
    AP_y: float
    AP_z: float
    RP_l: float
    l_mean: float
    S_l: float
    AP_a: float | None = None
    AP_b: float | None = None
    AP_c: float | None = None
    RP_a: float | None = None
    RP_b: float | None = None
    RP_c: float | None = None

    def as_dict(self) -> dict[str, float | int | None]:
        """JSON-ready dict of every field (m, rad)."""
        return asdict(self)


def _rotations(name: str, value, shape: tuple[int | None, ...]) -> np.ndarray:
    R = as_array(name, value, shape)
    err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max()
    if err > 1e-6 or np.any(np.linalg.det(R) < 0):
        raise InputError(
            name, "rotation matrices (orthonormal, det +1)", f"R^T R - I up to {err:.3g}"
        )
    return R


def pose_characteristics(
    positions,
    commanded,
    orientations=None,
    commanded_orientation=None,
) -> PoseCharacteristics:
    """AP and RP of ``n`` attained poses at one commanded pose (ISO 9283:1998, 7.2).

    Parameters
    ----------
    positions : (n, 3) array_like, m
        Attained positions ``x_j``, n >= 2.
    commanded : (3,) array_like, m
        Commanded position ``x_c``, same frame.
    orientations : (n, 3, 3) array_like, optional
        Attained orientations (rotation matrices, same frame).
    commanded_orientation : (3, 3) array_like, optional
        Commanded orientation; required with ``orientations``.

    Returns
    -------
    PoseCharacteristics
    """
    x = as_array("positions", positions, (None, 3))
    n = len(x)
    if n < 2:
        raise InputError("positions", "at least 2 attained poses", f"{n}")
    xc = as_array("commanded", commanded, (3,))
    bary = x.mean(axis=0)
    ap = bary - xc
    dist = np.linalg.norm(x - bary, axis=1)  # the standard's l_j
    l_mean = float(dist.mean())
    S_l = float(dist.std(ddof=1))
    orient: dict[str, float] = {}
    if (orientations is None) != (commanded_orientation is None):
        raise InputError(
            "orientations",
            "orientations and commanded_orientation given together",
            "only one of them",
        )
    if orientations is not None:
        R = _rotations("orientations", orientations, (n, 3, 3))
        Rc = _rotations("commanded_orientation", commanded_orientation, (3, 3))
        abc = xyz_angles(Rc.T @ R)
        mean = abc.mean(axis=0)
        rp = 3.0 * abc.std(axis=0, ddof=1)
        orient = {
            "AP_a": float(mean[0]),
            "AP_b": float(mean[1]),
            "AP_c": float(mean[2]),
            "RP_a": float(rp[0]),
            "RP_b": float(rp[1]),
            "RP_c": float(rp[2]),
        }
    return PoseCharacteristics(
        n=n,
        AP_p=float(np.linalg.norm(ap)),
        AP_x=float(ap[0]),
        AP_y=float(ap[1]),
        AP_z=float(ap[2]),
        RP_l=l_mean + 3.0 * S_l,
        l_mean=l_mean,
        S_l=S_l,
        **orient,
    )


def multidirectional_variation(positions_by_direction: Sequence) -> float:
    """Multidirectional pose accuracy variation ``vAP_p`` (m), ISO 9283:1998, 7.2.3.

    The largest distance between the barycentres of the positions attained at one
    commanded pose when it is approached from different directions.

    Parameters
    ----------
    positions_by_direction : sequence of (n_k, 3) array_like, m
        One array of attained positions per approach direction (at least 2).
    """
    if len(positions_by_direction) < 2:
        raise InputError(
            "positions_by_direction", "at least 2 approach directions", len(positions_by_direction)
        )
    bary = np.array(
        [
            as_array(f"positions_by_direction[{k}]", p, (None, 3)).mean(axis=0)
            for k, p in enumerate(positions_by_direction)
        ]
    )
    d = np.linalg.norm(bary[:, None, :] - bary[None, :, :], axis=-1)
    return float(d.max())


def expected_rp_isotropic(sigma: float, n: int = 30, first_order: bool = True) -> float:
    """Mean ``RP_l`` (m) of ``n`` positions scattered as ``N(x0, sigma^2 I_3)``.

    Derivation. ``x_j - xbar ~ N(0, (n - 1)/n sigma^2 I)``, so
    ``l_j = s chi_3`` with ``s = sigma sqrt((n - 1)/n)`` and ``chi_3`` the chi
    distribution with 3 degrees of freedom: mean ``mu = 2 sqrt(2/pi)``, variance
    ``v = 3 - mu^2``, and ``E chi^3 = 4 mu``, ``E chi^4 = 15``, which give its kurtosis
    ``k = (E chi^4 - 4 mu E chi^3 + 6 mu^2 E chi^2 - 3 mu^4) / v^2 = 3.108``.
    Hence ``E[mean l] = s mu`` exactly. ``S_l`` is the square root of an unbiased
    variance estimate; to first order in ``1/n`` (delta method,
    ``Var(S^2) = v^2 (2/(n-1) + (k-3)/n)``),
    ``E[S_l] = s sqrt(v) (1 - 1/(4 (n-1)) - (k-3)/(8 n))``. The ``l_j`` share ``xbar``,
    which correlates them weakly; that effect is of higher order and left out.

    ``RP = s (mu + 3 sqrt(v) b)``, with ``b`` the bracket above, or ``b = 1`` when
    ``first_order`` is false (the plain chi result, 0.55 % high at n = 30).

    Parameters
    ----------
    sigma : float
        Standard deviation per axis, m.
    n : int
        Poses per study (>= 2).
    first_order : bool
        Include the first-order small-sample bias of ``S_l``.
    """
    sigma = positive("sigma", sigma)
    whole("n", n, 2, "an int >= 2")
    mu = 2.0 * math.sqrt(2.0 / math.pi)
    v = 3.0 - mu**2
    m4 = 15.0 - 4.0 * mu * (4.0 * mu) + 6.0 * mu**2 * 3.0 - 3.0 * mu**4
    kurt = m4 / v**2
    b = 1.0 - 1.0 / (4.0 * (n - 1)) - (kurt - 3.0) / (8.0 * n) if first_order else 1.0
    s = sigma * math.sqrt((n - 1) / n)
    return s * (mu + 3.0 * math.sqrt(v) * b)


@functools.lru_cache(maxsize=4)
def _normal_sample(samples: int, seed: int) -> np.ndarray:
    """A fixed standard-normal sample (samples, 3), cached: calibration loops reuse it."""
    z = np.random.default_rng(seed).standard_normal((samples, 3))
    z.setflags(write=False)
    return z


def expected_rp_gaussian(cov, n: int = 30, *, samples: int = 200_000, seed: int = 0) -> float:
    """Mean ``RP_l`` (m) of ``n`` positions scattered as ``N(x0, cov)``, any covariance.

    The same derivation as :func:`expected_rp_isotropic`, with the moments of
    ``l = |y|``, ``y ~ N(0, (n - 1)/n cov)``, taken from ``samples`` draws of a fixed
    ``seed`` (deterministic): ``RP = E l + 3 sd(l) (1 - 1/(4 (n-1)) - (k - 3)/(8 n))``,
    ``k`` the kurtosis of ``l``.

    Parameters
    ----------
    cov : (3, 3) array_like, m^2
        Covariance of the attained positions (symmetric positive semi-definite).
    n : int
        Poses per study.
    samples, seed : int
        Size and seed of the moment sample.
    """
    C = as_array("cov", cov, (3, 3))
    whole("n", n, 2, "an int >= 2")
    w, V = np.linalg.eigh(0.5 * (C + C.T))
    if w.min() < -1e-12 * max(w.max(), 1e-300):
        raise InputError("cov", "a positive semi-definite covariance", cov)
    z = _normal_sample(int(samples), int(seed))
    y = (z * np.sqrt(np.clip(w, 0.0, None) * (n - 1) / n)) @ V.T
    dist = np.linalg.norm(y, axis=1)
    m, sd = dist.mean(), dist.std()
    if sd == 0.0:
        return 0.0
    kurt = np.mean((dist - m) ** 4) / sd**4
    return float(m + 3.0 * sd * (1.0 - 1.0 / (4.0 * (n - 1)) - (kurt - 3.0) / (8.0 * n)))
