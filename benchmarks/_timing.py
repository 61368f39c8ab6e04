"""Timing helpers shared by the benchmark scripts (not a test)."""

from __future__ import annotations

import time

__all__ = ["best_of", "best_of_with_result"]


def best_of_with_result(fn, repeat: int = 5):
    """``(seconds, result)``: the fastest of ``repeat`` calls of ``fn()`` and the last call's result."""
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def best_of(fn, repeat: int = 5) -> float:
    """Seconds: the fastest of ``repeat`` calls of ``fn()``."""
    return best_of_with_result(fn, repeat)[0]
