"""The 6-DOF visual-servoing laws on stereo features, and the block that runs them per frame.

The classical laws command the camera twist (:mod:`servocell.control.ibvs`,
:mod:`~servocell.control.pbvs`, :mod:`~servocell.control.hybrid` conventions: the
camera's own twist in its frame, here the stereo frame): :class:`StereoIBVS` stacks both
images' interaction matrices, each moved to the stereo frame by the twist transformation
of its offset (:func:`~servocell.loops.stereo_geometry.camera_offset_twist`), its current
depths triangulated from the measured points; :class:`StereoPBVS` and
:class:`StereoHybrid` (2.5D) take the pose fitted to the triangulated points
(:func:`servocell.control.pbvs.pose_from_stereo`). The Youla laws
(:class:`YoulaImageLaw`, :class:`YoulaPoseLaw`) output the joint-space error ``e_q`` of
the paper's cascade (:mod:`servocell.pipeline.cascade`).

:class:`VSLawBlock` runs one law per run of a batch at the frame rate, in the cell's
diagram (:func:`servocell.loops.vs_6dof.vs_cell_diagram`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from servocell import transforms as tr
from servocell.camera.models import StereoCamera
from servocell.camera.stereo import triangulate_unchecked
from servocell.control.eye_in_hand import EyeInHand
from servocell.control.gain import (
    AdaptiveGain,
    check_gain,
    check_mu,
    control_law,
    control_law_unchecked,
)
from servocell.control.hybrid import HybridController
from servocell.control.ibvs import check_points_depth, interaction_matrix_unchecked
from servocell.control.pbvs import PBVSController
from servocell.errors import InputError
from servocell.geometry import kabsch, kabsch_stack, quintic
from servocell.loops.stereo_geometry import (
    Cell,
    camera_offset_twist,
    relative_poses,
    split_features,
    stereo_features,
)
from servocell.robots.ikine import pose_error
from servocell.sim.block import Block

__all__ = [
    "StereoHybrid",
    "StereoIBVS",
    "StereoPBVS",
    "VSLawBlock",
    "YoulaImageLaw",
    "YoulaPoseLaw",
    "image_joint_jacobian",
]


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

        # pbvs.pose_from_stereo without its input checks (called every frame)
        return kabsch(self.points_target, self._triangulate(s))

    @staticmethod
    def _pose_stack(laws: Sequence[_StereoLaw], S: np.ndarray) -> np.ndarray:
        """:meth:`pose` (K, 4, 4) of K laws on one rig and target model for their
        features (K, 4N): the same operations, stacked."""

        first = laws[0]
        f = np.asarray(S, float).reshape(S.shape[0], -1, 4)
        st = first.stereo
        P = triangulate_unchecked(f[..., :2], f[..., 2:], st.baseline, *st.camera._intrinsics)
        return kabsch_stack(first.points_target, P)

    def _triangulate(self, s: np.ndarray) -> np.ndarray:
        """The stereo-frame points (N, 3) of the features (4N,): the law's camera has no
        distortion, so only the disparity check of ``StereoCamera.triangulate`` is kept."""
        left, right = split_features(s)
        st = self.stereo
        return triangulate_unchecked(left, right, st.baseline, *st.camera._intrinsics)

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
        return control_law_unchecked(e1, self.gain, self.smooth_start_mu, t, e1_initial)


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
        left, right = split_features(s)
        left, Z = check_points_depth(left, Z)
        right, _ = check_points_depth(right, Z)
        return self._interaction(left, right, Z)

    def _interaction(self, left: np.ndarray, right: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """:meth:`interaction` of the law's own arrays (no checks: per frame); stacks
        (..., N, 2), (..., N) give (..., 4N, 6)."""
        cam = self.stereo.camera
        Ll = interaction_matrix_unchecked(left, Z, cam) @ self._V_left
        Lr = interaction_matrix_unchecked(right, Z, cam) @ self._V_right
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
        Z = triangulate_unchecked(left, right, st.baseline, *st.camera._intrinsics)[..., 2]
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
        left, right = split_features(s)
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

        left, right = split_features(s)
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
    T = relative_poses(cell, np.concatenate([q + D, q - D]))
    pc = pts @ np.swapaxes(T[:, :3, :3], -1, -2) + T[:, None, :3, 3]
    f = stereo_features(stereo, pc.reshape(-1, 3)).reshape(2 * n, -1)
    return ((f[:n] - f[n:]) / (2.0 * h)).T


# -- the laws of a batch at the frame rate -------------------------------------------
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
