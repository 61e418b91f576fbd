"""Running scenarios in worker processes: the same files as one process, in the same order."""

import json

import matplotlib.pyplot as plt
import pytest
from typer.testing import CliRunner

from golden.golden import differences, strip_wall_clock
from servocell import scenarios
from servocell.cli import app
from servocell.errors import AlgebraicLoopError, InputError, ServocellError
from servocell.reproduce import reproduce, resolve_jobs
from servocell.scenarios.registry import ScenarioResult, register

QUICK = ["robot-calibration", "fig17", "fig19"]


def _folder(path):
    metrics = json.loads((path / "metrics.json").read_text())
    manifest = json.loads((path / "manifest.json").read_text())
    pngs = {p.name: p.read_bytes() for p in sorted(path.glob("*.png"))}
    return metrics, manifest, pngs


def test_two_workers_write_what_one_process_writes(tmp_path):
    serial, parallel = tmp_path / "serial", tmp_path / "parallel"
    # a folder with an older entry: kept in its place, the new ones appended in order
    parallel.mkdir()
    (parallel / "metrics.json").write_text(json.dumps({"older": {"x": 1}}))
    started = []
    reproduce(QUICK, serial, report=False)
    reproduce(QUICK, parallel, report=False, jobs=2, on_start=started.append)
    m1, man1, png1 = _folder(serial)
    m2, man2, png2 = _folder(parallel)
    assert list(m2) == ["older", *QUICK]
    assert list(man1["scenarios"]) == list(man2["scenarios"]) == QUICK
    assert not differences(strip_wall_clock(m1), strip_wall_clock({k: m2[k] for k in QUICK}))
    assert png1 == png2 and len(png1) >= len(QUICK)
    assert sorted(started) == sorted(QUICK)


def test_longest_first_by_the_folders_last_times(tmp_path):
    (tmp_path / "metrics.json").write_text(
        json.dumps({sid: {"elapsed_s": t} for sid, t in zip(QUICK, (1.0, 3.0, 2.0), strict=True)})
    )
    started = []
    reproduce(QUICK, tmp_path, report=False, jobs=2, on_start=started.append)
    # two start at once, the longest two; the shortest waits for a free worker
    assert started[:2] == ["fig17", "fig19"] and started[2] == "robot-calibration"


def test_jobs_is_checked_and_capped():
    assert resolve_jobs(1, 5) == 1
    assert resolve_jobs(8, 3) == 3
    assert 1 <= resolve_jobs("auto", 100) <= 1024
    for bad in (0, -1, 1.5, "two", True, None):
        with pytest.raises(InputError, match="jobs"):
            resolve_jobs(bad, 3)


def test_bad_jobs_on_the_command_line_exits_2_and_writes_nothing(tmp_path):
    out = tmp_path / "o"
    result = CliRunner().invoke(app, ["reproduce", "fig17", "--jobs", "0", "--out", str(out)])
    assert result.exit_code == 2
    assert "--jobs" in result.output and "Traceback" not in result.output
    assert not out.exists()


@pytest.mark.parametrize(
    "error, text",
    [
        (InputError("cell.x", "a number", "abc"), "cell.x: expected a number"),
        # rebuilt from its message alone it would come back garbled: sent as its text
        (AlgebraicLoopError(["a.y -> b.u", "b.y -> a.u"]), "a.y -> b.u, b.y -> a.u"),
    ],
)
def test_a_workers_error_reaches_the_caller_with_its_text(tmp_path, error, text):
    @register("test-fails", "raises", {})
    def _fails(params):
        raise error

    @register("test-fine", "fine", {})
    def _fine(params):
        return ScenarioResult({"value": 1.0}, {"": plt.figure()})

    try:
        with pytest.raises(ServocellError) as info:
            reproduce(["test-fine", "test-fails"], tmp_path, report=False, jobs=2)
        assert text in str(info.value)
    finally:
        scenarios.registry._REGISTRY.pop("test-fails")
        scenarios.registry._REGISTRY.pop("test-fine")


def test_ctrl_c_in_a_worker_stops_every_worker_and_leaves_no_partial_files(tmp_path):
    import multiprocessing as mp
    import time

    @register("test-interrupt", "raises KeyboardInterrupt", {})
    def _interrupt(params):
        raise KeyboardInterrupt

    @register("test-slow", "sleeps", {})
    def _slow(params):
        time.sleep(30.0)
        return ScenarioResult({"value": 1.0}, {"": plt.figure()})

    try:
        t0 = time.perf_counter()
        with pytest.raises(KeyboardInterrupt):
            reproduce(["test-slow", "test-interrupt"], tmp_path, report=False, jobs=2)
        # the sleeping worker was ended, not waited for
        assert time.perf_counter() - t0 < 20.0
        assert not mp.active_children()
        assert not list(tmp_path.glob("test-*")) and not list(tmp_path.glob(".*.tmp"))
        metrics = (
            json.loads((tmp_path / "metrics.json").read_text() or "{}")
            if (tmp_path / "metrics.json").exists()
            else {}
        )
        assert not metrics
    finally:
        scenarios.registry._REGISTRY.pop("test-interrupt")
        scenarios.registry._REGISTRY.pop("test-slow")
