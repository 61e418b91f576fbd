"""A sweep's numbers do not depend on chunking, workers, completion order or resumes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from servocell.sweep import SCENARIOS, get_scenario, load_results, run_sweep
from servocell.sweep.runner import run_chunk
from servocell.sweep.samplers import sample_streams


def _same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_streams_are_the_spawned_children():
    children = np.random.SeedSequence(42).spawn(5)
    mine = sample_streams(42, [0, 3, 4])
    for g, i in zip(mine, [0, 3, 4], strict=True):
        ref = np.random.default_rng(children[i])
        assert g.standard_normal(4).tolist() == ref.standard_normal(4).tolist()


def test_chunk_is_a_pure_function_of_its_samples(small_cfg):
    js = small_cfg.model_dump_json()
    whole = run_chunk(js, 0, 20)
    parts = [run_chunk(js, a, b) for a, b in ((0, 1), (1, 8), (8, 20))]
    joined = {k: np.concatenate([p[k] for p in parts]) for k in whole}
    _same(whole, joined)
    assert whole["sample"].tolist() == list(range(20))


def test_noisy_chunk_is_a_pure_function_of_its_samples(noisy_cfg):
    js = noisy_cfg.model_dump_json()
    whole = run_chunk(js, 0, 12)
    parts = [run_chunk(js, a, b) for a, b in ((0, 5), (5, 6), (6, 12))]
    _same(whole, {k: np.concatenate([p[k] for p in parts]) for k in whole})
    # the noise is real: the samples differ
    assert np.unique(whole["final_error_m"]).size == 12


def test_workers_and_chunk_sizes_give_identical_results(small_cfg, tmp_path):
    run_sweep(small_cfg, tmp_path / "a", workers=1, chunk_size=60)
    run_sweep(small_cfg, tmp_path / "b", workers=2, chunk_size=7, figures=False)
    run_sweep(small_cfg, tmp_path / "c", workers=1, chunk_size=16, figures=False)
    a, b, c = (load_results(tmp_path / d) for d in "abc")
    _same(a, b)
    _same(a, c)
    assert a["sample"].tolist() == list(range(60))
    summaries = [(tmp_path / d / "summary.json").read_bytes() for d in "abc"]
    assert summaries[0] == summaries[1] == summaries[2]
    assert (tmp_path / "a" / "small-distributions.png").stat().st_size > 0


def test_summary_is_byte_identical_across_runs(small_cfg, tmp_path):
    run_sweep(small_cfg, tmp_path / "x", workers=2, chunk_size=11, figures=False)
    first = (tmp_path / "x" / "summary.json").read_bytes()
    # the same folder again, a fresh run
    run_sweep(small_cfg, tmp_path / "x", workers=1, chunk_size=25, figures=False)
    assert (tmp_path / "x" / "summary.json").read_bytes() == first
    text = first.decode()
    for word in ("seconds", "samples_per_s", "workers", "chunk"):
        assert word not in text.replace("failed_chunks", "")


class _Interrupt:
    """An evaluator that lets ``k`` chunks through, then interrupts the run."""

    def __init__(self, inner, k: int):
        self.inner, self.k, self.calls = inner, k, 0

    def __call__(self, *args):
        self.calls += 1
        if self.calls > self.k:
            raise KeyboardInterrupt
        return self.inner(*args)


def test_resume_after_interruption_loses_nothing(small_cfg, tmp_path, monkeypatch):
    ref_dir, run_dir = tmp_path / "ref", tmp_path / "run"
    run_sweep(small_cfg, ref_dir, workers=1, chunk_size=10, figures=False)
    scen = get_scenario("camera-adjustment")
    flaky = _Interrupt(scen.evaluate, 3)
    monkeypatch.setitem(SCENARIOS, scen.name, dataclasses.replace(scen, evaluate=flaky))
    with pytest.raises(KeyboardInterrupt):
        run_sweep(small_cfg, run_dir, workers=1, chunk_size=10, figures=False)
    assert len(list((run_dir / "chunks").glob("*.parquet"))) == 3
    monkeypatch.setitem(SCENARIOS, scen.name, scen)
    report = run_sweep(small_cfg, run_dir, workers=2, chunk_size=13, resume=True, figures=False)
    assert report.samples_run == 30  # only the unfinished samples ran again
    _same(load_results(ref_dir), load_results(run_dir))
    assert (ref_dir / "summary.json").read_bytes() == (run_dir / "summary.json").read_bytes()


def test_resume_refuses_a_different_sweep(small_cfg, tmp_path):
    from servocell.errors import InputError

    run_sweep(small_cfg, tmp_path / "r", workers=1, chunk_size=60, figures=False)
    other = small_cfg.model_copy(update={"seed": 124})
    with pytest.raises(InputError, match="--resume"):
        run_sweep(other, tmp_path / "r", workers=1, resume=True, figures=False)


class _FailFirst:
    """Raises on the first attempt of every chunk starting at ``bad`` (or always)."""

    def __init__(self, inner, bad: int, always: bool = False):
        self.inner, self.bad, self.always, self.seen = inner, bad, always, 0

    def __call__(self, settings, params, rngs):
        if float(params["phi_deg"][0]) == self.bad_phi and (self.always or self.seen == 0):
            self.seen += 1
            raise RuntimeError("simulated worker failure")
        return self.inner(settings, params, rngs)


def test_failed_chunks_are_retried_then_reported(small_cfg, tmp_path, monkeypatch):
    scen = get_scenario("camera-adjustment")
    js = small_cfg.model_dump_json()
    bad_phi = float(run_chunk(js, 20, 30)["phi_deg"][0])
    once = _FailFirst(scen.evaluate, 20)
    once.bad_phi = bad_phi
    monkeypatch.setitem(SCENARIOS, scen.name, dataclasses.replace(scen, evaluate=once))
    report = run_sweep(small_cfg, tmp_path / "once", workers=1, chunk_size=10, figures=False)
    assert report.retried_chunks == 1 and not report.failed_chunks
    assert report.summary["completed"] == 60

    always = _FailFirst(scen.evaluate, 20, always=True)
    always.bad_phi = bad_phi
    monkeypatch.setitem(SCENARIOS, scen.name, dataclasses.replace(scen, evaluate=always))
    report = run_sweep(
        small_cfg, tmp_path / "always", workers=1, chunk_size=10, retries=2, figures=False
    )
    # the failing chunk is halved down to its bad sample (20..30, 20..25, 20..22, then
    # 20..21), which gets its first try and two retries; the other 9 samples complete
    assert always.seen == 6
    s = report.summary
    assert s["completed"] == 59 and s["errored_samples"] == 1
    assert s["failed_chunks"] == [
        {"start": 20, "stop": 21, "attempts": 3, "error": "RuntimeError: simulated worker failure"}
    ]
    # --resume runs the failed sample again
    monkeypatch.setitem(SCENARIOS, scen.name, scen)
    report = run_sweep(
        small_cfg, tmp_path / "always", workers=1, chunk_size=10, resume=True, figures=False
    )
    assert report.samples_run == 1 and report.summary["completed"] == 60


def test_joint_mass_mismatch_scenario(tmp_path):
    from servocell.sweep import parse_sweep

    cfg = parse_sweep(
        {
            "name": "masses",
            "scenario": "fig11-mismatch",
            "samples": 3,
            "seed": 9,
            "settings": {"horizon_s": 0.15, "dt_s": 5e-4, "output_dt_s": 1e-3},
            "nominal": {"link3_mass_factor": 1.1},
            "parameters": {
                "mass_factor": {
                    "distribution": "samples",
                    "values": [0.8, 1.0, 1.2],
                    "pick": "cycle",
                }
            },
        }
    )
    report = run_sweep(cfg, tmp_path / "m", workers=1, chunk_size=2, figures=False)
    cols = load_results(tmp_path / "m")
    assert cols["mass_factor"].tolist() == [0.8, 1.0, 1.2]
    assert report.summary["failures"] == 0
    js = cfg.model_dump_json()
    np.testing.assert_array_equal(
        run_chunk(js, 1, 2)["final_error_rad"], cols["final_error_rad"][1:2]
    )
    # heavier links than the model believes: the loop lags more
    assert cols["final_error_rad"][2] > cols["final_error_rad"][0]


class _DieOnce:
    """Kills its worker process the first time it sees the chunk starting at ``start``."""

    def __init__(self, inner, marker, bad_phi: float):
        self.inner, self.marker, self.bad_phi = inner, marker, bad_phi

    def __call__(self, settings, params, rngs):
        import os

        if float(params["phi_deg"][0]) == self.bad_phi and not self.marker.exists():
            self.marker.write_text("killed")
            os._exit(1)  # the worker dies: the pool breaks
        return self.inner(settings, params, rngs)


@pytest.mark.skipif(
    __import__("multiprocessing").get_start_method() != "fork",
    reason="the patched evaluator reaches the workers by fork",
)
def test_a_killed_worker_loses_no_sample(small_cfg, tmp_path, monkeypatch):
    run_sweep(small_cfg, tmp_path / "ref", workers=1, chunk_size=60, figures=False)
    scen = get_scenario("camera-adjustment")
    bad_phi = float(run_chunk(small_cfg.model_dump_json(), 15, 30)["phi_deg"][0])
    dying = _DieOnce(scen.evaluate, tmp_path / "marker", bad_phi)
    monkeypatch.setitem(SCENARIOS, scen.name, dataclasses.replace(scen, evaluate=dying))
    report = run_sweep(small_cfg, tmp_path / "run", workers=2, chunk_size=15, figures=False)
    assert (tmp_path / "marker").exists()
    assert report.retried_chunks >= 1 and not report.failed_chunks
    _same(load_results(tmp_path / "ref"), load_results(tmp_path / "run"))
