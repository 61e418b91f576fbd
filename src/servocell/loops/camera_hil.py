"""The hardware-in-the-loop camera as a measurement block (Figure 9, lower path).

:class:`HILMeasurement` is the image path of :class:`~servocell.imaging.hil.HILCamera`
as one discrete block, interchangeable with
:class:`~servocell.loops.camera_measurement.CameraMeasurement`::

    q_vf ─► [scene: render + noise] ─ frames at frame_rate ─► average M frames
                                                                  │
    y (held u_hat) ◄── centroid -> u (perspective corrected) ◄── find_markers

At every frame (``period = 1 / frame_rate``) the block takes the camera arm's true
joint angle ``q_vf`` (the physical world); every ``M`` frames it renders those
frames, averages them, finds the marker and publishes its estimate ``y``, held
until the next one. :func:`hil_model_linearization_diagram` closes Figure 15's
cascade (:func:`servocell.loops.cascade`) through it.

State, all in ``z`` (no Python-side state): the frames of the current average are
kept as what they are made of, their joint angles and their noise draws, and are
rendered when the average is complete (the same images as rendering each at its
instant: the scene is a pure function of the pose). Random draws: images are too
big for ``noise_shape``, so each frame's image noise comes from a
``numpy.random.Generator`` seeded by the bits of one standard normal draw from the
run's own stream (``noise_shape = (2,)``: the frame's seed draw, and the seed draw
of the acquisition average before the start). A run is thus reproducible from its
seed whatever its batch. The simulator asks a discrete block for its output and
its update at each sample with the same arguments; a one-entry cache keyed on all of
them spares rendering twice (it carries nothing between samples).

The sensor sees only images and a prediction: at acquisition (the first sample) the
model's expected position ``fu tan(phi + q_v0)`` (nominal pose: the disturbance
``d`` is unknown to it), ``M`` frames at the initial pose searched with the wide
acquisition gate; afterwards its own previous centroid with the tracking gate,
reading out only the camera's window (``HILCamera.readout_px``) around it if one is
set (the window is placed from the prediction held during the average). A marker it
cannot find keeps the last estimate held and counts as lost (the next average reads
the full sensor and searches with the acquisition gate).
"""

from __future__ import annotations

import math

import numpy as np

from servocell._validate import positive
from servocell.errors import InputError
from servocell.imaging.features import MarkerNotFoundError
from servocell.imaging.hil import HILCamera
from servocell.loops.camera_siso import (
    AVERAGED_OUTPUTS,
    ModelLinearizationDesign,
    outer_controller_block,
    projection_diagram,
)
from servocell.sim.block import Block
from servocell.sim.diagram import Diagram

__all__ = ["HILMeasurement", "hil_model_linearization_diagram"]

# discrete-state columns; the joint angles and seed draws of the frames follow
_STARTED, _COUNT, _HELD, _PRED_U, _PRED_V, _LOST, _SIGMA = range(7)
_NFIXED = 7


def _rng(draw: float) -> np.random.Generator:
    """A generator seeded by the 64 bits of one standard normal draw."""
    return np.random.default_rng(int(np.float64(draw).view(np.uint64)))


class HILMeasurement(Block):
    """The HIL image path as a discrete measurement block (see the module docstring).

    Parameters
    ----------
    camera : HILCamera
        The image path (scene, noise, estimator).
    frame_rate : float
        Frames per second, Hz (``dt`` must divide its period).
    frames : int or (R,) ints
        ``M``, frames averaged per published estimate, >= 1 (one per run).
    phi : float or (R,) floats
        Bearing of the reference point per run, rad (the scene).
    q_v0 : float or (R,) floats
        Nominal joint offset per run, rad: with ``phi`` the model's prediction at
        acquisition (the disturbance ``d`` is not known to the sensor).
    cache : bool
        Evaluate a sample once for its output and its update (default; see
        :meth:`_stepped`); ``False`` evaluates twice, with the same result.
    name : str

    Notes
    -----
    Ports: ``q_vf`` (the camera joint's true angle, rad) -> ``y`` (the held
    estimate, m on the image plane), ``seen`` (0 when the last average lost the
    marker, else 1), ``lost`` (``1 - seen``), ``sigma_est`` (noise level estimated
    from the first frame, grey levels). Discrete states per run
    (``nz = 7 + 2 max(M)``): ``[started, frames taken, held u (m), prediction u,
    v (px), consecutive lost averages, sigma (grey levels), q_vf of the frames
    (rad)..., seed draws of the frames...]``.
    """

    symbolic = False

    def __init__(
        self,
        camera: HILCamera,
        frame_rate: float,
        frames,
        phi,
        q_v0=0.0,
        *,
        cache: bool = True,
        name: str = "hil",
    ) -> None:
        if not isinstance(camera, HILCamera):
            raise InputError(f"{name}.camera", "a HILCamera", camera)
        frame_rate = positive(f"{name}.frame_rate", frame_rate)
        frames = np.atleast_1d(np.asarray(frames, dtype=float))
        phi = np.atleast_1d(np.asarray(phi, dtype=float))
        q_v0 = np.atleast_1d(np.asarray(q_v0, dtype=float))
        if (
            frames.ndim != 1
            or np.any(~np.isfinite(frames))
            or np.any(frames < 1)
            or np.any(frames != np.round(frames))
        ):
            raise InputError(f"{name}.frames", "whole numbers >= 1", frames)
        for field, v in (("phi", phi), ("q_v0", q_v0)):
            if v.ndim != 1 or np.any(~np.isfinite(v)):
                raise InputError(f"{name}.{field}", "finite angles in rad", v)
        self.camera = camera
        self.cache = bool(cache)
        self._last: tuple | None = None
        self.max_frames = int(frames.max())
        self._declare(
            name,
            {"q_vf": ()},
            {"y": (), "seen": (), "lost": (), "sigma_est": ()},
            units={"q_vf": "rad", "y": "m"},
            nz=_NFIXED + 2 * self.max_frames,
            period=1.0 / frame_rate,
            params={"frames": frames[:1].reshape(()), "phi": phi[:1].reshape(()),
                    "q_v0": q_v0[:1].reshape(())},
        )  # fmt: skip
        self.noise_shape = (2,)
        runs = max(frames.size, phi.size, q_v0.size)
        if runs > 1:
            try:
                self.run_params = {
                    k: np.broadcast_to(v, (runs,)).copy()
                    for k, v in (("frames", frames), ("phi", phi), ("q_v0", q_v0))
                }
            except ValueError:
                raise InputError(
                    f"{name}", "frames, phi and q_v0 of one length (or one value)", runs
                ) from None

    # -- one run --------------------------------------------------------------------
    def _acquire(self, z: np.ndarray, q_vf: float, M: int, phi: float, q_v0: float, w: float):
        """The average before the start: M frames at the initial pose, wide gate."""
        cam = self.camera
        pred = cam.u_to_px(cam.camera.fu * math.tan(phi + q_v0))
        z[_STARTED] = 1.0
        z[_PRED_U : _PRED_V + 1] = pred
        if not np.isfinite(q_vf):
            z[_LOST] = 1.0
            return
        stack = cam.frame(phi, q_vf, _rng(w), size=M)
        z[_SIGMA] = cam.noise_sigma(stack[0])
        try:
            est = cam.average_and_estimate(list(stack), pred, acquisition=True)
        except MarkerNotFoundError:
            z[_LOST] = 1.0
        else:
            z[_HELD] = est.u
            z[_PRED_U : _PRED_V + 1] = est.centroid_px
            z[_LOST] = 0.0

    def _publish(self, z: np.ndarray, n: int, phi: float) -> None:
        """Render the n frames of the average, average them, estimate, publish."""
        cam = self.camera
        lost = z[_LOST] > 0
        pred = z[_PRED_U : _PRED_V + 1].copy()
        window = None if lost else cam.readout_window(pred)
        qs = z[_NFIXED : _NFIXED + n]
        ws = z[_NFIXED + self.max_frames : _NFIXED + self.max_frames + n]
        images = [
            cam.frame(phi, q, _rng(w), window=window)
            for q, w in zip(qs, ws, strict=True)
            if np.isfinite(q)
        ]
        try:
            if not images:
                raise MarkerNotFoundError("R", "no frame (non-finite pose)")
            est = cam.average_and_estimate(images, pred, acquisition=bool(lost), window=window)
        except MarkerNotFoundError:
            z[_LOST] += 1.0
        else:
            z[_HELD] = est.u
            z[_PRED_U : _PRED_V + 1] = est.centroid_px
            z[_LOST] = 0.0

    def _step(self, z, u, p) -> np.ndarray:
        """The states after the frame at this sample, (B, nz)."""
        q_vf = np.broadcast_to(np.asarray(u["q_vf"], dtype=float), (z.shape[0],))
        out = np.array(z, dtype=float, copy=True)
        noise = p["noise"]
        B = out.shape[0]
        par = {k: np.broadcast_to(p[k], (B,)) for k in ("frames", "phi", "q_v0")}
        for b in range(B):
            M, phi = round(float(par["frames"][b])), float(par["phi"][b])
            zb = out[b]
            if zb[_STARTED] < 0.5:
                self._acquire(zb, float(q_vf[b]), M, phi, float(par["q_v0"][b]), noise[b, 1])
            k = round(zb[_COUNT])
            zb[_NFIXED + k] = q_vf[b]
            zb[_NFIXED + self.max_frames + k] = noise[b, 0]
            zb[_COUNT] = k + 1
            if k + 1 >= M:
                self._publish(zb, M, phi)
                zb[_COUNT] = 0.0
        return out

    # -- what the simulator calls ----------------------------------------------------
    def _stepped(self, z, u, p) -> np.ndarray:
        """:meth:`_step`, evaluated once for the output and the update of one sample.

        The simulator asks for both with the same arguments; rendering and
        estimating twice would double the block's cost. The cache holds the last
        result keyed on every argument it depends on, so it carries nothing from one
        sample to the next (``cache=False`` gives the same numbers).
        """
        if not self.cache:
            return self._step(z, u, p)
        arrays = (z, u["q_vf"], p["noise"], *(p[k] for k in ("frames", "phi", "q_v0")))
        key = tuple((a.shape, a.tobytes()) for a in map(np.ascontiguousarray, arrays))
        last = self._last
        if last is None or last[0] != key:
            last = self._last = (key, self._step(z, u, p))
        return last[1].copy()

    def output(self, t, x, z, u, p):
        z = self._stepped(z, u, p)
        lost = (z[:, _LOST] > 0) * 1.0
        return {"y": z[:, _HELD], "seen": 1.0 - lost, "lost": lost, "sigma_est": z[:, _SIGMA]}

    def update(self, t, x, z, u, p):
        return self._stepped(z, u, p)


def hil_model_linearization_diagram(
    loop: ModelLinearizationDesign, camera: HILCamera, frame_rate: float, frames
) -> Diagram:
    """Figure 15 measured through the HIL image path (sampled data).

    The cascade of :func:`~servocell.loops.camera_siso.model_linearization_diagram`
    with :class:`HILMeasurement` in place of the projection: the projection block
    still gives the true feature ``u`` and ``in_view`` (for evaluation only; the
    sensor never reads them) and ``q_vf``, which drives the rendering. Outputs
    ``u``, ``measured`` (the held estimate), ``lost``, ``sigma_est``, ``q_R``,
    ``q_vf``, ``in_view``, ``e``. Needs a seed per run (``simulate(..., seed=...)``).

    Parameters
    ----------
    loop : ModelLinearizationDesign
        The runs (camera arm, controllers, target); ``loop.arm.fu`` must equal
        ``camera.camera.fu``.
    camera : HILCamera
    frame_rate : float
        Hz.
    frames : int or (B,) ints
        Frames averaged per estimate, per run.
    """
    from servocell.loops.cascade_loop import camera_loop

    arm = loop.arm
    if not math.isclose(arm.fu, camera.camera.fu, rel_tol=1e-12):
        raise InputError("camera", f"a camera with fu = {arm.fu} m (the arm's)", camera)
    B = arm.batch
    hil = HILMeasurement(
        camera,
        frame_rate,
        np.broadcast_to(frames, (B,)),
        arm.phi,
        np.broadcast_to(arm.q_v0, (B,)),
        name="hil",
    )
    measurement = Diagram(
        [projection_diagram(arm), hil],
        [("projection.q_vf", "hil.q_vf")],
        inputs={"q": "projection.q"},
        outputs={
            "y": "hil.y",
            "u": "projection.y",
            "in_view": "projection.in_view",
            "q_vf": "projection.q_vf",
            "lost": "hil.lost",
            "sigma_est": "hil.sigma_est",
        },
        name="camera",
    )
    return camera_loop(
        outer_controller_block(loop.controller),
        measurement,
        np.broadcast_to(loop.target, (B,)),
        tau_in_s=arm.tau_in_s,
        name="camera_loop",
        outputs={**AVERAGED_OUTPUTS, "lost": "camera_lost", "sigma_est": "camera_sigma_est"},
    )
