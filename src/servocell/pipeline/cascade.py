"""The 6-DOF cascade of paper Figures 7 and 8 as a diagram (:func:`servocell.loops.cascade`).

Every joint ``j`` has

- an inner joint loop. By default (``inner="joints"``) the real one of Figure 10:
  the true robot (:class:`~servocell.loops.robot_plant.RobotPlant`, its link masses
  and inertias per run ``mass_scale``, ``inertia_scale``) under the Youla joint
  controller and the feedback-linearizing interface built on the *estimated*
  model (:func:`~servocell.loops.joint.inner_joint_loop`); with the model exact it
  closes to ``T_in = (3 tau s + 1) / (tau s + 1)^3`` (Eq. 42). ``inner="designed"``
  takes ``T_in`` itself (the paper's Section 6 simplification,
  :func:`~servocell.loops.designed_inner_loop`);
- an outer controller ``G_out``: the model-linearization Youla design (Eqs. 62-69)
  with ``C1 = 1`` on ``T_in``, for ``T_out = wn^2/(s^2 + 2 zeta wn s + wn^2)``.
  ``C1 = 1`` because the measurement already expresses the error in joint
  coordinates (through an image Jacobian or the robot's Jacobian), which
  decouples the 6-DOF loop into six identical SISO loops (:func:`outer_controller`).

The joint reference is ``q_R = q_ff + G_out e``; the error ``e`` (6,) comes from a
discrete measurement block sampled at the frame rate
(:mod:`servocell.pipeline.measurement`), held between frames; the continuous
parts are integrated with RK4.
"""

from __future__ import annotations

from collections.abc import Callable

import control as ct
import numpy as np

from servocell.cell.scene import time_grid
from servocell.control import youla
from servocell.errors import InputError
from servocell.loops import cascade, designed_inner_loop
from servocell.loops.joint import inner_joint_loop, per_joint, youla_joint_controller
from servocell.loops.robot_plant import RobotPlant
from servocell.robots.dynamics import Dynamics
from servocell.sim.block import Block
from servocell.sim.diagram import Diagram
from servocell.sim.library import LTI
from servocell.sim.run import simulate

__all__ = [
    "INNER_LOOPS",
    "cell_cascade",
    "cell_key",
    "inner_initial",
    "outer_controller",
    "reused",
    "robot_key",
    "simulate_batch",
    "time_grid",
    "window_frames",
]

#: The inner-loop options: the real joint loops on the robot plant, or ``T_in``.
INNER_LOOPS = ("joints", "designed")


_DIAGRAMS: dict[tuple, Diagram] = {}
_MAX_DIAGRAMS = 32


#: The frame windows a stage's diagram holds come in multiples of this many frames.
WINDOW_FRAMES_STEP = 8


def window_frames(frames: int) -> int:
    """The window (frames) a stage's diagram holds for averages of up to ``frames`` frames.

    Rounded up to a multiple of :data:`WINDOW_FRAMES_STEP`: the frames averaged are a
    per-run parameter and the window holds the newest first, so a longer window gives
    the same means (its unused places add exact zeros), while cells whose ``M``
    differs a little (a sweep over noise levels) share one compiled build.
    """
    n = int(frames)
    return WINDOW_FRAMES_STEP * max(1, -(-n // WINDOW_FRAMES_STEP))


def reused(key: tuple, build: Callable[[], Diagram]) -> Diagram:
    """The diagram of structure ``key``, built once per process.

    The compiled engine keeps a diagram's build with the diagram object, so handing
    the simulator the same object for the same structure skips lowering it again
    (about 0.25 s a stage); per-run values are parameters, not part of the key.
    """
    if key not in _DIAGRAMS:
        if len(_DIAGRAMS) >= _MAX_DIAGRAMS:
            _DIAGRAMS.pop(next(iter(_DIAGRAMS)))
        _DIAGRAMS[key] = build()
    return _DIAGRAMS[key]


def robot_key(robot) -> tuple:
    """What of a robot a diagram's structure depends on (:meth:`Robot.structure_key`).

    A DH robot: its table, Hayati's ``beta``, base and tool; a URDF robot: its joint
    kinds, placements, axes, flange and tool.
    """
    return tuple(robot.structure_key())


def outer_controller(tau_in_s: float, wn: float, zeta: float) -> ct.TransferFunction:
    """Per-channel ``G_out`` (joint error rad -> joint reference rad), Youla, C1 = 1."""
    return youla.controller(
        youla.camera_linearized_plant(1.0, tau_in_s), youla.t_second_order(wn, zeta)
    )


def cell_cascade(
    measurement: Block,
    feedforward: Block,
    cell,
    *,
    inner: str = "joints",
    dynamics: Dynamics | None = None,
    name: str = "cascade",
) -> Diagram:
    """The stage loop: ``loops.cascade(inner, G_out per joint, measurement, feedforward=...)``.

    Parameters
    ----------
    measurement : Block
        Input ``q`` (6,) rad (the encoders), output ``e`` (6,) rad.
    feedforward : Block
        Source of ``q_ff`` (6,) rad (output ``y``).
    cell : servocell.cell.Cell
        Its control's designs: ``tau_in_s`` (inner time constant, s), ``wn_rad_s``
        (outer natural frequency, rad/s) and ``zeta`` (damping), read here for both
        stages (the fields :func:`cell_key` keys their diagrams by).
    inner : {"joints", "designed"}
    dynamics : Dynamics
        The robot's estimated model (``inner="joints"``): the interface uses it, the
        true plant starts as it and is scaled per run by ``inner.plant.mass_scale``
        / ``inner.plant.inertia_scale``.
    name : str

    Returns
    -------
    Diagram
        Outputs ``q``, ``q_R``, ``e`` and the measurement's others
        (``<measurement>_<port>``); the joint loop's ``inner_q_link`` etc.
    """
    if inner not in INNER_LOOPS:
        raise InputError("inner", f"one of {INNER_LOOPS}", inner)
    tau_in_s, wn, zeta = cell.control.tau_in_s, cell.control.wn_rad_s, cell.control.zeta
    n = 6
    if inner == "joints":
        if dynamics is None:
            raise InputError("dynamics", "the robot's estimated Dynamics for inner='joints'", None)
        loop = inner_joint_loop(
            RobotPlant(dynamics), dynamics, youla_joint_controller(tau_in_s), name="inner"
        )
    else:
        loop = designed_inner_loop(tau_in_s, n, name="inner")
    outer = LTI(per_joint(outer_controller(tau_in_s, wn, zeta), n), name="outer")
    return cascade(loop, outer, measurement, feedforward=feedforward, name=name)


def inner_initial(inner: str, q0: np.ndarray, tau_in_s: float, prefix: str = "") -> dict:
    """``simulate`` keyword values that start the inner loops at rest at ``q0`` (B, 6) rad.

    Returns ``{"params": ..., "x0": ...}``: the plant's ``q0`` for the real joint
    loops, the equilibrium states of ``T_in`` for the designed one.
    """
    q0 = np.atleast_2d(np.asarray(q0, dtype=float))
    if inner == "joints":
        return {"params": {f"{prefix}inner.plant.q0": q0}, "x0": None}
    t_in = LTI(per_joint(youla.inner_loop(tau_in_s), q0.shape[1]), name="t_in")
    unit = -np.linalg.solve(t_in.A, t_in.B)  # (nx, n): states at rest per unit reference
    return {"params": {}, "x0": {f"{prefix}inner.t_in": q0 @ unit.T}}


def cell_key(cell, inner: str) -> tuple:
    """What of a cell's camera and control a stage diagram's structure depends on.

    Stages 2 and 3 build their measurement and cascade from these (frame rate, inner
    and outer designs, the inner loops, the lens, the latency), so a field that enters
    both builds enters both diagrams' keys here (:func:`reused`).
    """
    return (
        cell.camera.frame_rate_hz,
        cell.control.tau_in_s,
        cell.control.wn_rad_s,
        cell.control.zeta,
        inner,
        tuple(cell.camera.distortion),
        cell.camera.latency_frames,
    )


def simulate_batch(
    cell,
    diagram: Callable[[int], Diagram],
    *,
    frames,
    centroid_noise_px: np.ndarray,
    noise: bool,
    inner: str,
    q0: np.ndarray,
    params: dict,
    scales: np.ndarray | None,
    camera: np.ndarray | None,
    horizon_s: float,
    dt: float,
    output_dt: float,
    seeds,
    engine: str,
    threads: int,
    rows: np.ndarray | None = None,
    prefix: str = "",
):
    """Simulate a batch of one stage's cells; return the trajectory and the link angles.

    What stages 2 and 3 share: the time grid on the frame period
    (:func:`time_grid`), the diagram holding :func:`window_frames` of the largest
    ``frames``, the measurement's per-run centroid noise and frames averaged, the
    inner loops at rest at ``q0`` (B, 6) rad (:func:`inner_initial`), each run's true
    camera (B, 10) in place of the calibrated lens when given, and each cell's true
    link mass and inertia factors ``scales`` (B, 2, 6) on the real joint loops
    (default 1: the model is exact).

    Parameters
    ----------
    cell : servocell.cell.Cell
        Its camera's frame rate and its control's ``tau_in_s``.
    diagram : callable
        The stage's diagram for a window of that many frames.
    frames : (B,) ints
        Frames averaged per run.
    centroid_noise_px : (B, K) ndarray
        Per-frame centroid std of each of the ``K`` markers, px; each marker gives
        four features (``u_l, v_l, u_r, v_r``), of which ``rows`` are measured (all
        by default).
    noise : bool
        False: noise-free features.
    params : dict
        The stage's own per-run parameters.
    horizon_s, dt, output_dt : float
        Before :func:`time_grid` puts them on the frame period, s.
    prefix : str
        The measurement's and inner loops' place in the diagram (``"cascade."``).

    Returns
    -------
    traj : servocell.sim.Trajectory
    q_link : (B, T, 6) ndarray, rad
        The robot's link angles (the plant's with real joint loops, else ``T_in``'s).
    """
    q0 = np.atleast_2d(np.asarray(q0, float))
    B = q0.shape[0]
    frames = np.broadcast_to(np.asarray(frames, dtype=int), (B,))
    period = 1.0 / cell.camera.frame_rate_hz
    dt, output_dt, horizon_s = time_grid(period, dt, output_dt, horizon_s)
    loop = diagram(window_frames(frames.max()))
    noise_px = np.repeat(centroid_noise_px, 4, axis=1)
    if rows is not None:
        noise_px = noise_px[:, rows]
    start = inner_initial(inner, q0, cell.control.tau_in_s, prefix=prefix)
    params = {
        **params,
        f"{prefix}camera.centroid_noise_px": noise_px * (1.0 if noise else 0.0),
        f"{prefix}camera.frames": frames.astype(float),
        **start["params"],
    }
    if camera is not None:
        params[f"{prefix}camera.camera"] = np.broadcast_to(np.asarray(camera, float), (B, 10))
    if inner == "joints":
        scales = np.ones((B, 2, 6)) if scales is None else np.broadcast_to(scales, (B, 2, 6))
        params[f"{prefix}inner.plant.mass_scale"] = scales[:, 0]
        params[f"{prefix}inner.plant.inertia_scale"] = scales[:, 1]
    traj = simulate(
        loop,
        horizon_s,
        dt,
        output_dt=output_dt,
        params=params,
        x0=start["x0"],
        seed=np.asarray(seeds, dtype=np.int64).reshape(B),
        engine=engine,
        threads=threads,
    )
    return traj, traj.outputs["inner_q_link" if inner == "joints" else "q"]
