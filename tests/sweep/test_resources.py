"""Data and resources: nothing lost, nothing replaced unasked, processes bounded.

- a full disk while a stage's figure is written: the stage is not recorded as
  finished (``metrics.json``, ``manifest.json``), the command ends with a clean
  message naming the file (exit 1, no traceback);
- a sweep into a folder that holds a different sweep is refused (exit 2) unless
  ``--replace``;
- ``--workers`` above the usable cores is refused (exit 2) unless ``--oversubscribe``,
  and no more processes start than there are chunks to run;
- a ``cell`` sweep's metric paths are checked before the first sample (exit 2).
"""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import matplotlib.pyplot as plt
import pytest
from typer.testing import CliRunner

from servocell import scenarios
from servocell.cli import app
from servocell.scenarios.registry import ScenarioResult, register
from servocell.sweep import parse_sweep
from servocell.sweep.runner import check_workers, run_sweep
from sweep.conftest import SMALL

runner = CliRunner()


# --- a full disk -------------------------------------------------------------------


@pytest.fixture
def drawing_scenario():
    """A registered scenario of one figure and one metric (fast)."""

    @register("test-draws", "draws one figure", {"seed": 1})
    def _draw(params):
        fig, ax = plt.subplots()
        ax.plot([0, 1], [0, 1])
        return ScenarioResult(metrics={"value": 1.0}, figures={"": fig})

    try:
        yield "test-draws"
    finally:
        scenarios.registry._REGISTRY.pop("test-draws")


def _fill_disk_for_png(monkeypatch) -> None:
    """From now on, writing any ``*.png`` fails as on a full disk (ENOSPC from fsync)."""
    real = os.fsync

    def fsync(fd):
        if ".png." in os.readlink(f"/proc/self/fd/{fd}"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(fd)

    monkeypatch.setattr(os, "fsync", fsync)


@pytest.fixture
def full_disk_for_png(monkeypatch):
    _fill_disk_for_png(monkeypatch)


def _recorded(out: Path) -> tuple[dict, dict]:
    metrics = (
        json.loads((out / "metrics.json").read_text()) if (out / "metrics.json").exists() else {}
    )
    manifest = json.loads((out / "manifest.json").read_text())
    return metrics, manifest.get("scenarios", {})


def test_a_full_disk_leaves_the_stage_unfinished(tmp_path, drawing_scenario, full_disk_for_png):
    out = tmp_path / "out"
    result = runner.invoke(app, ["reproduce", drawing_scenario, "--jobs", "1", "--out", str(out)])
    assert result.exit_code == 1, result.output
    assert "no space left on device" in result.stderr
    assert f"{out / 'test-draws.png'}" in result.stderr
    assert "Traceback" not in result.output
    metrics, entries = _recorded(out)
    assert drawing_scenario not in metrics and drawing_scenario not in entries
    assert not list(out.glob(".*.tmp"))


def test_a_full_disk_on_a_rerun_forgets_the_old_records(tmp_path, drawing_scenario, monkeypatch):
    from servocell.reproduce import reproduce

    out = tmp_path / "out"
    reproduce([drawing_scenario], out, report=False)
    assert drawing_scenario in _recorded(out)[0]
    _fill_disk_for_png(monkeypatch)
    with pytest.raises(OSError, match="no space left on device"):
        reproduce([drawing_scenario], out, report=False)
    metrics, entries = _recorded(out)
    assert drawing_scenario not in metrics and drawing_scenario not in entries


def test_a_full_disk_while_a_sweep_draws_leaves_no_summary(tmp_path, full_disk_for_png):
    cfg = parse_sweep({**SMALL, "samples": 4})
    with pytest.raises(OSError, match="no space left on device"):
        run_sweep(cfg, tmp_path / "out", workers=1)
    assert not (tmp_path / "out" / "summary.json").exists()


# --- a sweep into another sweep's folder -------------------------------------------

TINY_SWEEP = (
    "samples = 6\nseed = {seed}\n[settings]\nhorizon_s = 0.2\ndt_s = 1e-3\noutput_dt_s = 2e-3\n"
    '[parameters.phi_deg]\ndistribution = "uniform"\nlow = 5\nhigh = 30\n'
)


def _sweep_file(tmp_path: Path, seed: int, name: str = "tiny_sweep") -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(TINY_SWEEP.format(seed=seed))
    return path


def _sweep_cli(path: Path, out: Path, *extra: str):
    return runner.invoke(app, ["sweep", str(path), "--out", str(out), "--workers", "1",
                               "--quiet", *extra])  # fmt: skip


def test_a_different_sweep_into_a_finished_sweeps_folder_is_refused(tmp_path):
    out = tmp_path / "out"
    first = _sweep_file(tmp_path, seed=1)
    assert _sweep_cli(first, out).exit_code == 0
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    other = _sweep_file(tmp_path / "..", seed=2, name=f"{tmp_path.name}-other")
    r = _sweep_cli(other, out)
    assert r.exit_code == 2, r.output
    assert "--out: expected a folder without another sweep's results" in r.output
    assert "(seed 1), 6 of 6 samples" in r.output and "Traceback" not in r.output
    # nothing of the finished sweep changed
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before
    # --replace runs it, and the old sweep's figures go with its results
    r = _sweep_cli(other, out, "--replace")
    assert r.exit_code == 0, r.output
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["sweep"]["seeds"] == {"seed": 2}
    assert not (out / "tiny_sweep-distributions.png").exists()
    assert (out / f"{other.stem}-distributions.png").exists()


def test_the_same_sweep_again_runs_again_as_before(tmp_path):
    out = tmp_path / "out"
    path = _sweep_file(tmp_path, seed=1)
    assert _sweep_cli(path, out).exit_code == 0
    summary = (out / "summary.json").read_bytes()
    assert _sweep_cli(path, out).exit_code == 0  # run again from scratch, same numbers
    assert (out / "summary.json").read_bytes() == summary


def test_an_unreadable_index_is_not_removed_unasked(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "index.json").write_text("{not json")
    path = _sweep_file(tmp_path, seed=1)
    r = _sweep_cli(path, out)
    assert r.exit_code == 2 and "--out:" in r.output
    assert (out / "index.json").read_text() == "{not json"
    assert _sweep_cli(path, out, "--replace").exit_code == 0


def test_replace_and_resume_together_are_refused(tmp_path):
    r = _sweep_cli(_sweep_file(tmp_path, seed=1), tmp_path / "out", "--replace", "--resume")
    assert r.exit_code == 2 and "--replace" in r.output


# --- workers -----------------------------------------------------------------------


def test_more_workers_than_cores_are_refused(tmp_path, monkeypatch):
    from servocell.sweep import runner as sweep_runner

    monkeypatch.setattr(sweep_runner, "usable_cores", lambda: 2)
    started = []
    monkeypatch.setattr(sweep_runner, "_LocalBackend", lambda n: started.append(n))
    out = tmp_path / "out"
    r = runner.invoke(app, ["sweep", str(_sweep_file(tmp_path, seed=1)), "--out", str(out),
                            "--workers", "5000", "--quiet"])  # fmt: skip
    assert r.exit_code == 2, r.output
    assert "--workers: expected at most 2 (the usable cores" in r.output and "5000" in r.output
    assert not started and not out.exists()


def test_oversubscribe_allows_them_but_no_more_processes_than_chunks(tmp_path, monkeypatch):
    from servocell.sweep import runner as sweep_runner

    monkeypatch.setattr(sweep_runner, "usable_cores", lambda: 2)
    started = []
    real = sweep_runner._LocalBackend

    def backend(n):
        started.append(n)
        return real(1)  # run in this process: the test starts no pool at all

    monkeypatch.setattr(sweep_runner, "_LocalBackend", backend)
    r = _sweep_cli(_sweep_file(tmp_path, seed=1), tmp_path / "out", "--workers", "5000",
                   "--oversubscribe", "--chunk-size", "2")  # fmt: skip
    # _sweep_cli passes --workers 1 first; the later --workers 5000 wins
    assert r.exit_code == 0, r.output
    assert started == [3]  # 6 samples in chunks of 2: three chunks, three processes at most


@pytest.mark.parametrize("workers", [0, -1, True])
def test_check_workers_refuses_non_positive(workers):
    from servocell.errors import InputError

    with pytest.raises(InputError) as err:
        check_workers(workers)
    assert err.value.field == "--workers"


def test_check_workers_ignores_a_remote_schedulers_workers(monkeypatch):
    from servocell.sweep import runner as sweep_runner

    monkeypatch.setattr(sweep_runner, "usable_cores", lambda: 2)
    check_workers(64, dask="tcp://10.0.0.1:8786")
    check_workers(2)
    check_workers(None)


# --- a cell sweep's metric paths ---------------------------------------------------

TINY_CELL = """
name = "tiny"
seed = 5
stages = ["camera_adjustment"]
[camera_adjustment]
zetas = [1.0]
zeta_sweep = [0.7, 1.0]
horizon_s = 0.2
noise_study_frames = [1]
"""


def test_a_misspelt_metric_path_is_refused_before_the_first_sample(tmp_path, monkeypatch):
    from servocell.sweep import cell as cell_sweep

    cell = tmp_path / "tiny.toml"
    cell.write_text(TINY_CELL)
    sweep = tmp_path / "cell_sweep.toml"
    sweep.write_text(
        f'scenario = "cell"\nsamples = 3\nseed = 1\nmetrics = ["runs.0.final_error_m", '
        f'"final_error_rad"]\n[settings]\ncell = "{cell}"\nstage = "camera_adjustment"\n'
        '[parameters."control.wn_rad_s"]\ndistribution = "uniform"\nlow = 6.0\nhigh = 14.0\n'
    )
    runs = []
    real = cell_sweep.run_sample
    monkeypatch.setattr(cell_sweep, "run_sample", lambda c: runs.append(c) or real(c))
    out = tmp_path / "out"
    r = _sweep_cli(sweep, out)
    assert r.exit_code == 2, r.output
    assert "metrics[1]: expected metric paths of the camera_adjustment stage" in r.output
    assert "final_error_rad" in r.output and "Traceback" not in r.output
    assert len(runs) == 1  # the base cell's run, no sample
    assert not list(out.glob("chunks/*")) and not (out / "index.json").exists()
