"""6-DOF visual servoing on the dynamic cell: the classical laws and the Youla outer loop.

Each law is the outer loop of one diagram over the inner joint loops of the robot
plant (:func:`servocell.loops.joint.inner_joint_loop`)::

    q_link ─► camera ─ s ─► law ─ twist ─► joint_rates ─ qd ─► 1/s ──┐
    (true)    (stereo,      (IBVS, PBVS,   (J^+, limits)              ├─► switch ─ q_R ─►
               noise,        2.5D; Youla)                             │   joint_loop ─► q
               M-frame      ─ e_q ─► G_out (Youla) ──(+ q_ff)─────────┘
               mean)

- ``camera`` (:class:`StereoFeatureCamera`, discrete at the frame rate): the true
  camera-target pose from the true link angles (and the joint and mounting errors the
  models do not know) -> both images of the N points through the camera model
  (distortion included) -> per-frame Gaussian centroid noise (the block's own
  ``noise_shape``, drawn from the run's seed) -> the mean of the last ``M`` frames ->
  undistorted -> ``latency_frames`` frames of processing latency.
- ``law`` (:class:`VSLawBlock`, same rate): one law object per run (the runs of a
  batch may use different laws): the classical laws command the camera twist
  (:mod:`servocell.control.ibvs`, :mod:`~servocell.control.pbvs`,
  :mod:`~servocell.control.hybrid` conventions: the camera's own twist in its frame);
  the Youla laws output the joint-space error ``e_q`` of the paper's cascade
  (:mod:`servocell.pipeline.cascade`).
- ``joint_rates`` (:class:`JointRatesBlock`): ``qd = J^+ twist`` with the joint-limit
  and rated-speed clamp of :func:`servocell.control.joint_rates.resolve_joint_rates`,
  ``J`` the model's eye-in-hand or eye-to-hand Jacobian at the encoder angles.
- ``integ``: ``q_R = q0 + int qd dt`` of the held rate; at the frame instants it is
  the discrete integrator ``q_R[k+1] = q_R[k] + T qd[k]`` exactly, and a ramp in
  between (what a robot's velocity interface does with a held rate command).
- Youla branch: ``G_out`` per joint on the held ``e_q`` plus the feedforward
  ``q_ff`` (``sim.Quintic``); ``switch`` takes ``q_R`` from the branch of the run's law.

The stereo rig: the camera frame of every law is the stereo frame (baseline centre);
the left camera sits at ``+b/2`` along x, the right one at ``-b/2``
(:class:`servocell.camera.StereoCamera`). IBVS stacks both images' interaction
matrices, each moved to the stereo frame by the twist transformation of its offset
(:func:`camera_offset_twist`); its current depths come from triangulating the
measured points. PBVS and 2.5D take the pose fitted to the triangulated points
(:func:`servocell.control.pbvs.pose_from_stereo`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import control as ct
import numpy as np

from servocell import transforms as tr
from servocell._validate import positive, whole_frames
from servocell.camera.models import StereoCamera
from servocell.camera.stereo import _triangulate
from servocell.control.eye_in_hand import EyeInHand
from servocell.control.eye_to_hand import EyeToHand
from servocell.control.gain import AdaptiveGain, _control_law, check_gain, check_mu, control_law
from servocell.control.hybrid import HybridController
from servocell.control.ibvs import _check_points_depth, _interaction_matrix
from servocell.control.joint_rates import JointLimits, _resolve_joint_rates
from servocell.control.pbvs import PBVSController
from servocell.control.theta_u import skew
from servocell.errors import InputError
from servocell.loops.joint import per_joint
from servocell.robots.ikine import pose_error
from servocell.sim.block import Block
from servocell.sim.diagram import Diagram
from servocell.sim.library import LTI, Constant, Sum, Switch

__all__ = [
    "JointRatesBlock",
    "RunQuintic",
    "StereoFeatureCamera",
    "StereoHybrid",
    "StereoIBVS",
    "StereoPBVS",
    "VSLawBlock",
    "YoulaImageLaw",
    "YoulaPoseLaw",
    "camera_offset_twist",
    "image_joint_jacobian",
    "stereo_features",
    "true_pose_function",
    "vs_cell_diagram",
]

Cell = EyeInHand | EyeToHand


def camera_offset_twist(offset: np.ndarray) -> np.ndarray:
    """Twist transformation (6, 6) from a rig frame to a camera at ``offset`` (3,), m.

    The camera has the rig's orientation; a rig twist ``(v, w)`` (rig frame, about
    its origin) moves the camera's centre with ``v + w x offset``:
    ``xi_cam = [[I, -[offset]x], [0, I]] @ xi_rig``.
    """
    V = np.eye(6)
    V[:3, 3:] = -skew(np.asarray(offset, float))
    return V


def stereo_features(stereo: StereoCamera, points_camera: np.ndarray) -> np.ndarray:
    """Stereo features (4N,) of stereo-frame points (N, 3): per point ``u_l v_l u_r v_r``."""
    left, right = stereo.project(points_camera)
    return np.column_stack([left, right]).ravel()


def _split(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    f = np.asarray(s, float).reshape(-1, 4)
    return f[:, :2], f[:, 2:]


def true_pose_function(
    true_cell: Cell, joint_error: np.ndarray | None = None
) -> Callable[[np.ndarray], np.ndarray]:
    """``q_link (6,) -> T_camera_target (4, 4)`` of the true cell.

    ``true_cell`` carries the true mounting (hand-eye or marker frame);
    ``joint_error`` (6,) rad is added to the link angles (compliance, a kinematic
    error no model knows).
    """
    d = np.zeros(true_cell.robot.n) if joint_error is None else np.asarray(joint_error, float)
    return _TruePose(true_cell, d)


class _TruePose:
    """``q -> T_camera_target`` of :func:`true_pose_function`, with :meth:`batch` for
    the runs of a batch at once (what :class:`StereoFeatureCamera` calls per frame)."""

    def __init__(self, cell: Cell, d: np.ndarray) -> None:
        self.cell, self.d = cell, d

    def __call__(self, q: np.ndarray) -> np.ndarray:
        return self.cell.relative_pose(np.asarray(q, float) + self.d)

    def batch(self, qs: np.ndarray) -> np.ndarray:
        """``T_camera_target`` (B, 4, 4) of the link angles (B, n).

        The same operations as :meth:`__call__` run by run (stacked forward kinematics
        and matrix products: numpy applies the same kernel to every matrix of a stack,
        which the tests check bit for bit against the per-run poses).
        """
        return _relative_poses(self.cell, np.asarray(qs, float) + self.d)


def _relative_poses(cell: Cell, q: np.ndarray) -> np.ndarray:
    """``cell.relative_pose`` of a stack of configurations (B, n): (B, 4, 4)."""
    if isinstance(cell, EyeInHand):
        T_wc = cell.robot.fkine(q) @ cell.T_tool_camera
        return _invert_stack(T_wc) @ cell.T_world_target
    return tr.invert(cell.T_world_camera) @ (cell.robot.fkine(q) @ cell.T_tool_target)


def _invert_stack(T: np.ndarray) -> np.ndarray:
    """:func:`servocell.transforms.invert` of a stack of rigid transforms (B, 4, 4)."""
    Rt = np.swapaxes(T[:, :3, :3], -1, -2)
    out = np.broadcast_to(np.eye(4), T.shape).copy()
    out[:, :3, :3] = Rt
    out[:, :3, 3] = ((-Rt) @ T[:, :3, 3, None])[..., 0]
    return out


# -- laws (one run, numpy) --------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class _StereoLaw:
    """What every classical law on the stereo features shares.

    Parameters
    ----------
    stereo : StereoCamera
        The law's camera model, without distortion (the features are undistorted).
    points_target : (N, 3) array_like
        The points in the target frame, m.
    T_desired_camera_target : (4, 4) array_like
        The target in the desired camera (stereo) frame, m.
    gain : float or AdaptiveGain
        ``lambda``, 1/s (an adaptive gain is evaluated at ``||e1||_inf``).
    """

    stereo: StereoCamera
    points_target: np.ndarray
    T_desired_camera_target: np.ndarray
    gain: float | AdaptiveGain
    smooth_start_mu: float | None = None
    kind = "twist"

    def __post_init__(self) -> None:
        if not isinstance(self.stereo, StereoCamera) or self.stereo.camera.distortion:
            raise InputError(
                "stereo", "a StereoCamera without distortion (the law's model)", self.stereo
            )
        object.__setattr__(self, "gain", check_gain(self.gain))
        object.__setattr__(self, "smooth_start_mu", check_mu(self.smooth_start_mu))
        pts = np.asarray(self.points_target, float)
        object.__setattr__(self, "points_target", pts)
        pc = tr.apply(self.T_desired_camera_target, pts)
        if np.any(pc[:, 2] <= 0.0):
            raise InputError("T_desired_camera_target", "every point in front (Z* > 0)", pc)
        # constant over the run: computed once
        object.__setattr__(self, "_s_star", stereo_features(self.stereo, pc))
        object.__setattr__(self, "_Z_star", pc[:, 2])
        self._setup()

    def _setup(self) -> None:
        pass

    def with_gain(self, gain: float | AdaptiveGain):
        """The same law with another gain."""
        return dataclasses.replace(self, gain=gain)

    @property
    def desired_features(self) -> np.ndarray:
        """``s*`` (4N,), image unit."""
        return self._s_star

    def pose(self, s: np.ndarray) -> np.ndarray:
        """``T_camera_target`` (4, 4) fitted to the triangulated features (4N,)."""
        from servocell.geometry import kabsch

        # pbvs.pose_from_stereo without its input checks (called every frame)
        return kabsch(self.points_target, self._triangulate(s))

    @staticmethod
    def _pose_stack(laws: Sequence[_StereoLaw], S: np.ndarray) -> np.ndarray:
        """:meth:`pose` (K, 4, 4) of K laws on one rig and target model for their
        features (K, 4N): the same operations, stacked."""
        from servocell.geometry import kabsch_stack

        first = laws[0]
        f = np.asarray(S, float).reshape(S.shape[0], -1, 4)
        st = first.stereo
        P = _triangulate(f[..., :2], f[..., 2:], st.baseline, *st.camera._intrinsics)
        return kabsch_stack(first.points_target, P)

    def _triangulate(self, s: np.ndarray) -> np.ndarray:
        """The stereo-frame points (N, 3) of the features (4N,): the law's camera has no
        distortion, so only the disparity check of ``StereoCamera.triangulate`` is kept."""
        left, right = _split(s)
        st = self.stereo
        return _triangulate(left, right, st.baseline, *st.camera._intrinsics)

    def e1(self, t: float, s: np.ndarray, q: np.ndarray) -> np.ndarray:
        """The error in the twist space (6,), m and rad."""
        raise NotImplementedError

    def command(
        self, t: float, s: np.ndarray, q: np.ndarray, e1_initial: np.ndarray | None = None
    ) -> np.ndarray:
        """Camera twist (6,), m/s and rad/s, stereo frame: ``-lambda(e1) e1``, plus
        ``lambda(e1) e1(0) exp(-mu t)`` with a smooth start (``e1_initial`` = ``e1(0)``)."""
        return control_law(self.e1(t, s, q), self.gain, self.smooth_start_mu, t, e1_initial)

    def _command(self, t: float, e1: np.ndarray, e1_initial: np.ndarray | None) -> np.ndarray:
        """:meth:`command` from this sample's ``e1`` (6,) (``e1_initial`` given with a
        smooth start): no checks, what :class:`VSLawBlock` calls per frame."""
        return _control_law(e1, self.gain, self.smooth_start_mu, t, e1_initial)


@dataclass(frozen=True, eq=False)
class StereoIBVS(_StereoLaw):
    """IBVS on both images' points (4N features), literature sign convention.

    ``depth``: ``"current"`` (``L(s, Z)``, ``Z`` triangulated from the measured
    features), ``"desired"`` (``L(s*, Z*)``) or ``"mean"`` (their mean).
    """

    depth: str = "current"

    def _setup(self) -> None:
        if self.depth not in ("current", "desired", "mean"):
            raise InputError("depth", "one of 'current', 'desired', 'mean'", self.depth)
        st = self.stereo
        # the cameras' twist transformations are constant: built once
        object.__setattr__(self, "_V_left", camera_offset_twist(st.left_centre))
        object.__setattr__(self, "_V_right", camera_offset_twist(st.right_centre))
        L_star = self.interaction(self._s_star, self._Z_star)
        object.__setattr__(self, "_L_star", L_star)
        object.__setattr__(self, "_L_star_pinv", np.linalg.pinv(L_star))

    def interaction(self, s: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """Stacked ``L`` (4N, 6) of the stereo features for the rig's twist."""
        left, right = _split(s)
        left, Z = _check_points_depth(left, Z)
        right, _ = _check_points_depth(right, Z)
        return self._interaction(left, right, Z)

    def _interaction(self, left: np.ndarray, right: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """:meth:`interaction` of the law's own arrays (no checks: per frame); stacks
        (..., N, 2), (..., N) give (..., 4N, 6)."""
        cam = self.stereo.camera
        Ll = _interaction_matrix(left, Z, cam) @ self._V_left
        Lr = _interaction_matrix(right, Z, cam) @ self._V_right
        L = np.empty((*left.shape[:-2], 4 * left.shape[-2], 6))
        L[..., 0::4, :], L[..., 1::4, :] = Ll[..., 0::2, :], Ll[..., 1::2, :]
        L[..., 2::4, :], L[..., 3::4, :] = Lr[..., 0::2, :], Lr[..., 1::2, :]
        return L

    @staticmethod
    def _e1_stack(laws: Sequence[StereoIBVS], S: np.ndarray) -> np.ndarray:
        """:meth:`e1` (K, 6) of K laws on one rig with measured depths ("current" or
        "mean") for their features (K, 4N): the same operations, stacked (numpy's
        per-matrix kernels for the products and pseudo-inverses; tests check the bits)."""
        first = laws[0]
        f = np.asarray(S, float).reshape(S.shape[0], -1, 4)
        left, right = f[..., :2], f[..., 2:]
        st = first.stereo
        Z = _triangulate(left, right, st.baseline, *st.camera._intrinsics)[..., 2]
        L = first._interaction(left, right, Z)
        for k, law in enumerate(laws):
            if law.depth == "mean":
                L[k] = 0.5 * (L[k] + law._L_star)
        E = np.asarray(S, float) - np.array([law._s_star for law in laws])
        return (np.linalg.pinv(L) @ E[..., None])[..., 0]

    def e1(self, t: float, s: np.ndarray, q: np.ndarray) -> np.ndarray:
        """``L^+ (s - s*)`` (6,)."""
        e = np.asarray(s, float) - self._s_star
        if self.depth == "desired":
            return self._L_star_pinv @ e
        left, right = _split(s)
        L = self._interaction(left, right, self._triangulate(s)[:, 2])
        if self.depth == "mean":
            L = 0.5 * (L + self._L_star)
        return np.linalg.pinv(L) @ e


@dataclass(frozen=True, eq=False)
class StereoPBVS(_StereoLaw):
    """PBVS on the stereo pose: ``translation="camera"`` or ``"target"``."""

    translation: str = "camera"

    def _setup(self) -> None:
        law = PBVSController(self.T_desired_camera_target, 1.0, self.translation)
        object.__setattr__(self, "_law", law)

    def e1(self, t: float, s: np.ndarray, q: np.ndarray) -> np.ndarray:
        """``L^-1 (s - s*)`` (6,) of the fitted pose."""
        return self._e1_pose(self.pose(s))

    def _e1_pose(self, T: np.ndarray) -> np.ndarray:
        return self._law._e1(T)


@dataclass(frozen=True, eq=False)
class StereoHybrid(_StereoLaw):
    """2.5D on the stereo pose: the points' centroid, its depth ratio and theta-u."""

    def _setup(self) -> None:
        law = HybridController(
            self.stereo.camera,
            self.T_desired_camera_target,
            1.0,
            reference_point=np.mean(self.points_target, axis=0),
        )
        object.__setattr__(self, "_law", law)

    def e1(self, t: float, s: np.ndarray, q: np.ndarray) -> np.ndarray:
        """``L^-1 e`` (6,) of the fitted pose."""
        return self._e1_pose(self.pose(s))

    def _e1_pose(self, T: np.ndarray) -> np.ndarray:
        return self._law._e1(*self._law._measure(T))


@dataclass(frozen=True, eq=False)
class YoulaImageLaw:
    """The stage-2 outer error of the Youla cascade: ``e_q = J^+ (p_R(t) - s)`` (6,), rad.

    ``p_R(t)`` are the features the model predicts at the feedforward's planned
    joints ``q_ff(t)`` (a quintic from ``q_start`` to ``q_goal`` over ``duration`` s)
    and ``J = ds/dq`` the model's image Jacobian there (:func:`image_joint_jacobian`):
    the feedback acts on what the feedforward cannot know (as stage 3 of the
    pipeline does). With ``q_start == q_goal`` this is the pipeline's stage 2.
    """

    cell: EyeInHand
    stereo: StereoCamera
    points_target: np.ndarray
    q_start: np.ndarray
    q_goal: np.ndarray
    duration: float
    kind = "joint_error"

    def _reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        from servocell.geometry import quintic

        done = t >= self.duration
        if done and hasattr(self, "_final"):
            return self._final
        q = quintic(self.q_start, self.q_goal, self.duration, t)[0]
        p_R = stereo_features(
            self.stereo, tr.apply(self.cell.relative_pose(q), self.points_target)
        )
        J = image_joint_jacobian(self.cell, self.stereo, self.points_target, q)
        out = (p_R, np.linalg.pinv(J))
        if done:
            object.__setattr__(self, "_final", out)
        return out

    def command(self, t: float, s: np.ndarray, q: np.ndarray) -> np.ndarray:
        """``e_q`` (6,), rad."""
        p_R, J_pinv = self._reference(t)
        return J_pinv @ (p_R - np.asarray(s, float))


@dataclass(frozen=True, eq=False)
class YoulaPoseLaw:
    """The stage-3 outer error of the Youla cascade: the tool-pose error through ``J(q)^-1``.

    The tool pose is fitted to the triangulated markers and put in the world with
    the camera's model pose; the reference is the feedforward's planned pose
    ``FK(q_ff(t))`` (quintic from ``q_start`` to ``q_goal`` over ``duration`` s), as
    :mod:`servocell.pipeline.stage3` does.
    """

    stereo: StereoCamera
    points_target: np.ndarray
    robot: object
    T_world_camera: np.ndarray
    q_start: np.ndarray
    q_goal: np.ndarray
    duration: float
    kind = "joint_error"

    def command(self, t: float, s: np.ndarray, q: np.ndarray) -> np.ndarray:
        """``e_q`` (6,), rad."""
        from servocell.geometry import kabsch, quintic

        left, right = _split(s)
        T_ct = kabsch(self.points_target, self.stereo.triangulate(left, right))
        T_hat = self.T_world_camera @ T_ct
        T_ref = self.robot.fkine(quintic(self.q_start, self.q_goal, self.duration, t)[0])
        return np.linalg.solve(self.robot.jacobian(q), pose_error(T_hat, T_ref))


def image_joint_jacobian(
    cell: Cell, stereo: StereoCamera, points_target: np.ndarray, q: np.ndarray, h: float = 1e-6
) -> np.ndarray:
    """``ds/dq`` (4N, n), image unit per rad, of the model at ``q`` (central differences)."""
    n = cell.robot.n
    pts = np.asarray(points_target, float)
    # the 2n shifted configurations at once: q + h e_j, then q - h e_j (the same
    # additions, poses and projections as one column at a time)
    D = h * np.eye(n)
    T = _relative_poses(cell, np.concatenate([q + D, q - D]))
    pc = pts @ np.swapaxes(T[:, :3, :3], -1, -2) + T[:, None, :3, 3]
    f = stereo_features(stereo, pc.reshape(-1, 3)).reshape(2 * n, -1)
    return ((f[:n] - f[n:]) / (2.0 * h)).T


# -- blocks -----------------------------------------------------------------------------
class StereoFeatureCamera(Block):
    """The stereo camera at its frame rate: true pose -> noisy, averaged, undistorted features.

    Ports: ``q`` (n,) rad, the true link angles -> ``s`` (4N,) image unit, the mean of
    the last ``M`` frames' centroids, undistorted (per point ``u_l v_l u_r v_r``), and
    ``in_view`` (1 when every point is inside both images at this frame, else 0).

    Parameters
    ----------
    true_pose : callable ``q (n,) -> T_camera_target (4, 4)``
        The true geometry (:func:`true_pose_function`).
    stereo : StereoCamera
        The true camera model (distortion included).
    points_target : (N, 3) array_like
        The points in the target frame, m.
    sigma : float or (4N,) array_like
        Per-frame centroid standard deviation of each coordinate, image unit.
    frames : int
        ``M`` frames averaged (a sliding mean, so ``s`` updates every frame).
    period : float
        Frame period, s.
    latency_frames : int
        ``L >= 0``: the mean of frame ``k`` reaches the law at frame ``k + L``
        (processing); until frame ``L`` the law sees the first frame's mean.
    n_joints : int
    name : str
    """

    def __init__(
        self,
        true_pose: Callable[[np.ndarray], np.ndarray],
        stereo: StereoCamera,
        points_target: np.ndarray,
        sigma: float | np.ndarray,
        frames: int,
        period: float,
        *,
        latency_frames: int = 1,
        n_joints: int = 6,
        name: str = "camera",
    ) -> None:
        if not isinstance(stereo, StereoCamera):
            raise InputError(f"{name}.stereo", "a StereoCamera", stereo)
        self.true_pose, self.stereo = true_pose, stereo
        self.points = np.asarray(points_target, float)
        nf = 4 * self.points.shape[0]
        self.nf = nf
        self.sigma = np.broadcast_to(np.asarray(sigma, float), (nf,)).copy()
        if np.any(self.sigma < 0):
            raise InputError(f"{name}.sigma", "standard deviations >= 0", sigma)
        if isinstance(frames, bool) or int(frames) != frames or frames < 1:
            raise InputError(f"{name}.frames", "an integer M >= 1", frames)
        self.M = int(frames)
        self.latency = whole_frames(f"{name}.latency_frames", latency_frames)
        self.law_camera = dataclasses.replace(stereo.camera, distortion=None)
        self.noise_shape = (nf,)
        # z: [frames taken, ring of the last M raw frames, ring of the last L means]
        self._declare(
            name,
            {"q": (n_joints,)},
            {"s": (nf,), "in_view": ()},
            units={"q": "rad"},
            nz=1 + self.M * nf + self.latency * nf,
            period=period,
        )

    def _sample(self, t, z, u, p):
        """All runs at one frame: (current means (B, 4N), in view (B,), raw frames (B, 4N)).

        Vectorized over the runs (one projection, one undistortion for the batch);
        cached, since the simulator asks for the outputs and then the update at the
        same instant with the same states.
        """
        key = (t, z.tobytes(), u["q"].tobytes())
        if getattr(self, "_cache", (None,))[0] == key:
            return self._cache[1]
        B, N, M, nf = z.shape[0], self.points.shape[0], self.M, self.nf
        qs = np.broadcast_to(u["q"], (B, u["q"].shape[-1]))
        if isinstance(self.true_pose, _TruePose):
            # every run's pose and points at once (tr.apply's operations, stacked)
            T = self.true_pose.batch(qs)
            pc = (self.points @ np.swapaxes(T[:, :3, :3], -1, -2) + T[:, None, :3, 3]).reshape(
                B * N, 3
            )
        else:
            pc = np.concatenate([tr.apply(self.true_pose(q), self.points) for q in qs])
        seen = self.stereo.in_view(pc).reshape(B, N).all(axis=1).astype(float)
        frames = self._project(pc.reshape(B, N, 3)) + self.sigma * p["noise"]
        count = z[:, 0].astype(int)
        ring = z[:, 1 : 1 + M * nf].reshape(B, M, nf).copy()
        ring[np.arange(B), count % M] = frames
        filled = np.arange(M)[None, :] < np.minimum(count + 1, M)[:, None]
        avg = (ring * filled[..., None]).sum(axis=1) / filled.sum(axis=1)[:, None]
        out = (self._undistort(avg), seen, frames)
        self._cache = (key, out)
        return out

    def _project(self, pc: np.ndarray) -> np.ndarray:
        """The features (B, 4N) of each run's stereo-frame points (B, N, 3).

        A run with a point at or behind the rig has no image: its row is NaN, which
        the simulator takes as that run's divergence (a non-finite discrete state ends
        the run, ``stable: false``, at this frame) while the other runs go on.
        """
        B, N = pc.shape[:2]
        front = np.all(pc[..., 2] > 0.0, axis=1)
        if front.all():  # the whole batch in one projection
            return stereo_features(self.stereo, pc.reshape(B * N, 3)).reshape(B, self.nf)
        out = np.full((B, self.nf), np.nan)
        if front.any():
            rows = stereo_features(self.stereo, pc[front].reshape(-1, 3))
            out[front] = rows.reshape(-1, self.nf)
        return out

    def _undistort(self, f: np.ndarray) -> np.ndarray:
        """The undistorted features (B, 4N) of the means ``f`` (B, 4N).

        A run whose mean is NaN (no image) stays NaN, and so does one whose features
        lie beyond the fold of the lens model (no ray images there: the markers are
        out of the lens's field), which ends that run as diverged.
        """
        cam = self.stereo.camera
        if not cam.distortion:
            return f

        def undistorted(rows: np.ndarray) -> np.ndarray:
            g = rows.reshape(-1, 4)
            both = np.column_stack([cam.undistort(g[:, :2]), cam.undistort(g[:, 2:])])
            return both.reshape(rows.shape)

        finite = np.all(np.isfinite(f), axis=1)
        try:
            if finite.all():  # the whole batch in one undistortion
                return undistorted(f)
            out = np.full_like(f, np.nan)
            out[finite] = undistorted(f[finite])
            return out
        except InputError:  # run by run: which runs' features are beyond the fold
            out = np.full_like(f, np.nan)
            for b in np.flatnonzero(finite):
                try:
                    out[b] = undistorted(f[b : b + 1])[0]
                except InputError:
                    pass
            return out

    def _delayed(self, count: np.ndarray) -> np.ndarray:
        """Column indices (B, 4N) in ``z`` of the mean frame ``count`` overwrites (k mod L)."""
        start = 1 + self.M * self.nf + (count % self.latency) * self.nf
        return start[:, None] + np.arange(self.nf)

    def output(self, t, x, z, u, p):
        s, seen, _ = self._sample(t, z, u, p)
        if self.latency:
            # frame k - L's mean (in the slot frame k overwrites); before frame L, the
            # first frame's (slot 0), and the very first frame passes straight through
            count = z[:, 0].astype(int)
            slot = self._delayed(np.where(count >= self.latency, count, 0))
            s = np.where(count[:, None] > 0, np.take_along_axis(z, slot, axis=1), s)
        return {"s": s, "in_view": seen}

    def update(self, t, x, z, u, p):
        s, _, frames = self._sample(t, z, u, p)
        z = z.copy()
        M, nf = self.M, self.nf
        count = z[:, 0].astype(int)
        for b in range(z.shape[0]):
            k = count[b] % M
            z[b, 1 + k * nf : 1 + (k + 1) * nf] = frames[b]
        if self.latency:
            np.put_along_axis(z, self._delayed(count), s, axis=1)
        z[:, 0] = count + 1
        return z


class VSLawBlock(Block):
    """The outer law of each run at the frame rate.

    Ports: ``s`` (4N,) features, ``q`` (n,) encoder angles -> ``twist`` (6,) m/s,
    rad/s (the classical laws; zero for a Youla run) and ``e_q`` (n,) rad (the Youla
    laws' joint-space error; zero for a classical run). ``t`` is the time since the
    task started; a law with ``smooth_start_mu`` gets its ``e1(0)``, taken at the first
    sample and kept in the block's discrete state.

    Parameters
    ----------
    laws : sequence
        One law per run of the batch (objects with ``kind`` ``"twist"`` or
        ``"joint_error"`` and ``command(t, s, q) -> (6,)``).
    n_features, n_joints : int
    period : float
    name : str
    """

    def __init__(
        self,
        laws: Sequence,
        n_features: int,
        period: float,
        *,
        n_joints: int = 6,
        name: str = "law",
    ) -> None:
        self.laws = list(laws)
        if not self.laws or any(
            getattr(law, "kind", None) not in ("twist", "joint_error") for law in self.laws
        ):
            raise InputError(f"{name}.laws", "one law (twist or joint_error kind) per run", laws)
        # the IBVS runs on measured depths of one rig: their e1 stacked per frame
        ibvs = [
            b
            for b, law in enumerate(self.laws)
            if isinstance(law, StereoIBVS) and law.depth != "desired"
        ]
        rig = {self.laws[b].stereo for b in ibvs}
        self._ibvs = ibvs if len(ibvs) > 1 and len(rig) == 1 else []
        # the PBVS and 2.5D runs of one rig and target model: their poses stacked
        posed = [
            b for b, law in enumerate(self.laws) if isinstance(law, StereoPBVS | StereoHybrid)
        ]
        model = {(self.laws[b].stereo, self.laws[b].points_target.tobytes()) for b in posed}
        self._posed = posed if len(posed) > 1 and len(model) == 1 else []
        # z: [samples taken, e1(0) (6,)] per run, for the smooth start
        self._declare(
            name,
            {"s": (n_features,), "q": (n_joints,)},
            {"twist": (6,), "e_q": (n_joints,)},
            units={"q": "rad", "e_q": "rad"},
            nz=7,
            period=period,
        )

    def _e1_initial(self, law, t, z_b, s, q):
        """``e1(0)`` of a smooth-start law: this sample's at the first one, else stored."""
        if getattr(law, "smooth_start_mu", None) is None:
            return None
        return law.e1(t, s, q) if z_b[0] == 0 else z_b[1:7]

    def output(self, t, x, z, u, p):
        B = u["s"].shape[0]
        if B != len(self.laws):
            raise InputError(f"{self.name}.laws", f"one law per run ({B} runs)", len(self.laws))
        twist, e_q = np.zeros((B, 6)), np.zeros((B, u["q"].shape[1]))
        # a run without an image (NaN features: its markers behind the camera) commands
        # NaN, which ends it as diverged; the laws run on the others
        blind = ~np.all(np.isfinite(u["s"]), axis=1)
        twist[blind], e_q[blind] = np.nan, np.nan
        stacked = {}
        ibvs = [b for b in self._ibvs if not blind[b]]
        if ibvs:
            laws = [self.laws[b] for b in ibvs]
            stacked = dict(zip(ibvs, StereoIBVS._e1_stack(laws, u["s"][ibvs]), strict=True))
        posed = [b for b in self._posed if not blind[b]]
        if posed:
            laws = [self.laws[b] for b in posed]
            T = _StereoLaw._pose_stack(laws, u["s"][posed])
            for k, (b, law) in enumerate(zip(posed, laws, strict=True)):
                stacked[b] = law._e1_pose(T[k])
        for b, law in enumerate(self.laws):
            if blind[b]:
                continue
            s, q = u["s"][b], u["q"][b]
            if isinstance(law, _StereoLaw):
                # e1 once per sample (the smooth start's e1(0) at the first one is it)
                e1 = stacked[b] if b in stacked else law.e1(t, s, q)
                smooth = law.smooth_start_mu is not None
                twist[b] = law._command(
                    t, e1, (e1 if z[b, 0] == 0 else z[b, 1:7]) if smooth else None
                )
            elif law.kind == "twist":
                twist[b] = law.command(t, s, q, self._e1_initial(law, t, z[b], s, q))
            else:
                e_q[b] = law.command(t, s, q)
        return {"twist": twist, "e_q": e_q}

    def update(self, t, x, z, u, p):
        z = z.copy()
        for b, law in enumerate(self.laws):
            smooth = getattr(law, "smooth_start_mu", None) is not None
            if z[b, 0] == 0 and smooth and np.all(np.isfinite(u["s"][b])):
                z[b, 1:7] = law.e1(t, u["s"][b], u["q"][b])
        z[:, 0] += 1
        return z


class JointRatesBlock(Block):
    """``qd = J^+ twist`` with joint limits and rated speeds, at the frame rate.

    Ports: ``twist`` (6,), ``q`` (n,) encoder angles -> ``qd`` (n,) rad/s and
    ``scale`` (the clamp's factor, 1 when the twist is realised in full).

    Parameters
    ----------
    cell : EyeInHand or EyeToHand
        The model's geometry (its :meth:`camera_jacobian`).
    limits : JointLimits or None
    period : float
    name : str
    """

    def __init__(
        self, cell: Cell, limits: JointLimits | None, period: float, *, name: str = "joint_rates"
    ) -> None:
        if not isinstance(cell, EyeInHand | EyeToHand):
            raise InputError(f"{name}.cell", "an EyeInHand or EyeToHand", cell)
        self.cell, self.limits = cell, limits
        n = cell.robot.n
        if limits is not None and (not isinstance(limits, JointLimits) or limits.n != n):
            raise InputError(f"{name}.limits", f"JointLimits for {n} joints or None", limits)
        self._declare(
            name,
            {"twist": (6,), "q": (n,)},
            {"qd": (n,), "scale": ()},
            units={"q": "rad", "qd": "rad/s"},
            period=period,
        )
        self._dt = positive(f"{name}.period", self.period)

    def output(self, t, x, z, u, p):
        B = u["twist"].shape[0]
        qd, scale = np.zeros((B, self.cell.robot.n)), np.ones(B)
        twist, q = u["twist"], np.broadcast_to(u["q"], (B, self.cell.robot.n))
        active = np.flatnonzero(np.any(twist != 0.0, axis=1))
        if active.size:
            # cell.joint_rates of every moving run: the Jacobians and their
            # pseudo-inverses stacked (numpy's per-matrix kernels: the same bits, as the
            # tests check), the limits checked once at construction
            J = self.cell.camera_jacobian(q[active])
            Jp = np.linalg.pinv(J)
            for k, b in enumerate(active):
                qd[b], scale[b] = _resolve_joint_rates(
                    J[k], twist[b], q[b], self._dt, self.limits, 0.0, Jp[k]
                )
        return {"qd": qd, "scale": scale}

    def update(self, t, x, z, u, p):
        return z


class RunQuintic(Block):
    """Rest-to-rest quintic joint moves, one per run (start, target and duration per run).

    ``y = start + (target - start) s^3 (10 - 15 s + 6 s^2)``, ``s = clip(t / duration)``;
    :class:`servocell.sim.Quintic` with the duration per run as well.

    Parameters
    ----------
    start, target : (B, n) array_like
        rad.
    duration : (B,) array_like
        s, > 0.
    name : str
    """

    def __init__(self, start, target, duration, *, name: str = "q_ff") -> None:
        start = np.atleast_2d(np.asarray(start, float))
        target = np.atleast_2d(np.asarray(target, float))
        duration = np.broadcast_to(np.asarray(duration, float), (start.shape[0],)).copy()
        if start.shape != target.shape:
            raise InputError(f"{name}.target", f"the shape of start {start.shape}", target.shape)
        if np.any(~np.isfinite(duration) | (duration <= 0.0)):
            raise InputError(f"{name}.duration", "durations > 0 (s)", duration)
        n = start.shape[1]
        self._declare(
            name,
            {},
            {"y": (n,)},
            units={"y": "rad"},
            params={"start": start[0], "target": target[0], "duration": duration[0]},
        )
        self.run_params = {"start": start, "target": target, "duration": duration}

    def output(self, t, x, z, u, p):
        s = np.clip(t / np.atleast_1d(p["duration"]), 0.0, 1.0)[:, None]
        blend = s**3 * (10.0 - 15.0 * s + 6.0 * s**2)
        return {"y": p["start"] + (p["target"] - p["start"]) * blend}

    symbolic = True

    def sym_output(self, t, x, z, u, p):
        import casadi as ca

        s = ca.fmin(ca.fmax(t / p["duration"], 0.0), 1.0)
        blend = s**3 * (10.0 - 15.0 * s + 6.0 * s**2)
        return {"y": p["start"] + (p["target"] - p["start"]) * blend}


def vs_cell_diagram(
    joint_loop: Diagram,
    camera: StereoFeatureCamera,
    laws: Sequence,
    cell: Cell,
    limits: JointLimits | None,
    g_out: ct.TransferFunction,
    q_ff_start: np.ndarray,
    q_ff_goal: np.ndarray,
    q_ff_duration: float | np.ndarray,
    *,
    name: str = "vs_cell",
) -> Diagram:
    """The whole cell for a batch of runs, one law per run (see the module docstring).

    Parameters
    ----------
    joint_loop : Diagram
        :func:`servocell.loops.joint.inner_joint_loop` (input ``q_R``; outputs ``q``,
        ``q_link``, ``qd``, ``u``), named ``joint_loop``.
    camera : StereoFeatureCamera
    laws : sequence
        One per run (:class:`StereoIBVS`, :class:`StereoPBVS`, :class:`StereoHybrid`,
        :class:`YoulaImageLaw`, :class:`YoulaPoseLaw`).
    cell : EyeInHand or EyeToHand
        The model geometry for the twist-to-joint-rate map.
    limits : JointLimits or None
    g_out : control.TransferFunction
        Youla outer controller per joint (``pipeline.cascade.outer_controller``).
    q_ff_start, q_ff_goal : (B, n) or (n,) ndarray
        The Youla runs' feedforward quintic (equal for a constant reference), rad.
    q_ff_duration : float or (B,) ndarray
        Its duration, s (per run).

    Returns
    -------
    Diagram
        Outputs ``q``, ``q_link``, ``qd``, ``u`` (the joint loop's), ``q_R``, ``s``,
        ``in_view``, ``twist``, ``e_q``, ``qd_cmd``, ``scale``. Per-run parameters:
        ``joint_loop.plant.q0`` and the integrator's start (``x0={"integ": q0}``).
    """
    n = cell.robot.n
    period = camera.period
    is_youla = np.array([[1.0 if law.kind == "joint_error" else 0.0] for law in laws])[:, 0]
    q_ff_start = np.atleast_2d(np.asarray(q_ff_start, float))
    q_ff_goal = np.atleast_2d(np.asarray(q_ff_goal, float))
    ff = RunQuintic(q_ff_start, q_ff_goal, q_ff_duration, name="q_ff")
    blocks: list[Block] = [
        joint_loop,
        camera,
        VSLawBlock(laws, camera.nf, period, n_joints=n, name="law"),
        JointRatesBlock(cell, limits, period, name="joint_rates"),
        LTI(per_joint(ct.tf([1.0], [1.0, 0.0]), n), name="integ"),
        LTI(per_joint(g_out, n), name="g_out"),
        ff,
        Sum("++", name="youla_ref", shape=(n,)),
        Constant(is_youla, name="is_youla", per_run=True),
        Switch(name="switch", shape=(n,)),
    ]
    wires = [
        ("joint_loop.q_link", "camera.q"),
        ("camera.s", "law.s"),
        ("joint_loop.q", "law.q"),
        ("law.twist", "joint_rates.twist"),
        ("joint_loop.q", "joint_rates.q"),
        ("joint_rates.qd", "integ.u"),
        ("law.e_q", "g_out.u"),
        ("q_ff.y", "youla_ref.in0"),
        ("g_out.y", "youla_ref.in1"),
        ("youla_ref.y", "switch.in0"),
        ("integ.y", "switch.in1"),
        ("is_youla.y", "switch.ctrl"),
        ("switch.y", "joint_loop.q_R"),
    ]
    outputs = {k: f"joint_loop.{k}" for k in ("q", "q_link", "qd", "u")}
    outputs |= {
        "q_R": "switch.y",
        "s": "camera.s",
        "in_view": "camera.in_view",
        "twist": "law.twist",
        "e_q": "law.e_q",
        "qd_cmd": "joint_rates.qd",
        "scale": "joint_rates.scale",
    }
    return Diagram(blocks, wires, outputs=outputs, name=name)
