"""The command line: listing, reproducing, and clear errors with exit code 2."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from servocell import scenarios
from servocell.cli import app
from servocell.reproduce import reproduce
from servocell.scenarios.registry import ScenarioResult, register

runner = CliRunner()


def test_list_shows_every_registered_id():
    result = runner.invoke(app, ["reproduce", "--list"])
    assert result.exit_code == 0
    for sid in scenarios.ids():
        assert sid in result.output


def test_unknown_id_exits_2_lists_valid_ids_and_writes_nothing(tmp_path):
    out = tmp_path / "out"
    result = runner.invoke(app, ["reproduce", "robot-calibration", "nope", "--out", str(out)])
    assert result.exit_code == 2
    assert "nope" in result.output and "robot-calibration" in result.output
    assert "Traceback" not in result.output
    assert not out.exists()


def test_reproduce_writes_figure_and_merges_metrics(tmp_path):
    result = runner.invoke(app, ["reproduce", "robot-calibration", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "robot-calibration.png").stat().st_size > 1000
    data = json.loads((tmp_path / "metrics.json").read_text())
    entry = data["robot-calibration"]
    assert entry["elapsed_s"] > 0
    assert entry["rms_error_after_m"] < entry["rms_error_before_m"]
    # a second scenario merges in beside the first
    (tmp_path / "metrics.json").write_text(json.dumps({"other": {"x": 1}, **data}))
    reproduce(["robot-calibration"], tmp_path)
    assert set(json.loads((tmp_path / "metrics.json").read_text())) == {
        "other",
        "robot-calibration",
    }
    # the manifest describes what ran; the entry without one is left as it was
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert list(manifest["scenarios"]) == ["robot-calibration"]
    assert manifest["scenarios"]["robot-calibration"]["params"] == dict(
        scenarios.get("robot-calibration").params
    )


def test_a_nan_metric_fails_before_any_file_of_that_scenario_is_written(tmp_path):
    import matplotlib.pyplot as plt

    @register("test-nan", "emits NaN", {})
    def _bad(params):
        fig = plt.figure()
        return ScenarioResult({"value": float(np.nan)}, {"": fig})

    try:
        with pytest.raises(ValueError, match=r"test-nan\.value"):
            reproduce(["test-nan"], tmp_path)
        assert not (tmp_path / "test-nan.png").exists()
        assert not (tmp_path / "metrics.json").exists()
    finally:
        scenarios.registry._REGISTRY.pop("test-nan")


def test_corrupt_metrics_file_and_unwritable_out_exit_2(tmp_path):
    (tmp_path / "metrics.json").write_text("[1, 2")
    result = runner.invoke(app, ["reproduce", "robot-calibration", "--out", str(tmp_path)])
    assert result.exit_code == 2 and "metrics.json" in result.output
    assert not (tmp_path / "robot-calibration.png").exists()
    blocker = tmp_path / "file"
    blocker.write_text("x")
    result = runner.invoke(app, ["reproduce", "robot-calibration", "--out", str(blocker / "o")])
    assert result.exit_code == 2 and "--out" in result.output
    assert "Traceback" not in result.output
    # a corrupt manifest fails the same way, before anything runs
    other = tmp_path / "other"
    other.mkdir()
    (other / "manifest.json").write_text("{")
    result = runner.invoke(app, ["reproduce", "robot-calibration", "--out", str(other)])
    assert result.exit_code == 2 and "manifest.json" in result.output.replace("\n", "")
    assert not (other / "robot-calibration.png").exists()


def test_outputs_follow_the_umask(tmp_path):
    import os

    reproduce(["robot-calibration"], tmp_path)
    umask = os.umask(0)
    os.umask(umask)
    mode = (tmp_path / "metrics.json").stat().st_mode & 0o777
    assert mode == 0o666 & ~umask


def test_a_run_killed_while_writing_figures_does_not_record_the_stage_as_finished(
    tmp_path, monkeypatch
):
    import matplotlib.pyplot as plt

    import servocell.io
    import servocell.reproduce

    @register("test-two-figures", "two figures", {})
    def _two(params):
        return ScenarioResult({"value": 1.0}, {"": plt.figure(), "b": plt.figure()})

    real = servocell.io.atomic_write_bytes
    pngs = []

    def killed_at_second_png(path, data):
        if str(path).endswith(".png"):
            pngs.append(path)
            if len(pngs) == 2:
                raise KeyboardInterrupt  # the process dies here
        real(path, data)

    monkeypatch.setattr(servocell.io, "atomic_write_bytes", killed_at_second_png)
    monkeypatch.setattr(
        servocell.reproduce, "atomic_write_bytes", killed_at_second_png, raising=False
    )
    try:
        with pytest.raises(KeyboardInterrupt):
            reproduce(["test-two-figures"], tmp_path, report=False)
        assert len(list(tmp_path.glob("test-two-figures*.png"))) == 1  # killed at the 2nd
        # the files first, the records last: no entry whose figures are missing
        metrics = tmp_path / "metrics.json"
        assert not metrics.exists() or "test-two-figures" not in json.loads(metrics.read_text())
        manifest = json.loads((tmp_path / "manifest.json").read_text())
        assert "test-two-figures" not in manifest.get("scenarios", {})
    finally:
        scenarios.registry._REGISTRY.pop("test-two-figures")


def test_version_plain_help_and_the_hint_for_a_figure_of_another_scenario(tmp_path):
    from importlib.metadata import version

    r = runner.invoke(app, ["--version"])
    assert r.exit_code == 0 and r.output.strip() == f"servocell {version('servocell')}"
    r = runner.invoke(app, ["reproduce", "--help"])
    assert r.exit_code == 0 and "--list" in r.output and "<bool>" not in r.output
    r = runner.invoke(app, ["reproduce", "fig24", "--out", str(tmp_path / "o")])
    assert r.exit_code == 2
    assert "fig24 is a figure of fig23: run fig23" in " ".join(r.output.split())
    assert not (tmp_path / "o").exists()
