"""The stereo camera of the 6-DOF cell as a frame-rate block: true pose -> the law's features.

:class:`StereoFeatureCamera`: the true camera-target pose from the true link angles (and
the joint and mounting errors the models do not know) -> both images of the N points
through the camera model (distortion included) -> per-frame Gaussian centroid noise (the
block's own ``noise_shape``, drawn from the run's seed) -> the mean of the last ``M``
frames -> undistorted -> ``latency_frames`` frames of processing latency. It is the
``camera`` of :func:`servocell.loops.vs_6dof.vs_cell_diagram`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from servocell import transforms as tr
from servocell._validate import whole_frames
from servocell.camera.models import StereoCamera
from servocell.errors import InputError
from servocell.loops.stereo_geometry import TruePose, stereo_features
from servocell.sim.block import Block

__all__ = ["StereoFeatureCamera"]


class StereoFeatureCamera(Block):
    """The stereo camera at its frame rate: true pose -> noisy, averaged, undistorted features.

    Ports: ``q`` (n,) rad, the true link angles -> ``s`` (4N,) image unit, the mean of
    the last ``M`` frames' centroids, undistorted (per point ``u_l v_l u_r v_r``), and
    ``in_view`` (1 when every point is inside both images at this frame, else 0).

    Parameters
    ----------
    true_pose : callable ``q (n,) -> T_camera_target (4, 4)``
        The true geometry (:func:`~servocell.loops.stereo_geometry.true_pose_function`).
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
        if isinstance(self.true_pose, TruePose):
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
