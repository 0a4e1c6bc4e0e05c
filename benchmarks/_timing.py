"""The best-of-N timer the benchmarks share (not a benchmark itself: run.py runs bench_*.py)."""

from __future__ import annotations

import time
from typing import Any, Callable


def best(fn: Callable[[], Any], repeat: int = 5, *, clock: Callable[[], float] = time.perf_counter
         ) -> tuple[float, Any]:
    """Shortest time [s] of ``repeat`` calls of ``fn`` on ``clock``, and the last call's return value.

    ``clock=time.process_time`` measures CPU time, which a loaded, shared machine
    disturbs less than wall time.
    """
    ts, out = [], None
    for _ in range(repeat):
        t = clock()
        out = fn()
        ts.append(clock() - t)
    return min(ts), out
