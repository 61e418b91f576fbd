"""Each stage's spec: the typed, frozen inputs a stage runs on, built from a :class:`Cell`.

One :class:`~servocell.cell.specs.StageSpec` per stage; every field keeps the cell's
name and SI unit and says which cell field(s) it comes from, or which constant of
the stage's method it is (:func:`~servocell.cell.specs.from_cell`,
:func:`~servocell.cell.specs.method`). ``Spec.from_cell(cell)`` builds the spec of a
user's cell; the paper's registered scenarios build theirs from their flat
parameters (:meth:`~servocell.cell.specs.StageSpec.from_mapping`); ``manifest.json``
records :meth:`~servocell.cell.specs.StageSpec.as_record`.

Stages not listed in :data:`STAGE_SPECS` still take the flat mapping of
:func:`servocell.scenarios.cell_stages.stage_params`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from servocell.cell.model import Cell
from servocell.cell.specs import StageSpec, from_cell, method

__all__ = ["STAGE_SPECS", "Iso9283Spec", "JointLoopSpec", "PipelineSpec"]


@dataclass(frozen=True)
class JointLoopSpec(StageSpec):
    """Stage ``joint_loop``: the Figure 10 loop on the tool robot (step, quintic, saturated).

    Also the paper's ``fig11`` (its IRB 4600, which ignores the robot fields).
    """

    STAGE: ClassVar[str] = "joint_loop"
    ALIASES: ClassVar = {"robot": "model"}

    model: str = from_cell("tool_robot.model")
    flange_link: str | None = from_cell("tool_robot.flange_link")
    payload_kg: float = from_cell("tool_robot.payload_kg")
    joint_limits_rad: tuple[tuple[float, float], ...] | None = from_cell(
        "tool_robot.joint_limits_rad"
    )
    q_start_rad: tuple[float, ...] = from_cell("joint_loop.q_start_rad")
    q_target_rad: tuple[float, ...] = from_cell("joint_loop.q_target_rad")
    tau_in_s: float = from_cell("control.tau_in_s")
    horizon_s: float = from_cell("joint_loop.horizon_s")
    quintic_duration_s: float = from_cell("joint_loop.quintic_duration_s")
    quintic_horizon_s: float = from_cell(
        "joint_loop.quintic_duration_s",
        "joint_loop.horizon_s",
        why="the quintic move, then the step's horizon to settle",
    )
    saturated_horizon_s: float = from_cell(
        "joint_loop.horizon_s", why="at least 3 s: the torque-saturated step is slower"
    )
    torque_limit_factor: float = from_cell("joint_loop.torque_limit_factor")
    dt_s: float = method("the RK4 step of the joint loop (Figure 11's)", 2.5e-4)
    output_dt_s: float = method("the output sample of Figure 11", 1e-3)
    sample_period_s: float = method(
        "fig11's sampled-data variant: encoders, Tustin controller and held torque", 1e-3
    )

    @classmethod
    def derived(cls, cell: Cell) -> dict[str, float]:
        """The quintic's and the saturated step's horizons."""
        j = cell.joint_loop
        return {
            "quintic_horizon_s": j.quintic_duration_s + j.horizon_s,
            "saturated_horizon_s": max(3.0, j.horizon_s),
        }


@dataclass(frozen=True)
class PipelineSpec(StageSpec):
    """Stage ``pipeline``: the whole cell of Figure 4 (its scene is the cell's ``cell_scene``)."""

    STAGE: ClassVar[str] = "pipeline"

    seed: int = from_cell("seed")
    stage2_horizon_s: float = from_cell("pipeline.stage2_horizon_s")
    stage3_settle_s: float = from_cell("pipeline.stage3_settle_s")


@dataclass(frozen=True)
class Iso9283Spec(StageSpec):
    """Stage ``iso9283``: ISO 9283 on the tool robot, alone and under stage 3."""

    STAGE: ClassVar[str] = "iso9283"
    # the registered scenario's keys (the file units of the goals' fields)
    ALIASES: ClassVar = {"target_ap_mm": "iso_ap_mm", "target_rp_mm": "iso_rp_mm"}

    seed: int = from_cell("seed")
    cells: int = from_cell("iso9283.cells")
    cycles: int = from_cell("iso9283.cycles")
    cube_size_m: float = from_cell("iso9283.cube_size_m")
    stage3_settle_s: float = from_cell("iso9283.stage3_settle_s")
    stage2_horizon_s: float = from_cell("pipeline.stage2_horizon_s")
    rated_rp_m: float = from_cell("iso9283.rated_rp_m")
    encoder_counts_per_rev: int = from_cell("iso9283.encoder_counts_per_rev")
    iso_ap_m: float = from_cell("goals.iso_ap_m")
    iso_rp_m: float = from_cell("goals.iso_rp_m")
    calibrated_side: bool = from_cell("iso9283.calibrated_side")


#: The stages that run on a spec, and their spec classes.
STAGE_SPECS: dict[str, type[StageSpec]] = {
    "joint_loop": JointLoopSpec,
    "pipeline": PipelineSpec,
    "iso9283": Iso9283Spec,
}
