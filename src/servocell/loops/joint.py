"""The inner joint loop of Figure 10: feedback linearization plus Youla joint control.

Blocks, in the order of the figure::

    q_R ──► JointController (Youla G per joint) ──v──► NonlinearInterface ──u──► RobotPlant ──► q
              ▲                                        (u = M̂(q) v + ĥ(q, qd))        │
              └──────────────────────── measured q, qd ◄──────────────────────────────┘

The nonlinear interface uses the *nominal* model; the plant is the *true* robot,
a separate object that may differ from it (link masses and inertias, friction,
joint elasticity and backlash, joint torque disturbances). Section 2.4 of the paper
treats all of these as disturbances the loop must reject.

With the nominal model exact, the loop from ``q_R`` to ``q`` is, per joint, the
designed ``T = (3 tau s + 1)/(tau s + 1)^3`` (Eq. 32).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import control as ct
import numpy as np
import pinocchio as pin

from servocell._validate import as_array, positive
from servocell.errors import InputError
from servocell.robots.dynamics import Actuator, DynamicParams, Dynamics, LinkInertia
from servocell.sim.block import Block
from servocell.sim.diagram import Diagram
from servocell.sim.library import LTI, Gain, Sum, ZeroOrderHold
from servocell.sim.lti import DiscreteLTIBlock, LTIBlock


def youla_joint_controller(tau: float) -> ct.TransferFunction:
    """The joint controller G of the Youla design with T of Eq. 32 on 1/s^2.

    Derived (see ``docs/seed-errata.md``): G = (3 tau s + 1) / (tau^3 s + 3 tau^2).
    """
    from servocell.control import youla

    return youla.controller(youla.double_integrator(), youla.t_double_integrator(tau))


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
class NonlinearInterface:
    """Eq. 23 with the nominal model: u = M̂(q) v + ĥ(q, qd), optionally saturated.

    Attributes
    ----------
    nominal : Dynamics
        The model the controller believes in.
    torque_limit : (n,) ndarray or None, N m
        Symmetric actuator limits; ``None`` for an ideal actuator.
    """

    nominal: Dynamics
    torque_limit: np.ndarray | None = None

    def torque(
        self, q: np.ndarray, qd: np.ndarray, v: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Torques u (B, n) N m and the virtual input actually applied (B, n) rad/s^2."""
        nom = self.nominal
        # hot path: Pinocchio directly (inputs come from the simulator, already checked);
        # rnea with qdd = v is exactly M̂ v + Ĉ qd + ĝ
        u = np.empty_like(v)
        for b in range(v.shape[0]):
            u[b] = pin.rnea(nom.model, nom.data, q[b], qd[b], v[b])
        u += nom.B * qd
        if self.torque_limit is None:
            return u, v
        u_sat = np.clip(u, -self.torque_limit, self.torque_limit)
        v_app = v.copy()
        hit = np.any(u_sat != u, axis=1)
        for b in np.nonzero(hit)[0]:
            # the nominal model's acceleration under the saturated torque
            v_app[b] = self.nominal.forward(q[b], qd[b], u_sat[b])
        return u_sat, v_app


@dataclass(frozen=True, eq=False)
class JointFriction:
    """Joint friction the nominal model does not know, in joint units (N m, rad/s).

    On a rigid joint it acts on the joint speed; on an elastic joint it acts on the
    motor side (gear and bearings), where most drive friction sits.

    ``tau_f = viscous * qd + coulomb * tanh(qd / smoothing)``; the tanh keeps the
    ODE smooth enough for a fixed-step integrator (a documented approximation of
    the sign function below ``smoothing`` rad/s).
    """

    viscous: np.ndarray
    coulomb: np.ndarray
    smoothing: float = 0.01

    def torque(self, qd: np.ndarray) -> np.ndarray:
        """Friction torque (B, n), N m, opposing the joint speeds qd (B, n) rad/s."""
        return self.viscous * qd + self.coulomb * np.tanh(qd / self.smoothing)


@dataclass(frozen=True, eq=False)
class JointElasticity:
    """Elastic joints with backlash between motor and link (two-mass model, Spong).

    Link: ``D(q) qdd + C qd + g = tau_s``; motor (joint units):
    ``J thdd + B thd + tau_s = u``; shaft ``tau_s = k dz(th - q) + c (thd - qd)``
    where ``dz`` is a dead zone of half-width ``backlash``. The encoders measure the
    motor side ``th``, so the compliance shows up as a link error the joint loop
    cannot see: the paper's "deviation between the actual joint rotation and its
    measured value".

    Attributes
    ----------
    stiffness : (n,) ndarray, N m/rad
    damping : (n,) ndarray, N m s/rad
    backlash : (n,) ndarray, rad (half-width of the dead zone)
    """

    stiffness: np.ndarray
    damping: np.ndarray
    backlash: np.ndarray

    def shaft_torque(self, dth: np.ndarray, dthd: np.ndarray) -> np.ndarray:
        """Shaft torque (B, n) N m for motor-minus-link angle and speed (B, n)."""
        b = self.backlash
        dz = np.where(dth > b, dth - b, np.where(dth < -b, dth + b, 0.0))
        return self.stiffness * dz + self.damping * dthd


Disturbance = Callable[[float], np.ndarray]


@dataclass(frozen=True, eq=False)
class RobotPlant:
    """The true robot: rigid-body dynamics plus what the nominal model leaves out.

    States per run: ``[q, qd]`` (rigid) or ``[q, qd, th, thd]`` (elastic), rad and rad/s.

    Attributes
    ----------
    dynamics : Dynamics
        True rigid-body dynamics (reflected rotor inertia included when rigid).
    friction : JointFriction or None
    elasticity : JointElasticity or None
    disturbance : callable t -> (n,) or (B, n) N m, or None
        Joint torque disturbance added to the actuator torque.
    """

    dynamics: Dynamics
    friction: JointFriction | None = None
    elasticity: JointElasticity | None = None
    disturbance: Disturbance | None = None
    _link: Dynamics | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.elasticity is not None and self._link is None:
            # the link side of an elastic joint carries no rotor inertia or motor damping
            p = self.dynamics.params
            bare = tuple(Actuator(a.gear_ratio) for a in p.actuators)
            link = Dynamics(self.dynamics.robot, DynamicParams(p.links, bare, p.gravity))
            object.__setattr__(self, "_link", link)

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.dynamics.n

    @property
    def nx(self) -> int:
        """States per run."""
        return (4 if self.elasticity is not None else 2) * self.n

    def initial_state(self, q0: np.ndarray) -> np.ndarray:
        """At-rest states (B, nx) at joint angles q0 (B, n), springs preloaded by gravity."""
        q0 = np.atleast_2d(q0)
        zeros = np.zeros_like(q0)
        if self.elasticity is None:
            return np.hstack([q0, zeros])
        # the motor side leads the link by the spring deflection that holds gravity
        g = np.array([self._link.gravity(q) for q in q0])
        k, bl = self.elasticity.stiffness, self.elasticity.backlash
        th0 = q0 + g / k + np.sign(g) * bl
        return np.hstack([q0, zeros, th0, zeros])

    def measured(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """What the encoders see: joint angles and speeds (B, n)."""
        n = self.n
        if self.elasticity is None:
            return x[:, :n], x[:, n : 2 * n]
        return x[:, 2 * n : 3 * n], x[:, 3 * n :]

    def link_angles(self, x: np.ndarray) -> np.ndarray:
        """True link-side joint angles (B, n), rad."""
        return x[:, : self.n]

    def derivatives(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """State derivatives (B, nx) for actuator torques u (B, n), N m."""
        n = self.n
        q, qd = x[:, :n], x[:, n : 2 * n]
        drive = u if self.disturbance is None else u + self.disturbance(t)
        if self.elasticity is None:
            tau = drive if self.friction is None else drive - self.friction.torque(qd)
            dyn = self.dynamics
            tau = tau - dyn.B * qd
            qdd = np.empty_like(q)
            for b in range(x.shape[0]):
                qdd[b] = pin.aba(dyn.model, dyn.data, q[b], qd[b], tau[b])
            return np.concatenate([qd, qdd], axis=1)
        th, thd = x[:, 2 * n : 3 * n], x[:, 3 * n :]
        tau_s = self.elasticity.shaft_torque(th - q, thd - qd)
        qdd = np.empty_like(q)
        for b in range(x.shape[0]):
            qdd[b] = self._link.forward(q[b], qd[b], tau_s[b])
        motor = drive - tau_s - self.dynamics.B * thd
        if self.friction is not None:
            motor = motor - self.friction.torque(thd)
        thdd = motor / self.dynamics.params.reflected_inertia
        return np.hstack([qd, qdd, thd, thdd])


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


def torque_limits(params: DynamicParams, factor: float = 1.0) -> np.ndarray:
    """Symmetric torque limits ``factor * rated torque`` (n,), N m."""
    factor = positive("factor", factor)
    return factor * params.rated_torque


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


# -- the same loop as blocks (servocell.sim diagrams) ---------------------------


class RobotPlantBlock(Block):
    """The true robot as a block: torques ``u`` in, encoder ``q``, ``qd`` and ``q_link`` out.

    Ports: ``u`` (n,) N m -> ``q``, ``qd`` (n,) rad, rad/s (what the encoders see:
    the motor side of an elastic joint) and ``q_link`` (n,) rad (the true link
    angles). Per-run parameters: ``q0`` (n,) rad, the run starts at rest there
    (springs preloaded by gravity when elastic); ``mass_scale`` and
    ``inertia_scale`` (n,), each link's mass and rotational inertia about its centre
    of mass relative to the plant's model (a Monte Carlo over the true robot).

    The block compiles (symbolic rigid-body dynamics,
    :class:`servocell.robots.symbolic_dynamics.SymbolicDynamics`) unless the plant
    carries a disturbance given as a Python function of time.

    Parameters
    ----------
    plant : RobotPlant
    name : str
    """

    def __init__(self, plant: RobotPlant, *, name: str = "plant") -> None:
        self.plant = plant
        n = plant.n
        self._declare(
            name,
            {"u": (n,)},
            {"q": (n,), "qd": (n,), "q_link": (n,)},
            units={"u": "N m", "q": "rad", "qd": "rad/s", "q_link": "rad"},
            nx=plant.nx,
            feedthrough=set(),
            params={"q0": np.zeros(n), "mass_scale": np.ones(n), "inertia_scale": np.ones(n)},
        )
        self.symbolic = plant.disturbance is None
        self._scaled: dict[bytes, RobotPlant] = {}

    def _plants(self, p) -> list[RobotPlant] | None:
        """One plant per run when the runs' link scales differ from 1, else None."""
        ms, js = p["mass_scale"], p["inertia_scale"]
        if np.all(ms == 1.0) and np.all(js == 1.0):
            return None
        B = max(ms.shape[0], js.shape[0])
        ms, js = np.broadcast_to(ms, (B, self.plant.n)), np.broadcast_to(js, (B, self.plant.n))
        plants = []
        for m, j in zip(ms, js, strict=True):
            key = m.tobytes() + j.tobytes()
            if key not in self._scaled:
                base = self.plant.dynamics.params
                links = tuple(
                    LinkInertia(lk.mass * mi, lk.com, lk.inertia * ji)
                    for lk, mi, ji in zip(base.links, m, j, strict=True)
                )
                dyn = Dynamics(
                    self.plant.dynamics.robot, DynamicParams(links, base.actuators, base.gravity)
                )
                self._scaled[key] = RobotPlant(
                    dyn, self.plant.friction, self.plant.elasticity, self.plant.disturbance
                )
            plants.append(self._scaled[key])
        return plants

    def initial_state(self, p):
        plants = self._plants(p)
        if plants is None:
            return self.plant.initial_state(p["q0"])
        q0 = np.broadcast_to(p["q0"], (len(plants), self.plant.n))
        return np.vstack([pl.initial_state(q[None]) for pl, q in zip(plants, q0, strict=True)])

    def output(self, t, x, z, u, p):
        q, qd = self.plant.measured(x)
        return {"q": q, "qd": qd, "q_link": self.plant.link_angles(x)}

    def derivative(self, t, x, z, u, p):
        plants = self._plants(p)
        if plants is None:
            return self.plant.derivatives(t, x, u["u"])
        return np.vstack(
            [pl.derivatives(t, x[b : b + 1], u["u"][b : b + 1]) for b, pl in enumerate(plants)]
        )

    # -- symbolic (one run) --------------------------------------------------------
    def _sym(self):
        from servocell.robots.symbolic_dynamics import SymbolicDynamics

        if not hasattr(self, "_sym_models"):
            link = self.plant._link if self.plant.elasticity is not None else None
            self._sym_models = (
                SymbolicDynamics(self.plant.dynamics),
                None if link is None else SymbolicDynamics(link),
            )
        return self._sym_models

    def sym_output(self, t, x, z, u, p):
        n = self.plant.n
        if self.plant.elasticity is None:
            return {"q": x[:n], "qd": x[n : 2 * n], "q_link": x[:n]}
        return {"q": x[2 * n : 3 * n], "qd": x[3 * n :], "q_link": x[:n]}

    def sym_derivative(self, t, x, z, u, p):
        import casadi as ca

        n, plant = self.plant.n, self.plant
        rigid, link = self._sym()
        scales = {"mass_scale": p["mass_scale"], "inertia_scale": p["inertia_scale"]}
        q, qd = x[:n], x[n : 2 * n]
        drive = u["u"]

        def friction(w):
            f = plant.friction
            return ca.DM(f.viscous) * w + ca.DM(f.coulomb) * ca.tanh(w / f.smoothing)

        if plant.elasticity is None:
            tau = drive if plant.friction is None else drive - friction(qd)
            # h includes the reflected damping r^2 B_m qd, M the armature
            return ca.vertcat(qd, rigid.forward(q, qd, tau, **scales))
        el = plant.elasticity
        th, thd = x[2 * n : 3 * n], x[3 * n :]
        dth, b = th - q, ca.DM(el.backlash)
        dz = ca.if_else(dth > b, dth - b, ca.if_else(dth < -b, dth + b, 0.0))
        tau_s = ca.DM(el.stiffness) * dz + ca.DM(el.damping) * (thd - qd)
        qdd = link.forward(q, qd, tau_s, **scales)
        motor = drive - tau_s - ca.DM(plant.dynamics.B) * thd
        if plant.friction is not None:
            motor = motor - friction(thd)
        thdd = motor / ca.DM(plant.dynamics.params.reflected_inertia)
        return ca.vertcat(qd, qdd, thd, thdd)


class InterfaceBlock(Block):
    """Eq. 23 as a block: ``u = M̂(q) v + ĥ(q, qd)``, optionally saturated.

    Ports: ``q``, ``qd``, ``v`` (n,) -> ``u`` (n,) N m and ``v_applied`` (n,) rad/s^2
    (the nominal model's acceleration under the applied torque; ``v`` unless the
    torque saturates).
    """

    def __init__(self, interface: NonlinearInterface, *, name: str = "interface") -> None:
        self.interface = interface
        n = interface.nominal.n
        self._declare(
            name,
            {"q": (n,), "qd": (n,), "v": (n,)},
            {"u": (n,), "v_applied": (n,)},
            units={"q": "rad", "qd": "rad/s", "v": "rad/s^2", "u": "N m", "v_applied": "rad/s^2"},
        )

    def output(self, t, x, z, u, p):
        torque, v_applied = self.interface.torque(u["q"], u["qd"], u["v"])
        return {"u": torque, "v_applied": v_applied}

    symbolic = True

    def sym_output(self, t, x, z, u, p):
        import casadi as ca

        from servocell.robots.symbolic_dynamics import SymbolicDynamics

        if not hasattr(self, "_sym_model"):
            self._sym_model = SymbolicDynamics(self.interface.nominal)
        nom = self._sym_model
        q, qd, v = u["q"], u["qd"], u["v"]
        torque = nom.inverse(q, qd, v)
        limit = self.interface.torque_limit
        if limit is None:
            return {"u": torque, "v_applied": v}
        lim = ca.DM(limit)
        clipped = ca.fmin(ca.fmax(torque, -lim), lim)
        hit = ca.sum1(clipped != torque) > 0
        # the nominal model's acceleration under the saturated torque
        return {"u": clipped, "v_applied": ca.if_else(hit, nom.forward(q, qd, clipped), v)}


def per_joint(g: ct.TransferFunction, n: int) -> ct.StateSpace:
    """``g`` on each of ``n`` joints (Eq. 36, ``G_sys = G I``) as one MIMO system.

    Each joint's states are contiguous, in the observable canonical form of ``g``
    (as :class:`JointController`); continuous or discrete as ``g`` is.
    """
    from servocell.sim.lti import _observable_form

    a, b, c, d = _observable_form(g)
    eye = np.eye(n)
    return ct.ss(np.kron(eye, a), np.kron(eye, b[:, None]), np.kron(eye, c[None]), d * eye, g.dt)


def inner_joint_loop(
    plant: RobotPlant,
    nominal: Dynamics,
    g: ct.TransferFunction,
    *,
    torque_limit: np.ndarray | None = None,
    anti_windup: bool = False,
    name: str = "joint_loop",
) -> Diagram:
    """Figure 10 as a diagram: input ``q_R`` (n,) rad; outputs ``q``, ``q_link``, ``qd``, ``u``,
    ``v`` (the applied virtual input) and ``e``.

    Blocks: ``err`` (``q_R - q``), ``ctrl`` (``g`` on every joint), ``interface``
    (Eq. 23 with the nominal model, saturated at ``torque_limit``), ``plant`` (the
    true robot). With ``anti_windup`` the controller runs in Hanus' conditioned
    form, wired as its figure: the state is driven by the applied virtual input,
    ``xdot = (A - B D^-1 C) x + B D^-1 v_applied``, and ``v = C x + D e``.
    """
    n = plant.n
    ctrl = per_joint(g, n)
    blocks: list[Block] = [
        Sum("+-", name="err", shape=(n,)),
        RobotPlantBlock(plant, name="plant"),
        InterfaceBlock(NonlinearInterface(nominal, torque_limit), name="interface"),
    ]
    wires = [
        ("plant.q", "err.in1"),
        ("plant.q", "interface.q"),
        ("plant.qd", "interface.qd"),
        ("interface.u", "plant.u"),
    ]
    if anti_windup:
        A, B, C, D = (np.asarray(m) for m in (ctrl.A, ctrl.B, ctrl.C, ctrl.D))
        Dinv = np.linalg.inv(D)
        blocks += [
            LTI(ct.ss(A - B @ Dinv @ C, B @ Dinv, C, np.zeros_like(D)), name="ctrl"),
            Gain(D, name="lead"),
            Sum("++", name="v", shape=(n,)),
        ]
        wires += [
            ("interface.v_applied", "ctrl.u"),
            ("err.y", "lead.u"),
            ("ctrl.y", "v.in0"),
            ("lead.y", "v.in1"),
            ("v.y", "interface.v"),
        ]
    else:
        blocks.append(LTI(ctrl, name="ctrl"))
        wires += [("err.y", "ctrl.u"), ("ctrl.y", "interface.v")]
    return Diagram(
        blocks,
        wires,
        inputs={"q_R": "err.in0"},
        outputs={
            "q": "plant.q",
            "q_link": "plant.q_link",
            "qd": "plant.qd",
            "u": "interface.u",
            "v": "interface.v_applied",
            "e": "err.y",
        },
        name=name,
    )


def sampled_inner_joint_loop(
    plant: RobotPlant,
    nominal: Dynamics,
    g: ct.TransferFunction,
    period: float,
    *,
    method: str = "tustin",
    name: str = "joint_loop",
) -> Diagram:
    """Figure 10 as a real cell runs it, as a diagram: encoders sampled every ``period`` s,
    ``g`` discretized (``control.sample_system``, Tustin by default), the torque of the
    nominal interface held until the next sample.

    Input ``q_R`` (n,); outputs ``q``, ``q_link``, ``qd`` and the held torque ``u``.
    """
    n = plant.n
    gd = ct.sample_system(g, period, method=method)
    gd = ct.tf(gd.num[0][0], gd.den[0][0], period)
    return Diagram(
        [
            Sum("+-", name="err", shape=(n,)),
            LTI(per_joint(gd, n), name="ctrl"),
            InterfaceBlock(NonlinearInterface(nominal), name="interface"),
            ZeroOrderHold(period, name="hold", shape=(n,)),
            RobotPlantBlock(plant, name="plant"),
        ],
        [
            ("plant.q", "err.in1"),
            ("err.y", "ctrl.u"),
            ("ctrl.y", "interface.v"),
            ("plant.q", "interface.q"),
            ("plant.qd", "interface.qd"),
            ("interface.u", "hold.u"),
            ("hold.y", "plant.u"),
        ],
        inputs={"q_R": "err.in0"},
        outputs={"q": "plant.q", "q_link": "plant.q_link", "qd": "plant.qd", "u": "hold.y"},
        name=name,
    )


def single_joint_loop(
    plant: RobotPlant,
    nominal: Dynamics,
    g: ct.TransferFunction,
    joint: int,
    q_hold: np.ndarray,
    *,
    link_scales: np.ndarray | None = None,
    name: str = "inner",
) -> Diagram:
    """One joint of the real robot as a SISO inner loop (ports ``q_R`` -> ``q``, rad).

    The SISO camera and tool loops of Sections 6-7 take the inner loop as its design
    ``T_in``; this is the option beside it: joint ``joint`` of the true robot through
    the 6-DOF joint loop of :func:`inner_joint_loop` (Eq. 23 with the nominal model,
    ``g`` on every joint), the other joints held at ``q_hold`` by their own loops.
    The robot starts at rest at ``q_hold`` with joint ``joint`` at 0, so ``q`` is the
    joint's motion from where the SISO loop starts (as ``T_in``'s output).

    ``link_scales`` (2, n): the true robot's link masses (row 0) and rotational
    inertias (row 1) relative to ``plant``'s model, the defaults of the plant block's
    ``mass_scale`` / ``inertia_scale`` (parameters of the compiled function, so a
    changed error needs no new build). Outputs ``q`` (rad), ``q_rate`` (the joint's
    speed as its encoder measures it, rad/s: with the exact model ``T_in``'s rate)
    and ``u`` (the torques, N m).
    """
    import casadi as ca

    from servocell.sim.library import Function

    n = plant.n
    hold = np.asarray(q_hold, dtype=float).copy()
    if hold.shape != (n,) or not 0 <= joint < n:
        raise InputError("q_hold", f"({n},) joint angles and a joint in 0..{n - 1}", hold.shape)
    hold[joint] = 0.0
    loop = inner_joint_loop(plant, nominal, g, name="joints")
    plant_params = loop.blocks["plant"].params
    plant_params["q0"] = hold.copy()
    if link_scales is not None:
        scales = np.asarray(link_scales, dtype=float)
        if scales.shape != (2, n) or not np.all(scales > 0):
            raise InputError("link_scales", f"positive factors of shape (2, {n})", scales.shape)
        plant_params["mass_scale"], plant_params["inertia_scale"] = scales[0], scales[1]

    def expand(u):
        q = np.broadcast_to(hold, (u.shape[0], n)).copy()
        q[:, joint] = u
        return q

    def expand_sym(u):
        parts = [ca.DM([hold[i]]) if i != joint else u for i in range(n)]
        return ca.vertcat(*parts)

    return Diagram(
        [
            Function(
                expand, sym=expand_sym, inputs={"u": ()}, outputs={"y": (n,)}, name="reference"
            ),
            loop,
            Function(
                lambda q: q[:, joint],
                sym=lambda q: q[joint],
                inputs={"q": (n,)},
                outputs={"y": ()},
                name="joint",
            ),
            Function(
                lambda qd: qd[:, joint],
                sym=lambda qd: qd[joint],
                inputs={"qd": (n,)},
                outputs={"y": ()},
                name="joint_rate",
            ),
        ],
        [
            ("reference.y", "joints.q_R"),
            ("joints.q_link", "joint.q"),
            ("joints.qd", "joint_rate.qd"),
        ],
        inputs={"q_R": "reference.u"},
        outputs={"q": "joint.y", "q_rate": "joint_rate.y", "u": "joints.u"},
        name=name,
    )
