"""The SISO stages over the real joint 1 (``<stage>.inner_loop = "joint"``, scenarios.siso_inner).

References: feedback linearization with the exact model makes the joint loop the
designed ``T_in`` (Eq. 42), so the stage's metrics over the real joint equal its
``T_in`` metrics; the model error (``disturbances.link_mass_error``) makes them
depart, by little. The runs are short and use CasADi's interpreter (the compiled
engine's path without the C builds, 30-50 s cold on this machine; the same results).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from typer.testing import CliRunner

from servocell.cell import Cell
from servocell.cli import app
from servocell.config import parse_cell
from servocell.config.file import ConfigError
from servocell.preflight import preflight
from servocell.scenarios.cell_stages import stage_params, stage_spec
from servocell.scenarios.siso_inner import link_scales, spec_inner
from servocell.userrun import run_cost

# no C compiler (see the module docstring); the figures skip their layout pass
pytestmark = [
    pytest.mark.filterwarnings("ignore::servocell.sim.codegen.CompilerFallbackWarning"),
    pytest.mark.usefixtures("interpreter_without_layout"),
]

STAGES = ("camera_adjustment", "tool_manipulation")

#: Short studies: a few runs, 0.5 s (the noise study 1.5 s).
SMALL = {
    "camera_adjustment.zetas": (1.0, 0.7),
    "camera_adjustment.zeta_sweep": (0.9,),
    "camera_adjustment.horizon_s": 0.5,
    "camera_adjustment.noise_study_frames": (1, 4),
    "tool_manipulation.zetas": (1.0,),
    "tool_manipulation.controllers": ("feedforward_feedback", "switching"),
    "tool_manipulation.horizon_s": 0.5,
    "tool_manipulation.noise_study_frames": (2,),
    # the measured gaps below are the inner loop's alone: no camera latency (the
    # cell's default of 1 frame now delays the SISO measurement; test_latency.py)
    "camera.latency_frames": 0,
}


_RUNS: dict = {}


def _run(stage: str, inner: str = "designed", error: float = 0.1) -> dict:
    from servocell.scenarios import camera_adjustment, tool_manipulation

    key = (stage, inner, error)
    if key not in _RUNS:
        cell = Cell().replace(
            **SMALL, **{f"{stage}.inner_loop": inner, "disturbances.link_mass_error": error}
        )
        spec = stage_spec(cell, stage)
        if stage == "camera_adjustment":
            _RUNS[key] = camera_adjustment.run_case(spec, "cell-camera-adjustment").metrics
        else:
            _RUNS[key] = tool_manipulation.run_tool(spec, "cell-tool-manipulation").metrics
    return _RUNS[key]


def _leaves(value, path: str = "") -> dict:
    """The metrics' leaves by path, without the inner loop's record."""
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            if k not in ("inner_loop", "engine", "elapsed_s"):
                out |= _leaves(v, f"{path}.{k}")
        return out
    if isinstance(value, list):
        return {
            k: v for i, item in enumerate(value) for k, v in _leaves(item, f"{path}[{i}]").items()
        }
    return {path: value}


def _numeric(v) -> bool:
    return isinstance(v, float | int) and not isinstance(v, bool)


@pytest.mark.parametrize("stage", STAGES)
def test_with_the_exact_model_the_real_joint_gives_the_designed_metrics(stage):
    designed, exact = _leaves(_run(stage)), _leaves(_run(stage, "joint", 0.0))
    record = _run(stage, "joint", 0.0)["inner_loop"]
    # the compiled engine's path (CasADi; its interpreter here), not numpy
    assert record["engine"] == "interpreter"
    assert record["link_mass_factors"] == [1.0] * 6
    assert designed.keys() == exact.keys()
    for k, a in designed.items():
        b = exact[k]
        if _numeric(a) and _numeric(b):
            # measured: largest relative difference 8.7e-12 (camera: a noise run's
            # steady std) and 4.5e-13 (tool: a noise run's final error); largest
            # absolute 7e-12 (an overshoot of 24.9 %)
            assert math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-15), (k, a, b)
        else:
            assert a == b, (k, a, b)


def _rel_gaps(stage: str) -> list[float]:
    """|joint - designed| / |designed| of the main runs' overshoot, settling and rise times."""
    keys = ("overshoot_pct", "settling_time_s", "rise_time_s")
    gaps = []
    for a, b in zip(_run(stage)["runs"], _run(stage, "joint", 0.1)["runs"], strict=True):
        for k in keys:
            if _numeric(a[k]) and _numeric(b[k]) and a[k] != 0:
                gaps.append(abs(b[k] - a[k]) / abs(a[k]))
    return gaps


@pytest.mark.parametrize("stage", STAGES)
def test_a_model_error_departs_from_the_designed_metrics_by_little(stage):
    m = _run(stage, "joint", 0.1)
    factors = np.array(
        [m["inner_loop"]["link_mass_factors"], m["inner_loop"]["link_inertia_factors"]]
    )
    assert np.all(np.abs(factors - 1.0) <= 0.1) and np.any(factors != 1.0)
    gaps = _rel_gaps(stage)
    # measured (10 % link error, seed 0): largest 2.7 % (camera: the feedback-
    # linearization run's rise time, 0.1416 -> 0.1453 s; its overshoot 24.9 -> 24.5 %)
    # and 0.47 % (tool: the switching controller's overshoot, 22.21 -> 22.31 %)
    assert 1e-4 < max(gaps) < 0.05, gaps
    assert all(r["stable"] for r in m["runs"])


def test_the_true_robot_is_drawn_from_the_seed_within_the_error():
    a, b = link_scales(0.1, 0), link_scales(0.1, 1)
    assert a.shape == (2, 6) and np.all(np.abs(a - 1) <= 0.1) and not np.array_equal(a, b)
    np.testing.assert_array_equal(link_scales(0.1, 0), a)
    np.testing.assert_array_equal(link_scales(0.0, 0), np.ones((2, 6)))


def test_the_default_cell_runs_the_designed_t_in_and_says_so():
    s = stage_spec(Cell(), "camera_adjustment")
    assert s.inner_loop == "designed" and s.inner_model is None and s.inner_hold_rad is None
    assert spec_inner(s).diagram() is None  # each loop builder's own T_in: the paper's results
    on = stage_spec(Cell().replace(**{"camera_adjustment.inner_loop": "joint"}), s.STAGE)
    assert on.inner_model == "irb4600" and on.inner_robot_field == "camera_robot.model"
    assert on.inner_hold_rad == Cell().camera_robot.home_rad
    joint = Cell().replace(**{"tool_manipulation.inner_loop": "joint"})
    q = stage_params(joint, "tool_manipulation")
    assert q["inner_model"] == "irb4600" and q["inner_robot_field"] == "tool_robot.model"
    assert q["inner_hold_rad"] == [0.0, 0.0, 0.0, 0.0, math.radians(30.0), 0.0]
    from servocell.report.user import params_table

    assert "inner_loop" in params_table(q) and "inner_hold_rad" in params_table(q)
    stages = {"stages": ("camera_adjustment", "tool_manipulation")}
    over_joint = Cell().replace(**stages, **{f"{s}.inner_loop": "joint" for s in STAGES})
    assert run_cost(over_joint).seconds > run_cost(Cell().replace(**stages)).seconds + 60


def test_a_bad_inner_loop_is_refused_naming_the_field(tmp_path):
    with pytest.raises(ConfigError, match=r"^camera_adjustment\.inner_loop: expected .*'joint'"):
        parse_cell(
            {"stages": ["camera_adjustment"], "camera_adjustment": {"inner_loop": "joints"}}
        )
    path = tmp_path / "c.toml"
    path.write_text('stages = ["tool_manipulation"]\n[tool_manipulation]\ninner_loop = "real"\n')
    result = CliRunner().invoke(app, ["run", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    assert "tool_manipulation.inner_loop: expected" in " ".join(result.output.split())
    assert not (tmp_path / "out").exists()


def test_preflight_refuses_a_hold_pose_outside_the_joint_limits():
    limits = ((-math.pi, math.pi),) * 4 + ((-0.1, 0.1), (-math.pi, math.pi))  # wrist at 30 deg
    cell = Cell().replace(
        **{
            "stages": ("tool_manipulation",),
            "tool_manipulation.inner_loop": "joint",
            "tool_robot.joint_limits_rad": limits,
        }
    )
    with pytest.raises(
        ConfigError, match=r"^tool_robot\.joint_limits_deg: expected limits holding"
    ):
        preflight(cell)
    preflight(cell.replace(**{"tool_manipulation.inner_loop": "designed"}))
