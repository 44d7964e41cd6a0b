"""Small helpers shared by the benchmark scripts."""

from __future__ import annotations

import argparse
import resource
import statistics
import time
from collections.abc import Callable
from typing import Any


def parse_quick() -> bool:
    p = argparse.ArgumentParser()
    p.add_argument("--quick", action="store_true")
    return bool(p.parse_args().quick)


def median_time(fn: Callable[[], Any], repeats: int = 5) -> float:
    """Median wall time of ``fn()`` over ``repeats`` calls (s)."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far (MiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def report(name: str, value: float, unit: str, target: str, ok: bool) -> bool:
    print(f"{name:<48s} {value:12.4g} {unit:<8s} target {target:<14s} {'ok' if ok else 'MISSED'}")
    return ok
