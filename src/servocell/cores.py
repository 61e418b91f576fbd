"""How many cores this process should keep busy: one answer for every pool of threads.

The affinity mask says which cores the process may run on; a container's CPU
quota (cgroup ``cpu.max``, or v1's ``cpu.cfs_quota_us``) may allow less time than
that; and a parent that runs several workers at once gives each its share through
``$SERVOCELL_CORES`` (:func:`servocell.workers.worker_init`), which a user may
also set. :func:`usable_cores` is the smallest of the three; the compiled batches'
threads, the Monte Carlo's and ``--jobs auto`` all ask it.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from servocell._validate import whole
from servocell.errors import InputError

__all__ = ["ENV", "cgroup_cpu_limit", "thread_count", "usable_cores"]

#: The environment variable that caps :func:`usable_cores`.
ENV = "SERVOCELL_CORES"


def _affinity() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _quota(text: str) -> float | None:
    """Cores from ``"<quota> <period>"`` (v2) or two lines quota, period (v1)."""
    parts = text.split()
    if len(parts) != 2 or parts[0] in ("max", "-1"):
        return None
    try:
        quota, period = float(parts[0]), float(parts[1])
    except ValueError:
        return None
    return quota / period if quota > 0 and period > 0 else None


def _group_and_ancestors(mount: Path, rel: str) -> list[Path]:
    """``mount/rel`` and each folder above it up to ``mount`` itself."""
    d = mount / rel if rel else mount
    return [d, *(p for p in d.parents if p.is_relative_to(mount))]


def _read(path: Path) -> str | None:
    try:
        return path.read_text().strip()
    except OSError:
        return None


def cgroup_cpu_limit(
    root: Path | str = "/sys/fs/cgroup", proc_cgroup: Path | str = "/proc/self/cgroup"
) -> float | None:
    """The CPU time this process's cgroup may use, in cores, or None without a limit.

    Reads cgroup v2's ``cpu.max`` (``"max 100000"`` or ``"150000 100000"``), or v1's
    ``cpu.cfs_quota_us`` / ``cpu.cfs_period_us``, of the process's own cgroup and
    each of its ancestors (a parent's quota binds its children); the tightest limit
    found wins. Unreadable files count as no limit (the quota only narrows what the
    affinity mask allows).
    """
    root = Path(root)
    lines = (_read(Path(proc_cgroup)) or "").splitlines()
    limits: list[float] = []
    for line in lines:
        parts = line.split(":", 2)
        if len(parts) != 3:
            continue
        controllers, rel = parts[1], parts[2].strip().lstrip("/")
        if controllers == "":  # v2: the unified hierarchy
            texts = [_read(d / "cpu.max") for d in _group_and_ancestors(root, rel)]
        elif "cpu" in controllers.split(","):
            # v1: the controller's own mount ("cpu,cpuacct"), or the usual "cpu" link
            mounts = dict.fromkeys([root / controllers, root / "cpu"])
            texts = [
                f"{_read(d / 'cpu.cfs_quota_us')} {_read(d / 'cpu.cfs_period_us')}"
                for m in mounts
                for d in _group_and_ancestors(m, rel)
            ]
        else:
            continue
        limits.extend(q for t in texts if t and (q := _quota(t)) is not None)
    return min(limits) if limits else None


def usable_cores() -> int:
    """Cores to keep busy: affinity, capped by the CPU quota and ``$SERVOCELL_CORES``, >= 1.

    A fractional quota counts as its ceiling (1.5 cores lets two threads share the
    time).

    Raises
    ------
    InputError
        ``$SERVOCELL_CORES`` is set but is not a whole number >= 1.
    """
    n = _affinity()
    limit = cgroup_cpu_limit()
    if limit is not None:
        n = min(n, max(1, math.ceil(limit)))
    value = os.environ.get(ENV, "").strip()
    if value:
        if not (value.isascii() and value.isdigit()) or int(value) < 1:  # "²" is a digit
            raise InputError(f"${ENV}", "a whole number of cores >= 1", value)
        n = min(n, int(value))
    return n


def thread_count(threads: int | None, name: str = "threads") -> int:
    """A caller's ``threads`` argument: a positive int, or None for :func:`usable_cores`."""
    if threads is None:
        return usable_cores()
    return whole(name, threads, 1, "a positive int or None")
