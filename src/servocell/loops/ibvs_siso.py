"""Classical IBVS on the SISO camera arm of Section 6 (paper Section 3 on Figure 12's plant).

The camera joint of Figure 13 rotates the camera about one axis, so the single feature
``u = fu tan(phi + q_vf)`` (Eq. 41) depends on that rotation only. The classical IBVS law
(Eq. 13, literature sign) commands a joint *rate*::

    qdot_c = -lambda L_q^+ (u - u*)

with ``L_q = du/dq_vf`` the interaction entry of the joint. The inner joint loop of the
cascade is position-controlled (``T_in = (3 tau s + 1)/(tau s + 1)^3``, Eq. 42), so the
rate is integrated into the joint reference ``q_R`` (one integrator state) that feeds
the same ``T_in`` as the paper's Youla designs::

    u* ─► (+) ─e─► -lambda L_q^+ ─qdot_c─► 1/s ─q_R─► T_in ─q_v─► (+ d + q_v0) ─► camera ─► u
           ▲ -                                                                          │
           └────────────────────────────────── measured u ◄──────────────────────────────┘

Sign of the SISO interaction entry
----------------------------------
:func:`servocell.control.ibvs.interaction_matrix` uses ``s_dot = L v_c`` with ``v_c`` the
camera's own twist in its frame (x right, y down, z along the optical axis). Its u row,
``wy`` column is ``-(fu^2 + u^2)/fu`` (for ``v = 0``, zero skew and offsets): a positive
rotation of the camera about its own y axis moves a point towards negative u. In
Eq. 41 a positive ``q`` moves the point towards positive u (``du/dq = fu / cos^2(phi + q)
> 0``), so the joint turns the camera about its **-y** axis: ``w_c = (0, -qdot, 0)`` and
``L_q = L[u, 3:] @ (0, -1, 0) = -L[u, wy] = (fu^2 + u^2)/fu = fu / cos^2(phi + q)``.
:data:`JOINT_AXIS_CAMERA` holds that axis; the tests check ``L_q`` against finite
differences of ``fu tan(phi + q)``.

Linearized about the target, ``e_dot = L_q qdot_v`` and ``qdot_c = -lambda e / L_q``
give the loop ``lambda T_in(s) / s``: a first-order ``exp(-lambda t)`` response while
``lambda << 1/tau_in``, unstable beyond the gain margin of ``T_in(s)/s``
(:func:`stability_limit`; 182 1/s at ``tau_in = 0.01`` s).

- :class:`IBVSLoop`: the continuous loop (batched over gains).
- :class:`AveragedIBVSLoop`: the same law fed by the noisy, averaging camera of
  :class:`servocell.loops.camera_siso.AveragedModelLinearizationLoop` (sampled-data:
  frames at ``frame_rate``, mean of ``M`` held; the rate command is held with it).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import control as ct
import numpy as np

from servocell._validate import positive
from servocell.camera.models import PinholeCamera
from servocell.control import youla
from servocell.control.ibvs import interaction_matrix
from servocell.errors import InputError
from servocell.loops.averaging import accumulate
from servocell.loops.camera_siso import CameraArm

__all__ = [
    "JOINT_AXIS_CAMERA",
    "AveragedIBVSLoop",
    "IBVSLoop",
    "linearized_loop",
    "siso_interaction",
    "stability_limit",
]

InteractionChoice = Literal["current", "desired", "mean"]
_CHOICES = ("current", "desired", "mean")

#: The camera joint's rotation axis in the camera frame (x right, y down, z optical):
#: a positive joint rate ``qdot`` is the camera twist ``w = qdot * JOINT_AXIS_CAMERA``.
JOINT_AXIS_CAMERA = np.array([0.0, -1.0, 0.0])


def _camera(fu: float) -> PinholeCamera:
    return PinholeCamera(fu, fu)


def siso_interaction(u: np.ndarray, fu: float) -> np.ndarray:
    """Interaction entry ``L_q = du/dq`` of the camera joint, from the interaction matrix.

    Parameters
    ----------
    u : (B,) array_like
        Image coordinates on the u axis (``v = 0``), same unit as ``fu`` (m or px).
    fu : float
        Focal length, image unit, > 0 (zero skew and principal point, as Eq. 41).

    Returns
    -------
    (B,) ndarray
        ``L[u, 3:] @ JOINT_AXIS_CAMERA = (fu^2 + u^2)/fu``, image unit per rad (> 0).
        The depth does not enter the rotation columns; a unit depth is passed.
    """
    u = np.atleast_1d(np.asarray(u, dtype=float))
    pts = np.column_stack([u, np.zeros_like(u)])
    L = interaction_matrix(pts, 1.0, _camera(positive("fu", fu)))
    return L[0::2, 3:] @ JOINT_AXIS_CAMERA


@dataclass(frozen=True)
class _QuadraticEntry:
    """``L_q(u)`` as the exact quadratic it is, sampled once from :func:`siso_interaction`.

    The pinhole rotation column is a polynomial of degree 2 in ``u`` (``v = 0``), so its
    values at three points determine it exactly; evaluating the polynomial inside the
    integrator avoids rebuilding the full (2N, 6) matrix four times per RK4 step.
    """

    coef: np.ndarray  # (3,) highest power first

    @classmethod
    def from_interaction_matrix(cls, fu: float) -> _QuadraticEntry:
        nodes = np.array([-fu, 0.0, fu])
        return cls(np.polyfit(nodes, siso_interaction(nodes, fu), 2))

    def __call__(self, u: np.ndarray) -> np.ndarray:
        a2, a1, a0 = self.coef
        return (a2 * u + a1) * u + a0


def _per_run(name: str, value, size: int) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.ndim != 1 or arr.size not in (1, size) or not np.all(np.isfinite(arr)):
        raise InputError(name, f"a finite scalar or an array of shape ({size},)", value)
    return np.broadcast_to(arr, (size,)).copy()


@dataclass(frozen=True, eq=False)
class IBVSLoop:
    """The classical IBVS law commanding the SISO camera arm's joint rate (continuous).

    States per run: the inner loop's (``arm.nx``) and the rate integrator ``q_R`` (rad).

    Attributes
    ----------
    arm : CameraArm
        Plant: inner closed loop, disturbance ``d``, camera (batch ``B``).
    gain : (B,) ndarray, 1/s
        ``lambda`` > 0 per run.
    target : (B,) ndarray
        Target feature ``u*``, image unit.
    interaction : {"current", "desired", "mean"} or sequence of them, one per run
        Which ``L_q`` the law inverts: at the current ``u`` (the classical choice), at
        ``u*`` (constant), or their mean ``0.5 (L_q(u) + L_q(u*))``.
    """

    arm: CameraArm
    gain: np.ndarray
    target: np.ndarray | float = 0.0
    interaction: InteractionChoice | tuple[InteractionChoice, ...] = "current"
    _entry: _QuadraticEntry = field(init=False, repr=False)
    _weight: np.ndarray = field(init=False, repr=False)  # (B,) weight of L_q(u)

    def __post_init__(self) -> None:
        B = self.arm.batch
        gain = _per_run("gain", self.gain, B)
        if np.any(gain <= 0):
            raise InputError("gain", "gains > 0 (1/s)", self.gain)
        object.__setattr__(self, "gain", gain)
        object.__setattr__(self, "target", _per_run("target", self.target, B))
        choice = self.interaction
        choices = [choice] * B if isinstance(choice, str) else list(choice)
        if len(choices) != B or any(c not in _CHOICES for c in choices):
            raise InputError(
                "interaction",
                f"one of 'current', 'desired', 'mean', or {B} of them (one per run)",
                choice,
            )
        weight = np.array([{"current": 1.0, "desired": 0.0, "mean": 0.5}[c] for c in choices])
        object.__setattr__(
            self, "interaction", choice if isinstance(choice, str) else tuple(choices)
        )
        object.__setattr__(self, "_weight", weight)
        object.__setattr__(self, "_entry", _QuadraticEntry.from_interaction_matrix(self.arm.fu))

    @property
    def nx(self) -> int:
        """States per run: inner loop and the rate integrator."""
        return self.arm.nx + 1

    def initial_state(self) -> np.ndarray:
        """At rest, ``q_R = 0``, (B, nx)."""
        return np.zeros((self.arm.batch, self.nx))

    def entry(self, u: np.ndarray) -> np.ndarray:
        """The ``L_q`` (B,) the law inverts at measured features ``u`` (B,), unit/rad."""
        w = self._weight
        return w * self._entry(u) + (1.0 - w) * self._entry(self.target)

    def rate_command(self, u: np.ndarray) -> np.ndarray:
        """``qdot_c = -lambda L_q^+ (u - u*)`` (B,), rad/s, for measured ``u`` (B,)."""
        return -self.gain * (u - self.target) / self.entry(u)

    def derivatives(self, t: float, x: np.ndarray) -> np.ndarray:
        """State derivatives (B, nx)."""
        xi, q_R = x[:, : self.arm.nx], x[:, self.arm.nx]
        rate = self.rate_command(self.arm.feature(xi))
        return np.concatenate([self.arm.derivatives(xi, q_R), rate[:, None]], axis=1)

    def outputs(self, t: float, x: np.ndarray) -> dict[str, np.ndarray]:
        """``u`` (image unit), ``q_vf``, ``q_R`` (rad), ``q_R_rate``, ``joint_speed``
        (``dq_v/dt``, rad/s) and ``in_view`` (0/1); each (B,)."""
        xi = x[:, : self.arm.nx]
        u = self.arm.feature(xi)
        return {
            "u": u,
            "q_vf": self.arm.q_vf(xi),
            "q_R": x[:, self.arm.nx],
            "q_R_rate": self.rate_command(u),
            "joint_speed": self.arm.q_v_rate(xi),
            "in_view": self.arm.in_view(xi).astype(float),
        }


@dataclass(frozen=True, eq=False)
class AveragedIBVSLoop:
    """:class:`IBVSLoop` measured by a noisy camera that averages M frames (sampled-data).

    The same camera as :class:`servocell.loops.camera_siso.AveragedModelLinearizationLoop`:
    frames at ``frame_rate`` Hz, each the true feature plus white noise of std
    ``frame_sigma``; every ``M`` frames their mean becomes the measurement, held until
    the next mean. The law uses the held measurement, so its rate command is held
    too; the integrator and the inner loop stay continuous. The measurement at t = 0
    is one average taken before the start.

    Discrete states per run: ``[running sum, frames summed, held measurement,
    held rate command (rad/s)]``.

    Attributes
    ----------
    loop : IBVSLoop
    frame_rate : float, Hz
    frames : (B,) ndarray
        ``M`` >= 1 per run.
    frame_sigma : (B,) ndarray
        Per-frame feature noise std, image unit, >= 0.
    seed : int
        Seed of the noise generator (``numpy.random.default_rng``).
    noise_index : (B,) int ndarray, optional
        Noise channel of each run. Each draw is ``rng.normal(size=C)`` with
        ``C = max(noise_index) + 1`` and run ``b`` takes channel ``noise_index[b]``
        (times its ``frame_sigma``). Default ``arange(B)``: the draws of
        :class:`~servocell.loops.camera_siso.AveragedModelLinearizationLoop` with the
        same seed and batch, so both designs can see the *same* noise realization.
    """

    loop: IBVSLoop
    frame_rate: float
    frames: np.ndarray
    frame_sigma: np.ndarray | float
    seed: int = 0
    noise_index: np.ndarray | None = None
    _rng: np.random.Generator = field(init=False, repr=False)

    nz = 4

    def __post_init__(self) -> None:
        B = self.loop.arm.batch
        object.__setattr__(self, "frame_rate", positive("frame_rate", self.frame_rate))
        frames = _per_run("frames", self.frames, B)
        if np.any(frames < 1) or np.any(frames != np.round(frames)):
            raise InputError("frames", "whole numbers >= 1", self.frames)
        object.__setattr__(self, "frames", frames)
        sigma = _per_run("frame_sigma", self.frame_sigma, B)
        if np.any(sigma < 0):
            raise InputError("frame_sigma", "standard deviations >= 0", self.frame_sigma)
        object.__setattr__(self, "frame_sigma", sigma)
        idx = np.arange(B) if self.noise_index is None else np.asarray(self.noise_index)
        if idx.shape != (B,) or not np.issubdtype(idx.dtype, np.integer) or np.any(idx < 0):
            raise InputError("noise_index", f"({B},) integers >= 0", self.noise_index)
        object.__setattr__(self, "noise_index", idx.copy())
        object.__setattr__(self, "_rng", np.random.default_rng(self.seed))

    @property
    def nx(self) -> int:
        """Continuous states per run."""
        return self.loop.nx

    def _noise(self) -> np.ndarray:
        """One standard-normal draw per run (B,), shared by runs on the same channel."""
        return self._rng.normal(size=int(self.noise_index.max()) + 1)[self.noise_index]

    @property
    def period(self) -> float:
        """One camera frame, s."""
        return 1.0 / self.frame_rate

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Continuous (B, nx) and discrete (B, 4) initial states."""
        x0 = self.loop.initial_state()
        u0 = self.loop.arm.feature(x0[:, : self.loop.arm.nx])
        meas = u0 + self._noise() * self.frame_sigma / np.sqrt(self.frames)
        z0 = np.stack(
            [np.zeros_like(u0), np.zeros_like(u0), meas, self.loop.rate_command(meas)], axis=1
        )
        return x0, z0

    def update(self, t: float, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Take a frame; every M frames publish the average and the new rate command."""
        frame = self.loop.arm.feature(x[:, : self.loop.arm.nx])
        frame = frame + self.frame_sigma * self._noise()
        total, count, held, done = accumulate(z[:, 0], z[:, 1], z[:, 2], frame, self.frames)
        rate = np.where(done, self.loop.rate_command(held), z[:, 3])
        return np.stack([total, count, held, rate], axis=1)

    def derivatives(self, t: float, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Continuous derivatives (B, nx) with the held rate command."""
        arm = self.loop.arm
        xi, q_R = x[:, : arm.nx], x[:, arm.nx]
        return np.concatenate([arm.derivatives(xi, q_R), z[:, 3:4]], axis=1)

    def outputs(self, t: float, x: np.ndarray, z: np.ndarray) -> dict[str, np.ndarray]:
        """True ``u``, held ``measured`` feature, ``joint_speed`` (rad/s), ``in_view``."""
        xi = x[:, : self.loop.arm.nx]
        return {
            "u": self.loop.arm.feature(xi),
            "measured": z[:, 2],
            "joint_speed": self.loop.arm.q_v_rate(xi),
            "in_view": self.loop.arm.in_view(xi).astype(float),
        }


def linearized_loop(tau_in: float) -> ct.TransferFunction:
    """Open loop per unit gain, ``T_in(s)/s`` (1/s), of the IBVS loop linearized at the target.

    ``L_q^+`` cancels the camera gain ``L_q`` exactly at the target, so the loop gain
    is ``lambda T_in(s)/s`` whatever the bearing.
    """
    return youla.inner_loop(positive("tau_in", tau_in)) * ct.tf([1.0], [1.0, 0.0])


def stability_limit(tau_in: float) -> tuple[float, float]:
    """Largest stable gain of the linearized loop and its phase crossover.

    Parameters
    ----------
    tau_in : float
        Inner-loop time constant, s.

    Returns
    -------
    gain : float, 1/s
        The gain margin of ``T_in(s)/s``: the loop ``lambda T_in/s`` is stable for
        ``0 < lambda < gain`` (``control.stability_margins``).
    omega : float, rad/s
        Frequency of the phase crossover, where the loop oscillates at the limit.
    """
    gm, _pm, _sm, w_pc, _w_gc, _w_sm = ct.stability_margins(linearized_loop(tau_in))
    return float(gm), float(w_pc)
