"""The walking stack in real time beside CPU hogs: every loop's overrun fraction, period and work p99, policy.

``bruce bench realtime --duration 30 --hogs 2 --json``: the stack of processes (``bruce sim --runner realtime``,
the scheduling of ``config/runtime.toml``) walks at ``--vx`` for ``--duration`` simulated seconds while this
benchmark runs ``--hogs`` CPU-bound busy processes at normal priority (started when the stack's clock starts).
Per loop: ``overrun_fraction`` (late ticks by the overrun rule: period > late_factor x nominal or work > nominal),
``period_p99_us``, ``period_max_us``, ``work_p99_us``, ``longest_late_run``, ``policy``, ``nominal_period_us``,
and as the baseline measured in the same run, ``work_inline_p99_us``: the same component's step timed in one
process on an idle stack before the hogs start (a ratio to it is what compares across machines: this machine is
shared with other work, and its absolute figures move with that load).

``host`` (``machine`` is the harness's: versions): what the stack cannot control, measured over the run: CPUs, load
average before/after, whether it runs in a virtual machine, the **steal time** per CPU (``/proc/stat``: time the
hypervisor ran something else while this CPU wanted to run; no SCHED_FIFO priority reaches below the guest kernel,
so a 20 ms steal is a 20 ms stall of every loop on that CPU), and the SCHED_FIFO/RR programs outside the stack that
ran beside it (another real-time stack on the same CPUs preempts this one), and the longest garbage collection of
the supervisor (this process, above every loop).

The soak's figures per loop: ``period_max_us``, the worst period; ``longest_late_run``, the longest run of
consecutive late ticks; ``longest_missed_run``, the longest run of consecutive missed deadlines (a stall of n
periods misses n - 1 deadlines within one tick).
"""

from __future__ import annotations

import argparse
import gc
import os
import subprocess
import sys
import time
from typing import Any, Mapping

import numpy as np

from bruce.bench.harness import percentiles_us
from bruce.errors import UserError

_HOG = "while True:\n    pass\n"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=float, default=30.0, help="simulated (= wall) seconds of walking (default 30)")
    p.add_argument("--hogs", type=int, default=2, help="CPU-bound busy processes at normal priority (default 2)")
    p.add_argument("--vx", type=float, default=0.3, help="walking velocity [m/s] (default 0.3)")
    p.add_argument("--policy", choices=("fifo", "other"), default=None,
                   help="override config/runtime.toml's scheduling policy (other: the normal scheduler, to compare)")
    p.add_argument("--baseline-s", type=float, default=2.0,
                   help="simulated seconds of the inline baseline (per-component work, idle machine; default 2)")
    p.add_argument("--wbc-rate", type=int, default=None, metavar="HZ",
                   help="the low level's rate, one of config/runtime.toml [rates] wbc_hz (default: the estimation's "
                   "rate); the simulated driver ticks at it, estimation and the high level keep theirs")


class _Timed:
    """A component whose every step is timed (the inline baseline)."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.name, self.inputs, self.outputs = inner.name, inner.inputs, inner.outputs
        self.every = inner.every        # the inline schedule of --wbc-rate (bruce.threads.stack.apply_rates)
        self.ns: list[int] = []

    def step(self, tick: int, t: float, inputs: Mapping[str, Any]):
        t0 = time.perf_counter_ns()
        out = self.inner.step(tick, t, inputs)
        self.ns.append(time.perf_counter_ns() - t0)
        return out


def _baseline(robot, vx: float, seconds: float, rates) -> dict[str, dict]:
    """Per-component step time [us] in one process (inline runner), walking, nothing else of ours running, at the
    stack's ``rates`` (:class:`bruce.threads.stack.Rates`)."""
    from bruce.sim.scenario import scenario, with_overrides
    from bruce.threads.inline import run_inline
    from bruce.threads.sim_driver import SimDriverComponent
    from bruce.threads.stack import PIPELINE, driver_settings, make_component

    settings = driver_settings(rates)
    sc = with_overrides(scenario("walk"), duration=seconds, vx=vx)
    drv = SimDriverComponent(robot, settings, sc)
    comps = [_Timed(make_component(n, robot, rates=rates)) for n in PIPELINE]
    n = int(round(seconds / settings.control_dt))
    t0 = time.perf_counter_ns()
    run_inline(drv, comps, n)
    total = time.perf_counter_ns() - t0
    out = {c.name: percentiles_us(np.asarray(c.ns[n // 4:])) for c in comps}   # after the first steps' warm-up
    per_tick = total / n - sum(np.sum(c.ns) for c in comps) / n
    out["driver"] = {"mean_us": float(per_tick / 1e3), "n": n}
    return out


def _steal_ms() -> list[float]:
    """Steal time per CPU since boot [ms] (``/proc/stat`` cpuN field 8, in USER_HZ ticks)."""
    hz = os.sysconf("SC_CLK_TCK")
    out = []
    with open("/proc/stat") as fh:
        for line in fh:
            f = line.split()
            if f[0].startswith("cpu") and f[0] != "cpu" and len(f) > 8:
                out.append(int(f[8]) * 1e3 / hz)
    return out


def _foreign_realtime(exclude: set[int]) -> list[str]:
    """User-space SCHED_FIFO/RR processes now running that are not ``exclude`` (this benchmark and its stack)."""
    found = []
    for d in os.listdir("/proc"):
        if not d.isdigit() or int(d) in exclude:
            continue
        try:
            with open(f"/proc/{d}/stat") as fh:
                st = fh.read()
            with open(f"/proc/{d}/cmdline", "rb") as fh:
                cmd = fh.read().replace(b"\0", b" ").decode(errors="replace").strip()
        except OSError:
            continue
        fields = st[st.rindex(")") + 2:].split()
        # fields from 3 (state) on: policy is field 41, ppid field 4; kernel threads have no command line
        if cmd and int(fields[41 - 3]) in (1, 2) and int(fields[4 - 3]) not in exclude:
            found.append(f"{d} {cmd[:80]}")
    return found


def _ours() -> set[int]:
    """This process and every process below it."""
    kids: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as fh:
                    st = fh.read()
            except OSError:
                continue
            kids.setdefault(int(st[st.rindex(")") + 2:].split()[1]), []).append(int(d))
    out, todo = set(), [os.getpid()]
    while todo:
        p = todo.pop()
        out.add(p)
        todo.extend(kids.get(p, []))
    return out


def _in_vm() -> bool:
    try:
        with open("/proc/cpuinfo") as fh:
            return " hypervisor" in fh.read()
    except OSError:
        return False


def run(args: argparse.Namespace) -> dict:
    from bruce.config import load_robot
    from bruce.sim.scenario import scenario, with_overrides
    from bruce.threads.stack import stack_rates
    from bruce.threads.supervisor import StackSpec, Supervisor

    if args.hogs < 0 or not args.duration > 0:
        raise UserError("--hogs must be >= 0 and --duration > 0")
    rates = stack_rates(args.wbc_rate)
    robot = load_robot()
    base = _baseline(robot, args.vx, args.baseline_s, rates)
    # this process becomes the stack's supervisor (SCHED_FIFO 85, both CPUs): the baseline's heap (a MuJoCo run)
    # is frozen out of the collector, and every collection it still makes during the run is timed
    gc.collect()
    gc.freeze()
    gc_ns = {"max": 0, "t0": 0}

    def gc_timer(phase: str, info: dict) -> None:
        if phase == "start":
            gc_ns["t0"] = time.perf_counter_ns()
        else:
            gc_ns["max"] = max(gc_ns["max"], time.perf_counter_ns() - gc_ns["t0"])
    sc = with_overrides(scenario("walk"), duration=args.duration, vx=args.vx)
    hogs: list[subprocess.Popen] = []
    load0 = os.getloadavg()

    seen: dict[str, set[str]] = {"foreign": set()}
    steal0: list[float] = []

    def start_hogs(ns: str) -> None:   # noqa: ARG001 - when every process is ready and the clock starts
        seen["foreign"].update(_foreign_realtime(_ours()))
        steal0[:] = _steal_ms()
        for _ in range(args.hogs):
            hogs.append(subprocess.Popen([sys.executable, "-I", "-c", _HOG], cwd="/"))

    gc.callbacks.append(gc_timer)
    try:
        res = Supervisor.run(StackSpec(f"bench{os.getpid()}", sc, "realtime", "sim", on_running=start_hogs,
                                       policy=args.policy, wbc_rate=args.wbc_rate))
        steal1 = _steal_ms()
        gc.callbacks.remove(gc_timer)
        seen["foreign"].update(_foreign_realtime(_ours()))
    finally:
        for h in hogs:
            h.kill()
            h.wait()
    s = res.summary
    loops = {}
    for name, st in (s["timing"]["processes"] or {}).items():
        if not st:
            loops[name] = None
            continue
        b = base.get(name, {})
        loops[name] = {k: st.get(k) for k in ("overrun_fraction", "period_p50_us", "period_p99_us", "period_max_us",
                                              "work_p50_us", "work_p99_us", "work_max_us", "longest_late_run",
                                              "longest_missed_run", "overruns", "ticks", "policy", "priority",
                                              "nominal_period_us")}
        loops[name]["cpus"] = (st.get("hygiene") or {}).get("cpus")
        loops[name]["refused"] = (st.get("hygiene") or {}).get("refused")
        loops[name]["work_inline_p99_us"] = b.get("p99_us", b.get("mean_us"))
        nom = st.get("nominal_period_us") or 0
        loops[name]["period_p99_over_nominal"] = (st["period_p99_us"] / nom) if nom and st.get("period_p99_us") \
            else None
    return {"fell": s["fell"], "t_fell": s["t_fell"], "faults": s.get("faults", []), "loops": loops,
            "hogs": args.hogs, "vx": args.vx, "duration_s": s["duration_s"], "distance_m": s["distance_m"],
            "wbc_rate_hz": rates.wbc_hz or rates.state_hz, "state_rate_hz": rates.state_hz,
            "realtime_factor": s["timing"]["realtime_factor"], "load_average_before": list(load0),
            "load_average_after": list(os.getloadavg()),
            "host": {"cpus": os.cpu_count(), "virtual_machine": _in_vm(), "load_average_before": list(load0),
                        "load_average_after": list(os.getloadavg()),
                        "steal_ms_per_cpu": [b - a for a, b in zip(steal0, steal1)] if steal0 else None,
                        "other_realtime_processes": sorted(seen["foreign"]),
                        "supervisor_gc_max_ms": gc_ns["max"] / 1e6},
            "note": "measured on a machine shared with other work: absolute figures move with its load"}
