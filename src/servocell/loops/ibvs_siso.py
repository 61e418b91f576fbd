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
``lambda << 1/tau_in_s``, unstable beyond the gain margin of ``T_in(s)/s``
(:func:`stability_limit`; 182 1/s at ``tau_in_s = 0.01`` s).

- :class:`IBVSDesign`: the law of a batch of runs (gains, target, interaction entry).
- :func:`ibvs_diagram`: the continuous loop as a cascade of blocks (batched over gains).
- :func:`averaged_ibvs_diagram`: the same law fed by the noisy, averaging camera of
  :func:`servocell.loops.camera_siso.averaging_camera` (sampled-data: frames at
  ``frame_rate``, mean of ``M`` held; the rate command is held with it).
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
from servocell.loops.camera_siso import CameraArm
from servocell.sim.diagram import Diagram
from servocell.sim.library import LTI, Constant, Function

__all__ = [
    "JOINT_AXIS_CAMERA",
    "IBVSDesign",
    "averaged_ibvs_diagram",
    "ibvs_diagram",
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
class IBVSDesign:
    """The classical IBVS law of a batch of runs on the SISO camera arm: gains, entries.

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
    weight: np.ndarray = field(init=False, repr=False)  # (B,) weight of L_q(u)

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
        object.__setattr__(self, "weight", weight)
        object.__setattr__(self, "_entry", _QuadraticEntry.from_interaction_matrix(self.arm.fu))

    def entry(self, u: np.ndarray) -> np.ndarray:
        """The ``L_q`` (B,) the law inverts at measured features ``u`` (B,), unit/rad."""
        return _law_entry(u, self.target, self.weight, self._entry.coef)

    def rate_command(self, u: np.ndarray) -> np.ndarray:
        """``qdot_c = -lambda L_q^+ (u - u*)`` (B,), rad/s, for measured ``u`` (B,)."""
        return _law_rate(u, self.gain, self.target, self.weight, self._entry.coef)


def _quadratic(coef, u):
    a2, a1, a0 = (float(c) for c in coef)
    return (a2 * u + a1) * u + a0


# plain arithmetic: the same code evaluates numpy arrays and CasADi SX
def _law_entry(u, target, weight, coef):
    return weight * _quadratic(coef, u) + (1.0 - weight) * _quadratic(coef, target)


def _law_rate(u, gain, target, weight, coef):
    return -gain * (u - target) / _law_entry(u, target, weight, coef)


def _law(design: IBVSDesign) -> Diagram:
    """The outer controller: the rate law on the measured ``u = u* - e``, integrated.

    Input ``u`` (the cascade's error ``e = u* - u``), output ``y`` (``q_R``, rad):
    ``q_R' = -lambda (u - u*) / L_q``, one integrator state per run.
    """
    coef = design._entry.coef

    def rate(e, gain, target, weight):
        return _law_rate(target - e, gain, target, weight, coef)

    consts = {"gain": design.gain, "target": design.target, "weight": design.weight}
    return Diagram(
        [
            *(Constant(v, name=k, per_run=True) for k, v in consts.items()),
            Function(
                rate,
                sym=rate,
                inputs={"e": (), "gain": (), "target": (), "weight": ()},
                outputs={"rate": ()},
                units={"rate": "rad/s", "gain": "1/s"},
                name="law",
            ),
            LTI(ct.tf([1.0], [1.0, 0.0]), name="integrator"),
        ],
        [*((f"{k}.y", f"law.{k}") for k in consts), ("law.rate", "integrator.u")],
        inputs={"u": "law.e"},
        outputs={"y": "integrator.y"},
        name="outer",
    )


def ibvs_diagram(design: IBVSDesign, inner: Diagram | None = None) -> Diagram:
    """The continuous IBVS loop as a cascade (:func:`servocell.loops.cascade`).

    Inner loop ``T_in`` with its rate (or ``inner``, ports ``q_R -> q, q_rate``),
    outer controller the integrated rate law, measurement the camera projection,
    target each run's ``u*``. Outputs ``u`` (image unit), ``q_vf``, ``q_R`` (rad),
    ``joint_speed`` (``dq_v/dt``, rad/s), ``in_view`` (0/1), ``e``.
    """
    from servocell.loops.camera_siso import projection_diagram

    outputs = {"u": "y", "q_vf": "projection_q_vf", "in_view": "projection_in_view"}
    return _ibvs_loop(design, projection_diagram(design.arm), inner, outputs)


def averaged_ibvs_diagram(
    design: IBVSDesign,
    frame_rate: float,
    frames,
    frame_noise_m,
    averaging: str = "block",
    inner: Diagram | None = None,
) -> Diagram:
    """The IBVS law measured by a noisy camera that averages M frames (sampled data).

    The camera of
    :func:`~servocell.loops.camera_siso.averaged_model_linearization_diagram`
    (:func:`~servocell.loops.camera_siso.averaging_camera`: frames at ``frame_rate``
    Hz, per-frame noise ``frame_noise_m``, mean of ``frames`` held). The law sees the held
    measurement, so its rate command is held with it; the integrator and the inner
    loop stay continuous. The noise comes from each run's seed
    (``simulate(..., seed=...)``); a Youla loop built on the same camera and given the
    same seeds sees the same noise on every frame. Outputs ``u`` (the true feature),
    ``measured`` (the held measurement), ``joint_speed``, ``q_R``, ``q_vf``,
    ``in_view``, ``e``.
    """
    from servocell.loops.camera_siso import AVERAGED_OUTPUTS, averaging_camera

    camera = averaging_camera(design.arm, frame_rate, frames, frame_noise_m, averaging)
    return _ibvs_loop(design, camera, inner, AVERAGED_OUTPUTS)


def _ibvs_loop(
    design: IBVSDesign, camera: Diagram, inner: Diagram | None, outputs: dict[str, str]
) -> Diagram:
    """The IBVS law closed through ``camera``; ``joint_speed`` is the inner loop's rate."""
    from servocell.loops.cascade_loop import camera_loop

    return camera_loop(
        _law(design),
        camera,
        design.target,
        tau_in_s=design.arm.tau_in_s,
        inner=inner,
        rate=True,
        name="ibvs_loop",
        outputs={**outputs, "joint_speed": "inner_q_rate"},
    )


def linearized_loop(tau_in_s: float) -> ct.TransferFunction:
    """Open loop per unit gain, ``T_in(s)/s`` (1/s), of the IBVS loop linearized at the target.

    ``L_q^+`` cancels the camera gain ``L_q`` exactly at the target, so the loop gain
    is ``lambda T_in(s)/s`` whatever the bearing.
    """
    return youla.inner_loop(positive("tau_in_s", tau_in_s)) * ct.tf([1.0], [1.0, 0.0])


def stability_limit(tau_in_s: float) -> tuple[float, float]:
    """Largest stable gain of the linearized loop and its phase crossover.

    Parameters
    ----------
    tau_in_s : float
        Inner-loop time constant, s.

    Returns
    -------
    gain : float, 1/s
        The gain margin of ``T_in(s)/s``: the loop ``lambda T_in/s`` is stable for
        ``0 < lambda < gain`` (``control.stability_margins``).
    omega : float, rad/s
        Frequency of the phase crossover, where the loop oscillates at the limit.
    """
    gm, _pm, _sm, w_pc, _w_gc, _w_sm = ct.stability_margins(linearized_loop(tau_in_s))
    return float(gm), float(w_pc)
