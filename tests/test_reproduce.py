"""Running scenarios in worker processes: the same files as one process, in the same order."""

import json

import matplotlib.pyplot as plt
import pytest
from typer.testing import CliRunner

from golden.golden import differences, strip_wall_clock
from servocell import scenarios
from servocell.cli import app
from servocell.errors import AlgebraicLoopError, InputError, ServocellError
from servocell.reproduce import last_seconds, reproduce, resolve_jobs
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


def test_a_new_folder_is_ordered_by_the_cached_times(tmp_path, monkeypatch):
    hint = tmp_path / "cache" / "scenario-seconds.json"
    monkeypatch.setattr("servocell.reproduce.timings_path", lambda: hint)
    hint.parent.mkdir()
    hint.write_text(json.dumps({"fig19": 5.0, "robot-calibration": 4.0, "fig17": 0.1}))
    out = tmp_path / "new"
    started = []
    reproduce(QUICK, out, report=False, jobs=2, on_start=started.append)
    assert started[:2] == ["fig19", "robot-calibration"] and started[2] == "fig17"
    # every run updates the hint with its own seconds (written by the parent)
    recorded = json.loads(hint.read_text())
    metrics = json.loads((out / "metrics.json").read_text())
    for sid in QUICK:
        assert recorded[sid] == round(metrics[sid]["elapsed_s"], 3)
    # the folder's own times win over the hint; a corrupt hint is no hint
    hint.write_text("{not json")
    assert last_seconds(out) == {sid: metrics[sid]["elapsed_s"] for sid in QUICK}
    assert last_seconds(tmp_path / "empty") == {}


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


def test_ctrl_c_ends_every_worker_unwinding_its_task_and_leaves_no_partial_files(tmp_path):
    import multiprocessing as mp
    import os
    import signal
    import threading
    import time

    def sleep(params):
        try:
            time.sleep(30.0)
        finally:  # the worker's SIGTERM unwinds the task: its clean-up runs
            (tmp_path / f"unwound-{os.getpid()}").touch()
        return ScenarioResult({"value": 1.0}, {"": plt.figure()})

    register("test-slow", "sleeps", {})(sleep)
    register("test-slow-2", "sleeps", {})(sleep)

    out = tmp_path / "out"
    # the CLI's process: Python's own Ctrl-C handler. Installed here (at the C level
    # too) because in two full parallel runs of the suite this test found SIGINT not
    # raising in its worker process, with the culprit not found (it passes alone)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    # Ctrl-C reaches the parent (the workers leave SIGINT to it)
    timer = threading.Timer(2.0, os.kill, (os.getpid(), signal.SIGINT))
    # other tests' pools may still be winding down: only this run's workers count
    before = set(mp.active_children())
    try:
        t0 = time.perf_counter()
        timer.start()
        with pytest.raises(KeyboardInterrupt):
            reproduce(["test-slow", "test-slow-2"], out, report=False, jobs=2)
        assert time.perf_counter() - t0 < 20.0  # ended, not waited for
        # every worker of this run ends within seconds (in about 1 of 5 runs one is
        # still listed right after stop_pool returns, cause not pinned down; gone
        # within this wait)
        deadline = time.perf_counter() + 10.0
        while set(mp.active_children()) - before and time.perf_counter() < deadline:
            time.sleep(0.1)
        assert not set(mp.active_children()) - before
        assert len(list(tmp_path.glob("unwound-*"))) == 2
        assert not list(out.glob("test-*")) and not list(out.glob(".*.tmp"))
        assert not (out / "metrics.json").exists()
    finally:
        timer.cancel()
        if previous is not None:  # None: a handler not installed from Python
            signal.signal(signal.SIGINT, previous)
        scenarios.registry._REGISTRY.pop("test-slow")
        scenarios.registry._REGISTRY.pop("test-slow-2")


def test_a_worker_that_dies_is_named_with_its_scenario(tmp_path):
    import os

    @register("test-dies", "exits hard", {})
    def _dies(params):
        os._exit(9)  # as the out-of-memory killer would end it

    try:
        with pytest.raises(ServocellError, match="worker process died while running test-dies"):
            reproduce(["test-dies", "robot-calibration"], tmp_path, report=False, jobs=2)
    finally:
        scenarios.registry._REGISTRY.pop("test-dies")


def test_without_fork_one_process_runs_them(monkeypatch):
    import multiprocessing as mp

    monkeypatch.setattr(mp, "get_all_start_methods", lambda: ["spawn"])
    assert resolve_jobs(4, 5) == 1 and resolve_jobs("auto", 5) == 1


def test_each_worker_gets_its_share_of_the_cores(tmp_path, monkeypatch):
    import servocell.cores as cores

    monkeypatch.delenv(cores.ENV, raising=False)
    monkeypatch.setattr(cores, "_affinity", lambda: 6)  # inherited by the forked workers
    monkeypatch.setattr(cores, "cgroup_cpu_limit", lambda: None)

    @register("test-cores", "reports its cores", {})
    def _cores(params):
        return ScenarioResult({"cores": cores.usable_cores()})

    @register("test-cores-2", "reports its cores", {})
    def _cores2(params):
        return ScenarioResult({"cores": cores.usable_cores()})

    try:
        reproduce(["test-cores", "test-cores-2"], tmp_path, report=False, jobs=2)
    finally:
        scenarios.registry._REGISTRY.pop("test-cores")
        scenarios.registry._REGISTRY.pop("test-cores-2")
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    # 6 cores, 2 workers at once: 3 threads each (compiled batches, Monte Carlo)
    assert metrics["test-cores"]["cores"] == metrics["test-cores-2"]["cores"] == 3
    assert cores.usable_cores() == 6  # this process keeps its own count
