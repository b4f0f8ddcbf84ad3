"""The timing helper the benchmark scripts share: medians, since these machines are noisy.
Importing it also limits BLAS to one thread, as every entry point does."""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from blendatten_core.threads import single_blas_thread

single_blas_thread()


def timed(function, repeat: int) -> float:
    """Median seconds of ``repeat`` calls of ``function()``."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)
