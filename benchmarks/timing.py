"""The timing helper the benchmark scripts share: medians, since these machines are noisy."""

from __future__ import annotations

import statistics
import time


def timed(function, repeat: int) -> float:
    """Median seconds of ``repeat`` calls of ``function()``."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)
