"""Worker processes: start-up shared by the sweep pool and the parallel scenario runner."""

from __future__ import annotations

import os
import pickle
import threading
import time


def _watch_parent(ppid: int, period_s: float = 0.5) -> None:
    while True:
        time.sleep(period_s)
        if os.getppid() != ppid:  # re-parented: the process that started us is gone
            os._exit(1)


def worker_init() -> None:
    """Pool-worker start-up: exit as soon as the parent process dies.

    A pool worker its killed parent leaves behind would otherwise hold its memory
    until it finishes its task or is killed; a daemon thread polls ``os.getppid()``
    (it changes when the parent dies, on every POSIX system).
    """
    threading.Thread(target=_watch_parent, args=(os.getppid(),), daemon=True).start()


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
