"""Timing: median and spread of repeated calls, ratios of medians, the run's deadline."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np


def stats(samples: list[float]) -> dict[str, Any]:
    """Median, quartiles, min and max of per-call times in seconds."""
    a = np.asarray(samples, dtype=float)
    q1, med, q3 = np.percentile(a, [25, 50, 75])
    return {"median_s": float(med), "q1_s": float(q1), "q3_s": float(q3), "min_s": float(a.min()),
            "max_s": float(a.max()), "repeats": len(a)}


def measure(fn: Callable[[], Any], *, repeats: int | None = None, budget_s: float = 0.3,
            min_repeats: int = 5, max_repeats: int = 51, min_sample_s: float = 2e-3,
            warmup: bool = True) -> tuple[dict[str, Any], Any]:
    """Time ``fn()``: median and spread over repeats, each sample of enough calls to last
    ``min_sample_s``.

    Parameters
    ----------
    fn : callable
        The measured work, no arguments.
    repeats : int, optional
        Fixed number of samples; otherwise as many as fit ``budget_s`` within
        ``[min_repeats, max_repeats]``.
    warmup : bool
        Make one untimed call first (recorded as ``first_call_s``). Turn off for work that
        is expensive and has no one-time cost to exclude.

    Returns
    -------
    stats : dict
        :func:`stats` of the per-call times, plus ``calls_per_sample`` and ``first_call_s``.
    value : object
        What the last call returned.
    """
    first = None
    if warmup:
        t0 = time.perf_counter()
        value = fn()
        first = time.perf_counter() - t0
    t0 = time.perf_counter()
    value = fn()
    single = time.perf_counter() - t0
    number = max(1, math.ceil(min_sample_s / max(single, 1e-9))) if repeats is None else 1
    if repeats is None:
        repeats = int(np.clip(budget_s / max(single * number, 1e-9), min_repeats, max_repeats))
    samples = [single] if number == 1 else []
    while len(samples) < repeats:
        t0 = time.perf_counter()
        for _ in range(number):
            value = fn()
        samples.append((time.perf_counter() - t0) / number)
    out = stats(samples)
    out.update(calls_per_sample=number, first_call_s=first)
    return out, value


def timed_runs(fn: Callable[[], Any], runs: int, repeat_below_s: float) -> tuple[dict[str, Any], Any]:
    """Run once; repeat up to ``runs`` times in all if the first run took less than
    ``repeat_below_s`` (for work too long to repeat many times, such as whole simulations)."""
    t0 = time.perf_counter()
    value = fn()
    samples = [time.perf_counter() - t0]
    if samples[0] < repeat_below_s:
        for _ in range(runs - 1):
            t0 = time.perf_counter()
            value = fn()
            samples.append(time.perf_counter() - t0)
    st = stats(samples)
    st["first_s"] = samples[0]
    return st, value


def ratio(a: dict[str, Any] | None, b: dict[str, Any] | None) -> float | None:
    """``median(a) / median(b)``, None if either is missing."""
    if not a or not b or "median_s" not in a or "median_s" not in b:
        return None
    return float(a["median_s"] / b["median_s"])


class Deadline:
    """Wall-clock budget of the whole run; the simulation cases check it before starting."""

    def __init__(self, seconds: float) -> None:
        self.end = time.perf_counter() + seconds

    def remaining(self) -> float:
        """Seconds left until the deadline (negative once it has passed)."""
        return self.end - time.perf_counter()
