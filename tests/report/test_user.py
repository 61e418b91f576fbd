"""The report of a user cell: config copy, kind, parameters with units, verdicts, warnings.

One ``servocell run`` of a cell whose tool is never in view (fu 8 mm, L 1.6 m; the
issue's example) with a short tool stage; the 6-DOF stage's layout and verdict on a
pipeline stage whose simulation is replaced by fixed metrics (the real one takes
tens of seconds on a fresh compile cache; the figure itself is tested in
tests/pipeline/test_layout_figure.py).
"""

import hashlib
import json
import re

import pytest
from typer.testing import CliRunner

from servocell.cli import app

runner = CliRunner()

CONFIG = b"""# a cell whose tool is never in view
name = "blind"
stages = ["tool_manipulation"]
[camera]
fu_m = 8e-3
[tool_manipulation]
L_m = 1.6
zetas = [1.0]
controllers = ["feedback_only"]
horizon_s = 0.5
noise_study_frames = [1]
"""


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = tmp_path_factory.mktemp("user")
    cfg = root / "blind cell.toml"
    cfg.write_bytes(CONFIG)
    out = root / "out"
    result = runner.invoke(app, ["run", str(cfg), "--out", str(out)])
    return cfg, out, result


def test_the_run_copies_its_config_and_says_what_the_folder_is(run):
    cfg, out, result = run
    assert result.exit_code == 0, result.output
    assert (out / "config.toml").read_bytes() == cfg.read_bytes() == CONFIG
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["kind"] == "user-cell"
    assert manifest["config"]["sha256"] == hashlib.sha256(CONFIG).hexdigest()
    assert manifest["config"]["file"] == "blind cell.toml"
    assert manifest["config"]["copy"] == "config.toml"


def test_the_cli_prints_the_warnings(run):
    _, _, result = run
    text = " ".join(result.output.split())
    assert "warning: blind-tool-manipulation: the tool is never in the camera's view" in text


def test_the_report_is_about_the_cell(run):
    _, out, _ = run
    page = (out / "report.html").read_text(encoding="utf-8")
    assert "<h1>Cell <code>blind</code></h1>" in page
    # no paper sections, no ledger, no count of registered scenarios
    assert 'id="claims"' not in page and "Not run in this folder" not in page
    assert "registered scenario" not in page
    # every parameter with its unit; the file's value reached the stage
    assert re.search(r'<th class="key">L_m</th><td class="num">1.6</td><td>m</td>', page)
    assert re.search(r'<th class="key">fu_m</th><td class="num">0.008</td><td>m</td>', page)
    assert re.search(r'<th class="key">horizon_s</th><td class="num">0.5</td><td>s</td>', page)
    assert "the tool is never in the camera&#x27;s view" in page
    assert 'id="layout"' not in page  # no 6-DOF stage, no layout
    # every cell parameter from the copy, with its unit and where it came from
    row = r'title="[^"]*">L_m</th><td class="num">1.6</td><td>m</td><td class="set">file'
    assert 'id="cell-parameters"' in page and re.search(row, page)
    # the configuration file as it was
    assert "# a cell whose tool is never in view" in page
    assert "as recorded in the manifest" in page


def test_report_command_rebuilds_a_user_folder_and_notices_a_changed_copy(run):
    _, out, _ = run
    (out / "report.html").unlink()
    (out / "config.toml").write_bytes(CONFIG + b"# edited later\n")
    result = runner.invoke(app, ["report", "--out", str(out)])
    assert result.exit_code == 0, result.output
    page = (out / "report.html").read_text(encoding="utf-8")
    assert "the copy was changed after the run" in page and 'id="claims"' not in page
    (out / "config.toml").write_bytes(CONFIG)


def test_a_six_dof_stage_draws_the_layout_and_gets_a_verdict(tmp_path, monkeypatch):
    from servocell.scenarios import pipeline
    from servocell.scenarios.registry import ScenarioResult

    metrics = {
        "budget": {"goal_position_mm": 0.1, "goal_orientation_deg": 0.05},
        "stage3_tool_position_error_m": 2.5e-4,
        "stage3_tool_orientation_error_deg": 0.01,
        "stage3_entered_view_s": None,
    }
    monkeypatch.setattr(pipeline, "run_on", lambda p, scene, **kw: ScenarioResult(metrics))
    cfg = tmp_path / "six.toml"
    cfg.write_text('name = "six"\nstages = ["pipeline"]\n')
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(cfg), "--out", str(out)])
    assert result.exit_code == 0, result.output
    text = " ".join(result.output.split())
    assert "six-pipeline: goal NOT met: final tool error \u2264 0.1 mm and \u2264 0.05 deg" in text
    assert "(reached 0.25 mm, 0.01 deg)" in text
    assert "warning: six-pipeline: stage 3: the tool never came into the camera's view" in text
    assert (out / "six-pipeline-layout.png").read_bytes()[:4] == b"\x89PNG"
    page = (out / "report.html").read_text(encoding="utf-8")
    assert 'id="layout"' in page and page.count("six-pipeline-layout.png") == 1
    assert '<td class="unmet">not met</td>' in page
