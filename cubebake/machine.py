"""What this process may use of the machine it runs on.

The processor count is the process's CPU affinity (a Slurm job, a container or ``taskset`` gives
it fewer processors than the host has), else ``os.cpu_count()``. Memory: :mod:`cubebake.memory`.
"""

from __future__ import annotations

import os


def cores() -> int:
    """The processors this process may run on (at least 1)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):  # no affinity on this platform
        return os.cpu_count() or 1
