"""Figure 10 as simulator systems: the loop classes that came before the diagrams.

:class:`InnerJointLoop` is the closed loop as one continuous system and
:class:`SampledInnerJointLoop` as a sampled-data one (sampled encoders, discrete
controller, held torque), both for :func:`servocell.sim.integrate.simulate`;
:class:`JointController` is the batched Youla controller ``G`` per joint of the first.
The diagrams of :mod:`servocell.loops.joint` (:func:`~servocell.loops.joint.inner_joint_loop`,
:func:`~servocell.loops.joint.sampled_inner_joint_loop`) wire the same loop from blocks;
the tests hold the two forms equal.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import control as ct
import numpy as np

from servocell._validate import as_array
from servocell.errors import InputError
from servocell.loops.joint import NonlinearInterface
from servocell.loops.robot_plant import RobotPlant
from servocell.sim.lti import DiscreteLTIBlock, LTIBlock


@dataclass(frozen=True, eq=False)
class JointController:
    """The same SISO controller on every joint (Eq. 36: G_sys = G I), batched.

    With ``anti_windup`` the controller is run in Hanus' conditioned form: its state
    is driven by the virtual input that was actually applied, so it does not wind up
    while the torque saturates. This needs a biproper G with minimum-phase zeros
    (true of the paper's design).

    Attributes
    ----------
    block : LTIBlock
        Realization of G (one run, broadcast over runs and joints).
    n : int
        Number of joints.
    """

    block: LTIBlock
    n: int

    @classmethod
    def from_tf(cls, g: ct.TransferFunction, n: int) -> JointController:
        """Controller ``g`` on each of ``n`` joints."""
        return cls(LTIBlock.from_tf(g), n)

    @property
    def nx(self) -> int:
        """States per run (n joints times the controller order)."""
        return self.n * self.block.n

    def output(self, xc: np.ndarray, e: np.ndarray) -> np.ndarray:
        """Virtual input v (B, n), rad/s^2, for states (B, nx) and errors e (B, n), rad."""
        blk = self.block
        xc = xc.reshape(-1, self.n, blk.n)
        return np.einsum("i,bji->bj", blk.C[0], xc) + blk.D[0] * e

    def derivatives(self, xc: np.ndarray, e: np.ndarray, v_applied: np.ndarray | None = None):
        """State derivatives (B, nx); ``v_applied`` (B, n) engages the anti-windup form."""
        blk = self.block
        A, Bv, C, D = blk.A[0], blk.B[0], blk.C[0], blk.D[0]
        xc = xc.reshape(-1, self.n, blk.n)
        dx = np.einsum("ik,bjk->bji", A, xc) + Bv * e[..., None]
        if v_applied is not None:
            # Hanus: xdot = A x + B e + B D^-1 (v_applied - v)
            v = np.einsum("i,bji->bj", C, xc) + D * e
            dx = dx + Bv * ((v_applied - v) / D)[..., None]
        return dx.reshape(-1, self.nx)


@dataclass(frozen=True, eq=False)
class InnerJointLoop:
    """The closed loop of Figure 10 as one continuous system for the simulator.

    State per run: ``[plant states, controller states]``.

    Attributes
    ----------
    plant : RobotPlant
    interface : NonlinearInterface
    controller : JointController
    reference : callable t -> (B, n) rad
    anti_windup : bool
        Drive the controller with the applied virtual input (Hanus; only matters when
        the interface saturates). Off by default: the paper's G has no integrator, so
        plain clipping cannot wind up, and on the Figure 11 step the conditioned form
        loses the lead action and overshoots more (see ``fig11`` metrics).
    """

    plant: RobotPlant
    interface: NonlinearInterface
    controller: JointController
    reference: Callable[[float], np.ndarray]
    anti_windup: bool = False

    def __post_init__(self) -> None:
        if self.controller.n != self.plant.n:
            raise InputError("controller", f"{self.plant.n} joints", self.controller.n)

    @property
    def nx(self) -> int:
        """States per run."""
        return self.plant.nx + self.controller.nx

    def initial_state(self, q0: np.ndarray) -> np.ndarray:
        """Plant at rest at q0 (B, n) and controller states at zero, (B, nx)."""
        xp = self.plant.initial_state(q0)
        return np.hstack([xp, np.zeros((xp.shape[0], self.controller.nx))])

    def _signals(self, t: float, x: np.ndarray):
        xp, xc = x[:, : self.plant.nx], x[:, self.plant.nx :]
        q, qd = self.plant.measured(xp)
        e = self.reference(t) - q
        v = self.controller.output(xc, e)
        u, v_app = self.interface.torque(q, qd, v)
        return xp, xc, q, qd, e, v, u, v_app

    def derivatives(self, t: float, x: np.ndarray) -> np.ndarray:
        """State derivatives (B, nx)."""
        xp, xc, _q, _qd, e, _v, u, v_app = self._signals(t, x)
        saturating = self.anti_windup and self.interface.torque_limit is not None
        dxc = self.controller.derivatives(xc, e, v_app if saturating else None)
        return np.concatenate([self.plant.derivatives(t, xp, u), dxc], axis=1)

    def outputs(self, t: float, x: np.ndarray) -> dict[str, np.ndarray]:
        """``q`` (measured), ``q_link``, ``qd``, ``u`` (N m), ``v`` (applied), ``e``; (B, n)."""
        xp, _xc, q, qd, e, _v, u, v_app = self._signals(t, x)
        return {
            "q": q,
            "q_link": self.plant.link_angles(xp),
            "qd": qd,
            "u": u,
            "v": v_app,
            "e": e,
        }


def as_batch(q: np.ndarray, n: int, name: str = "q") -> np.ndarray:
    """Joint angles as a (B, n) batch."""
    q = np.atleast_2d(as_array(name, q))
    if q.shape[1] != n:
        raise InputError(name, f"joint angles of shape (B, {n}) rad", f"shape {q.shape}")
    return q


@dataclass(frozen=True, eq=False)
class SampledInnerJointLoop:
    """Figure 10 as a real cell runs it: sampled encoders, discrete controller, held torque.

    At every ``t = k period`` the encoders are read, the discretized controller
    (``DiscreteLTIBlock``, Tustin by default) and the nominal interface compute the
    torque, and the torque is held until the next sample. The plant stays
    continuous. A sampled-data system for :func:`servocell.sim.integrate.simulate`.

    Discrete states per run ``z = [controller states (n * order), held torque (n)]``.
    """

    plant: RobotPlant
    interface: NonlinearInterface
    controller: DiscreteLTIBlock
    reference: Callable[[float], np.ndarray]

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.plant.n

    @property
    def nx(self) -> int:
        """Continuous (plant) states per run."""
        return self.plant.nx

    @property
    def nz(self) -> int:
        """Discrete states per run."""
        return self.n * self.controller.n + self.n

    @property
    def period(self) -> float:
        """Sample period, s."""
        return self.controller.period

    def initial_state(self, q0: np.ndarray) -> np.ndarray:
        """Plant at rest at q0 (B, n)."""
        return self.plant.initial_state(q0)

    def update(self, t: float, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Sample, run the controller one step, and latch the torque."""
        n, nc = self.n, self.controller.n
        xd = z[:, : n * nc].reshape(-1, n, nc)
        q, qd = self.plant.measured(x)
        xd_next, v = self.controller.step(xd, self.reference(t) - q)
        u, _ = self.interface.torque(q, qd, v)
        return np.concatenate([xd_next.reshape(-1, n * nc), u], axis=1)

    def derivatives(self, t: float, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Plant derivatives under the held torque."""
        return self.plant.derivatives(t, x, z[:, -self.n :])

    def outputs(self, t: float, x: np.ndarray, z: np.ndarray) -> dict[str, np.ndarray]:
        """``q`` (measured), ``q_link``, ``qd`` and the held torque ``u``; (B, n)."""
        q, qd = self.plant.measured(x)
        return {"q": q, "q_link": self.plant.link_angles(x), "qd": qd, "u": z[:, -self.n :]}
