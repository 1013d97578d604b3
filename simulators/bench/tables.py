"""Benchmark tables as Markdown: what a command prints is what docs/benchmarks.md records."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np


def markdown(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def mm(value: float) -> str:
    return f"{value:.2f}"


def latency(seconds: list[float]) -> dict[str, float]:
    """Samples, median and 95th percentile of a list of durations, in ms."""
    ms = np.array(seconds) * 1000.0
    return {
        "samples": len(seconds),
        "median_ms": round(float(np.median(ms)), 3),
        "p95_ms": round(float(np.percentile(ms, 95)), 3),
    }


def timed(action: Callable[[], object], samples: int) -> dict[str, float]:
    """`latency` of `samples` calls of `action`, one after the other."""
    seconds = []
    for _ in range(samples):
        start = time.perf_counter()
        action()
        seconds.append(time.perf_counter() - start)
    return latency(seconds)
