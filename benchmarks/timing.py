"""Timing helpers the benchmarks share (not a benchmark itself: `run.py` runs the `bench_*.py` files only)."""

from __future__ import annotations

import time

import numpy as np


def latency_ms(fn, calls: int, warmup: int = 20) -> tuple[float, float]:
    """(median, 90th percentile) milliseconds of ``fn()`` over `calls` calls, after `warmup` untimed ones."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times) * 1e3), float(np.quantile(times, 0.9) * 1e3)
