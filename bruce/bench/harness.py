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
