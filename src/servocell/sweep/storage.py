"""Sweep results on disk: Parquet chunks as they finish, an index written atomically.

Layout of ``DIR``::

    index.json                       # digest of the sweep, finished chunks [start, stop,
                                     # SHA-256 of the file] and failed ones
    chunks/samples-<start>-<stop>.parquet   # one per finished chunk (sample rows start..stop-1)
    results.parquet                  # every finished sample, sorted by sample index
    summary.json                     # see servocell.sweep.analysis
    <name>-distributions.png, <name>-sensitivity.png

A chunk file is written (atomically) before the index names it, so an interrupted
sweep loses no finished chunk and never reads a half-written one; ``--resume``
runs exactly the samples the index does not hold, and again any chunk whose file
is missing, truncated, corrupt or holds other samples than its name says.
"""

from __future__ import annotations

import hashlib
import io
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from servocell.errors import Described, InputError
from servocell.io import OutputFileError, atomic_write_bytes, atomic_write_json, read_json_object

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
        if not os.path.lexists(self.index_path):
            return None
        try:  # a regular file, size-capped, any JSON failure a clean error
            data = read_json_object(self.index_path)
        except OutputFileError as exc:
            raise InputError("--out", "a folder with a readable index.json", str(exc)) from None
        if data.get("format") != INDEX_FORMAT:
            raise InputError("--out", f"an index.json of format {INDEX_FORMAT}", data)
        return data

    def plan(
        self, digest: str, samples: int, resume: bool, *, replace: bool = False
    ) -> dict[str, Any]:
        """The index a run would start from, reading the folder without changing it.

        With ``resume``, the existing index with every finished chunk checked (the
        file exists, its SHA-256 is the recorded one, it holds exactly its sample
        ids): a chunk that fails a check is dropped from ``done`` and run again.
        Otherwise (or when the folder holds no sweep) a fresh index, which
        :meth:`start` makes by removing the folder's sweep: refused when that is
        another sweep (another digest: another file, seed or base cell), finished or
        interrupted, unless ``replace``.

        Raises
        ------
        InputError
            With ``resume``, when the folder holds a different sweep; without
            ``resume`` or ``replace``, likewise (naming ``--out``).
        """
        if resume:
            index = self.read_index()
        elif not replace:
            self._refuse_another(digest)
            index = None
        else:
            index = None
        if index is None:
            return {"format": INDEX_FORMAT, "digest": digest, "samples": samples, "done": [],
                    "failed": [], "fresh": True}  # fmt: skip
        if index.get("digest") != digest:
            raise InputError(
                "--resume",
                "the same sweep as the one that wrote the folder (same file, same values)",
                f"a different sweep (digest {digest[:12]} vs {str(index.get('digest'))[:12]})",
            )
        good, bad, at = [], [], 0
        for entry in sorted(index.get("done", []), key=lambda e: tuple(e[:2])):
            # an entry overlapping a kept one would duplicate samples
            ok = self._chunk_ok(entry) and int(entry[0]) >= at
            (good if ok else bad).append(entry)
            at = int(entry[1]) if ok else at
        return {**index, "done": good, "failed": [], "rejected": bad}  # failed ones run again

    def _refuse_another(self, digest: str) -> None:
        """Refuse to run over the results of another sweep (or an unreadable index)."""
        expected = (
            "a folder without another sweep's results (--replace removes them, "
            "--resume continues the same sweep)"
        )
        try:
            index = self.read_index()
        except InputError as err:  # cannot tell whose it is: not removed unasked either
            raise InputError("--out", expected, Described(f"{self.root} ({err})")) from None
        if index is not None and index.get("digest") != digest:
            raise InputError(
                "--out", expected, Described(f"{self.root}, which holds {self._describe(index)}")
            )

    def _describe(self, index: Mapping[str, Any]) -> str:
        """The sweep an index belongs to, in words (name, seed, samples done)."""
        from servocell.manifest import read_manifest

        try:
            entry = (read_manifest(self.root) or {}).get("sweep")
        except ValueError:  # an unreadable manifest: the index alone
            entry = None
        entry = entry if isinstance(entry, Mapping) else {}
        done = sum(int(e[1]) - int(e[0]) for e in index.get("done", []) if len(e) >= 2)
        what = f"the sweep {entry['name']!r}" if "name" in entry else "another sweep"
        seed = (
            entry.get("seeds", {}).get("seed") if isinstance(entry.get("seeds"), Mapping) else None
        )
        return (
            f"{what}{f' (seed {seed})' if seed is not None else ''}, {done} of "
            f"{index.get('samples', '?')} samples, digest {str(index.get('digest'))[:12]}"
        )

    def start(self, plan: dict[str, Any]) -> dict[str, Any]:
        """Open the folder for a run from :meth:`plan`: the index as it is written.

        A fresh plan removes the folder's previous sweep; a resumed one removes the
        chunks that failed their check and the temporary files of interrupted writes.
        """
        index = {k: v for k, v in plan.items() if k not in ("fresh", "rejected")}
        if plan.get("fresh"):
            self.clear()
        kept = {self._chunk_path(e[0], e[1]) for e in index["done"]}
        for entry in plan.get("rejected", []):
            path = self._chunk_path(entry[0], entry[1])
            if path not in kept:  # a duplicate entry of a good chunk keeps its file
                path.unlink(missing_ok=True)
        self._remove_temporaries()
        self.root.mkdir(parents=True, exist_ok=True)
        atomic_write_json(self.index_path, index)
        return index

    def _remove_temporaries(self) -> None:
        # ".<name>.<random>.tmp": atomic writes a killed run never finished
        for folder in (self.root, self.chunks):
            if folder.is_dir():
                for f in folder.glob(".*.tmp"):
                    f.unlink(missing_ok=True)

    def _chunk_ok(self, entry: Any) -> bool:
        """True when a ``done`` entry's file is intact and holds its own samples."""
        try:
            start, stop = int(entry[0]), int(entry[1])
            data = self._chunk_path(start, stop).read_bytes()
            if len(entry) > 2 and hashlib.sha256(data).hexdigest() != entry[2]:
                return False
            ids = pq.read_table(pa.BufferReader(data), columns=["sample"]).column(0)
            return bool(np.array_equal(ids.to_numpy(), np.arange(start, stop)))
        except (OSError, TypeError, ValueError, IndexError, KeyError, pa.ArrowException):
            return False

    def clear(self) -> None:
        """Remove the folder's sweep: chunks, index, results, summary and the figures its
        manifest names (plain names in the folder only); nothing else."""
        if self.chunks.exists():
            for f in self.chunks.glob("samples-*.parquet"):
                f.unlink()
        for name in ("index.json", "results.parquet", "summary.json", *self._old_figures()):
            (self.root / name).unlink(missing_ok=True)

    def _old_figures(self) -> list[str]:
        """The figures the folder's manifest lists for its sweep (another name's too)."""
        from servocell.folder import FolderFileRefused, check_plain_name
        from servocell.manifest import read_manifest

        try:
            entry = (read_manifest(self.root) or {}).get("sweep")
        except ValueError:
            return []
        names = entry.get("figures") if isinstance(entry, Mapping) else None
        out = []
        for name in names if isinstance(names, list) else []:
            try:
                name = check_plain_name(name)
            except FolderFileRefused:  # never a file outside the folder
                continue
            if name.endswith(("-distributions.png", "-sensitivity.png")):
                out.append(name)
        return out

    @staticmethod
    def remaining(index: Mapping[str, Any]) -> list[tuple[int, int]]:
        """Sample ranges ``[start, stop)`` the index does not hold as finished."""
        todo, at = [], 0
        for a, b in _ranges_union([list(r[:2]) for r in index["done"]]):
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
        data = buf.getvalue()
        atomic_write_bytes(self._chunk_path(start, stop), data)
        # the checksum lets --resume tell a truncated, corrupt or swapped file
        index["done"].append([int(start), int(stop), hashlib.sha256(data).hexdigest()])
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
        tables = [pq.read_table(self._chunk_path(r[0], r[1])) for r in sorted(index["done"])]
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
