"""Verdicts and warnings of a user run's stages, derived from their metrics alone.

A *verdict* compares a stage's result with a goal the stage carries (the
pipeline's tool accuracy goal, ISO 9283 targets, every vs_6dof run stable). A
*warning* says the result is not what a working cell gives:

- ``never_in_view``: the tool never enters the camera's view (the tool stage's
  visibility interval is empty, a run spent its whole horizon out of view, or
  the pipeline's stage 3 never saw the tool);
- ``left_view``: the features left the camera's view during a run;
- ``unstable`` / ``not_settled``: a run diverged, or did not settle in the
  2 % band within its horizon;
- ``torque_above_rated`` / ``speed_above_rated``: a joint's peak torque or
  speed is above the robot's rated value;
- ``budget_short``: the pipeline's precision budget predicts the goal is out of
  reach.

Everything here reads JSON values (``metrics.json`` and ``manifest.json``
entries); nothing runs a model.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from servocell.cell.model import STAGES  # the stages of a cell, as the report names them
from servocell.report.format import format_number

#: the stages that run the whole 6-DOF cell (the layout figure belongs to them)
SIX_DOF_STAGES = ("pipeline", "vs_6dof", "iso9283")

#: record keys that name a run, in the order the label gives them
_LABEL_KEYS = (
    "variant",
    "law",
    "method",
    "controller",
    "stage",
    "start",
    "joint",
    "zeta",
    "frames",
)
#: how many run labels a warning lists before "and N more"
MAX_LISTED = 6


@dataclass(frozen=True)
class Finding:
    """One warning about a stage.

    Attributes
    ----------
    stage : str
        The scenario id of the stage (``<name>-<stage>``).
    kind : str
        ``never_in_view``, ``left_view``, ``unstable``, ``not_settled``,
        ``torque_above_rated``, ``speed_above_rated`` or ``budget_short``.
    message : str
        One line for a person (no HTML).
    """

    stage: str
    kind: str
    message: str


@dataclass(frozen=True)
class Verdict:
    """A stage's result against one of its goals.

    Attributes
    ----------
    goal : str
        The goal as text, with units.
    met : bool
    measured : str
        What the stage reached, with units.
    """

    goal: str
    met: bool
    measured: str


def stage_of(sid: str, entry: Mapping[str, Any] | None) -> str | None:
    """The configuration stage of a scenario id (``cell-tool-manipulation``: tool_manipulation).

    The title of a user stage is ``"<name>: <stage words>"``; failing that the
    id's suffix decides. ``None`` for a scenario that is no stage.
    """
    title = str(entry.get("title", "")) if entry is not None else ""
    _, sep, words = title.partition(": ")
    if sep and words.replace(" ", "_") in STAGES:
        return words.replace(" ", "_")
    for stage in sorted(STAGES, key=len, reverse=True):
        if sid.endswith("-" + stage.replace("_", "-")):
            return stage
    return None


def _label(record: Mapping[str, Any]) -> str:
    parts = [
        f"{k} {format_number(record[k])}"
        for k in _LABEL_KEYS
        if k in record and record[k] is not None
    ]
    return ", ".join(parts) or "run"


def _grouped(records: Sequence[Mapping[str, Any]]) -> list[str]:
    """Run labels, the joints of one run together (``variant step: joints 1, 2, 3``)."""
    groups: dict[str, list[str]] = {}
    for r in records:
        joint = r.get("joint")
        key = _label({k: v for k, v in r.items() if k != "joint"}) if joint is not None else None
        if key is None:
            groups.setdefault(_label(r), [])
        else:
            groups.setdefault(key, []).append(format_number(joint))
    return [
        f"{k}: joint{'s' if len(j) > 1 else ''} {', '.join(j)}" if j else k
        for k, j in groups.items()
    ]


def file_value(labels: Sequence[str]) -> str:
    shown = "; ".join(labels[:MAX_LISTED])
    more = len(labels) - MAX_LISTED
    return shown + (f"; and {more} more" if more > 0 else "")


def _record_tables(metrics: Mapping[str, Any]) -> Iterable[tuple[str, list[Mapping[str, Any]]]]:
    for key, value in metrics.items():
        if isinstance(value, list) and value and all(isinstance(r, Mapping) for r in value):
            yield key, list(value)


def _num(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value)


def _above_rated(record: Mapping[str, Any], what: str) -> float | None:
    """Peak over rated (``what`` is ``torque`` or ``speed``), from either form of the metrics."""
    ratio = _num(record.get(f"peak_{what}_over_rated"))
    if ratio is not None:
        return ratio
    unit = "nm" if what == "torque" else "rad_s"
    peak, rated = (_num(record.get(f"{k}_{what}_{unit}")) for k in ("peak", "rated"))
    if peak is None or rated is None or rated <= 0:
        return None
    return abs(peak) / rated


def _run_warnings(
    sid: str, stage: str | None, params: Mapping[str, Any], metrics
) -> list[Finding]:
    out: list[Finding] = []
    horizon = _num(params.get("horizon_s"))
    for table, records in _record_tables(metrics):
        n = len(records)
        where = f"the {n} row{'s' if n != 1 else ''} of {table}"

        def warn(kind: str, text: str, hit: list[Mapping[str, Any]]) -> None:
            if hit:
                out.append(Finding(sid, kind, f"{text}: {file_value(_grouped(hit))}"))

        unstable = [r for r in records if r.get("stable") is False]
        warn("unstable", f"unstable in {len(unstable)} of {where}", unstable)
        # an unstable run is reported as such, not also as unsettled
        unsettled = [r for r in records if r.get("settled") is False and r not in unstable]
        warn(
            "not_settled",
            f"not settled (2 % band) within the horizon in {len(unsettled)} of {where}",
            unsettled,
        )
        left = [r for r in records if r.get("left_view") is True]
        warn("left_view", f"the features left the camera's view in {len(left)} of {where}", left)
        # a run out of view for its whole horizon never saw the tool (the main runs
        # of the tool stage run for horizon_s; other tables have their own horizons)
        if table == "runs" and horizon is not None:
            blind = [
                r
                for r in records
                if (t := _num(r.get("time_out_of_view_s"))) is not None and t >= horizon
            ]
            warn(
                "never_in_view",
                f"the tool was never in the camera's view during {len(blind)} of {where} "
                f"(out of view for the whole {format_number(horizon)} s)",
                blind,
            )
        for what in ("torque", "speed"):
            ratios = [(_above_rated(r, what), r) for r in records]
            over = [(x, r) for x, r in ratios if x is not None and x > 1.0]
            if over:
                worst, at = max(over, key=lambda o: o[0])
                warn(
                    f"{what}_above_rated",
                    f"peak joint {what} above rated in {len(over)} of {where}, up to "
                    f"{format_number(worst)} x rated ({_label(at)})",
                    [r for _, r in over],
                )
    if stage == "tool_manipulation" and metrics.get("visibility_interval_deg") == []:
        out.insert(
            0,
            Finding(
                sid,
                "never_in_view",
                "the tool is never in the camera's view, at any tool angle (its visibility "
                "interval is empty): every run is open loop and the noise runs measure nothing",
            ),
        )
    if stage == "pipeline":
        if "stage3_entered_view_s" in metrics and metrics["stage3_entered_view_s"] is None:
            out.insert(
                0,
                Finding(
                    sid, "never_in_view", "stage 3: the tool never came into the camera's view"
                ),
            )
        budget = metrics.get("budget")
        out += _pipeline_tail_warnings(sid, metrics)
        if isinstance(budget, Mapping) and budget.get("budget_allows_goal") is False:
            out.append(
                Finding(
                    sid,
                    "budget_short",
                    "the precision budget predicts the goal is out of reach: predicted tool "
                    f"std {format_number(budget.get('predicted_tool_position_std_mm'))} mm, "
                    f"{format_number(budget.get('predicted_tool_orientation_std_deg'))} deg",
                )
            )
    if stage == "iso9283":
        blind = _iso_blind_cycles(metrics)
        if blind is not None:
            out.insert(0, Finding(sid, "never_in_view", blind))
    return out


#: The pipeline's tail RMS keys (``metrics["tail"]``) against its goals, per stage.
_TAILS = (
    (
        "stage 2",
        "camera",
        "stage2_camera_position_error_mm",
        "stage2_camera_orientation_error_deg",
    ),
    ("stage 3", "tool", "stage3_tool_position_error_mm", "stage3_tool_orientation_error_deg"),
)


def _pipeline_tail_warnings(sid: str, metrics: Mapping[str, Any]) -> list[Finding]:
    """Stages 2-3 whose error at the end of the horizon is above the cell's goal.

    The RMS of the error over the tail of each stage's horizon (``metrics["tail"]``,
    the last ``fraction`` of it; an older folder: stage 3's ``*_rms_tail_*`` keys)
    against ``goals.position_mm`` and ``orientation_deg`` (the budget's): above, the
    loop oscillates or has not settled, whatever its final sample says.
    """
    budget = metrics.get("budget")
    if not isinstance(budget, Mapping):
        return []
    goal_mm, goal_deg = (
        _num(budget.get("goal_position_mm")),
        _num(budget.get("goal_orientation_deg")),
    )
    if goal_mm is None or goal_deg is None:
        return []
    tail = metrics.get("tail")
    if isinstance(tail, Mapping):
        fraction = _num(tail.get("fraction"))
        span = (
            f"the last {format_number(100 * fraction)} % of its horizon"
            if fraction
            else "its tail"
        )
        rows = [(st, what, _num(tail.get(p)), _num(tail.get(a))) for st, what, p, a in _TAILS]
    else:
        m = _num(metrics.get("stage3_tool_position_rms_tail_m"))
        span = "the end of its horizon"
        rows = [
            (
                "stage 3",
                "tool",
                None if m is None else m * 1e3,
                _num(metrics.get("stage3_tool_orientation_rms_tail_deg")),
            ),
        ]
    out = []
    for stage, what, mm, deg in rows:
        if mm is None or deg is None or (mm <= goal_mm and deg <= goal_deg):
            continue
        out.append(
            Finding(
                sid,
                "not_settled",
                f"{stage}: the {what} error oscillates or has not settled by the end of the "
                f"stage: RMS over {span} {format_number(mm)} mm, {format_number(deg)} deg "
                f"against the goal {format_number(goal_mm)} mm, {format_number(goal_deg)} deg",
            )
        )
    return out


def _iso_blind_cycles(metrics: Mapping[str, Any]) -> str | None:
    """The ISO 9283 cycles whose tool never came into view (no visual servoing in them)."""
    mc = metrics.get("monte_carlo")
    measured = mc.get("cycles_measured") if isinstance(mc, Mapping) else None
    cycles = metrics.get("cycles")
    if not isinstance(measured, list) or not isinstance(cycles, int) or cycles < 1:
        return None
    short, missed, total = [], 0, 0
    for cell, poses in enumerate(measured):
        if not isinstance(poses, list):
            return None
        for k, seen in enumerate(poses):
            if not isinstance(seen, int):
                return None
            total += cycles
            if seen < cycles:
                missed += cycles - seen
                short.append(f"cell {cell} P{k + 1} ({seen} of {cycles} seen)")
    if not missed:
        return None
    return (
        f"the tool never came into the camera's view in {missed} of {total} cycles (which "
        f"get no visual correction): {file_value(short)}"
    )


def _pipeline_verdicts(metrics: Mapping[str, Any]) -> list[Verdict]:
    budget = metrics.get("budget")
    if not isinstance(budget, Mapping) or "goal_position_mm" not in budget:
        return []
    pos = _num(metrics.get("stage3_tool_position_error_m"))
    ang = _num(metrics.get("stage3_tool_orientation_error_deg"))
    goal_mm, goal_deg = (
        _num(budget.get("goal_position_mm")),
        _num(budget.get("goal_orientation_deg")),
    )
    if pos is None or ang is None or goal_mm is None or goal_deg is None:
        return []
    # from the numbers and the goals, not from the stage's own goal_met flag
    met = abs(pos) * 1e3 <= goal_mm and abs(ang) <= goal_deg
    return [
        Verdict(
            f"final tool error \u2264 {format_number(goal_mm)} mm and "
            f"\u2264 {format_number(goal_deg)} deg",
            met,
            f"{format_number(None if pos is None else pos * 1e3)} mm, {format_number(ang)} deg",
        )
    ]


def _iso_verdicts(metrics: Mapping[str, Any]) -> list[Verdict]:
    verdicts = metrics.get("verdict")
    if not isinstance(verdicts, Mapping):
        return []
    out = []
    mc = metrics.get("monte_carlo") if isinstance(metrics.get("monte_carlo"), Mapping) else {}
    cells = metrics.get("cells")
    for side, v in verdicts.items():
        if not isinstance(v, Mapping) or not isinstance(v.get("met"), bool):
            continue
        ap, rp = _num(v.get("target_AP_p_m")), _num(v.get("target_RP_l_m"))
        poses = v.get("poses") if isinstance(v.get("poses"), Mapping) else {}
        failed = [p for p, ok in poses.items() if not (ok.get("AP_p_ok") and ok.get("RP_l_ok"))]
        measured = (
            f"{len(poses) - len(failed)} of {len(poses)} poses within the targets (cell 0)"
            + (f"; failing: {', '.join(failed)}" if failed else "")
        )
        side_mc = mc.get(side) if isinstance(mc, Mapping) else None
        if isinstance(side_mc, Mapping) and "cells_meeting_target" in side_mc:
            measured += f"; {side_mc['cells_meeting_target']} of {cells} cells meet them"
        out.append(
            Verdict(
                f"{side}: AP_p \u2264 {format_number(None if ap is None else ap * 1e3)} mm and "
                f"RP_l \u2264 {format_number(None if rp is None else rp * 1e3)} mm at every pose",
                v["met"],
                measured,
            )
        )
    return out


def _vs_6dof_verdicts(metrics: Mapping[str, Any]) -> list[Verdict]:
    """Every law's run stable: a diverged run (``stable`` false) is the stage's failure."""
    runs = metrics.get("runs")
    if not isinstance(runs, list):
        return []
    records = [r for r in runs if isinstance(r, Mapping) and isinstance(r.get("stable"), bool)]
    if not records:
        return []
    unstable = [r for r in records if r["stable"] is False]
    measured = f"{len(records) - len(unstable)} of {len(records)} runs stable"
    if unstable:
        labels = []
        for r in unstable:
            t, why = _num(r.get("diverged_at_s")), r.get("unstable_reason")
            when = f" at {format_number(t)} s" if t is not None else ""
            labels.append(_label(r) + when + (f": {why}" if isinstance(why, str) else ""))
        measured = f"unstable: {file_value(labels)} ({measured})"
    return [
        Verdict(
            "every law's run stable (its markers stay in front of the cameras, its state finite)",
            not unstable,
            measured,
        )
    ]


def stage_verdicts(stage: str | None, metrics: Any) -> list[Verdict]:
    """The verdicts of a stage against its goals (empty when the stage has none)."""
    if not isinstance(metrics, Mapping):
        return []
    if stage == "pipeline":
        return _pipeline_verdicts(metrics)
    if stage == "iso9283":
        return _iso_verdicts(metrics)
    if stage == "vs_6dof":
        return _vs_6dof_verdicts(metrics)
    return []


def stage_warnings(
    sid: str, stage: str | None, params: Mapping[str, Any] | None, metrics: Any
) -> list[Finding]:
    """The warnings of one stage from its parameters (manifest) and metrics."""
    if not isinstance(metrics, Mapping):
        return []
    return _run_warnings(sid, stage, params if isinstance(params, Mapping) else {}, metrics)


def folder_findings(
    manifest: Mapping[str, Any] | None, data: Mapping[str, Any]
) -> dict[str, tuple[list[Verdict], list[Finding]]]:
    """Verdicts and warnings of every scenario of a folder, by id (manifest order)."""
    entries = manifest.get("scenarios") if isinstance(manifest, Mapping) else None
    entries = entries if isinstance(entries, Mapping) else {}
    out = {}
    for sid in list(entries) + [k for k in data if k not in entries]:
        entry = entries.get(sid) if isinstance(entries.get(sid), Mapping) else None
        stage = stage_of(sid, entry)
        params = entry.get("params") if entry is not None else None
        metrics = data.get(sid)
        out[sid] = (stage_verdicts(stage, metrics), stage_warnings(sid, stage, params, metrics))
    return out


def summary_lines(findings: Mapping[str, tuple[list[Verdict], list[Finding]]]) -> list[str]:
    """Plain lines for the command line: each verdict, then each warning."""
    lines = []
    for sid, (verdicts, warnings) in findings.items():
        for v in verdicts:
            lines.append(
                f"{sid}: goal {'met' if v.met else 'NOT met'}: {v.goal} (reached {v.measured})"
            )
        for w in warnings:
            lines.append(f"warning: {sid}: {w.message}")
    return lines
