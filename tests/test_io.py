"""Atomic output and the NaN guard."""

import json

import numpy as np
import pytest

from servocell.io import NonFiniteOutputError, atomic_write_json, merge_json


def test_nan_is_refused_and_nothing_is_written(tmp_path):
    path = tmp_path / "m.json"
    with pytest.raises(NonFiniteOutputError, match=r"m\.x"):
        atomic_write_json(path, {"m": {"x": float("nan")}})
    assert not path.exists()
    assert list(tmp_path.iterdir()) == []


def test_merge_keeps_other_keys_and_converts_numpy(tmp_path):
    path = tmp_path / "metrics.json"
    merge_json(path, "a", {"v": np.float64(1.5), "ok": np.bool_(True)})
    merge_json(path, "b", {"arr": np.arange(3)})
    data = json.loads(path.read_text())
    assert data == {"a": {"v": 1.5, "ok": True}, "b": {"arr": [0, 1, 2]}}
