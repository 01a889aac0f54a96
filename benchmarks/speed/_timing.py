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


def interleaved_samples(
    variants: dict[str, Callable[[], object]], n: int, windows: int, warmup: int = 3
) -> dict[str, list[float]]:
    """Calls/s of each variant in each of ``windows`` windows of ``n`` calls.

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
    return rates


def interleaved_rates(
    variants: dict[str, Callable[[], object]], n: int, windows: int, warmup: int = 3
) -> dict[str, float]:
    """Median calls/s of each variant over ``windows`` windows of ``n`` calls (:func:`interleaved_samples`)."""
    return {k: statistics.median(v) for k, v in interleaved_samples(variants, n, windows, warmup).items()}


def window_ratios(samples: dict[str, list[float]], baseline: str) -> dict[str, float]:
    """Median over windows of each variant's rate over the baseline's in the same window.

    Noise on these machines comes in bursts of seconds: a ratio within one
    window compares runs made under the same conditions, so it varies less
    between runs than the ratio of the two medians.
    """
    base = samples[baseline]
    return {k: statistics.median(r / b for r, b in zip(v, base)) for k, v in samples.items()}
