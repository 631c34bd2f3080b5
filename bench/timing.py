"""Timing helpers shared by the bench scripts: paired, interleaved rounds on a shared, noisy machine."""

from __future__ import annotations

import json
import statistics
import time


def emit(obj: dict) -> None:
    """Print one JSON line (flushed; ``Infinity`` for a never-reached target, never ``null``)."""
    print(json.dumps(obj), flush=True)


def timed(fn, repeat: int) -> float:
    """Wall time of the fastest of ``repeat`` consecutive calls of ``fn()``, ms."""
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return 1e3 * best


def paired(variants: dict, rounds: int, repeat: int) -> tuple[dict, list]:
    """Median ms of each variant (name -> callable) over paired rounds in rotating order, and the per-round
    times (ms, each the fastest of ``repeat`` calls). Every variant runs once first as a warm-up."""
    names = list(variants)
    for f in variants.values():  # warm-up (workers, caches)
        f()
    per_round = []
    for r in range(rounds):
        order = names[r % len(names):] + names[: r % len(names)]
        per_round.append({n: timed(variants[n], repeat) for n in order})
    return {n: statistics.median(t[n] for t in per_round) for n in names}, per_round
