"""One place for threads: the BLAS thread setting, called by every entry point (the command, the
posing tool, the benchmarks, the tests), and the cores a process may use.

OpenBLAS worker threads spin after each small product and starve other threads on small
machines: the software rasteriser's among them (measured: 60-70 ms a frame instead of 16 on 2
cores).  The core's per-frame products are too small to gain from threads.  threadpoolctl sets
this at run time, whenever numpy was imported, so no entry point has to set an environment
variable before its first import.
"""

from __future__ import annotations

import os


def single_blas_thread() -> None:
    """Limit the BLAS libraries numpy and scipy loaded to one thread, for this process."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1, user_api="blas")


def usable_cores() -> int:
    """The cores this process may run on (its affinity where the system says, which a container
    or ``taskset`` may limit below the machine's count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not on every system
        return os.cpu_count() or 1
