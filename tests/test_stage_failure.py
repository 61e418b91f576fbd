"""A stage that fails mid-run does not take the run with it (issue 27, item 5).

Before: the exception of one stage ended ``servocell run`` (exit 2 or a traceback),
and the finished stages' results were left without a report.
"""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from servocell.cli import app
from servocell.errors import InputError
from servocell.scenarios import camera_adjustment

runner = CliRunner()

CELL = (
    'name = "c"\nstages = ["camera_adjustment", "tool_manipulation"]\n'
    "[camera_adjustment]\nzetas = [1.0]\nzeta_sweep = [1.0]\nhorizon_s = 0.5\n"
    "noise_study_frames = [1]\n"
    "[tool_manipulation]\nzetas = [1.0]\nhorizon_s = 0.5\nnoise_study_frames = [1]\n"
    'controllers = ["feedback_only"]\n'
)


def _run(tmp_path, monkeypatch, exc: Exception):
    def boom(p, sid):
        raise exc

    monkeypatch.setattr(camera_adjustment, "run_case", boom)
    path = tmp_path / "c.toml"
    path.write_text(CELL)
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(path), "--out", str(out), "--jobs", "1"])
    return result, out


@pytest.mark.parametrize(
    ("exc", "message"),
    [
        (
            InputError("camera.period", "a multiple of dt", 0.0667),
            "camera.period: expected a multiple of dt, got 0.0667",
        ),
        (ZeroDivisionError("float division by zero"), "unexpected ZeroDivisionError"),
    ],
)
def test_a_failing_stage_keeps_the_others_and_the_report(tmp_path, monkeypatch, exc, message):
    result, out = _run(tmp_path, monkeypatch, exc)
    assert result.exit_code == 3, result.output  # userrun.STAGE_FAILED_EXIT
    assert "Traceback" not in result.output
    assert f"stage c-camera-adjustment failed: {message}" in result.output
    metrics = json.loads((out / "metrics.json").read_text())
    failed = metrics["c-camera-adjustment"]["failed"]
    assert failed["type"] == type(exc).__name__ and message in failed["message"]
    assert failed["unexpected"] is isinstance(exc, ZeroDivisionError)
    assert metrics["c-tool-manipulation"]["runs"]  # the other stage ran and was kept
    assert (out / "c-tool-manipulation.png").exists()
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["scenarios"]["c-camera-adjustment"]["failed"]["message"] == failed["message"]
    assert "failed" not in manifest["scenarios"]["c-tool-manipulation"]
    page = (out / "report.html").read_text()
    top = page[: page.index('id="contents"')]
    assert "1 of 2 stages run, 1 failed" in top and "failed: " in top
    section = page[page.index('<section id="stage-c-camera-adjustment"') :]
    assert "This stage failed while running" in section.split("</section>")[0]


def test_the_report_command_rebuilds_the_failed_stage_mark(tmp_path, monkeypatch):
    _, out = _run(tmp_path, monkeypatch, RuntimeError("solver gave up"))
    (out / "report.html").unlink()
    result = runner.invoke(app, ["report", "--out", str(out)])
    assert result.exit_code == 0, result.output
    page = (out / "report.html").read_text()
    assert "unexpected RuntimeError: solver gave up" in page and "FAILED" in page


def test_bad_input_still_writes_nothing(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(CELL.replace("horizon_s = 0.5\nnoise", "horizon_s = -1\nnoise", 1))
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and not (tmp_path / "out").exists()
