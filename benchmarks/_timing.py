"""Side-by-side timing used by the benchmarks: interleaved windows, a new order each window, medians."""

from __future__ import annotations

import random
import statistics
import time
from collections.abc import Callable


def time_rate(fn: Callable[[], object], n: int) -> float:
    """Calls of ``fn`` per second over ``n`` calls."""
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return n / (time.perf_counter() - t0)


def interleaved_rates(
    variants: dict[str, Callable[[], object]], n: int, windows: int, warmup: int = 3
) -> dict[str, float]:
    """Median calls/s of each variant over ``windows`` windows of ``n`` calls.

    These machines are noisy and favour whoever runs first in a window, so
    every window runs the variants in a new random order.
    """
    for fn in variants.values():
        for _ in range(warmup):
            fn()
    rates: dict[str, list[float]] = {k: [] for k in variants}
    order = list(variants)
    for w in range(windows):
        random.Random(w).shuffle(order)
        for name in order:
            rates[name].append(time_rate(variants[name], n))
    return {k: statistics.median(v) for k, v in rates.items()}
