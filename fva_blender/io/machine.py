"""What this machine gives the process: the cores it may run on."""
from __future__ import annotations

import os


def usable_cores() -> int:
    """The cores this process may use: ``os.sched_getaffinity`` (a taskset, cgroup cpuset or SLURM
    allocation, not the whole machine) where there is one (Linux), else ``os.cpu_count()``
    (macOS, Windows); at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):              # not Linux
        return os.cpu_count() or 1
