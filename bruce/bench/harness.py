"""Timing helpers for benchmarks: warm up, time many calls, report percentiles in microseconds."""

from __future__ import annotations

import os
import platform
import time
from importlib import metadata
from typing import Callable

import numpy as np


def percentiles_us(samples_ns: np.ndarray) -> dict[str, float | int]:
    """``{"p50_us", "p99_us", "n"}`` of durations given in nanoseconds."""
    s = np.asarray(samples_ns, dtype=float) / 1e3
    return {"p50_us": float(np.percentile(s, 50)), "p99_us": float(np.percentile(s, 99)), "n": int(s.size)}


def time_case(fn: Callable[[], object], n: int = 10000, warmup: int = 200,
              setup: Callable[[int], object] | None = None) -> dict[str, float | int]:
    """Call ``fn`` ``warmup`` times, then ``n`` times individually timed with ``perf_counter_ns``.

    ``setup(i)``, if given, runs before call i outside the timed region (e.g. to change the input state).
    """
    for i in range(warmup):
        if setup is not None:
            setup(i)
        fn()
    out = np.empty(n, dtype=np.int64)
    pc = time.perf_counter_ns
    for i in range(n):
        if setup is not None:
            setup(i)
        t0 = pc()
        fn()
        out[i] = pc() - t0
    return percentiles_us(out)


def time_pair(fn: Callable[[], object], base: Callable[[], object], n: int = 10000, warmup: int = 200,
              setup: Callable[[int], object] | None = None) -> tuple[dict[str, float | int], dict[str, float | int],
                                                                  dict[str, float]]:
    """Time ``fn`` and its baseline ``base`` side by side: call i runs ``setup(i)`` then ``fn`` (timed), then
    ``setup(i)`` again and ``base`` (timed), so both see the same inputs and the same machine load (on a shared
    machine two separate runs can differ by more than the effect measured). Returns ``(fn_stats, base_stats,
    ratio)`` with ``ratio = {"p50": fn_p50 / base_p50, "p99": fn_p99 / base_p99}`` (the thread CPU clock is
    used as well: ``cpu_p50_us``/``cpu_p99_us`` in each, robust to preemption)."""
    for i in range(warmup):
        if setup is not None:
            setup(i)
        fn()
        if setup is not None:
            setup(i)
        base()
    a = np.empty(n, dtype=np.int64)
    b = np.empty(n, dtype=np.int64)
    ac = np.empty(n, dtype=np.int64)
    bc = np.empty(n, dtype=np.int64)
    pc, tt = time.perf_counter_ns, time.thread_time_ns
    for i in range(n):
        if setup is not None:
            setup(i)
        c0 = tt()
        t0 = pc()
        fn()
        t1 = pc()
        c1 = tt()
        a[i], ac[i] = t1 - t0, c1 - c0
        if setup is not None:
            setup(i)
        c0 = tt()
        t0 = pc()
        base()
        t1 = pc()
        c1 = tt()
        b[i], bc[i] = t1 - t0, c1 - c0
    ra, rb = percentiles_us(a), percentiles_us(b)
    for r, c in ((ra, ac), (rb, bc)):
        r["cpu_p50_us"] = float(np.percentile(c, 50) / 1e3)
        r["cpu_p99_us"] = float(np.percentile(c, 99) / 1e3)
    ratio = {k: (ra[f"{k}_us"] / rb[f"{k}_us"] if rb[f"{k}_us"] > 0 else None)   # None: below clock resolution
             for k in ("p50", "p99", "cpu_p50", "cpu_p99")}
    return ra, rb, ratio


def machine_info() -> dict[str, object]:
    """CPU count, Python version and versions of the packages that matter for speed."""
    pkgs = {}
    for name in ("numpy", "numba", "osqp", "pin", "mujoco", "posix_ipc", "scipy"):
        try:
            pkgs[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    return {"cpu_count": os.cpu_count(), "machine": platform.machine(), "python": platform.python_version(),
            "packages": pkgs}
