"""Timing helpers shared by the benchmark scripts (imported from beside them)."""

from __future__ import annotations

import statistics
import time


def median_time(call, repeats: int, number: int) -> float:
    """Median over ``repeats`` batches of the mean time of one call [s]."""
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(number):
            call()
        samples.append((time.perf_counter() - start) / number)
    return statistics.median(samples)
