"""Fault injection: bad samples, killed workers and parents, damaged chunks, refused schedulers.

Each test asserts the guarantees of docs/sweeps.md: no sample lost or duplicated
(every sample id once, each with its own value), no finished result removed.
"""

from __future__ import annotations

import gc
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from servocell.errors import InputError
from servocell.sweep import load_results, parse_sweep, run_sweep
from sweep.faulty import faulty_sweep

HERE = Path(__file__).resolve().parent


def _chunk_files(out: Path) -> list[Path]:
    return sorted((out / "chunks").glob("samples-*.parquet"))


def _complete(out: Path, n: int) -> None:
    """Every sample 0..n-1 exactly once, each with its own value."""
    r = load_results(out)
    np.testing.assert_array_equal(r["sample"], np.arange(n))
    np.testing.assert_array_equal(r["double"], 2.0 * np.arange(n))


def test_one_bad_sample_fails_alone_with_two_workers(tmp_path):
    cfg = parse_sweep(faulty_sweep(40, bad=13.0))
    report = run_sweep(cfg, tmp_path, workers=2, chunk_size=4, figures=False)
    s = report.summary
    assert s["completed"] == 39 and s["errored_samples"] == 1
    (f,) = report.failed_chunks
    assert (f["start"], f["stop"]) == (13, 14) and f["attempts"] == 3
    assert "x: expected a good sample, got 13.0" in f["error"]
    r = load_results(tmp_path)
    np.testing.assert_array_equal(r["sample"], np.delete(np.arange(40), 13))
    np.testing.assert_array_equal(r["double"], 2.0 * r["sample"])


def test_a_killed_worker_loses_no_sample(tmp_path):
    cfg = parse_sweep(faulty_sweep(40, kill=22.0, marker=str(tmp_path / "killed")))
    report = run_sweep(cfg, tmp_path / "out", workers=2, chunk_size=5, figures=False)
    assert (tmp_path / "killed").exists()  # the worker did die
    assert not report.failed_chunks and report.summary["completed"] == 40
    _complete(tmp_path / "out", 40)


def test_a_refused_scheduler_keeps_a_finished_sweep(tmp_path):
    cfg = parse_sweep(faulty_sweep(12))
    run_sweep(cfg, tmp_path, workers=1, chunk_size=4, figures=False)
    _chunk_files(tmp_path)[0].unlink()  # so that a resume has work for the scheduler
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    for resume in (False, True):
        with pytest.raises(InputError, match="--dask: expected the address of a reachable"):
            run_sweep(cfg, tmp_path, dask="garbage", resume=resume, chunk_size=2, figures=False)
    after = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    assert after == before and len(after) == 6  # index, 2 chunks, results, summary, manifest


def test_a_client_starts_after_the_garbage_is_collected_and_without_collecting(monkeypatch):
    # the guard against distributed's lock deadlock (runner.new_client): a failed
    # client waiting in a reference cycle is finalized before the next one starts,
    # and no collection can run while it starts
    import distributed

    from servocell.sweep import runner

    finalized = []

    class Garbage:
        def __init__(self):
            self.cycle = self

        def __del__(self):
            finalized.append(True)

    seen = {}

    class FakeClient:
        def __init__(self, *args, **kwargs):
            seen["finalized_before"] = bool(finalized)
            seen["gc_enabled_during"] = gc.isenabled()
            seen["args"] = (args, kwargs)

    Garbage()
    monkeypatch.setattr(distributed, "Client", FakeClient)
    was_enabled = gc.isenabled()
    client = runner.new_client("tcp://127.0.0.1:1", timeout="1s")
    assert isinstance(client, FakeClient)
    assert seen == {
        "finalized_before": True,
        "gc_enabled_during": False,
        "args": (("tcp://127.0.0.1:1",), {"timeout": "1s"}),
    }
    assert gc.isenabled() == was_enabled


@pytest.mark.parametrize("fault", ["truncate", "empty", "corrupt", "swap", "delete"])
def test_a_damaged_chunk_is_run_again_on_resume(fault, tmp_path):
    cfg = parse_sweep(faulty_sweep(20))
    run_sweep(cfg, tmp_path, workers=1, chunk_size=5, figures=False)
    summary = (tmp_path / "summary.json").read_bytes()
    a, b = _chunk_files(tmp_path)[:2]
    data = a.read_bytes()
    if fault == "truncate":
        a.write_bytes(data[: len(data) // 2])
    elif fault == "empty":
        a.write_bytes(b"")
    elif fault == "corrupt":  # same length, one byte flipped in the middle
        i = len(data) // 2
        a.write_bytes(data[:i] + bytes([data[i] ^ 0xFF]) + data[i + 1 :])
    elif fault == "swap":  # a valid chunk under another's name: 5 duplicated, 5 missing
        a.write_bytes(b.read_bytes())
    else:
        a.unlink()
    report = run_sweep(cfg, tmp_path, workers=1, resume=True, chunk_size=5, figures=False)
    assert report.samples_run == 5 and not report.failed_chunks
    _complete(tmp_path, 20)
    assert (tmp_path / "summary.json").read_bytes() == summary


def test_resume_removes_temporaries_of_interrupted_writes(tmp_path):
    cfg = parse_sweep(faulty_sweep(8))
    run_sweep(cfg, tmp_path, workers=1, chunk_size=4, figures=False)
    stale = [tmp_path / ".index.json.abc.tmp", tmp_path / "chunks" / ".samples-x.tmp"]
    for p in stale:
        p.write_text("half")
    run_sweep(cfg, tmp_path, workers=1, resume=True, figures=False)
    assert not any(p.exists() for p in stale)


def _cli(*args: str) -> list[str]:
    # the faulty scenario registered in the child, then the real command line
    code = (
        f"import sys; sys.path.insert(0, {str(HERE)!r}); import faulty; "
        "from servocell.cli import main; sys.argv = ['servocell', *sys.argv[1:]]; main()"
    )
    return [sys.executable, "-c", code, *args]


def _children(pid: int) -> list:
    import psutil

    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def test_pool_workers_exit_within_10_s_of_the_parent_sigkill_and_resume_completes(tmp_path):
    import psutil

    (tmp_path / "sweep.toml").write_text(_toml(faulty_sweep(60, sleep_s=0.25)))
    out = tmp_path / "out"
    args = ["sweep", str(tmp_path / "sweep.toml"), "--out", str(out), "--quiet"]
    proc = subprocess.Popen(_cli(*args, "--workers", "2", "--chunk-size", "2"))
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # wait for both workers and a stored chunk
            if len(_children(proc.pid)) >= 2 and len(_chunk_files(out)) >= 2:
                break
            time.sleep(0.1)
        workers = _children(proc.pid)
        assert len(workers) >= 2
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        t0 = time.monotonic()
        _, alive = psutil.wait_procs(workers, timeout=10)
        assert not alive, f"workers alive {time.monotonic() - t0:.1f} s after the parent died"
    finally:
        proc.kill()
    done = json.loads((out / "index.json").read_text())["done"]
    assert 0 < len(done) < 30  # killed mid-run
    resumed = subprocess.run(_cli(*args, "--workers", "1", "--resume"), timeout=120)
    assert resumed.returncode == 0
    _complete(out, 60)


def test_local_dask_cluster_listens_on_loopback_only(small_cfg, tmp_path):
    import ipaddress

    import psutil

    pytest.importorskip("distributed")
    seen: list[str] = []

    def listeners(done: int, total: int) -> None:
        me = psutil.Process()
        for p in [me, *me.children(recursive=True)]:
            for c in p.net_connections(kind="inet"):
                if c.status == psutil.CONN_LISTEN:
                    seen.append(c.laddr.ip)

    report = run_sweep(small_cfg, tmp_path, workers=2, dask="local", chunk_size=20,
                       figures=False, on_progress=listeners)  # fmt: skip
    assert report.summary["completed"] == 60
    # scheduler, dashboard, two workers and their nannies: several listeners
    assert len(seen) >= 4, seen
    assert all(ipaddress.ip_address(ip).is_loopback for ip in seen), set(seen)


def _toml(d: dict) -> str:
    lines = [f'name = "{d["name"]}"', f'scenario = "{d["scenario"]}"', f"samples = {d['samples']}"]
    lines.append("[settings]")
    lines += [f"{k} = {json.dumps(v)}" for k, v in d["settings"].items()]
    x = d["parameters"]["x"]
    lines += ["[parameters.x]", 'distribution = "samples"', f"values = {x['values']}",
              'pick = "cycle"']  # fmt: skip
    return "\n".join(lines) + "\n"


def test_a_sweep_whose_every_sample_fails_says_so_and_claims_no_results(tmp_path):
    import io

    from rich.console import Console

    from servocell.sweep.command import sweep_command

    (tmp_path / "s.toml").write_text(_toml(faulty_sweep(1, bad=0.0)))
    buf = io.StringIO()
    code = sweep_command(
        tmp_path / "s.toml", tmp_path / "out", workers=1, dask=None, resume=False,
        quiet=False, chunk_size=None, console=Console(file=buf, width=200),
    )  # fmt: skip
    text = buf.getvalue()
    assert code == 1
    assert "sample 0 failed after 3 attempts: x: expected a good sample" in text
    assert "results.parquet" not in text and not (tmp_path / "out" / "results.parquet").exists()
    assert "fails every time with the same error is an input the scenario cannot run" in text


def test_the_automatic_chunk_shrinks_to_fit_a_small_memory(small_cfg, tmp_path, monkeypatch):
    import servocell.cost

    # 60 samples of 501 points x 64 bytes; a "machine" of 4 x 2 x 8 samples' worth
    per_sample = 501 * 64.0
    monkeypatch.setattr(servocell.cost, "memory_limit_bytes", lambda: 4 * 2 * 8 * per_sample)
    run_sweep(small_cfg, tmp_path, workers=2, figures=False)
    done = json.loads((tmp_path / "index.json").read_text())["done"]
    assert max(b - a for a, b, _ in done) == 8 and sum(b - a for a, b, _ in done) == 60


def test_a_bad_dask_host_is_refused_before_the_folder_is_touched(tmp_path):
    pytest.importorskip("distributed")
    cfg = parse_sweep(faulty_sweep(4))
    with pytest.raises(InputError, match=r"^--dask-host: expected an interface address"):
        run_sweep(cfg, tmp_path / "out", dask="local", dask_host="256.0.0.1", figures=False)
    assert not (tmp_path / "out").exists()


def test_duplicated_and_overlapping_index_entries_are_dropped_not_double_counted(tmp_path):
    cfg = parse_sweep(faulty_sweep(10))
    run_sweep(cfg, tmp_path, workers=1, chunk_size=5, figures=False)
    index = json.loads((tmp_path / "index.json").read_text())
    first = index["done"][0]
    index["done"] += [first, [first[0] + 1, first[1] + 1, first[2]]]  # same, shifted
    (tmp_path / "index.json").write_text(json.dumps(index))
    report = run_sweep(cfg, tmp_path, workers=1, resume=True, chunk_size=5, figures=False)
    assert report.samples_run == 0 and report.summary["completed"] == 10
    _complete(tmp_path, 10)
