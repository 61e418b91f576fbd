"""Worker processes: start-up shared by the sweep pool and the parallel scenario runner."""

from __future__ import annotations

import concurrent.futures as cf
import os
import pickle
import signal
import sys
import threading
import time

from servocell.cores import ENV


def _watch_parent(ppid: int, period_s: float = 0.5) -> None:
    while True:
        time.sleep(period_s)
        if os.getppid() != ppid:  # re-parented: the process that started us is gone
            os._exit(1)


def _exit_on_terminate(signum, frame) -> None:
    raise SystemExit(128 + signum)  # unwinds: ``finally`` blocks remove temporary files


def worker_init(ignore_interrupt: bool = False, cores: int | None = None) -> None:
    """Pool-worker start-up: exit as soon as the parent process dies.

    A worker left behind by a killed parent would otherwise hold its memory until
    it finishes its task or is killed; a daemon thread polls ``os.getppid()`` (it
    changes when the parent dies, on every POSIX system). The worker writes to the
    process's own stdout and stderr, not to a stream object it inherited from the
    parent (a progress display's, whose lock a fork may have copied held).

    ``ignore_interrupt``: Ctrl-C (SIGINT, sent to the whole process group) is left
    to the parent, which ends the workers itself (:func:`stop_pool`, SIGTERM, which
    unwinds the worker's task), so no worker prints a traceback. The handler is a
    Python one, not ``SIG_IGN``, so a program a worker starts (the C compiler)
    still stops on Ctrl-C.

    ``cores``: this worker's share of the machine, set as ``$SERVOCELL_CORES`` (which
    :func:`servocell.cores.usable_cores` obeys), so that workers running at once do
    not each start a thread per core. (OpenCV's own pool is left alone: changing its
    size in a forked child whose parent had started it hangs in ``setNumThreads``.)
    """
    sys.stdout, sys.stderr = sys.__stdout__, sys.__stderr__
    if cores is not None:
        os.environ[ENV] = str(int(cores))
    if ignore_interrupt:
        signal.signal(signal.SIGINT, lambda signum, frame: None)
        signal.signal(signal.SIGTERM, _exit_on_terminate)
    threading.Thread(target=_watch_parent, args=(os.getppid(),), daemon=True).start()


def stop_pool(pool: cf.ProcessPoolExecutor) -> None:
    """Cancel what is queued and end the workers now, running tasks included."""
    # the executor has no public way to end a running task (Python < 3.14)
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        proc.terminate()
    for proc in processes:
        proc.join(timeout=5.0)
        if proc.is_alive():  # its task did not unwind in time
            proc.kill()
            proc.join(timeout=5.0)


def survives_pickling(exc: BaseException) -> bool:
    """True when ``exc`` comes back from a worker as the same type with the same text.

    One that cannot be unpickled breaks a whole process pool; one rebuilt from its
    message alone (a custom ``__init__`` without ``__reduce__``) comes back garbled.
    """
    try:
        back = pickle.loads(pickle.dumps(exc))
    except Exception:
        return False
    return type(back) is type(exc) and str(back) == str(exc)
