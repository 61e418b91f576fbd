"""Position-based visual servoing (PBVS): a translation error and theta-u.

The features are built from the measured pose ``T_camera_target`` (4, 4) of the
target in the current camera frame ``c`` and the desired one ``T_desired_camera_target``
(frame ``c*``). Two variants of Chaumette & Hutchinson ("Visual servo control,
Part I", IEEE RAM 2006, Section 4), as ViSP's ``vpFeatureTranslation`` offers them:

``translation="camera"``
    ``s = (c*t_c, theta u)``, ``s* = 0``: the position of the current camera in the
    desired camera frame. ``L = [[c*R_c, 0], [0, L_thetau]]`` and the law gives
    ``v = -lambda c*R_c^T c*t_c``, ``w = -lambda theta u``: the camera's optical
    centre moves on a straight line to its goal (the target may leave the image).
``translation="target"``
    ``s = (c t_o, theta u)``, ``s* = (c* t_o, 0)``: the target origin in the current
    camera frame. ``L = [[-I, [c t_o]x], [0, L_thetau]]`` and
    ``v = -lambda ((c*t_o - c t_o) + [c t_o]x theta u)``, ``w = -lambda theta u``:
    the target origin moves on a straight line in the camera frame (so its image
    does too), the camera's path is not straight.

In both, ``theta u`` is that of ``c*R_c`` (:mod:`servocell.control.theta_u`), and the
twist convention is :mod:`servocell.control.ibvs`'s: the camera's own twist
``(v, w)`` in the current camera frame, m/s and rad/s, for a static target. The law is
``v_c = -lambda(e1) e1 [+ smooth start]`` with ``e1 = L^-1 (s - s*)``; since ``L`` is
square and invertible (``theta < 2 pi``), both variants impose
``e_dot = -lambda e``: the six error components decay as one exponential, decoupled.

The pose comes from the image by PnP (:func:`pose_from_pnp`, OpenCV) or from a stereo
rig by triangulating the markers and fitting the target model (:func:`pose_from_stereo`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from servocell._validate import as_array
from servocell.camera.models import PinholeCamera, StereoCamera
from servocell.camera.mounting import check_rigid
from servocell.control.gain import AdaptiveGain, check_gain, check_mu, control_law
from servocell.control.kinematic_loop import check_sim_args, servo
from servocell.control.theta_u import skew, theta_u_interaction_unchecked, theta_u_unchecked
from servocell.errors import InputError
from servocell.transforms import invert

TranslationChoice = Literal["camera", "target"]
_TRANSLATIONS = ("camera", "target")

__all__ = [
    "PBVSController",
    "pose_error",
    "pose_from_pnp",
    "pose_from_stereo",
    "pose_interaction_matrix",
    "simulate_pbvs",
]


def _check_translation(translation: str) -> str:
    if translation not in _TRANSLATIONS:
        raise InputError("translation", "one of 'camera', 'target'", translation)
    return translation


def _desired_from_current(T_camera_target: np.ndarray, T_desired: np.ndarray) -> np.ndarray:
    """``T_c*_c`` (4, 4): the current camera frame seen from the desired one."""
    return T_desired @ invert(T_camera_target)


def pose_error(
    T_camera_target: np.ndarray,
    T_desired_camera_target: np.ndarray,
    translation: TranslationChoice = "camera",
) -> np.ndarray:
    """PBVS error ``e = s - s*`` (6,): translation (m) then ``theta u`` (rad).

    Parameters
    ----------
    T_camera_target : (4, 4) array_like
        Target pose in the current camera frame, m.
    T_desired_camera_target : (4, 4) array_like
        Target pose in the desired camera frame, m.
    translation : {"camera", "target"}
        ``c*t_c`` (camera position in the desired camera frame) or
        ``c t_o - c* t_o`` (target origin, current minus desired, camera frames).

    Returns
    -------
    (6,) ndarray
        ``(e_t, theta u)``, m and rad; ``theta u`` of ``c*R_c``.
    """
    T = check_rigid("T_camera_target", T_camera_target)
    Td = check_rigid("T_desired_camera_target", T_desired_camera_target)
    return _pose_terms(T, Td, _check_translation(translation))[0]


def _pose_terms(T: np.ndarray, Td: np.ndarray, translation: str) -> tuple[np.ndarray, np.ndarray]:
    """(:func:`pose_error`, :func:`pose_interaction_matrix`) of checked rigid (4, 4)
    poses: ``c*R_c`` and its ``theta u`` computed once for both (per frame)."""
    T_dc = _desired_from_current(T, Td)
    tu = theta_u_unchecked(T_dc[:3, :3])
    e_t = T_dc[:3, 3] if translation == "camera" else T[:3, 3] - Td[:3, 3]
    L = np.zeros((6, 6))
    L[3:, 3:] = theta_u_interaction_unchecked(tu)
    if translation == "camera":
        # c*t_c changes with the camera's linear velocity, rotated into c*; a pure
        # rotation about the camera's own centre leaves it alone.
        L[:3, :3] = T_dc[:3, :3]
    else:
        # A static point seen from a moving camera: p_dot = -v - w x p = -v + [p]x w.
        L[:3, :3] = -np.eye(3)
        L[:3, 3:] = skew(T[:3, 3])
    return np.concatenate([e_t, tu]), L


def pose_interaction_matrix(
    T_camera_target: np.ndarray,
    T_desired_camera_target: np.ndarray,
    translation: TranslationChoice = "camera",
) -> np.ndarray:
    """Interaction matrix (6, 6) of :func:`pose_error`: ``e_dot = L @ (v, w)``.

    ``(v, w)`` is the camera's twist in the current camera frame (m/s, rad/s), the
    target static. ``"camera"``: ``[[c*R_c, 0], [0, L_thetau]]``; ``"target"``:
    ``[[-I, [c t_o]x], [0, L_thetau]]``. Rows: translation (dimensionless for ``v``,
    m for ``w``), then ``theta u`` (0 for ``v``, dimensionless for ``w``).
    """
    T = check_rigid("T_camera_target", T_camera_target)
    Td = check_rigid("T_desired_camera_target", T_desired_camera_target)
    return _pose_terms(T, Td, _check_translation(translation))[1]


@dataclass(frozen=True, eq=False)
class PBVSController:
    """PBVS law on a measured target pose (pure map ``(pose, t) -> camera twist``).

    Parameters
    ----------
    T_desired_camera_target : (4, 4) array_like
        Target pose in the desired camera frame, m.
    gain : float or AdaptiveGain
        ``lambda``, 1/s (adaptive: evaluated at ``||e1||_inf``).
    translation : {"camera", "target"}
        The translation feature (see the module docstring).
    smooth_start_mu : float, optional
        ``mu`` > 0, 1/s, of the smooth start; None for the plain law.
    """

    T_desired_camera_target: np.ndarray
    gain: float | AdaptiveGain
    translation: TranslationChoice = "camera"
    smooth_start_mu: float | None = None

    def __post_init__(self) -> None:
        Td = check_rigid("T_desired_camera_target", self.T_desired_camera_target).copy()
        Td.flags.writeable = False
        object.__setattr__(self, "T_desired_camera_target", Td)
        object.__setattr__(self, "gain", check_gain(self.gain))
        object.__setattr__(self, "translation", _check_translation(self.translation))
        object.__setattr__(self, "smooth_start_mu", check_mu(self.smooth_start_mu))

    def error(self, T_camera_target: np.ndarray) -> np.ndarray:
        """``s - s*`` (6,), m and rad, for the measured pose (4, 4)."""
        return pose_error(T_camera_target, self.T_desired_camera_target, self.translation)

    def interaction(self, T_camera_target: np.ndarray) -> np.ndarray:
        """``L`` (6, 6) at the measured pose."""
        return pose_interaction_matrix(
            T_camera_target, self.T_desired_camera_target, self.translation
        )

    def e1(self, T_camera_target: np.ndarray) -> np.ndarray:
        """``L^-1 (s - s*)`` (6,), m and rad."""
        return self._e1(check_rigid("T_camera_target", T_camera_target))

    def _e1(self, T_camera_target: np.ndarray) -> np.ndarray:
        """:meth:`e1` of a rigid (4, 4) float pose the caller built (no checks: per frame)."""
        e, L = _pose_terms(T_camera_target, self.T_desired_camera_target, self.translation)
        return np.linalg.solve(L, e)

    def twist(
        self,
        T_camera_target: np.ndarray,
        t: float = 0.0,
        e1_initial: np.ndarray | None = None,
    ) -> np.ndarray:
        """Camera twist (6,), m/s and rad/s, current camera frame.

        Parameters
        ----------
        T_camera_target : (4, 4) array_like
            Measured target pose in the current camera frame, m.
        t : float
            Time since the task started, s (smooth start only).
        e1_initial : (6,) array_like, optional
            ``e1(0)`` (:meth:`e1` at ``t = 0``), required with a smooth start at ``t > 0``.
        """
        return control_law(
            self.e1(T_camera_target), self.gain, self.smooth_start_mu, t, e1_initial
        )


def pose_from_pnp(
    image_points: np.ndarray, points_target: np.ndarray, camera: PinholeCamera
) -> np.ndarray:
    """Target pose ``T_camera_target`` (4, 4), m, from one image by PnP (OpenCV).

    Thin wrapper of :func:`servocell.imaging.features.estimate_pose` (IPPE for
    coplanar markers, SQPnP otherwise, then Levenberg-Marquardt refinement).

    Parameters
    ----------
    image_points : (N, 2) array_like
        Measured marker images, px, N >= 4 (distorted: the camera's distortion is used).
    points_target : (N, 3) array_like
        The same markers in the target frame, m.
    camera : PinholeCamera
        Pixel camera with zero skew.
    """
    from servocell.imaging.features import estimate_pose

    return estimate_pose(image_points, points_target, camera)


def pose_from_stereo(
    left: np.ndarray,
    right: np.ndarray,
    stereo: StereoCamera,
    points_target: np.ndarray,
) -> np.ndarray:
    """Target pose ``T_stereo_target`` (4, 4), m, from a stereo pair of marker images.

    The markers are triangulated (:meth:`StereoCamera.triangulate`, baseline-centred
    stereo frame) and the target model is fitted to them in least squares (Kabsch,
    :func:`servocell.geometry.kabsch`). The stereo frame is the "camera" frame
    of the PBVS law.

    Parameters
    ----------
    left, right : (N, 2) array_like
        Matched marker images, image unit, N >= 3 non-collinear markers.
    stereo : StereoCamera
        The rig.
    points_target : (N, 3) array_like
        The markers in the target frame, m.
    """
    from servocell.geometry import kabsch

    if not isinstance(stereo, StereoCamera):
        raise InputError("stereo", "a StereoCamera", stereo)
    model = as_array("points_target", points_target, (None, 3))
    if model.shape[0] < 3:
        raise InputError("points_target", "N >= 3 markers", f"shape {model.shape}")
    as_array("left", left, (model.shape[0], 2))
    as_array("right", right, (model.shape[0], 2))
    if np.linalg.matrix_rank(model - model.mean(axis=0), tol=1e-9) < 2:
        raise InputError("points_target", "markers not all on one line", model)
    return kabsch(model, stereo.triangulate(left, right))


def simulate_pbvs(
    controller: PBVSController,
    T_world_target: np.ndarray,
    T_world_camera0: np.ndarray,
    dt: float,
    steps: int,
    measure: Callable[[np.ndarray], np.ndarray] | None = None,
) -> dict[str, np.ndarray]:
    """Kinematic closed-loop PBVS: an ideal velocity-controlled camera, static target.

    As :func:`servocell.control.ibvs.simulate_ibvs`: at ``t = k dt`` the pose is
    measured, the twist held over ``dt`` and integrated exactly,
    ``T_{k+1} = T_k @ se3_exp(xi_k dt)``.

    Parameters
    ----------
    controller : PBVSController
    T_world_target : (4, 4) array_like
        Static target pose, m.
    T_world_camera0 : (4, 4) array_like
        Initial camera pose, m.
    dt : float
        Sample period, s, > 0.
    steps : int
        Number of periods, >= 1.
    measure : callable, optional
        Maps the true ``T_camera_target`` (4, 4) to the law's measurement (e.g. a
        projection with noise followed by :func:`pose_from_pnp`); the true pose if None.

    Returns
    -------
    dict of ndarray
        ``t`` (K,) s; ``T_world_camera`` (K, 4, 4); ``T_camera_target`` (K, 4, 4) (true);
        ``error`` (K, 6) of the measured pose, m and rad; ``twist`` (K, 6), m/s, rad/s;
        ``K = steps + 1``.
    """
    if not isinstance(controller, PBVSController):
        raise InputError("controller", "a PBVSController", controller)
    T_wt = check_rigid("T_world_target", T_world_target)
    T, dt, steps = check_sim_args(T_world_camera0, dt, steps)
    e1_initial = None

    def law(k: int, T: np.ndarray) -> dict[str, np.ndarray]:
        nonlocal e1_initial
        T_ct = invert(T) @ T_wt
        meas = T_ct if measure is None else measure(T_ct)
        if k == 0 and controller.smooth_start_mu is not None:
            e1_initial = controller.e1(meas)
        xi = controller.twist(meas, k * dt, e1_initial)
        return {"T_camera_target": T_ct, "error": controller.error(meas), "twist": xi}

    rec, _completed = servo(T, dt, steps, law)
    return {
        "t": dt * np.arange(len(rec["T_world_camera"])),
        "T_world_camera": np.array(rec["T_world_camera"]),
        "T_camera_target": np.array(rec["T_camera_target"]),
        "error": np.array(rec["error"]),
        "twist": np.array(rec["twist"]),
    }
