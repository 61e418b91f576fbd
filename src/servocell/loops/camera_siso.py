"""The SISO camera-adjustment loops of Section 6 (Figures 12-15).

A one-link camera arm turns the camera by ``q_v`` about the Z axis; a reference
point at bearing ``phi`` appears at ``u_R = fu tan(phi + q_vf)`` (Eqs. 41, 43) with
``q_vf = q_v + d_qv + q_v0`` (Figure 12). The inner joint loop is its designed
closed loop ``T_in = (3 tau_in_s s + 1)/(tau_in_s s + 1)^3`` (Eq. 42), as in the paper.

Blocks::

    u_bar ─► (+) ─e─► outer controller ─q_Rv─► T_in ─q_v─► (+ d + q_v0) ─q_vf─► camera ─► u_R
              ▲ -                                                                    │
              └──────────────────────────── measured u_R ◄────────────────────────────┘

- :func:`model_linearization_diagram` (Figure 15): the Youla designs of
  :class:`ModelLinearizationDesign` on the plant linearized at ``q_vf = 0``,
  ``C1 (3 tau_in_s s + 1)/(tau_in_s s + 1)^3``, with
  ``T_out = wn^2/(s^2 + 2 zeta wn s + wn^2)`` (Eqs. 62-69).
- :func:`feedback_linearization_diagram` (Figure 14): states ``W, W', W''``
  estimated from the measured ``q_vf`` and its derivative (Eqs. 57-60), the
  nonlinear interface (Eq. 61) and the Youla controller on the resulting 1/s^2
  (Eq. 56, corrected).
- :func:`averaged_model_linearization_diagram`: the model-linearization loop fed by
  :func:`averaging_camera`, a camera that takes frames at ``frame_rate`` with white
  feature noise and averages ``M`` of them (sampled-data: the measurement is held
  between averages).

A camera's processing latency (``latency`` frames) delays the measurement of
either design: the averaging camera's, or (:func:`feedback_linearization_diagram`)
a noise-free camera sampling the image at the frame rate.

Each is a diagram built by :func:`servocell.loops.cascade`, batched: per-run arrays
of ``phi``, ``d`` and the tuning; every block has a symbolic form, so each compiles.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control as ct
import numpy as np

from servocell._validate import positive
from servocell.control import youla
from servocell.errors import InputError
from servocell.sim.diagram import Diagram
from servocell.sim.library import LTI, Constant, Function
from servocell.sim.lti import LTIBlock


def camera_feature(theta: np.ndarray, fu: float) -> np.ndarray:
    """Image coordinate ``fu tan(theta)`` of a point at angle ``theta`` from the axis (Eq. 41)."""
    return fu * np.tan(theta)


def _per_run(name: str, value, size: int | None = None) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.ndim != 1 or (size is not None and arr.size not in (1, size)):
        raise InputError(name, f"a scalar or an array of shape ({size},)", f"shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(name, "finite values", value)
    return arr if size is None or arr.size == size else np.full(size, arr[0])


@dataclass(frozen=True, eq=False)
class CameraArm:
    """The camera arm of Figure 12: its runs' geometry, camera and inner-loop design.

    Attributes
    ----------
    phi : (B,) ndarray, rad
        Bearing of the reference point from the inertial X axis (Eq. 40).
    d : (B,) ndarray, rad
        Constant joint disturbance ``d_qv`` from t = 0.
    fu : float
        Focal length, m (metric image plane) or px.
    tau_in_s : float
        Inner-loop time constant, s (``1/tau_in_s`` is the paper's bandwidth).
    angle_of_view : float
        Full angle of view, rad; ``|phi + q_vf| > angle_of_view / 2`` is out of view.
    q_v0 : float
        Initial joint angle, rad.
    """

    phi: np.ndarray
    d: np.ndarray
    fu: float = 2.8e-3
    tau_in_s: float = 0.01
    angle_of_view: float = np.deg2rad(120.0)
    q_v0: float = 0.0

    def __post_init__(self) -> None:
        phi = _per_run("phi", self.phi)
        object.__setattr__(self, "phi", phi)
        object.__setattr__(self, "d", _per_run("d", self.d, phi.size))
        object.__setattr__(self, "fu", positive("fu", self.fu))
        object.__setattr__(self, "tau_in_s", positive("tau_in_s", self.tau_in_s))
        object.__setattr__(self, "angle_of_view", positive("angle_of_view", self.angle_of_view))

    @property
    def batch(self) -> int:
        """Number of runs."""
        return self.phi.size


def model_linearization_controller(
    C1: float, tau_in_s: float, wn: float, zeta: float
) -> ct.TransferFunction:
    """G_out of Eq. 69, derived by the Youla design on the linearized plant (Eq. 65)."""
    return youla.controller(
        youla.camera_linearized_plant(C1, tau_in_s), youla.t_second_order(wn, zeta)
    )


@dataclass(frozen=True, eq=False)
class ModelLinearizationDesign:
    """The Youla designs of Figure 15 for a batch of runs (Eqs. 62-69): controllers only.

    Each run's outer controller is ``G_out`` of Eq. 69 on the plant linearized at its
    bearing (``C1 = fu / cos^2(.)``, Eq. 63), with ``T_out = wn^2/(s^2 + 2 zeta wn s +
    wn^2)``. :func:`model_linearization_diagram` closes the loop.

    Attributes
    ----------
    arm : CameraArm
    wn : float or (B,) ndarray, rad/s
    zeta : (B,) ndarray
        Damping ratio per run.
    target : (B,) ndarray
        Target image coordinate ``u_bar`` (same unit as ``fu``).
    linearize_at : (B,) ndarray, rad
        Bearing used for C1 = fu / cos^2(.) (default: each run's phi, as Eq. 63).
    controller : LTIBlock
        The runs' controller realizations (observable canonical form), read-only.
    """

    arm: CameraArm
    wn: np.ndarray | float
    zeta: np.ndarray
    target: np.ndarray | float = 0.0
    linearize_at: np.ndarray | None = None
    controller: LTIBlock = field(init=False, repr=False)

    def __post_init__(self) -> None:
        B = self.arm.batch
        wn = _per_run("wn", self.wn, B)
        if np.any(wn <= 0):
            raise InputError("wn", "natural frequencies > 0 (rad/s)", self.wn)
        zeta = _per_run("zeta", self.zeta, B)
        object.__setattr__(self, "wn", wn)
        object.__setattr__(self, "zeta", zeta)
        object.__setattr__(self, "target", _per_run("target", self.target, B))
        at = (
            self.arm.phi
            if self.linearize_at is None
            else _per_run("linearize_at", self.linearize_at, B)
        )
        object.__setattr__(self, "linearize_at", at)
        # one Youla design per distinct (bearing, wn, zeta): sweeps repeat them a lot
        designs: dict[tuple[float, float, float], ct.TransferFunction] = {}
        keys = list(zip(at, wn, zeta, strict=True))
        for p, w, z in keys:
            if (p, w, z) not in designs:
                C1 = youla.camera_linearization_gain(self.arm.fu, p)
                designs[p, w, z] = model_linearization_controller(C1, self.arm.tau_in_s, w, z)
        object.__setattr__(self, "controller", LTIBlock.from_tf([designs[k] for k in keys]))


def projection_diagram(arm: CameraArm, name: str = "projection") -> Diagram:
    """The camera arm's image of the reference point: ``q_v -> u = fu tan(phi + q_vf)``.

    Outputs ``y`` (the feature, unit of ``fu``), ``in_view`` (1 inside the angle of
    view) and ``q_vf`` (the final joint angle ``q_v + d + q_v0``, rad); each run's
    bearing ``phi`` and offset ``d + q_v0`` are per-run constants.
    """
    fu, half = float(arm.fu), float(arm.angle_of_view) / 2
    offset = arm.d + arm.q_v0

    def fn(q, phi, offset, xp):
        q_vf = q + offset
        theta = phi + q_vf
        # camera_feature's fu tan(theta), in either namespace
        return {"y": fu * xp.tan(theta), "in_view": (xp.abs(theta) <= half) * 1.0, "q_vf": q_vf}

    return Diagram(
        [
            Constant(arm.phi, name="phi", per_run=True),
            Constant(np.broadcast_to(offset, arm.phi.shape), name="offset", per_run=True),
            Function(
                fn,
                xp=True,
                inputs={"q": (), "phi": (), "offset": ()},
                outputs={"y": (), "in_view": (), "q_vf": ()},
                units={"q": "rad", "phi": "rad", "offset": "rad", "q_vf": "rad"},
                name="f",
            ),
        ],
        [("phi.y", "f.phi"), ("offset.y", "f.offset")],
        inputs={"q": "f.q"},
        outputs={"y": "f.y", "in_view": "f.in_view", "q_vf": "f.q_vf"},
        name=name,
    )


def outer_controller_block(ctl: LTIBlock, name: str = "outer") -> LTI:
    """A batch of SISO controller realizations (``LTIBlock``) as a per-run LTI block."""
    return LTI.from_matrices(
        ctl.A,
        ctl.B[:, :, None],
        ctl.C[:, None, :],
        np.asarray(ctl.D, dtype=float).reshape(-1, 1, 1),
        name=name,
    )


def model_linearization_diagram(
    design: ModelLinearizationDesign, inner: Diagram | None = None
) -> Diagram:
    """Figure 15 as a cascade of blocks (:func:`servocell.loops.cascade`), the runs of ``design``.

    Inner loop ``T_in`` (:func:`~servocell.loops.cascade_loop.designed_inner_loop`),
    outer controller each run's Youla design (Eq. 69), measurement the camera
    projection ``u = fu tan(phi + q_vf)`` (:func:`projection_diagram`), target each run's
    ``u_bar``. Outputs ``u`` (image), ``q_R``, ``q_vf`` (rad), ``in_view`` (0/1),
    ``e``. Every block has a symbolic form: the loop compiles, one build for a batch.

    ``inner`` replaces ``T_in`` by another inner loop (ports ``q_R -> q``), e.g. the
    real IRB 4600 joint 1 with the other joints held
    (:func:`servocell.loops.joint.single_joint_loop`), or ``T_in`` with its rate
    (``designed_inner_loop(tau, rate=True)``: output ``joint_speed``, rad/s).
    """
    from servocell.loops.cascade_loop import camera_loop

    return camera_loop(
        outer_controller_block(design.controller),
        projection_diagram(design.arm),
        np.broadcast_to(design.target, (design.arm.batch,)),
        tau_in_s=design.arm.tau_in_s,
        inner=inner,
        name="camera_loop",
        outputs={"u": "y", "q_vf": "projection_q_vf", "in_view": "projection_in_view"},
        joint_speed=True,
    )


#: The output names of a loop measured by :func:`averaging_camera` (new -> the cascade's).
AVERAGED_OUTPUTS: dict[str, str] = {
    "measured": "y",
    "u": "camera_u",
    "q_vf": "camera_q_vf",
    "in_view": "camera_in_view",
}


def averaging_camera(
    arm: CameraArm,
    frame_rate: float,
    frames,
    frame_noise_m,
    averaging: str = "block",
    latency: int = 0,
) -> Diagram:
    """The arm's camera as a measurement: projection, then noisy frames averaged.

    :func:`projection_diagram` into a
    :class:`~servocell.loops.camera_measurement.CameraMeasurement` (block ``frames``:
    frames at ``frame_rate`` Hz, per-frame noise ``frame_noise_m`` and ``frames`` per run,
    block or sliding mean, published ``latency`` frames after the frame that
    completes it). Ports ``q`` -> ``y`` (the held measurement), ``u`` (the
    true feature), ``in_view``, ``q_vf``. Every loop that uses it draws the noise of
    block ``camera.frames`` from the run's seed, so two loops given the same seeds see
    the same noise on every frame.
    """
    from servocell.loops.camera_measurement import CameraMeasurement

    B = arm.batch
    return Diagram(
        [
            projection_diagram(arm),
            CameraMeasurement(
                frame_rate,
                np.broadcast_to(frames, (B,)),
                np.broadcast_to(frame_noise_m, (B,)),
                averaging=averaging,
                latency=latency,
                name="frames",
            ),
        ],
        [("projection.y", "frames.u"), ("projection.in_view", "frames.in_view")],
        inputs={"q": "projection.q"},
        outputs={
            "y": "frames.y",
            "u": "projection.y",
            "in_view": "projection.in_view",
            "q_vf": "projection.q_vf",
        },
        name="camera",
    )


def averaged_model_linearization_diagram(
    design: ModelLinearizationDesign,
    frame_rate: float,
    frames,
    frame_noise_m,
    averaging: str = "block",
    inner: Diagram | None = None,
    latency: int = 0,
) -> Diagram:
    """Figure 15 measured by a noisy camera averaging ``frames`` frames (sampled data).

    The cascade of :func:`model_linearization_diagram` with :func:`averaging_camera`
    as its measurement (``latency`` frames of processing). Outputs ``u`` (the true
    feature), ``measured`` (the held measurement), ``q_R``, ``q_vf``, ``in_view``,
    ``e``. Needs a seed per run (``simulate(..., seed=...)``). With ``frames = 1``
    and ``frame_noise_m = 0`` it is Figure 15 seen by a noise-free camera at ``frame_rate``
    with ``latency`` frames of delay.
    """
    from servocell.loops.cascade_loop import camera_loop

    return camera_loop(
        outer_controller_block(design.controller),
        averaging_camera(design.arm, frame_rate, frames, frame_noise_m, averaging, latency),
        np.broadcast_to(design.target, (design.arm.batch,)),
        tau_in_s=design.arm.tau_in_s,
        inner=inner,
        name="camera_loop",
        outputs=AVERAGED_OUTPUTS,
        joint_speed=True,
    )


def feedback_linearization_diagram(
    arm: CameraArm,
    tau_out: float,
    target: np.ndarray | float = 0.0,
    inner: Diagram | None = None,
    *,
    frame_rate: float | None = None,
    latency: int = 0,
) -> Diagram:
    """Figure 14 as a cascade: state transformation, nonlinear interface, Youla on 1/s^2.

    With ``theta = phi + 3 tau W1 + W`` (``W1 = W'``; q_v0 and d enter through the
    measured ``q_vf`` the states are computed from), the output obeys
    ``u'' = R + G q_Rv`` (Eqs. 46-48, with the inner loop of Eq. 44 read as
    ``tau^3 W3 + 3 tau^2 W2 + 3 tau W1 + W = q_Rv``; see the errata), so
    ``q_Rv = (U - R)/G`` (Eq. 61) makes ``u`` a double integrator of ``U``, and
    ``U = G_out (u_bar - u)`` with ``G_out = (3 tau_out s + 1)/(tau_out^3 s + 3 tau_out^2)``.

    Blocks: inner ``T_in`` with its rate (``q``, ``q_rate``); measurement the camera
    projection and the state transformation (Eqs. 58-60: ``W``, ``W1`` are the
    measured ``q_vf`` and its rate filtered by ``1/(3 tau_in_s s + 1)``, ``W2`` the
    derivative of ``W1``), ports ``y``, ``W``, ``W1``, ``W2``; outer the Youla
    controller and the interface of Eq. 61 (inputs ``u``, the error, and ``W``,
    ``W1``, ``W2``). The filters start at equilibrium with the first measurement
    (``W = q_vf(0)``, ``W1 = 0``; the bumpless choice): they filter ``q_v``, which
    starts at 0, and ``W`` adds the constant ``d + q_v0``.

    Parameters
    ----------
    arm : CameraArm
        Batch B.
    tau_out : float
        Outer-loop time constant, s.
    target : float or (B,) ndarray
        Target image coordinate ``u_bar`` (unit of ``fu``).
    inner : Diagram, optional
        Another inner loop in place of ``T_in`` with its rate (ports ``q_R`` ->
        ``q``, ``q_rate``), e.g. the real joint of
        :func:`servocell.loops.joint.single_joint_loop`. The state transformation
        and the interface stay those of the designed ``T_in`` (Eqs. 57-61): the law
        assumes the inner loop is ``T_in``.
    frame_rate : float, optional
        Hz; with ``latency``, the camera's frame rate.
    latency : int
        Frames of processing (default 0: the paper's continuous measurement). With
        ``latency > 0`` the image (the fed-back ``u`` and the ``q_vf`` the states are
        computed from) is sampled at ``frame_rate`` and reaches the law ``latency``
        frames later (:func:`_delayed_image`); the rate ``q_rate`` stays the inner
        loop's own. Then ``simulate`` needs a seed per run.

    Returns
    -------
    Diagram
        Outputs ``u`` (the true image), ``q_vf``, ``q_R`` (rad), ``in_view`` (0/1),
        ``e``; ``measured`` (the delayed image) with ``latency``.
    """
    from servocell.loops.cascade_loop import camera_loop

    tau_out = positive("tau_out", tau_out)
    B = arm.batch
    target = _per_run("target", target, B)
    tau, fu = float(arm.tau_in_s), float(arm.fu)
    filt = ct.tf([1.0], [3.0 * tau, 1.0])
    offset = np.broadcast_to(arm.d + arm.q_v0, (B,))

    def estimate(q_rate, w, z, offset):
        return {"W": w + offset, "W1": z, "W2": (q_rate - z) / (3 * tau)}

    delayed = _delayed_image(B, frame_rate, latency)
    measurement = Diagram(
        [
            projection_diagram(arm),
            *delayed,
            LTI(filt, name="filter_w"),
            LTI(filt, name="filter_z"),
            Constant(offset, name="offset", per_run=True),
            Function(
                estimate,
                sym=estimate,
                inputs={"q_rate": (), "w": (), "z": (), "offset": ()},
                outputs={"W": (), "W1": (), "W2": ()},
                name="states",
            ),
        ],
        [
            ("filter_w.y", "states.w"),
            ("filter_z.y", "states.z"),
            ("offset.y", "states.offset"),
            *_delayed_wires(delayed),
        ],
        inputs={
            "q": ["projection.q", "delay_q.u" if delayed else "filter_w.u"],
            "q_rate": ["filter_z.u", "states.q_rate"],
        },
        outputs={
            "y": "delay_u.y" if delayed else "projection.y",
            **({"u": "projection.y"} if delayed else {}),
            "in_view": "projection.in_view",
            "q_vf": "projection.q_vf",
            "W": "states.W",
            "W1": "states.W1",
            "W2": "states.W2",
        },
        name="camera",
    )

    def interface(U, W, W1, W2, phi, xp):
        theta = phi + 3 * tau * W1 + W
        sec2 = 1.0 / xp.cos(theta) ** 2
        R = 2 * fu * sec2 * xp.tan(theta) * (3 * tau * W2 + W1) ** 2 - fu * sec2 * (
            8 * W2 + 9 / tau * W1 + 3 / tau**2 * W
        )
        G = fu * sec2 * 3 / tau**2
        return (U - R) / G

    g = youla.controller(youla.double_integrator(), youla.t_double_integrator(tau_out))
    outer = Diagram(
        [
            LTI(g, name="youla"),
            Constant(arm.phi, name="phi", per_run=True),
            Function(
                interface,
                xp=True,
                inputs={"U": (), "W": (), "W1": (), "W2": (), "phi": ()},
                outputs={"q_R": ()},
                units={"W": "rad", "W1": "rad/s", "W2": "rad/s^2", "phi": "rad", "q_R": "rad"},
                name="interface",
            ),
        ],
        [("youla.y", "interface.U"), ("phi.y", "interface.phi")],
        inputs={"u": "youla.u", "W": "interface.W", "W1": "interface.W1", "W2": "interface.W2"},
        outputs={"y": "interface.q_R"},
        name="outer",
    )
    if inner is not None and "q_rate" not in inner.outputs:
        raise InputError("inner", "an inner loop with output port 'q_rate'", inner)
    names = {"u": "y", "q_vf": "camera_q_vf", "in_view": "camera_in_view"}
    if delayed:
        names |= {"u": "camera_u", "measured": "y"}
    return camera_loop(
        outer,
        measurement,
        target,
        tau_in_s=tau,
        inner=inner,
        rate=True,
        name="fl_loop",
        outputs=names,
    )


def _delayed_image(runs: int, frame_rate: float | None, latency: int) -> list:
    """The noise-free frames of a delayed camera: ``delay_u`` (the image), ``delay_q``.

    Both sample at ``frame_rate`` and publish ``latency`` frames later
    (:class:`~servocell.loops.camera_measurement.CameraMeasurement` with one frame,
    no noise); ``delay_q`` is the joint angle the image gives (``q_vf`` less the
    known offset), so the law's state estimate is as late as its image. Empty for
    ``latency = 0`` (the paper's continuous measurement).
    """
    from servocell.loops.camera_measurement import CameraMeasurement

    if latency == 0:
        return []
    if frame_rate is None:
        raise InputError("frame_rate", "a frame rate (Hz) with latency > 0", frame_rate)
    return [
        CameraMeasurement(frame_rate, np.ones(runs), np.zeros(runs), latency=latency, name=n)
        for n in ("delay_u", "delay_q")
    ]


def _delayed_wires(delayed: list) -> list[tuple[str, str]]:
    """The wires of :func:`_delayed_image`'s blocks inside the camera measurement."""
    if not delayed:
        return []
    return [
        ("projection.y", "delay_u.u"),
        ("projection.in_view", "delay_u.in_view"),
        ("projection.in_view", "delay_q.in_view"),
        ("delay_q.y", "filter_w.u"),
    ]
