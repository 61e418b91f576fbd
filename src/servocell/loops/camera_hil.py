"""The SISO camera-adjustment loop with the hardware-in-the-loop camera (Figure 9, lower path).

:class:`HILModelLinearizationLoop` is
:class:`~servocell.loops.camera_siso.AveragedModelLinearizationLoop` with the noisy
mathematical measurement replaced by the image path of
:class:`~servocell.imaging.hil.HILCamera`::

    u_bar ─► (+) ─e─► G_out ─q_Rv─► T_in ─q_v─► (+ d + q_v0) ─q_vf─► [scene: render + noise]
              ▲ -                                                          │ frames at frame_rate
              └── held u_hat ◄── centroid -> u ◄── find_markers ◄── average M frames

Sampled-data mode: ``period = 1 / frame_rate``; a frame is rendered at every sample
instant from the camera arm's true pose (the physical world), and every ``M`` frames
their mean image is handed to the sensor, whose estimate is published and held until
the next one. The outer controller and the inner loop stay continuous and are the
*same objects* as in the mathematical loop (``loop.controller``, ``loop.arm``): the
two camera models are interchangeable.

The sensor sees only images and a prediction: at acquisition (before t = 0) the
model's expected position ``fu tan(phi + q_v0)`` (nominal pose: the disturbance ``d``
is unknown to it) searched with the wide acquisition gate; afterwards its own previous
centroid with the tracking gate, reading out only the camera's window
(``HILCamera.readout_px``) around it if one is set; the window is placed at the start
of each average and kept for its M frames. A marker it cannot find keeps the last
estimate held and counts as lost (the next average reads the full sensor and searches
with the acquisition gate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from servocell._validate import positive
from servocell.errors import InputError
from servocell.imaging.features import MarkerNotFoundError
from servocell.imaging.hil import HILCamera
from servocell.loops.camera_siso import ModelLinearizationLoop, _per_run

__all__ = ["HILModelLinearizationLoop"]

# discrete-state columns
_COUNT, _HELD, _PRED_U, _PRED_V, _LOST, _SIGMA = range(6)


@dataclass(frozen=True, eq=False)
class HILModelLinearizationLoop:
    """The model-linearization loop measured through rendered, averaged images.

    Parameters
    ----------
    loop : ModelLinearizationLoop
        The loop (camera arm, controller, target) whose measurement is replaced;
        ``loop.arm.fu`` must equal ``camera.camera.fu``.
    camera : HILCamera
        The image path (scene, noise, estimator).
    frame_rate : float
        Camera frame rate, Hz; the sample period is one frame.
    frames : int or (B,) array_like
        Frames averaged per published estimate, M >= 1.
    seed : int
        Seed of the frames' noise; :meth:`initial_state` restarts the generator, so
        a simulation from it is reproducible.

    Notes
    -----
    Discrete states per run (``nz = 6``): ``[frames in the buffer, held estimate u
    (m), prediction u (px), prediction v (px), consecutive lost averages, noise sigma
    estimated from the first frame (grey levels)]``. The frame buffers themselves
    (images) and the random generator live in the block, not in ``z``.
    """

    loop: ModelLinearizationLoop
    camera: HILCamera
    frame_rate: float
    frames: np.ndarray | int
    seed: int = 0
    _work: dict = field(init=False, repr=False)

    nz = 6

    def __post_init__(self) -> None:
        object.__setattr__(self, "frame_rate", positive("frame_rate", self.frame_rate))
        B = self.loop.arm.batch
        frames = _per_run("frames", self.frames, B)
        if np.any(frames < 1) or np.any(frames != np.round(frames)):
            raise InputError("frames", "whole numbers >= 1", self.frames)
        object.__setattr__(self, "frames", frames.astype(int))
        if not math.isclose(self.loop.arm.fu, self.camera.camera.fu, rel_tol=1e-12):
            raise InputError(
                "camera", f"a camera with fu = {self.loop.arm.fu} m (the arm's)", self.camera
            )
        object.__setattr__(self, "_work", {})
        self._reset()

    def _reset(self) -> None:
        self._work["rng"] = np.random.default_rng(self.seed)
        self._work["buffers"] = [[] for _ in range(self.loop.arm.batch)]
        self._work["windows"] = [None] * self.loop.arm.batch

    @property
    def nx(self) -> int:
        """Continuous states per run (inner loop and controller)."""
        return self.loop.nx

    @property
    def period(self) -> float:
        """One camera frame, s."""
        return 1.0 / self.frame_rate

    @property
    def controller(self):
        """The outer controller: the mathematical loop's own block."""
        return self.loop.controller

    def model_prediction_px(self) -> np.ndarray:
        """Model's expected marker positions at the start, (B, 2) px (no disturbance)."""
        arm = self.loop.arm
        u = arm.fu * np.tan(arm.phi + arm.q_v0)
        return np.stack([self.camera.u_to_px(ub) for ub in u])

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """At rest, with one M-frame average taken at the initial pose before t = 0.

        Restarts the noise generator and empties the frame buffers. The noise level is
        estimated from the first of these frames.
        """
        self._reset()
        rng = self._work["rng"]
        x0 = self.loop.initial_state()
        q_vf = self.loop.arm.q_vf(x0[:, : self.loop.arm.nx])
        pred = self.model_prediction_px()
        z0 = np.zeros((self.loop.arm.batch, self.nz))
        for b in range(self.loop.arm.batch):
            stack = self.camera.frame(self.loop.arm.phi[b], q_vf[b], rng, size=self.frames[b])
            est = self.camera.average_and_estimate(list(stack), pred[b], acquisition=True)
            z0[b] = [0.0, est.u, *est.centroid_px, 0.0, self.camera.noise_sigma(stack[0])]
        return x0, z0

    def update(self, t: float, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Take a frame per run; every M frames average them and publish the estimate."""
        arm = self.loop.arm
        q_vf = arm.q_vf(x[:, : arm.nx])
        rng = self._work["rng"]
        buffers = self._work["buffers"]
        out = np.array(z, dtype=float, copy=True)
        windows = self._work["windows"]
        for b in range(arm.batch):
            lost = out[b, _LOST] > 0
            if out[b, _COUNT] == 0:  # a new average: place the readout window
                pred = out[b, _PRED_U : _PRED_V + 1]
                windows[b] = None if lost else self.camera.readout_window(pred)
            if np.isfinite(q_vf[b]):
                buffers[b].append(self.camera.frame(arm.phi[b], q_vf[b], rng, window=windows[b]))
            out[b, _COUNT] += 1.0
            if out[b, _COUNT] < self.frames[b]:
                continue
            try:
                if not buffers[b]:
                    raise MarkerNotFoundError("R", "no frame (non-finite pose)")
                est = self.camera.average_and_estimate(
                    buffers[b],
                    out[b, _PRED_U : _PRED_V + 1],
                    acquisition=bool(lost),
                    window=windows[b],
                )
            except MarkerNotFoundError:
                out[b, _LOST] += 1.0
            else:
                out[b, _HELD] = est.u
                out[b, _PRED_U : _PRED_V + 1] = est.centroid_px
                out[b, _LOST] = 0.0
            buffers[b].clear()
            out[b, _COUNT] = 0.0
        return out

    def derivatives(self, t: float, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Continuous derivatives (B, nx), the controller driven by the held estimate."""
        lp = self.loop
        xi, xc = x[:, : lp.arm.nx], x[:, lp.arm.nx :]
        e = lp.target - z[:, _HELD]
        q_R = lp.controller.output(xc, e)
        return np.concatenate(
            [lp.arm.derivatives(xi, q_R), lp.controller.derivatives(xc, e)], axis=1
        )

    def outputs(self, t: float, x: np.ndarray, z: np.ndarray) -> dict[str, np.ndarray]:
        """Ports, each (B,).

        ``u`` is the true feature (evaluation only: the sensor never reads it),
        ``measured`` the held estimate (m), ``in_view`` (0/1), ``lost`` (0/1: the last
        average did not find the marker), ``sigma_est`` (grey levels).
        """
        xi = x[:, : self.loop.arm.nx]
        return {
            "u": self.loop.arm.feature(xi),
            "measured": z[:, _HELD],
            "in_view": self.loop.arm.in_view(xi).astype(float),
            "lost": (z[:, _LOST] > 0).astype(float),
            "sigma_est": z[:, _SIGMA],
        }
