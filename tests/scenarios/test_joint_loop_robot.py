"""The joint-loop stage on the UR5 and on user robot files (servocell run)."""

from pathlib import Path

import control as ct
import numpy as np
import pytest

from servocell import userrun
from servocell.cell.stage_specs import JointLoopSpec
from servocell.config import ConfigError, load_config, parse_config
from servocell.control import youla
from servocell.errors import InputError
from servocell.metrics import step_metrics
from servocell.scenarios.fig11 import FIG11_PARAMS
from servocell.scenarios.joint_loop_robot import run_joint_loop

URDF = Path(__file__).parents[1] / "robots" / "data" / "two_link.urdf"
UR5_URDF = Path(__file__).parents[2] / "examples" / "robots" / "ur5" / "ur5_robot.urdf"
EXAMPLE = Path(__file__).parents[2] / "examples" / "ur5_joint_loop.toml"
SHORT = JointLoopSpec.from_mapping(
    {
        **FIG11_PARAMS,
        "robot": "ur5",
        "horizon_s": 0.3,
        "quintic_duration_s": 0.2,
        "quintic_horizon_s": 0.3,
        "saturated_horizon_s": 0.3,
    }
)


def test_config_accepts_ur5_and_a_robot_file_and_refuses_others(tmp_path, monkeypatch):
    cfg = parse_config({"stages": ["joint_loop"], "tool_robot": {"model": "ur5"}})
    (sc,) = userrun.scenarios_for(cfg)
    assert sc.params["model"] == "ur5"
    monkeypatch.chdir(tmp_path)  # a robot file is relative to the working directory
    (tmp_path / "arm.urdf").write_text(UR5_URDF.read_text())
    cfg = parse_config({"stages": ["joint_loop"], "tool_robot": {"model": "arm.urdf"}})
    assert userrun.scenarios_for(cfg)[0].params["model"] == "arm.urdf"
    # a robot of other than six joints is refused before the stage runs, naming the field
    (tmp_path / "two.urdf").write_text(URDF.read_text())
    cfg = parse_config({"stages": ["joint_loop"], "tool_robot": {"model": "two.urdf"}})
    with pytest.raises(ConfigError) as err:
        userrun.scenarios_for(cfg)
    assert err.value.field == "tool_robot.model" and "6-joint" in err.value.expected
    assert load_config(EXAMPLE).tool_robot.model == "ur5"
    for bad in ("kuka", "missing.urdf", "arm.step"):
        with pytest.raises(ConfigError) as err:
            parse_config({"stages": ["joint_loop"], "tool_robot": {"model": bad}})
        assert err.value.field == "tool_robot.model" and "irb4600, ur5" in err.value.expected


def test_ur5_step_is_the_designed_closed_loop():
    res = run_joint_loop(SHORT)
    m = res.metrics
    assert m["robot"] == "Universal Robots UR5"
    # exact linearization: every joint follows T(s) of Eq. 32, computed by python-control
    t = np.linspace(0.0, 0.3, 301)
    unit = ct.step_response(youla.t_double_integrator(SHORT.tau_in_s), t).outputs
    ref = step_metrics(t, unit, 1.0)
    steps = [r for r in m["runs"] if r["variant"] == "step"]
    assert len(steps) == 6
    for r in steps:
        assert r["overshoot_pct"] == pytest.approx(ref["overshoot_pct"], abs=0.05)
        assert r["settling_time_s"] == pytest.approx(ref["settling_time_s"], abs=2e-3)
    assert m["variants"]["step"]["final_position_error_m"] < 1e-6
    sat = [r for r in m["runs"] if r["variant"] == "step_saturated"]
    # the UR5 drives (150 / 28 N m) saturate on this step and the limit is respected
    assert all(r["peak_torque_nm"] <= r["rated_torque_nm"] * (1 + 1e-9) for r in sat)
    assert any(r["peak_torque_nm"] == pytest.approx(r["rated_torque_nm"]) for r in sat)
    assert set(res.figures) == {""}


def test_robot_file_refusals_name_the_field(tmp_path):
    with pytest.raises(InputError) as err:
        run_joint_loop(SHORT.replace(model=str(URDF)))
    assert err.value.field == "tool_robot.model" and "6-joint" in err.value.expected
    with pytest.raises(InputError) as err:
        run_joint_loop(SHORT.replace(model=str(tmp_path / "arm.step")))
    assert err.value.field == "tool_robot.model"
    with pytest.raises(InputError) as err:
        run_joint_loop(SHORT.replace(q_target_rad=np.deg2rad([400.0, 0, 0, 0, 0, 0]).tolist()))
    assert err.value.field == "joint_loop.q_target_deg"
    assert err.value.got == [400.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # as the file gives it
    kin_only = tmp_path / "kin.toml"
    kin_only.write_text("[[joint]]\nd_m = 0.1\na_m = 0.2\nalpha_deg = 0\n" * 6)
    with pytest.raises(InputError) as err:
        run_joint_loop(SHORT.replace(model=str(kin_only)))
    assert err.value.field == "tool_robot.model" and "masses" in err.value.expected
