"""A sweep over a cell whose robot is a ``*.xacro`` file: the runner's opt-in (issue 25).

``servocell sweep SWEEP.toml --allow-xacro`` (``allow_xacro=True`` in Python) is the
runner's choice, never the sweep file's. Without it the base cell's xacro model is
refused up front, naming the field and the sweep's flag; with it the file is expanded
once, in the parent, in the confined child (:mod:`servocell.robots.xacro_sandbox`),
and the workers are handed the expanded URDF text.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from servocell.cli import app
from servocell.config import ConfigError
from servocell.errors import InputError
from servocell.robots import xacro_sandbox
from servocell.sweep import load_results, load_sweep, run_sweep
from servocell.sweep.runner import run_chunk

runner = CliRunner()

# a 6-joint arm with masses (the joint loop needs the dynamics), written as a macro
ARM6 = """<?xml version="1.0"?>
<robot name="arm6" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:macro name="axis" params="n parent xyz axis">
    <link name="link_${n}">
      <inertial>
        <origin xyz="0 0 0.05"/>
        <mass value="${6.0 - 0.8 * n}"/>
        <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/>
      </inertial>
    </link>
    <joint name="joint_${n}" type="revolute">
      <parent link="${parent}"/>
      <child link="link_${n}"/>
      <origin xyz="${xyz}" rpy="0 0 0"/>
      <axis xyz="${axis}"/>
      <limit effort="150" lower="-3.1" upper="3.1" velocity="3"/>
    </joint>
  </xacro:macro>
  <link name="base_link"/>
  <xacro:axis n="1" parent="base_link" xyz="0 0 0.3" axis="0 0 1"/>
  <xacro:axis n="2" parent="link_1" xyz="0.1 0 0" axis="0 1 0"/>
  <xacro:axis n="3" parent="link_2" xyz="0 0 0.4" axis="0 1 0"/>
  <xacro:axis n="4" parent="link_3" xyz="0 0 0.1" axis="1 0 0"/>
  <xacro:axis n="5" parent="link_4" xyz="0.3 0 0" axis="0 1 0"/>
  <xacro:axis n="6" parent="link_5" xyz="0.08 0 0" axis="1 0 0"/>
</robot>
"""

# the exploit: a function's __globals__ through a descriptor, then os.system
_EXPLOIT = (
    '<?xml version="1.0"?>\n<robot name="x" xmlns:xacro="http://www.ros.org/wiki/xacro">'
    '<xacro:property name="d" value="${python.vars(python.type(xacro.tokenize))'
    "['__globals__']}\"/>"
    '<link name="l0"/><link name="l${python.vars(python.type(d))[\'__get__\']'
    "(d, xacro.tokenize)['os'].system('touch {marker}')}\"/></robot>\n"
)


def _sweep_files(folder: Path, robot_text: str, samples: int = 2) -> Path:
    """A sweep of the joint loop (0.05 s horizons) on a cell whose tool robot is a xacro."""
    robot = folder / "arm6.urdf.xacro"
    robot.write_text(robot_text)
    cell = folder / "cell.toml"
    cell.write_text(
        'name = "x"\nstages = ["joint_loop"]\n\n'
        f'[tool_robot]\nmodel = "{robot}"\n\n'
        "[joint_loop]\nhorizon_s = 0.05\nquintic_duration_s = 0.05\n"
    )
    sweep = folder / "sweep.toml"
    sweep.write_text(
        f'name = "xs"\nscenario = "cell"\nsamples = {samples}\nseed = 1\n'
        'metrics = ["final_position_error_m"]\n\n'
        f'[settings]\ncell = "{cell}"\nstage = "joint_loop"\n\n'
        '[parameters."joint_loop.torque_limit_factor"]\n'
        'distribution = "uniform"\nlow = 0.9\nhigh = 1.1\n'
    )
    return sweep


@pytest.fixture
def expansions(tmp_path, monkeypatch):
    """Count the sandbox's children, in this process and in forked workers (a file)."""
    log = tmp_path / "expansions.log"
    run_child = xacro_sandbox._run_child

    def counted(request, cwd):
        with log.open("a") as f:
            f.write(json.loads(request)["path"] + "\n")
        return run_child(request, cwd)

    monkeypatch.setattr(xacro_sandbox, "_run_child", counted)
    return lambda: log.read_text().splitlines() if log.exists() else []


def test_sweep_refuses_a_xacro_robot_without_the_flag(tmp_path, expansions):
    sweep = _sweep_files(tmp_path, ARM6)
    out = tmp_path / "out"
    result = runner.invoke(app, ["sweep", str(sweep), "--out", str(out), "--workers", "1"])
    assert result.exit_code == 2, result.output
    text = " ".join(result.output.split())
    assert "tool_robot.model" in text
    assert "servocell sweep SWEEP.toml --allow-xacro" in text  # this command's flag
    assert "servocell run" not in text
    assert "Traceback" not in result.output
    assert not out.exists() and expansions() == []
    with pytest.raises(ConfigError, match="allow-xacro") as err:  # and in Python
        load_sweep(sweep)
    assert err.value.field == "tool_robot.model"


def test_sweep_runs_a_xacro_robot_with_the_flag_expanding_it_once(tmp_path, expansions):
    sweep = _sweep_files(tmp_path, ARM6)
    out = tmp_path / "out"
    args = ["sweep", str(sweep), "--out", str(out), "--allow-xacro", "--quiet"]
    result = runner.invoke(app, [*args, "--workers", "2", "--chunk-size", "1"])
    assert result.exit_code == 0, result.output
    res = load_results(out)
    np.testing.assert_array_equal(res["sample"], [0, 1])
    assert np.all(np.isfinite(res["final_position_error_m"]))
    # once, in the parent: the two worker processes got the expanded text
    assert expansions() == [str((tmp_path / "arm6.urdf.xacro").resolve())]


def test_a_worker_never_expands_a_xacro_the_runner_did_not_allow(tmp_path, expansions):
    from servocell.sweep import cell as cell_sweep

    sweep = _sweep_files(tmp_path, ARM6, samples=1)
    cfg = load_sweep(sweep, allow_xacro=True)
    texts = cell_sweep.CELL.bind(cfg, allow_xacro=True).expanded_xacro()
    assert len(expansions()) == 1 and len(texts) == 1
    cell_sweep._BOUND.clear()  # a fresh worker process (a spawned Dask worker)
    # a chunk shipped without the parent's texts is the runner's refusal: nothing runs
    with pytest.raises(ConfigError, match="allow-xacro"):
        run_chunk(cfg.model_dump_json(), 0, 1)
    # with them, the worker loads the robot from the parent's text
    out = run_chunk(cfg.model_dump_json(), 0, 1, texts)
    assert np.isfinite(out["final_position_error_m"][0])
    assert len(expansions()) == 1


def test_python_run_sweep_takes_the_flag(tmp_path, expansions):
    sweep = _sweep_files(tmp_path, ARM6, samples=1)
    cfg = load_sweep(sweep, allow_xacro=True)
    with pytest.raises(ConfigError, match="allow-xacro"):
        run_sweep(cfg, tmp_path / "no", workers=1, figures=False)
    assert not (tmp_path / "no").exists()
    report = run_sweep(cfg, tmp_path / "out", workers=1, figures=False, allow_xacro=True)
    assert report.samples_run == 1 and not report.failed_chunks
    assert len(expansions()) == 1  # load_sweep bound it: run_sweep reuses that expansion


@pytest.mark.parametrize("table", ["parameters", "nominal"])
@pytest.mark.parametrize("field", ["tool_robot.model", "camera_robot.model"])
def test_a_sweep_cannot_change_the_robot_file(tmp_path, table, field):
    # the opt-in covers every robot a sweep loads: the base cell's, never a sample's own
    from servocell.sweep import parse_sweep

    sweep = _sweep_files(tmp_path, ARM6)
    data = tomllib.loads(sweep.read_text())
    data[table] = {
        field: {"distribution": "uniform", "low": 0, "high": 1} if table == "parameters" else 1.0
    }
    with pytest.raises(InputError, match="not a number") as err:
        parse_sweep(data, allow_xacro=True)
    assert err.value.field == f"{table}.{field}"


def test_sweep_with_the_flag_still_sandboxes_a_hostile_xacro(tmp_path):
    marker = tmp_path / "MARKER"
    sweep = _sweep_files(tmp_path, _EXPLOIT.replace("{marker}", str(marker)))
    out = tmp_path / "out"
    args = ["sweep", str(sweep), "--out", str(out), "--allow-xacro", "--workers", "1"]
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    text = " ".join(result.output.split())
    # the sandbox (or, on newer code, the expression whitelist) refuses the file
    assert "tool_robot.model" in text and "refused" in text and "expands to URDF" in text
    assert "Traceback" not in result.output
    assert not marker.exists() and not out.exists()


def test_dask_workers_load_the_parents_expansion_never_the_file(tmp_path):
    # fresh (spawned) worker processes: were one to expand the file itself, it would
    # meet the hostile text the file holds by then (the sandbox's refusal, or the marker)
    pytest.importorskip("distributed")
    sweep = _sweep_files(tmp_path, ARM6)
    cfg = load_sweep(sweep, allow_xacro=True)
    marker = tmp_path / "MARKER"
    (tmp_path / "arm6.urdf.xacro").write_text(_EXPLOIT.replace("{marker}", str(marker)))
    report = run_sweep(
        cfg,
        tmp_path / "out",
        workers=2,
        dask="local",
        chunk_size=1,
        figures=False,
        allow_xacro=True,
    )
    assert report.samples_run == 2 and not report.failed_chunks, report.failed_chunks
    assert np.all(np.isfinite(load_results(tmp_path / "out")["final_position_error_m"]))
    assert not marker.exists()
