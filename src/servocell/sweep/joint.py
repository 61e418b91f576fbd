"""The sweepable inner joint loop with uncertain link masses (``fig11-mismatch`` style).

The IRB 4600 step of Figure 11 through the inner loop of Figure 10: the nonlinear
interface uses the *nominal* (estimated) model, each run's *true* robot has its link
masses and inertias scaled by ``mass_factor * link<i>_mass_factor`` (inertia scales
with mass, the centre of mass stays). One ``simulate`` call per chunk of the Figure 10
diagram (:func:`servocell.loops.joint.inner_joint_loop`), its plant's per-run
``mass_scale`` and ``inertia_scale`` set to each run's factors: the same plant block
the fig11 scenario and the pipeline's joint loops run.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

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


def evaluate(
    settings: JointSettings,
    params: Mapping[str, np.ndarray],
    rngs: Sequence[np.random.Generator],
) -> dict[str, np.ndarray]:
    """Simulate a chunk of the mismatched inner loop; metrics per run, each (B,)."""
    from servocell import sim
    from servocell.loops.joint import inner_joint_loop, youla_joint_controller
    from servocell.loops.robot_plant import RobotPlant
    from servocell.robots.dynamics import Dynamics
    from servocell.robots.models.irb4600 import irb4600, irb4600_dynamic_params

    nominal = Dynamics(irb4600(), irb4600_dynamic_params())
    B = len(params["mass_factor"])
    # each run's true link masses and inertias: the nominal ones times the factors
    scale = np.column_stack(
        [
            np.asarray(params["mass_factor"], float)
            * np.asarray(params[f"link{i + 1}_mass_factor"], float)
            for i in range(N_JOINTS)
        ]
    )
    q0 = np.tile(np.asarray(settings.q_start_deg) * _DEG, (B, 1))
    q_target = np.asarray(settings.q_target_deg) * _DEG
    loop = inner_joint_loop(
        RobotPlant(nominal), nominal, youla_joint_controller(settings.tau_in_s)
    )
    cell = sim.Diagram(
        [sim.Step(q_target, name="ref"), loop],
        [("ref.y", f"{loop.name}.q_R")],
        outputs={"q_link": f"{loop.name}.q_link"},
        name="fig11_mismatch",
    )
    traj = sim.simulate(
        cell,
        settings.horizon_s,
        settings.dt_s,
        output_dt=settings.output_dt_s,
        params={
            f"{loop.name}.plant.q0": q0,
            f"{loop.name}.plant.mass_scale": scale,
            f"{loop.name}.plant.inertia_scale": scale,
        },
    )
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
        step_cost_s=2e-6,  # measured: see servocell.sweep.cost
        call_step_cost_s=1e-5,
        record_bytes=1024.0,
    )
)
