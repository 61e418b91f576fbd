"""Classical image-based visual servoing (IBVS) of point features (paper Section 3).

Sign convention
---------------
This module uses the visual-servoing literature's convention (Chaumette & Hutchinson,
"Visual servo control, Part I", IEEE RAM 2006; ViSP's ``vpFeaturePoint``)::

    s_dot = L @ v_c,        v_c = (vx, vy, vz, wx, wy, wz)

where ``v_c`` is the twist of the *camera itself* (linear velocity of its optical
centre, m/s, and angular velocity, rad/s), both expressed in the camera frame, and the
observed points are static. A static point then moves in the camera frame as
``P_dot = -v - w x P``.

The paper's Eqs. 16-17 instead take ``V_c`` to be the velocity of the point relative
to the camera, ``P_dot = v + w x P`` (Eq. 16's vector form; its printed components are
inconsistent with it and its second row has ``omega_Z Z`` for ``omega_X Z``). Eq. 17 is
therefore the negative of ``L``; :func:`paper_interaction_matrix` returns it, so
``paper_interaction_matrix(...) == -interaction_matrix(...)``.

Camera frame and image coordinates are those of :mod:`servocell.camera.pinhole`: z along
the optical axis, x right, y down; ``u = fu x + skew y + u0``, ``v = fv y + v0`` with
``(x, y) = (X / Z, Y / Z)``. Image quantities are in the camera's image unit (px or m
on the metric image plane).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from servocell._validate import as_array, positive
from servocell.camera.models import PinholeCamera
from servocell.control.gain import AdaptiveGain, check_gain, check_mu, control_law
from servocell.control.kinematic_loop import check_sim_args, servo
from servocell.errors import InputError

DepthChoice = Literal["current", "desired", "mean"]
_DEPTH_CHOICES = ("current", "desired", "mean")

__all__ = [
    "AdaptiveGain",
    "IBVSController",
    "interaction_matrix",
    "normalized_interaction_matrix",
    "paper_interaction_matrix",
    "simulate_ibvs",
    "velocity",
]


def check_camera(camera: PinholeCamera) -> PinholeCamera:
    if not isinstance(camera, PinholeCamera):
        raise InputError("camera", "a PinholeCamera", camera)
    if camera.distortion is not None and any(camera.distortion):
        # The matrix below is the ideal pinhole model's; with distortion it would need
        # the distortion Jacobian. Undistorted points with the same intrinsics satisfy
        # the ideal model exactly, so that is the supported route.
        raise InputError(
            "camera",
            "a camera without distortion (undistort the points with camera.undistort "
            "and pass dataclasses.replace(camera, distortion=None))",
            camera.distortion,
        )
    return camera


def check_points_depth(
    points: np.ndarray,
    depth: np.ndarray | float,
    points_name: str = "points",
    depth_name: str = "depth",
) -> tuple[np.ndarray, np.ndarray]:
    """Validated points (N, 2) and depths (N,) > 0; a scalar depth applies to all."""
    pts = as_array(points_name, points, (None, 2))
    if pts.shape[0] == 0:
        raise InputError(points_name, "at least one point", "shape (0, 2)")
    if np.ndim(depth) == 0:
        # One depth for every point (a common coarse approximation, e.g. ViSP's Z = 1).
        z = np.full(pts.shape[0], positive(depth_name, depth))
    else:
        z = as_array(depth_name, depth, (pts.shape[0],))
    bad = np.flatnonzero(z <= 0.0)
    if bad.size:
        raise InputError(
            depth_name,
            "depths > 0 (m, points in front of the camera)",
            f"{float(z[bad[0]])!r} at index {int(bad[0])}",
        )
    return pts, z


def normalized_interaction_matrix(xy: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Interaction matrix (2N, 6) of normalized point coordinates (literature convention).

    Parameters
    ----------
    xy : (N, 2) array_like
        Normalized coordinates ``(X / Z, Y / Z)``, dimensionless.
    depth : (N,) array_like
        Depths ``Z`` > 0, m.

    Returns
    -------
    (2N, 6) ndarray
        Rows ``x1, y1, x2, y2, ...``; ``d(x, y)/dt = L @ (v, w)`` for the camera twist
        ``(v, w)``, m/s and rad/s, in the camera frame. Units: 1/m for the linear
        columns, dimensionless (per rad) for the angular ones.
    """
    return _normalized_interaction_matrix(*check_points_depth(xy, depth))


def _normalized_interaction_matrix(xy: np.ndarray, z: np.ndarray) -> np.ndarray:
    """:func:`normalized_interaction_matrix` of checked (N, 2) and (N,) > 0 arrays, or
    stacks (..., N, 2), (..., N) for (..., 2N, 6) (the same operations per element)."""
    x, y = xy[..., 0], xy[..., 1]
    inv_z = 1.0 / z
    zero = np.zeros_like(x)
    # Chaumette & Hutchinson 2006, Eq. 11: derived from P_dot = -v - w x P.
    row_x = np.stack([-inv_z, zero, x * inv_z, x * y, -(1.0 + x * x), y], axis=-1)
    row_y = np.stack([zero, -inv_z, y * inv_z, 1.0 + y * y, -x * y, -x], axis=-1)
    out = np.empty((*x.shape[:-1], 2 * x.shape[-1], 6))
    out[..., 0::2, :] = row_x
    out[..., 1::2, :] = row_y
    return out


def interaction_matrix(
    points: np.ndarray, depth: np.ndarray | float, camera: PinholeCamera
) -> np.ndarray:
    """Interaction matrix (2N, 6) of image point features (literature sign convention).

    ``s_dot = L @ v_c`` where ``v_c = (vx, vy, vz, wx, wy, wz)`` is the camera's own
    twist in the camera frame (m/s, rad/s) and the observed points are static
    (Chaumette & Hutchinson 2006; ViSP). This is the **negative** of the paper's
    Eq. 17, whose ``V_c`` is the point's velocity relative to the camera; see
    :func:`paper_interaction_matrix`.

    With ``y = (v - v0) / fv`` and ``x = (u - u0 - skew y) / fu`` the normalized
    coordinates, the rows are ``[[fu, skew], [0, fv]] @ L_xy`` with the normalized
    matrix ``L_xy`` (:func:`normalized_interaction_matrix`)::

        L_x = [-1/Z,    0, x/Z,    x y, -(1 + x^2),  y]
        L_y = [   0, -1/Z, y/Z, 1 + y^2,      -x y, -x]

    so for ``skew = 0`` the u row is ``fu L_x`` and the v row ``fv L_y``. Skew is
    handled exactly (it mixes ``L_y`` into the u row).

    Parameters
    ----------
    points : (N, 2) array_like
        Image points ``(u, v)``, the camera's image unit (px or m), undistorted.
    depth : (N,) array_like or float
        Depth ``Z`` of each point in the camera frame, m, > 0 (a scalar applies to all).
    camera : PinholeCamera
        Intrinsics ``fu, fv, u0, v0, skew`` in the same image unit; no distortion.

    Returns
    -------
    (2N, 6) ndarray
        Rows ``u1, v1, u2, v2, ...``; columns ``vx, vy, vz`` (image unit per m) and
        ``wx, wy, wz`` (image unit per rad).

    Raises
    ------
    InputError
        ``points`` not (N, 2) or non-finite; ``depth`` not (N,), non-finite or <= 0;
        ``camera`` not a distortion-free :class:`PinholeCamera`.
    """
    camera = check_camera(camera)
    return interaction_matrix_unchecked(*check_points_depth(points, depth), camera)


def interaction_matrix_unchecked(
    pts: np.ndarray, z: np.ndarray, camera: PinholeCamera
) -> np.ndarray:
    """:func:`interaction_matrix` of checked points (N, 2), depths (N,) > 0 and a
    distortion-free camera (no checks: what a law calls per frame); stacks (..., N, 2)
    and (..., N) give (..., 2N, 6)."""
    y = (pts[..., 1] - camera.v0) / camera.fv
    x = (pts[..., 0] - camera.u0 - camera.skew * y) / camera.fu
    L_xy = _normalized_interaction_matrix(np.stack([x, y], axis=-1), z)
    Lx, Ly = L_xy[..., 0::2, :], L_xy[..., 1::2, :]
    out = np.empty_like(L_xy)
    # Chain rule through u = fu x + skew y + u0, v = fv y + v0.
    out[..., 0::2, :] = camera.fu * Lx + camera.skew * Ly
    out[..., 1::2, :] = camera.fv * Ly
    return out


def paper_interaction_matrix(
    points: np.ndarray, depth: np.ndarray | float, camera: PinholeCamera
) -> np.ndarray:
    """The paper's interaction matrix of Eq. 17 (its sign convention): ``-L``.

    The paper's ``V_c = (v, w)`` is the velocity of the point relative to the camera,
    ``P_dot = v + w x P`` (Eq. 16), i.e. minus the camera's twist for a static point.
    Hence ``s_dot = L_e V_c`` with ``L_e = -interaction_matrix(points, depth, camera)``.
    Eq. 17 assumes zero skew; this function accepts skew and stays ``-L``.

    Parameters
    ----------
    points : (N, 2) array_like
        Image points ``(u, v)``, image unit (px or m).
    depth : (N,) array_like or float
        Depths ``Z^C`` > 0, m.
    camera : PinholeCamera
        Distortion-free camera, same image unit.

    Returns
    -------
    (2N, 6) ndarray
        Rows ``u1, v1, ...``; columns ``(v_X, v_Y, v_Z, w_X, w_Y, w_Z)`` of the paper's
        ``V_c``, m/s and rad/s.
    """
    return -interaction_matrix(points, depth, camera)


def velocity(L: np.ndarray, error: np.ndarray, gain: float | AdaptiveGain) -> np.ndarray:
    """Classical IBVS law ``v_c = -gain L^+ e`` with ``e = s - s*`` (literature convention).

    Equivalent to the paper's Eq. 13, ``V_c = k L_e^+ e'`` with ``e' = s* - s``: its
    ``L_e = -L`` and ``V_c = -v_c`` (relative point velocity vs camera twist), so
    ``V_c = k (-L)^+ (-e) = k L^+ e = -v_c``. Both impose ``e_dot = -gain L L^+ e``,
    which is ``-gain e`` when ``e`` lies in the range of ``L`` (always near the goal
    for N >= 3 generic points, where ``L`` has full column rank).

    Parameters
    ----------
    L : (2N, 6) array_like
        Interaction matrix (literature convention), e.g. :func:`interaction_matrix`.
    error : (2N,) array_like
        Feature error ``s - s*``, image unit, stacked ``u1, v1, u2, v2, ...``.
    gain : float or AdaptiveGain
        Gain ``lambda`` > 0, 1/s; an :class:`AdaptiveGain` is evaluated at
        ``||L^+ e||_inf``.

    Returns
    -------
    (6,) ndarray
        Camera twist ``(vx, vy, vz, wx, wy, wz)`` in the camera frame, m/s and rad/s.
    """
    L = as_array("L", L, (None, 6))
    e = as_array("error", error, (L.shape[0],))
    gain = check_gain(gain)
    # pinv (SVD) gives the least-squares, minimum-norm twist also when L is rank
    # deficient (fewer than 3 points, or singular configurations).
    return control_law(np.linalg.pinv(L) @ e, gain)


@dataclass(frozen=True, eq=False)
class IBVSController:
    """Proportional IBVS controller on N point features.

    Parameters
    ----------
    camera : PinholeCamera
        Distortion-free camera; features in its image unit (px or m).
    desired_features : (N, 2) array_like
        Target image points ``s*``, image unit.
    desired_depth : (N,) array_like or float
        Depths ``Z*`` of the points at the target pose, m, > 0.
    gain : float or AdaptiveGain
        ``lambda`` > 0, 1/s: the error decays as ``exp(-lambda t)`` near the goal. An
        :class:`AdaptiveGain` is evaluated at ``||e1||_inf``, ``e1 = L^+ e``.
    depth : {"current", "desired", "mean"}
        Which interaction matrix the law inverts: ``L(s, Z)`` with the current depths,
        ``L(s*, Z*)`` (constant), or ViSP's mean ``0.5 (L(s, Z) + L(s*, Z*))``.
    smooth_start_mu : float, optional
        ``mu`` > 0, 1/s: ViSP's continuous sequencing,
        ``v(t) = -lambda e1(t) + lambda e1(0) exp(-mu t)`` (zero twist at ``t = 0``);
        None (default) for the plain law. See :func:`servocell.control.gain.control_law`.

    Notes
    -----
    The controller holds no state: the smooth start's ``e1(0)`` is kept by the caller
    (:func:`simulate_ibvs` stores :meth:`e1` at ``t = 0``) and passed to
    :meth:`twist`, so the law is a pure map ``(s, Z, t) -> twist``.
    """

    camera: PinholeCamera
    desired_features: np.ndarray
    desired_depth: np.ndarray
    gain: float | AdaptiveGain
    depth: DepthChoice = "desired"
    smooth_start_mu: float | None = None
    # L(s*, Z*) is constant: computed once here rather than at every sample.
    _L_desired: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        check_camera(self.camera)
        s_star, z_star = check_points_depth(
            self.desired_features, self.desired_depth, "desired_features", "desired_depth"
        )
        if self.depth not in _DEPTH_CHOICES:
            raise InputError("depth", "one of 'current', 'desired', 'mean'", self.depth)
        L_star = interaction_matrix(s_star, z_star, self.camera)
        for name, arr in (
            ("desired_features", s_star),
            ("desired_depth", z_star),
            ("_L_desired", L_star),
        ):
            arr = arr.copy()
            arr.flags.writeable = False  # frozen means frozen, including the arrays
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "gain", check_gain(self.gain))
        object.__setattr__(self, "smooth_start_mu", check_mu(self.smooth_start_mu))

    @property
    def desired_interaction(self) -> np.ndarray:
        """``L(s*, Z*)`` (2N, 6), literature convention (read-only)."""
        return self._L_desired

    def error(self, s: np.ndarray) -> np.ndarray:
        """Stacked feature error ``s - s*`` (2N,), image unit, from points ``s`` (N, 2)."""
        s = as_array("s", s, self.desired_features.shape)
        return (s - self.desired_features).ravel()

    def interaction(
        self, s: np.ndarray, Z_current: np.ndarray | float | None = None
    ) -> np.ndarray:
        """The interaction matrix (2N, 6) the law inverts for the chosen depth option.

        ``s`` (N, 2) are the current image points; ``Z_current`` (N,), m, is required
        for "current" and "mean", ignored for "desired".
        """
        s = as_array("s", s, self.desired_features.shape)
        if self.depth == "desired":
            return self.desired_interaction
        if Z_current is None:
            raise InputError("Z_current", f"current depths (N,) for depth={self.depth!r}", None)
        _, z = check_points_depth(s, Z_current, "s", "Z_current")
        L_now = interaction_matrix(s, z, self.camera)
        if self.depth == "current":
            return L_now
        return 0.5 * (L_now + self.desired_interaction)

    def e1(self, s: np.ndarray, Z_current: np.ndarray | float | None = None) -> np.ndarray:
        """The error in the twist space, ``e1 = L^+ (s - s*)`` (6,), m and rad."""
        return np.linalg.pinv(self.interaction(s, Z_current)) @ self.error(s)

    def twist(
        self,
        s: np.ndarray,
        Z_current: np.ndarray | float | None = None,
        t: float = 0.0,
        e1_initial: np.ndarray | None = None,
    ) -> np.ndarray:
        """Commanded camera twist (6,), m/s and rad/s, camera frame.

        Parameters
        ----------
        s : (N, 2) array_like
            Current image points, image unit.
        Z_current : (N,) array_like or float, optional
            Current depths, m, > 0; required unless ``depth == "desired"``.
        t : float
            Time since the task started, s (used by the smooth start only).
        e1_initial : (6,) array_like, optional
            ``e1(0)`` (see :meth:`e1`) stored at ``t = 0``; needed with a smooth
            start for ``t > 0``.
        """
        return control_law(self.e1(s, Z_current), self.gain, self.smooth_start_mu, t, e1_initial)


def simulate_ibvs(
    controller: IBVSController,
    points_world: np.ndarray,
    T_world_camera0: np.ndarray,
    dt: float,
    steps: int,
) -> dict[str, np.ndarray]:
    """Kinematic closed-loop IBVS: an ideal velocity-controlled camera, static points.

    At each sample ``k`` (``t = k dt``) the points are projected, the controller's
    twist ``xi_k`` is computed with the true depths (and, with a smooth start, the
    ``e1(0)`` stored at ``k = 0``), held constant over the period (zero-order hold, as a
    sampled controller does) and the pose is integrated exactly:
    ``T_{k+1} = T_k @ se3_exp(xi_k dt)``. Near the goal the discrete error therefore
    contracts by ``(1 - gain dt)`` per step, i.e. at the rate ``-log(1 - gain dt) / dt``
    (``~ gain`` for ``gain dt << 1``).

    Parameters
    ----------
    controller : IBVSController
        The law; its camera projects the points.
    points_world : (N, 3) array_like
        Static points in the world frame, m (N as in the controller's features).
    T_world_camera0 : (4, 4) array_like
        Initial camera pose, m.
    dt : float
        Sample period, s, > 0.
    steps : int
        Number of periods, >= 1.

    Returns
    -------
    dict of ndarray
        ``t`` (K,) s; ``T_world_camera`` (K, 4, 4); ``features`` (K, N, 2) image unit;
        ``depth`` (K, N) m; ``error`` (K, 2N) image unit; ``error_norm`` (K,);
        ``twist`` (K, 6) m/s, rad/s (the command applied from ``t[k]``; the last one is
        the command that would follow); ``completed`` 0-d bool. ``K = steps + 1``
        unless a point reached ``Z <= 0``, which stops the run (``completed`` False).
    """
    if not isinstance(controller, IBVSController):
        raise InputError("controller", "an IBVSController", controller)
    n = controller.desired_features.shape[0]
    pw = as_array("points_world", points_world, (n, 3))
    T, dt, steps = check_sim_args(T_world_camera0, dt, steps)  # as PBVS and the hybrid law

    cam = controller.camera
    e1_initial = None

    def law(k: int, T: np.ndarray) -> dict[str, np.ndarray] | None:
        nonlocal e1_initial
        # p_c = R^T (p_w - t): the world points seen from the current camera pose.
        pc = (pw - T[:3, 3]) @ T[:3, :3]
        if np.any(pc[:, 2] <= 0.0):
            return None
        s = cam.project(pc)
        if k == 0 and controller.smooth_start_mu is not None:
            e1_initial = controller.e1(s, pc[:, 2])
        xi = controller.twist(s, pc[:, 2], k * dt, e1_initial)
        return {"features": s, "depth": pc[:, 2], "error": controller.error(s), "twist": xi}

    rec, completed = servo(T, dt, steps, law)
    n = len(rec["T_world_camera"])
    err = np.array(rec["error"]).reshape(n, 2 * len(pw))
    return {
        "t": dt * np.arange(n),
        "T_world_camera": np.array(rec["T_world_camera"]).reshape(n, 4, 4),
        "features": np.array(rec["features"]).reshape(n, len(pw), 2),
        "depth": np.array(rec["depth"]).reshape(n, len(pw)),
        "error": err,
        "error_norm": np.linalg.norm(err, axis=1),
        "twist": np.array(rec["twist"]).reshape(n, 6),
        "completed": np.array(completed),
    }
