"""Blackboard: write/read of 256 B, 8 KB and 64 KB records, writer->blocked-reader latency, bare-memcpy baselines.

Cases (each {p50_us, p99_us, n}):
  write_<size>, read_<size>      Segment.write(record) / Segment.read() in one process
  latency_8k                     writer stamps monotonic_ns, a reader in another process blocked in wait_newer
                                 wakes and reads; latency = reader's monotonic_ns after the read - stamp
  latency_8k_3readers            same with three reader processes waiting on the same segment (all samples)
  baseline_write_8k / _read_8k   numpy copy into / out of a multiprocessing.shared_memory block (no seqlock)
  roundtrip_8k                   lockstep-style ping-pong: this process writes `ping`, another process blocked in
                                 wait_newer answers on `pong`, this process blocks until the answer (two wake-ups)
  baseline_latency_sem_8k        the same wake-up through a POSIX named semaphore (posix_ipc) instead of the futex
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import time
from typing import Any

import numpy as np

from bruce.bench.harness import percentiles_us, time_case
from bruce.shm import Segment
from bruce.shm.backend import backend_name

SIZES = {"256": 256, "8k": 8192, "64k": 65536}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--n", type=int, default=20000, help="timed calls per read/write case (default 20000)")
    p.add_argument("--n-latency", type=int, default=2000, help="wake-ups per latency case (default 2000)")
    p.add_argument("--period-ms", type=float, default=1.0, help="writer period in the latency cases (default 1)")


def _dtype(nbytes: int) -> np.dtype:
    return np.dtype([("counter", "i8"), ("data", "f8", ((nbytes - 8) // 8,))])


def _namespace() -> str:
    return f"bench{os.getpid()}"


def _rw_cases(n: int) -> dict[str, Any]:
    out: dict[str, Any] = {}
    ns = _namespace()
    for label, nbytes in SIZES.items():
        dt = _dtype(nbytes)
        w = Segment.create(f"rw{label}", dt, namespace=ns)
        r = Segment.attach(f"rw{label}", dt, namespace=ns)
        try:
            rec = np.zeros((), dt)
            rec["data"] = 1.0
            out[f"write_{label}"] = time_case(lambda: w.write(rec), n=n, warmup=500)
            out[f"read_{label}"] = time_case(r.read, n=n, warmup=500)
        finally:
            r.close()
            w.close(unlink=True)
    return out


def _baseline_cases(n: int) -> dict[str, Any]:
    from multiprocessing import shared_memory

    shm = shared_memory.SharedMemory(create=True, size=8192)
    try:
        view = np.ndarray((8192,), np.uint8, buffer=shm.buf)
        src = np.ones(8192, np.uint8)
        res = {"baseline_write_8k": time_case(lambda: np.copyto(view, src), n=n, warmup=500),
               "baseline_read_8k": time_case(view.copy, n=n, warmup=500)}
        del view
    finally:
        shm.close()
        shm.unlink()
    return res


def _futex_reader(ns: str, name: str, n: int, ready: Any, q: Any) -> None:
    r = Segment.attach(name, _dtype(8192), namespace=ns, timeout=5.0)
    lat = np.empty(n, np.int64)
    ready.set()
    seq = r.seq()
    i = 0
    while i < n:
        rec, seq, t = r.wait_newer(seq, timeout=5.0)
        if rec["counter"] < 0:  # the writer's stop record
            break
        lat[i] = time.monotonic_ns() - t
        i += 1
    r.close()
    q.put(lat[:i])


def _ponger(ns: str, n: int, ready: Any) -> None:
    dt = _dtype(8192)
    ping = Segment.attach("ping", dt, namespace=ns, timeout=5.0)
    pong = Segment.create("pong", dt, namespace=ns)
    ready.set()
    seq = 0
    for _ in range(n):
        rec, seq, _t = ping.wait_newer(seq, timeout=5.0)
        pong.write(rec)
    ping.close()
    pong.close(unlink=False)


def _roundtrip_case(n: int) -> dict[str, Any]:
    ctx = mp.get_context("spawn")
    ns, dt, warm = _namespace(), _dtype(8192), 100
    ping = Segment.create("ping", dt, namespace=ns)
    ready = ctx.Event()
    p = ctx.Process(target=_ponger, args=(ns, n + warm, ready))
    out = np.empty(n + warm, np.int64)
    pong = None
    try:
        p.start()
        ready.wait(30)
        pong = Segment.attach("pong", dt, namespace=ns, timeout=5.0)
        rec = np.zeros((), dt)
        seq = pong.seq()
        for i in range(n + warm):
            rec["counter"] = i
            t0 = time.perf_counter_ns()
            ping.write(rec)
            _r, seq, _t = pong.wait_newer(seq, timeout=5.0)
            out[i] = time.perf_counter_ns() - t0
        p.join(10)
    finally:
        if p.is_alive():
            p.terminate()
        if pong is not None:
            pong.close()
        from bruce.shm.admin import remove

        remove(ns, "pong")
        ping.close(unlink=True)
    return percentiles_us(out[warm:])


def _sem_reader(sem_name: str, shm_name: str, n: int, ready: Any, q: Any) -> None:
    import mmap

    import posix_ipc

    sem = posix_ipc.Semaphore(sem_name)
    shm = posix_ipc.SharedMemory(shm_name)
    mm = mmap.mmap(shm.fd, 8192)
    shm.close_fd()
    arr = np.ndarray((1024,), np.int64, buffer=mm)
    lat = np.empty(n, np.int64)
    ready.set()
    for i in range(n):
        sem.acquire(5.0)
        rec = arr.copy()
        lat[i] = time.monotonic_ns() - int(rec[0])
    del arr
    mm.close()
    q.put(lat)


def _latency_samples(n: int, period_s: float, readers: int) -> tuple[np.ndarray, int]:
    ctx = mp.get_context("spawn")
    ns, name = _namespace(), f"lat{readers}"
    dt = _dtype(8192)
    w = Segment.create(name, dt, namespace=ns)
    q = ctx.Queue()
    warm = 50
    evs = [ctx.Event() for _ in range(readers)]
    procs = [ctx.Process(target=_futex_reader, args=(ns, name, n + warm, e, q)) for e in evs]
    try:
        for p in procs:
            p.start()
        for e in evs:
            e.wait(30)
        time.sleep(0.2)
        rec = np.zeros((), dt)
        for i in range(n + warm):
            rec["counter"] = i
            w.write(rec)
            time.sleep(period_s)
        rec["counter"] = -1
        w.write(rec)
        lats = [q.get(timeout=30)[warm:] for _ in procs]
        for p in procs:
            p.join(10)
    finally:
        for p in procs:
            if p.is_alive():
                p.terminate()
        w.close(unlink=True)
    all_lat = np.concatenate(lats)
    return all_lat, int(readers * n - all_lat.size)  # missed: records a reader did not see (not waiting yet)


def _sem_samples(n: int, period_s: float) -> np.ndarray:
    import mmap

    import posix_ipc

    ctx = mp.get_context("spawn")
    sem_name, shm_name = f"/bruce-bench-sem-{os.getpid()}", f"/bruce-bench-semshm-{os.getpid()}"
    sem = posix_ipc.Semaphore(sem_name, posix_ipc.O_CREX, mode=0o600, initial_value=0)
    shm = posix_ipc.SharedMemory(shm_name, posix_ipc.O_CREX, mode=0o600, size=8192)
    mm = mmap.mmap(shm.fd, 8192)
    shm.close_fd()
    arr = np.ndarray((1024,), np.int64, buffer=mm)
    q, ready, warm = ctx.Queue(), ctx.Event(), 50
    p = ctx.Process(target=_sem_reader, args=(sem_name, shm_name, n + warm, ready, q))
    try:
        p.start()
        ready.wait(30)
        time.sleep(0.2)
        src = np.zeros(1024, np.int64)
        for _ in range(n + warm):
            src[0] = time.monotonic_ns()
            arr[:] = src
            sem.release()
            time.sleep(period_s)
        lat = q.get(timeout=30)[warm:]
        p.join(10)
    finally:
        if p.is_alive():
            p.terminate()
        del arr
        mm.close()
        sem.unlink()
        posix_ipc.unlink_shared_memory(shm_name)
    return lat


def _latency_cases(n: int, period_s: float, rounds: int = 4) -> dict[str, Any]:
    """The three wake-up cases, interleaved in ``rounds`` chunks so that they see the same machine load."""
    lat1: list[np.ndarray] = []
    lat3: list[np.ndarray] = []
    sem: list[np.ndarray] = []
    missed1 = missed3 = 0
    m = max(n // rounds, 1)
    for _ in range(rounds):
        a, k = _latency_samples(m, period_s, 1)
        lat1.append(a)
        missed1 += k
        sem.append(_sem_samples(m, period_s))
        a, k = _latency_samples(m, period_s, 3)
        lat3.append(a)
        missed3 += k
    out: dict[str, Any] = {"latency_8k": {**percentiles_us(np.concatenate(lat1)), "missed": missed1},
                           "latency_8k_3readers": {**percentiles_us(np.concatenate(lat3)), "missed": missed3},
                           "baseline_latency_sem_8k": percentiles_us(np.concatenate(sem))}
    return out


def run(args: argparse.Namespace) -> dict[str, Any]:
    n = getattr(args, "n", 20000)
    nl = getattr(args, "n_latency", 2000)
    period = getattr(args, "period_ms", 1.0) / 1e3
    out: dict[str, Any] = {}
    out.update(_rw_cases(n))
    out.update(_baseline_cases(n))
    out.update(_latency_cases(nl, period))
    out["roundtrip_8k"] = _roundtrip_case(nl)
    out["load_avg_1min"] = os.getloadavg()[0]  # other work on the machine dominates the wake-up tails
    out["backend"] = backend_name()
    return out
