"""The one process loop of the stack: clock strategies, per-tick loop health, the supervisor's gate, fault injection.

Every process of every stack (the control components, the MuJoCo and HIL drivers, the hardware driver, the gain
monitor) runs its component through these pieces:

- a **clock** decides when tick k starts: :class:`LockstepClock` waits (futex, no polling) for the trigger input of
  tick k; :class:`RealtimeClock` sleeps to the absolute deadline ``t0 + k * period`` (never drifting; after an
  overrun of more than one period it re-anchors instead of bursting to catch up);
- :class:`LoopHealth` times every tick (period start to start, work from the start of the step to the end of the
  publication), keeps bounded statistics (histograms: no growth in the loop), applies the overrun rule
  (:mod:`bruce.threads.overrun`) and publishes the figures every tick in the process's ``loop_<name>`` segment,
  which the supervisor watches;
- :class:`Gate` applies the supervisor's verdict to the inputs: after an overrun of the torque path the driver's
  command becomes damping, after any other overrun ``user.walk`` becomes 0. The fall rule runs in the driver's
  gate on the estimated state of the same tick, so a fall damps at the same tick in every runner (inline,
  lockstep, real time stay identical);
- ``--slow T:MS`` (:class:`SlowInjection`) adds MS milliseconds of busy work to every tick from stack time T.
"""

from __future__ import annotations

import os
import time
from typing import Callable

import numpy as np

from bruce.config import RobotConfig, RuntimeConfig, load_runtime
from bruce.model.stand import stand_com_height
from bruce.enums import ProcState
from bruce.shm import Segment
from bruce.shm.errors import SegmentNotFound, ShmError, segment_fault_text
from bruce.shm.estop import EstopMonitor
from bruce.shm.schemas import SCHEMAS, Field, Schema
from bruce.threads.overrun import Action, FallRule, FaultKind, OverrunRule, safe_action

LOOP = Schema("loop", 1, "any process", "One process loop's timing, written every tick (bruce.threads.loop).", (
    Field("tick", "i8", doc="last tick stepped"),
    Field("t_ns", "i8", unit="ns", doc="stack time of that tick (simulated time in sim, monotonic on the robot)"),
    Field("period_us", "f4", unit="us", doc="last period, start to start"),
    Field("work_us", "f4", unit="us", doc="last work time, step and publication"),
    Field("nominal_period_us", "f4", unit="us", doc="1 / rate"),
    Field("ticks", "i8", doc="ticks since start"),
    Field("late", "i8", doc="late ticks since start (overrun rule's definition)"),
    Field("late_in_window", "i4", doc="late ticks among the last window"),
    Field("longest_late_run", "i4", doc="longest run of consecutive late ticks"),
    Field("period_max_us", "f4", unit="us", doc="worst period since start"),
    Field("period_p50_us", "f4", unit="us", doc="median period since start (updated about once a second)"),
    Field("period_p99_us", "f4", unit="us", doc="99th percentile period since start (about once a second)"),
    Field("work_p99_us", "f4", unit="us", doc="99th percentile work time since start (about once a second)"),
    Field("fifo", "u1", doc="1 if the loop runs under SCHED_FIFO"),
    Field("priority", "u1", doc="its SCHED_FIFO priority (0: normal scheduler)"),
    Field("fault", "u1", doc="FaultKind raised by this loop (0 none, 3 overrun, 4 fell)"),
    Field("fault_t_ns", "i8", unit="ns", doc="stack time the fault was raised"),
    Field("fault_text", "S48", doc="the fault, one line"),
))
"""Segment ``loop_<process>``: written by that process, read by the supervisor and ``bruce shm ls``."""

VERIFY_EVERY_NS = 500_000_000
"""Stack time [ns] between two checks of a loop's segments (:meth:`LoopHealth.watch`): an fstat and a stat per
segment, so not every tick; on the loop's own clock, so at the same ticks in every lockstep run (#19)."""

_BIN_US = 10.0          # histogram bin [us]
_N_BINS = 20_000        # up to 200 ms; longer lands in the last bin (the maximum is kept exactly)


def loop_segment_name(process: str) -> str:
    return f"loop_{process}"


class Histogram:
    """Counts of durations in 10 us bins (fixed memory): percentiles over a whole run of any length."""

    def __init__(self) -> None:
        self.counts = np.zeros(_N_BINS, np.int64)
        self.n = 0
        self.max_us = 0.0

    def add(self, us: float) -> None:
        self.counts[min(int(us / _BIN_US), _N_BINS - 1)] += 1
        self.n += 1
        if us > self.max_us:
            self.max_us = us

    def percentile(self, q: float) -> float | None:
        """Upper edge of the bin holding the q-th percentile [us] (None when empty)."""
        if not self.n:
            return None
        k = int(np.searchsorted(np.cumsum(self.counts), q / 100.0 * self.n))
        return min((k + 1) * _BIN_US, self.max_us) if k < _N_BINS - 1 else self.max_us


class LoopHealth:
    """Timing of one loop, the overrun rule, and the ``loop_<name>`` segment (None: statistics only)."""

    def __init__(self, name: str, rate_hz: float, cfg: RuntimeConfig, namespace: str | None,
                 judge: bool = True, fifo: bool = False, priority: int = 0) -> None:
        self.name = name
        self.period_ns = int(round(1e9 / rate_hz))
        self._pct_every = max(1, int(rate_hz))
        self.rule = OverrunRule(self.period_ns, cfg.late_factor, cfg.window, cfg.late_ticks, cfg.stall_ticks)
        self.judge = judge              # lockstep: the simulator is the clock, lateness means nothing
        self.period = Histogram()
        self.work = Histogram()
        self.late_total = 0
        self._run = 0
        self.longest_late_run = 0
        self._missed = 0
        self.longest_missed_run = 0     # deadlines missed in a row: a stall of n periods is n - 1 of them
        self._last_start: int | None = None
        self.fault = FaultKind.NONE
        self.fault_t_ns = 0
        self.fault_text = ""
        self.rec = LOOP.zeros()
        self.rec["nominal_period_us"] = self.period_ns / 1e3
        self.rec["fifo"], self.rec["priority"] = int(fifo), priority
        self.seg = Segment.create(loop_segment_name(name), LOOP, namespace=namespace) if namespace else None
        if self.seg is not None:
            self.seg.write(self.rec, t_ns=0)
        self._watched: tuple[Segment, ...] = ()
        self._next_verify_ns = 0

    def watch(self, segments) -> None:
        """Check ``segments`` (the loop's inputs and outputs) every :data:`VERIFY_EVERY_NS` of stack time with
        :meth:`Segment.verify`: one replaced, truncated, or whose owner/mode changed raises the SEGMENT fault
        (the supervisor's verdict: damping) instead of being used on (#19)."""
        self._watched = tuple(segments)

    def _verify(self, t_stack_ns: int) -> None:
        self._next_verify_ns = t_stack_ns + VERIFY_EVERY_NS
        for seg in self._watched:
            try:
                seg.verify()
            except ShmError as e:
                self._watched = ()
                self.raise_fault(FaultKind.SEGMENT, t_stack_ns, segment_fault_text(seg.name, e))
                return

    def account(self, t0_ns: int, t1_ns: int, tick: int, t_stack_ns: int) -> None:
        """One tick that started at ``t0_ns`` and ended at ``t1_ns`` (monotonic) for stack tick ``tick``."""
        p = None if self._last_start is None else t0_ns - self._last_start
        self._last_start = t0_ns
        w = t1_ns - t0_ns
        self.work.add(w / 1e3)
        if p is not None:
            self.period.add(p / 1e3)
        late = self.rule.is_late(p, w)
        if self.judge:
            if self.rule.tick(p, w) and self.fault == FaultKind.NONE:
                self.raise_fault(FaultKind.OVERRUN, t_stack_ns,
                                 f"overrun: {self.rule.n_late} of {self.rule.window} ticks late")
        if late:
            self.late_total += 1
            self._run += 1
            self.longest_late_run = max(self.longest_late_run, self._run)
            self._missed += max(1, (p or 0) // self.period_ns - 1)
            self.longest_missed_run = max(self.longest_missed_run, self._missed)
        else:
            self._run = 0
            self._missed = 0
        r = self.rec
        r["tick"], r["t_ns"] = tick, t_stack_ns
        r["period_us"] = 0.0 if p is None else p / 1e3
        r["work_us"] = w / 1e3
        r["ticks"] = self.work.n
        r["late"], r["late_in_window"] = self.late_total, self.rule.n_late
        r["longest_late_run"], r["period_max_us"] = self.longest_late_run, self.period.max_us
        if self.work.n % self._pct_every == 0:      # ~30 us of numpy once a second, never a file in the loop
            r["period_p50_us"] = self.period.percentile(50) or 0.0
            r["period_p99_us"] = self.period.percentile(99) or 0.0
            r["work_p99_us"] = self.work.percentile(99) or 0.0
        if self.seg is not None:
            self.seg.write(r, t_ns=t_stack_ns)
        if self._watched and t_stack_ns >= self._next_verify_ns and self.fault != FaultKind.SEGMENT:
            self._verify(t_stack_ns)

    def raise_fault(self, kind: FaultKind, t_stack_ns: int, text: str) -> None:
        self.fault, self.fault_t_ns, self.fault_text = kind, t_stack_ns, text
        r = self.rec
        r["fault"], r["fault_t_ns"], r["fault_text"] = int(kind), t_stack_ns, text.encode()[:48]
        if self.seg is not None:
            self.seg.write(r, t_ns=t_stack_ns)

    def summary(self) -> dict:
        """Figures of the whole run (the driver's and the benchmark's JSON)."""
        n = max(self.work.n, 1)
        return {"ticks": self.work.n, "nominal_period_us": self.period_ns / 1e3,
                "work_p50_us": self.work.percentile(50), "work_p99_us": self.work.percentile(99),
                "work_max_us": self.work.max_us,
                "period_p50_us": self.period.percentile(50), "period_p99_us": self.period.percentile(99),
                "period_max_us": self.period.max_us, "overruns": self.late_total,
                "overrun_fraction": self.late_total / n, "longest_late_run": self.longest_late_run,
                "longest_missed_run": self.longest_missed_run,
                "policy": "fifo" if int(self.rec["fifo"]) else "other", "priority": int(self.rec["priority"]),
                "fault": self.fault.name.lower() if self.fault else None}

    def close(self) -> None:
        if self.seg is not None:
            self.seg.close(unlink=True)
            self.seg = None


class Gate:
    """The supervisor's verdict applied to a loop's inputs, and (for the driver) the fall rule.

    ``namespace`` None: no supervisor (inline runner): only the fall rule acts."""

    def __init__(self, namespace: str | None, fall: FallRule | None = None,
                 health: LoopHealth | None = None) -> None:
        self.namespace = namespace
        self.fall = fall
        self.health = health
        self.sup: Segment | None = None
        self.action = Action.RUN
        self.fell_t_ns: int | None = None
        # the e-stop latch any local tool sets (bruce shm estop, #19): damps the driver while latched
        self.estop = EstopMonitor(namespace) if namespace is not None else None

    def _verdict(self) -> Action:
        """The stack's action from the supervisor segment (overruns only; falls act locally, see the module)."""
        if self.namespace is None:
            return Action.RUN
        if self.sup is None:
            try:
                self.sup = Segment.attach("supervisor", SCHEMAS["supervisor"], namespace=self.namespace)
            except ShmError:
                return Action.RUN
        rec = self.sup.read()[0]
        n = int(rec["n_proc"])
        return safe_action([(rec["name"][i].decode(), FaultKind(int(rec["fault_code"][i])))
                            for i in range(min(n, len(rec["name"])))
                            if int(rec["fault_code"][i]) in (FaultKind.OVERRUN, FaultKind.SEGMENT)])

    def apply(self, inputs: dict) -> bool:
        """Filter one tick's inputs in place; returns ``force_damping`` for a driver (the verdict, or a fall)."""
        act = self._verdict()
        if self.health is not None and self.health.fault == FaultKind.SEGMENT:
            act = Action.DAMP           # this loop's own segment check failed: at once, not a poll later
        if act > self.action:
            self.action = act           # latched: the stack stays safe until it is restarted
        st = inputs.get("state")
        if self.fall is not None and st is not None and self.fell_t_ns is None:
            if self.fall.tick(st["R_wb"], float(st["p_wcom"][2]), bool(st["valid"])):
                self.fell_t_ns = int(st["t_ns"])
                if self.health is not None:
                    self.health.raise_fault(FaultKind.FELL, self.fell_t_ns, f"fell: {self.fall.cause}")
        if "user" in inputs and self.action >= Action.STOP_WALKING and inputs["user"] is not None:
            u = inputs["user"].copy()
            u["walk"], u["vx"], u["vy"], u["yaw_rate"] = 0, 0.0, 0.0, 0.0
            inputs["user"] = u
        latched = self.estop is not None and self.estop.active()
        return self.action >= Action.DAMP or self.fell_t_ns is not None or latched

    def filter_outputs(self, outputs: dict) -> dict:
        """The driver writes ``user`` as a scenario's operator: the verdict applies to what it publishes too."""
        if "user" in outputs and self.action >= Action.STOP_WALKING:
            u = outputs["user"]
            u["walk"], u["vx"], u["vy"], u["yaw_rate"] = 0, 0.0, 0.0, 0.0
        return outputs

    def close(self) -> None:
        if self.sup is not None:
            self.sup.close()
            self.sup = None
        if self.estop is not None:
            self.estop.close()


def driver_step(driver, tick: int, t: float, inputs: dict, written_ns: dict[str, int], now_ns: int,
                force_damping: bool) -> dict:
    """Step a driver component under the driver contract (``written_ns``: the blackboard layer's write time of each
    input, ``now_ns``: the receiver's clock, ``force_damping``: the gate's verdict; see
    :class:`bruce.threads.sim_driver.SimDriverComponent`)."""
    return driver.step(tick, t, inputs, written_ns=written_ns, now_ns=now_ns, force_damping=force_damping)


def fall_rule(robot: RobotConfig) -> FallRule:
    """The fall rule of ``config/runtime.toml`` for the robot's standing CoM height
    (:func:`bruce.model.stand.stand_com_height`, the height the simulator's ground truth judges falls by too)."""
    cfg = load_runtime()
    return FallRule(cfg.tilt_deg, cfg.com_height_fraction, stand_com_height(robot), cfg.confirm_ticks)


def fell_fault(gate: Gate) -> dict | None:
    """The fall a driver's gate detected, as a run-summary fault (None: no fall detected)."""
    if gate.fell_t_ns is None or gate.fall is None:
        return None
    return {"process": "driver", "kind": "fell", "t": gate.fell_t_ns * 1e-9, "cause": gate.fall.cause,
            "action": "damping"}


class SlowInjection:
    """``--slow T:MS``: MS milliseconds of busy work added to every tick from stack time T [s] (fault injection)."""

    def __init__(self, spec: str) -> None:
        self.t0, self.ms = (float(x) for x in spec.split(":")) if spec else (float("inf"), 0.0)

    def __call__(self, t: float) -> None:
        if t >= self.t0 - 1e-9:
            end = time.perf_counter_ns() + int(self.ms * 1e6)
            while time.perf_counter_ns() < end:
                pass


class RealtimeClock:
    """Absolute deadlines ``t0 + k * period`` on the monotonic clock: sleep to 200 us before, then spin.

    A tick that starts late by less than half a period runs at once (it catches up); later than that, the missed
    deadlines are skipped and the loop sleeps to the next one. A late SCHED_FIFO loop never runs back to back:
    measured, loops that did so on an overloaded core held it past the kernel's real-time budget
    (``sched_rt_runtime_us``, 95 %) and every real-time loop of that core was throttled for 50 ms.
    """

    def __init__(self, rate_hz: float) -> None:
        self.period_ns = int(round(1e9 / rate_hz))
        self.t_next = time.monotonic_ns()
        self.skipped = 0

    def start(self) -> None:
        self.t_next = time.monotonic_ns()

    def wait(self) -> None:
        """Return at the next deadline."""
        self.t_next += self.period_ns
        now = time.monotonic_ns()
        late = now - self.t_next
        if late > self.period_ns // 2:
            n = -(-late // self.period_ns)          # ceil: the deadlines already missed
            self.t_next += n * self.period_ns
            self.skipped += n
        elif late >= 0:
            return
        left = self.t_next - time.monotonic_ns()
        if left > 300_000:
            time.sleep((left - 200_000) * 1e-9)
        while time.monotonic_ns() < self.t_next:
            pass


class LockstepClock:
    """Tick k starts when the trigger segment holds a record of tick >= k (futex wait, 0.2 s slices that check
    ``stop()`` so a dead parent or a stop request ends the wait)."""

    def __init__(self, trigger: Segment, stop: Callable[[], bool]) -> None:
        self.trigger = trigger
        self.stop = stop

    def wait_tick(self, tick_min: int, timeout: float, abort: Callable[[], bool] | None = None):
        """The trigger record with ``tick >= tick_min``; None after ``timeout`` wall seconds, on stop or abort."""
        rec, s, _ = self.trigger.read()
        deadline = time.monotonic() + timeout
        while int(rec["tick"]) < tick_min:
            if self.stop() or (abort is not None and abort()):
                return None
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            try:
                rec, s, _ = self.trigger.wait_newer(s, timeout=min(left, 0.2))
            except TimeoutError:
                pass
        return rec


def parent_alive(parent: int) -> bool:
    """Whether the process that started us is still our parent (a dead parent re-parents us)."""
    return os.getppid() == parent


def removes_own_outputs(supervised: bool, gone: bool, seg_fault: bool) -> bool:
    """Whether a process ending removes its output segments. A supervised one leaves them (closed, stale: their
    readers damp) for the supervisor, which removes the whole namespace once every process has stopped: a loop
    still finishing the run's last tick must not find its inputs gone (it named a segment fault at the run's end
    time). After a segment fault they stay too: no reader may take their removal for a second attack. Only a dead
    supervisor (``gone``) leaves the clean-up to its children; an unsupervised process cleans up after itself."""
    return not seg_fault and (not supervised or gone)


def supervisor_gone(ns: str, parent: int) -> bool:
    """Whether the supervisor died instead of stopping the stack (it marks the stack STOPPED before its SIGTERM).
    A dying multi-threaded parent first re-parents its children to one of its own threads (same pid), so the death
    is waited for, up to a second."""
    try:
        sup = Segment.attach("supervisor", SCHEMAS["supervisor"], namespace=ns)
    except ShmError:
        return False
    try:
        if int(sup.read()[0]["stack_state"]) == int(ProcState.STOPPED):
            return False
        deadline = time.monotonic() + 1.0
        while parent_alive(parent) and time.monotonic() < deadline:
            time.sleep(0.01)
        return not parent_alive(parent)
    finally:
        sup.close()


def stack_running(namespace: str, stop: Callable[[], bool], timeout: float = 60.0) -> None:
    """Block until the supervisor segment says RUNNING; SystemExit(0) on ``stop()`` (a stop request or a dead
    parent), checked at least every 0.2 s, also while the supervisor segment does not exist yet."""
    deadline = time.monotonic() + timeout
    sup = None
    while sup is None:
        if stop():
            raise SystemExit(0)
        try:
            sup = Segment.attach("supervisor", SCHEMAS["supervisor"], namespace=namespace, timeout=0.2)
        except SegmentNotFound:
            if time.monotonic() > deadline:
                raise
    try:
        rec, seq, _ = sup.read()
        while int(rec["stack_state"]) != int(ProcState.RUNNING):
            if stop():
                raise SystemExit(0)
            try:
                rec, seq, _ = sup.wait_newer(seq, timeout=0.2)
            except TimeoutError:
                pass
    finally:
        sup.close()


def attach_inputs(names, namespace: str, stop: Callable[[], bool], timeout: float = 60.0) -> dict[str, Segment]:
    """Attach every input segment, waiting up to ``timeout`` s for each, checking ``stop()`` every 0.2 s (a child
    whose parent died during start-up leaves within a second instead of waiting the whole timeout)."""
    out: dict[str, Segment] = {}
    try:
        for n in names:
            deadline = time.monotonic() + timeout
            while n not in out:
                if stop():
                    raise SystemExit(0)
                try:
                    out[n] = Segment.attach(n, SCHEMAS[n], namespace=namespace, timeout=0.2)
                except SegmentNotFound:
                    if time.monotonic() > deadline:
                        raise
    except BaseException:
        for s in out.values():
            s.close()
        raise
    return out
