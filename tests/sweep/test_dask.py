"""The Dask path gives the numbers of the local run (LocalCluster, 2 worker processes)."""

from __future__ import annotations

import numpy as np
import pytest

from servocell.sweep import load_results, run_sweep

pytest.importorskip("distributed")


def test_dask_local_cluster_matches_local_run(small_cfg, tmp_path):
    run_sweep(small_cfg, tmp_path / "local", workers=1, chunk_size=60, figures=False)
    report = run_sweep(
        small_cfg, tmp_path / "dask", workers=2, dask="local", chunk_size=9, figures=False
    )
    assert report.samples_run == 60 and not report.failed_chunks
    a, b = load_results(tmp_path / "local"), load_results(tmp_path / "dask")
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert (tmp_path / "local" / "summary.json").read_bytes() == (
        tmp_path / "dask" / "summary.json"
    ).read_bytes()
