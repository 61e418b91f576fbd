"""The sweepable inner joint loop with uncertain link masses (``fig11-mismatch`` style).

The IRB 4600 step of Figure 11 through the inner loop of Figure 10: the nonlinear
interface uses the *nominal* (estimated) model, each run's *true* robot has its link
masses and inertias scaled by ``mass_factor * link<i>_mass_factor`` (inertia scales
with mass, the centre of mass stays). One ``simulate`` call per chunk: the plant
holds one Pinocchio model per run and loops over runs (Pinocchio evaluates one
configuration per call), so this scenario costs about 0.1-0.3 s of CPU per sample
(1 s horizon) and suits sweeps of hundreds of samples, not 100,000.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from servocell._validate import joint_angles_within
from servocell.metrics import step_metrics
from servocell.sweep.registry import register_sweep
from servocell.sweep.scenario import ParameterSpec, SweepScenario

_DEG = np.pi / 180.0
N_JOINTS = 6


class JointSettings(BaseModel):
    """``[settings]`` of the ``fig11-mismatch`` sweep (times in s, angles in deg)."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)

    horizon_s: float = Field(1.0, gt=0)
    dt_s: float = Field(2.5e-4, gt=0)
    output_dt_s: float = Field(1e-3, gt=0)
    tau_in_s: float = Field(0.01, gt=0, le=1.0)
    q_start_deg: list[float] = Field(default_factory=lambda: [0.0] * 6, min_length=6, max_length=6)
    q_target_deg: list[float] = Field(
        default_factory=lambda: [30.0, 60.0, -45.0, 15.0, 45.0, 90.0], min_length=6, max_length=6
    )
    band: float = Field(0.02, gt=0, lt=1)


PARAMETERS: dict[str, ParameterSpec] = {
    "mass_factor": ParameterSpec(
        1.0, "-", 0, 100, open_low=True, description="true / nominal mass of every link"
    ),
    **{
        f"link{i}_mass_factor": ParameterSpec(
            1.0, "-", 0, 100, open_low=True, description=f"true / nominal mass of link {i}"
        )
        for i in range(1, N_JOINTS + 1)
    },
}

METRICS = {
    "final_error_rad": "largest |q(T) - q_R| over the joints, rad",
    "overshoot_pct": "largest joint overshoot, % of its distance",
    "settling_time_s": "last joint to settle in its 2 % band, s (NaN: one did not)",
    "rise_time_s": "last joint to cover 90 % of its distance, s",
    "settled": "every joint inside its band at the horizon",
    "stable": "did not diverge",
    "failed": "unstable",
}


class PerRunRobotPlant:
    """A rigid robot plant with one true model per run (the interface of ``RobotPlant``).

    Parameters
    ----------
    models : sequence of servocell.robots.dynamics.Dynamics
        The true dynamics of each run, (B,).
    """

    def __init__(self, models: Sequence[Any]) -> None:
        self.models = list(models)
        self.n = self.models[0].n
        self.nx = 2 * self.n
        self._B = np.stack([m.B for m in self.models])

    def initial_state(self, q0: np.ndarray) -> np.ndarray:
        """At rest at q0 (B, n): (B, 2n)."""
        q0 = np.atleast_2d(q0)
        return np.hstack([q0, np.zeros_like(q0)])

    def measured(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Encoder angles and speeds (B, n)."""
        return x[:, : self.n], x[:, self.n :]

    def link_angles(self, x: np.ndarray) -> np.ndarray:
        """Link angles (B, n), rad."""
        return x[:, : self.n]

    def derivatives(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """State derivatives (B, 2n) for torques u (B, n), N m."""
        import pinocchio as pin

        n = self.n
        q, qd = x[:, :n], x[:, n:]
        tau = u - self._B * qd
        qdd = np.empty_like(q)
        for b, m in enumerate(self.models):
            qdd[b] = pin.aba(m.model, m.data, q[b], qd[b], tau[b])
        return np.concatenate([qd, qdd], axis=1)


def evaluate(
    settings: JointSettings,
    params: Mapping[str, np.ndarray],
    rngs: Sequence[np.random.Generator],
) -> dict[str, np.ndarray]:
    """Simulate a chunk of the mismatched inner loop; metrics per run, each (B,)."""
    from servocell.loops.joint import NonlinearInterface, youla_joint_controller
    from servocell.loops.joint_systems import InnerJointLoop, JointController
    from servocell.loops.reference import StepReference
    from servocell.robots.dynamics import DynamicParams, Dynamics, LinkInertia
    from servocell.robots.models.irb4600 import irb4600, irb4600_dynamic_params
    from servocell.sim.integrate import simulate

    robot, nominal_params = irb4600(), irb4600_dynamic_params()
    B = len(params["mass_factor"])
    models = []
    for b in range(B):
        links = []
        for i, lk in enumerate(nominal_params.links):
            f = float(params["mass_factor"][b] * params[f"link{i + 1}_mass_factor"][b])
            links.append(LinkInertia(lk.mass * f, lk.com, lk.inertia * f))
        true = DynamicParams(tuple(links), nominal_params.actuators, nominal_params.gravity)
        models.append(Dynamics(robot, true))
    q0 = np.tile(np.asarray(settings.q_start_deg) * _DEG, (B, 1))
    q_target = np.asarray(settings.q_target_deg) * _DEG
    loop = InnerJointLoop(
        PerRunRobotPlant(models),
        NonlinearInterface(Dynamics(robot, nominal_params)),
        JointController.from_tf(youla_joint_controller(settings.tau_in_s), N_JOINTS),
        StepReference(np.tile(q_target, (B, 1))),
    )
    traj = simulate(
        loop, loop.initial_state(q0), settings.horizon_s, settings.dt_s,
        output_dt=settings.output_dt_s,
    )  # fmt: skip
    q = traj.outputs["q_link"]
    stable = traj.stable.copy()
    per_joint = [
        step_metrics(traj.t, q[:, :, j], np.full(B, q_target[j]), band=settings.band)
        for j in range(N_JOINTS)
    ]

    def worst(key: str) -> np.ndarray:
        v = np.stack([m[key] for m in per_joint])
        with np.errstate(invalid="ignore"):
            out = np.max(v, axis=0)  # NaN (a joint never settled/rose) propagates
        return np.where(stable, out, np.nan)

    final = np.max(np.abs(np.stack([m["final_error"] for m in per_joint])), axis=0)
    settled = np.all(np.stack([m["settled"] for m in per_joint]), axis=0) & stable
    return {
        "final_error_rad": np.where(stable, final, np.nan),
        "overshoot_pct": worst("overshoot_pct"),
        "settling_time_s": worst("settling_time_s"),
        "rise_time_s": worst("rise_time_s"),
        "settled": settled,
        "stable": stable,
        "failed": ~stable,
    }


def _check(cfg, settings: JointSettings) -> None:
    from servocell.robots.models.irb4600 import irb4600

    angles = {key: getattr(settings, key) for key in ("q_start_deg", "q_target_deg")}
    joint_angles_within("settings", angles, np.rad2deg(irb4600().qlim), "IRB 4600")


FIG11_MISMATCH = register_sweep(
    SweepScenario(
        name="fig11-mismatch",
        description="Inner joint loop of the IRB 4600 with uncertain link masses (Figure 11)",
        parameters=PARAMETERS,
        metrics=METRICS,
        bool_metrics=frozenset({"settled", "stable", "failed"}),
        default_metrics=("final_error_rad", "settling_time_s", "overshoot_pct", "stable"),
        settings=JointSettings,
        evaluate=evaluate,
        check_extra=_check,
        step_cost_s=6e-5,  # measured: see servocell.sweep.cost
        call_step_cost_s=2.5e-4,
        record_bytes=1024.0,
    )
)
