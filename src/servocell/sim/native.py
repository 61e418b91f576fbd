"""A compiled CasADi function called through ``ctypes``, on several threads at once.

A library built by :mod:`servocell.sim.codegen` exports the CasADi C API of its
function (``<name>(arg, res, iw, w, mem)``, ``<name>_work``, ``<name>_checkout``,
...). CasADi's Python bindings hold the GIL while a function runs, and a CasADi
``map`` over threads takes up to seconds to build for a whole-run function; calling
the symbol through ``ctypes`` releases the GIL for the duration of each call, so
plain Python threads evaluate runs of a batch side by side, with no build at all.
Each thread has its own work vectors and memory slot; a run's numbers depend only on
its inputs (the same bits on any number of threads).

A lane build (:mod:`servocell.sim.lanes`, ``<name>_lanes() == L``) evaluates ``L``
runs per call on interleaved entries; :meth:`NativeFunction.evaluate_runs` takes the
same run-after-run arrays either way and interleaves each group of ``L`` runs into
the thread's own buffers (a last, short group is padded with copies of its last run,
whose results are dropped).
"""

from __future__ import annotations

import ctypes
import functools
import threading
import weakref
from collections.abc import Callable
from pathlib import Path

import numpy as np

from servocell.cores import usable_cores
from servocell.errors import InputError

__all__ = ["NativeFunction", "available_cores", "native_function"]

# the generated code's casadi_int (codegen's default; "long long int")
_INT = ctypes.c_longlong
_PTR = ctypes.c_void_p


def available_cores() -> int:
    """Cores this process should keep busy, >= 1 (:func:`servocell.cores.usable_cores`)."""
    return usable_cores()


def _nnz(lib, symbol: str, i: int) -> int:
    """Entries of input/output ``i`` from the library's sparsity pattern.

    CasADi's pattern is ``[nrow, ncol, colind (ncol + 1), row (nnz)]``, or
    ``[nrow, ncol, 1]`` for a dense one (a ``colind`` starts at 0, so the 1 tells).
    """
    fn = getattr(lib, symbol)
    fn.argtypes, fn.restype = [_INT], ctypes.POINTER(_INT)
    sp = fn(i)
    nrow, ncol = int(sp[0]), int(sp[1])
    return nrow * ncol if int(sp[2]) == 1 else int(sp[2 + ncol])


class NativeFunction:
    """The function ``name`` of the shared library ``path``, evaluated run by run.

    Parameters
    ----------
    path : path
        A library of :func:`servocell.sim.codegen.compile_function` /
        ``compile_recipe``.
    name : str
        The function's name (its symbol).

    Attributes
    ----------
    n_in, n_out : int
        Numbers of inputs and outputs.
    lanes : int
        Runs per call: 1, or the width of a lane build.
    """

    def __init__(self, path: Path | str, name: str) -> None:
        self.path, self.name = Path(path), str(name)
        try:
            lib = ctypes.CDLL(str(self.path))
            self._eval = getattr(lib, self.name)
            work = getattr(lib, f"{self.name}_work")
            self._checkout = getattr(lib, f"{self.name}_checkout")
            self._release = getattr(lib, f"{self.name}_release")
            n_in = getattr(lib, f"{self.name}_n_in")
            n_out = getattr(lib, f"{self.name}_n_out")
        except (OSError, AttributeError) as exc:
            raise InputError("library", f"a CasADi library exporting {name!r}", str(exc)) from None
        self._lib = lib  # keeps the library loaded while the symbols are in use
        lanes = getattr(lib, f"{self.name}_lanes", None)
        self._lane_error = getattr(lib, f"{self.name}_lane_error", None)
        if lanes is not None:
            lanes.restype = ctypes.c_int
        self.lanes = int(lanes()) if lanes is not None else 1
        self._lock = threading.Lock()
        self._eval.argtypes = [_PTR, _PTR, _PTR, _PTR, ctypes.c_int]
        self._eval.restype = ctypes.c_int
        self._checkout.argtypes, self._checkout.restype = [], ctypes.c_int
        self._release.argtypes, self._release.restype = [ctypes.c_int], None
        n_in.restype = n_out.restype = _INT
        self.n_in, self.n_out = int(n_in()), int(n_out())
        sizes = [_INT() for _ in range(4)]
        work.argtypes = [ctypes.POINTER(_INT)] * 4
        work(*sizes)
        self._sz_arg, self._sz_res, self._sz_iw, self._sz_w = (int(s.value) for s in sizes)
        self.in_sizes = [_nnz(lib, f"{self.name}_sparsity_in", i) for i in range(self.n_in)]
        self.out_sizes = [_nnz(lib, f"{self.name}_sparsity_out", j) for j in range(self.n_out)]

    def evaluate_runs(
        self, args: list[np.ndarray], results: list[np.ndarray], threads: int = 1
    ) -> None:
        """Evaluate ``B`` runs: run ``b`` reads ``args[i][b]`` and writes ``results[j][b]``.

        Parameters
        ----------
        args : list of (B, m_i) float64 ndarray
            One C-contiguous array per input, run after run (CasADi's column-major
            entries of the run's input flattened; ``m_i`` its number of entries).
        results : list of (B, n_j) float64 ndarray
            One C-contiguous array per output, written in place.
        threads : int
            Threads the runs are shared among (contiguous blocks of runs).

        Raises
        ------
        InputError
            Wrong number or layout of arrays, or ``threads`` not a positive int.
        RuntimeError
            The function reported an error for some run.
        """
        if len(args) != self.n_in or len(results) != self.n_out:
            raise InputError(
                "args", f"{self.n_in} inputs and {self.n_out} outputs", (len(args), len(results))
            )
        B = None
        sizes = [("args", i, m) for i, m in enumerate(self.in_sizes)]
        sizes += [("results", j, m) for j, m in enumerate(self.out_sizes)]
        for a, (kind, i, m) in zip((*args, *results), sizes, strict=True):
            if a.dtype != np.float64 or a.ndim != 2 or not a.flags.c_contiguous:
                raise InputError(f"{kind}[{i}]", "C-contiguous (B, m) float64 arrays", a.shape)
            # the library reads and writes exactly m entries per run: anything else
            # would read or write another run's memory
            if a.shape[1] != m:
                raise InputError(f"{kind}[{i}]", f"{m} entries per run", a.shape[1])
            if B is not None and a.shape[0] != B:
                raise InputError(f"{kind}[{i}]", f"{B} runs in every array", a.shape[0])
            B = a.shape[0]
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise InputError("threads", "a positive integer", threads)
        if not all(r.flags.writeable for r in results):
            raise InputError("results", "writeable arrays", "read-only")
        B = B or 0
        L = self.lanes
        # whole groups of L runs per thread (a lane build evaluates a group per call)
        split = np.array_split(np.arange(-(-B // L)), min(threads, max(B, 1)))
        groups = [c for c in split if c.size]
        chunks = [np.arange(g[0] * L, min((g[-1] + 1) * L, B)) for g in groups]
        # per failed block: the run the function refused, or what a thread raised
        errors: list[int | BaseException] = []
        if len(chunks) <= 1:
            self._run_block(args, results, chunks[0] if chunks else np.arange(0), errors)
        else:
            workers = [
                threading.Thread(target=self._run_block, args=(args, results, c, errors))
                for c in chunks
            ]
            for w in workers:
                w.start()
            for w in workers:
                w.join()
        raised = [e for e in errors if isinstance(e, BaseException)]
        if raised:
            raise raised[0]
        if errors:
            raise RuntimeError(f"{self.name}: evaluation failed for run {min(errors)}")

    def caller(self, args: list[np.ndarray], results: list[np.ndarray]) -> Callable[[], None]:
        """A call of the function on fixed buffers: for a loop of many small calls.

        Each call of the returned function reads ``args`` and writes ``results`` in
        place (1-D C-contiguous float64 arrays of the function's entries, checked
        here once), with no per-call checks; the buffers are kept alive by it. One
        thread only (it holds one memory slot of the library until it is dropped).

        Raises
        ------
        InputError
            Wrong number, type or size of a buffer.
        RuntimeError
            (from a call) The function reported an error.
        """
        if len(args) != self.n_in or len(results) != self.n_out:
            raise InputError(
                "args", f"{self.n_in} inputs and {self.n_out} outputs", (len(args), len(results))
            )
        if self.lanes != 1:
            raise InputError("library", "a one-run build for caller()", f"{self.lanes} lanes")
        sizes = [("args", i, m) for i, m in enumerate(self.in_sizes)]
        sizes += [("results", j, m) for j, m in enumerate(self.out_sizes)]
        for a, (kind, i, m) in zip((*args, *results), sizes, strict=True):
            if a.dtype != np.float64 or a.ndim != 1 or not a.flags.c_contiguous or a.size != m:
                raise InputError(f"{kind}[{i}]", f"a C-contiguous ({m},) float64 array", a.shape)
        arg = (_PTR * max(self._sz_arg, len(args)))(*(a.ctypes.data for a in args))
        res = (_PTR * max(self._sz_res, len(results)))(*(r.ctypes.data for r in results))
        iw = np.zeros(max(self._sz_iw, 1), dtype=np.int64)
        w = np.zeros(max(self._sz_w, 1))
        with self._lock:
            mem = self._checkout()
        keep = (args, results, arg, res, iw, w)
        ev, iw_p, w_p, name = self._eval, iw.ctypes.data, w.ctypes.data, self.name

        def call(_keep=keep) -> None:
            if ev(arg, res, iw_p, w_p, mem):
                raise RuntimeError(f"{name}: evaluation failed")

        weakref.finalize(call, self._release, mem)  # the slot back when the caller goes
        return call

    def _run_block(self, args, results, runs: np.ndarray, errors: list) -> None:
        """Runs ``runs`` one after the other on this thread (a thread's exception is
        handed to the caller through ``errors``, never lost)."""
        try:
            self._run_runs(args, results, runs, errors)
        except BaseException as exc:  # re-raised by evaluate_runs on the caller's thread
            errors.append(exc)

    def _run_runs(self, args, results, runs: np.ndarray, errors: list) -> None:
        """Runs ``runs`` one after the other (groups of :attr:`lanes`) with this thread's
        own work vectors."""
        L, runs_in, runs_out = self.lanes, args, results
        arg = (_PTR * max(self._sz_arg, len(args)))()
        res = (_PTR * max(self._sz_res, len(results)))()
        iw = np.zeros(max(self._sz_iw, 1), dtype=np.int64)
        w = np.zeros(max(self._sz_w, 1) * L)
        if L > 1:  # this thread's interleaved group buffers, (m, L) each
            lane_in = [np.empty((m, L)) for m in self.in_sizes]
            lane_out = [np.empty((n, L)) for n in self.out_sizes]
            args, results = lane_in, lane_out
            a_step = r_step = [0] * max(len(args), len(results))
        else:
            a_step = [a.strides[0] for a in args]
            r_step = [r.strides[0] for r in results]
        a_base = [a.ctypes.data for a in args]
        r_base = [r.ctypes.data for r in results]
        with self._lock:  # the library's memory pool is not promised to be thread-safe
            mem = self._checkout()
        try:
            for b in runs.tolist()[::L]:
                if L > 1:
                    block = slice(b, min(b + L, int(runs[-1]) + 1))
                    self._interleave(runs_in, block, lane_in)
                for i in range(len(args)):
                    arg[i] = a_base[i] + b * a_step[i]
                for j in range(len(results)):
                    res[j] = r_base[j] + b * r_step[j]
                # ctypes releases the GIL for the call: the other threads run meanwhile
                failed = self._eval(arg, res, iw.ctypes.data, w.ctypes.data, mem)
                if failed or (self._lane_error is not None and self._lane_error()):
                    errors.append(b)
                    return
                if L > 1:
                    for out, lane in zip(runs_out, lane_out, strict=True):
                        out[block] = lane.T[: block.stop - block.start]
        finally:
            with self._lock:
                self._release(mem)

    @staticmethod
    def _interleave(args, block: slice, lane_in: list[np.ndarray]) -> None:
        """The group ``block`` of runs into the (m, L) buffers (short group: last run repeated)."""
        count = block.stop - block.start
        for src, lane in zip(args, lane_in, strict=True):
            lane[:, :count] = src[block].T
            lane[:, count:] = src[block.stop - 1][:, None]


@functools.lru_cache(maxsize=64)
def native_function(path: str, name: str) -> NativeFunction:
    """:class:`NativeFunction` of ``path``'s ``name``, loaded once per process."""
    return NativeFunction(path, name)
