"""Sweep results on disk: Parquet chunks as they finish, an index written atomically.

Layout of ``DIR``::

    index.json                       # digest of the sweep, finished and failed chunks
    chunks/samples-<start>-<stop>.parquet   # one per finished chunk (sample rows start..stop-1)
    results.parquet                  # every finished sample, sorted by sample index
    summary.json                     # see servocell.sweep.analysis
    <name>-distributions.png, <name>-sensitivity.png

A chunk file is written (atomically) before the index names it, so an interrupted
sweep loses no finished chunk and never reads a half-written one; ``--resume``
runs exactly the samples the index does not hold.
"""

from __future__ import annotations

import io
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from servocell.errors import InputError
from servocell.io import atomic_write_bytes, atomic_write_json

INDEX_FORMAT = 1


def _ranges_union(ranges: list[list[int]]) -> list[list[int]]:
    merged: list[list[int]] = []
    for a, b in sorted(ranges):
        if merged and a <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    return merged


class SweepStore:
    """The output folder of one sweep.

    Parameters
    ----------
    root : Path
        The ``--out`` folder.
    """

    def __init__(self, root: Path | str) -> None:
        self.root = Path(root)
        self.chunks = self.root / "chunks"
        self.index_path = self.root / "index.json"

    # -- index -----------------------------------------------------------------
    def read_index(self) -> dict[str, Any] | None:
        """The index, or None when the folder holds no sweep."""
        if not self.index_path.exists():
            return None
        try:
            data = json.loads(self.index_path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise InputError("--out", "a folder with a readable index.json", str(exc)) from None
        if not isinstance(data, dict) or data.get("format") != INDEX_FORMAT:
            raise InputError("--out", f"an index.json of format {INDEX_FORMAT}", data)
        return data

    def start(self, digest: str, samples: int, resume: bool) -> dict[str, Any]:
        """Open the folder for a run: a fresh index, or the existing one with ``resume``.

        Raises
        ------
        InputError
            With ``resume``, when the folder holds a different sweep.
        """
        index = self.read_index() if resume else None
        if index is not None:
            if index.get("digest") != digest:
                raise InputError(
                    "--resume",
                    "the same sweep as the one that wrote the folder (same file, same values)",
                    f"a different sweep (digest {digest[:12]} vs {str(index.get('digest'))[:12]})",
                )
            index["failed"] = []  # failed chunks are run again
            return index
        self.clear()
        index = {
            "format": INDEX_FORMAT,
            "digest": digest,
            "samples": samples,
            "done": [],
            "failed": [],
        }
        self.root.mkdir(parents=True, exist_ok=True)
        atomic_write_json(self.index_path, index)
        return index

    def clear(self) -> None:
        """Remove this sweep's own files (chunks, index, results); nothing else."""
        if self.chunks.exists():
            for f in self.chunks.glob("samples-*.parquet"):
                f.unlink()
        for name in ("index.json", "results.parquet", "summary.json"):
            (self.root / name).unlink(missing_ok=True)

    @staticmethod
    def remaining(index: Mapping[str, Any]) -> list[tuple[int, int]]:
        """Sample ranges ``[start, stop)`` the index does not hold as finished."""
        todo, at = [], 0
        for a, b in _ranges_union([list(r) for r in index["done"]]):
            if a > at:
                todo.append((at, a))
            at = max(at, b)
        if at < index["samples"]:
            todo.append((at, index["samples"]))
        return todo

    def _chunk_path(self, start: int, stop: int) -> Path:
        return self.chunks / f"samples-{start:09d}-{stop:09d}.parquet"

    # -- chunks ----------------------------------------------------------------
    def write_chunk(
        self, index: dict[str, Any], start: int, stop: int, columns: Mapping[str, np.ndarray]
    ) -> None:
        """Store a finished chunk, then record it in the index (both atomically)."""
        table = pa.table({k: pa.array(np.asarray(v)) for k, v in columns.items()})
        buf = io.BytesIO()
        pq.write_table(table, buf)
        atomic_write_bytes(self._chunk_path(start, stop), buf.getvalue())
        index["done"].append([int(start), int(stop)])
        index["done"].sort()
        atomic_write_json(self.index_path, index)

    def record_failure(
        self, index: dict[str, Any], start: int, stop: int, error: str, attempts: int
    ) -> None:
        """Record a chunk that failed every attempt (it is run again on ``--resume``)."""
        index["failed"].append(
            {"start": int(start), "stop": int(stop), "attempts": attempts, "error": error}
        )
        index["failed"].sort(key=lambda f: f["start"])
        atomic_write_json(self.index_path, index)

    def read_results(self, index: Mapping[str, Any]) -> pa.Table | None:
        """Every finished sample, sorted by sample index (None when there is none)."""
        tables = [pq.read_table(self._chunk_path(a, b)) for a, b in sorted(index["done"])]
        if not tables:
            return None
        table = pa.concat_tables(tables, promote_options="default")
        order = np.argsort(table.column("sample").to_numpy(), kind="stable")
        return table.take(pa.array(order))

    def write_results(self, table: pa.Table) -> None:
        """``results.parquet``: every finished sample in one file (atomically)."""
        buf = io.BytesIO()
        pq.write_table(table, buf)
        atomic_write_bytes(self.root / "results.parquet", buf.getvalue())
