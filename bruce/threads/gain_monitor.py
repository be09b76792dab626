"""The live gain monitor: a process of its own that writes the ``gains`` segment at ``--rate`` Hz (default 50).

Each period it copies the latest ``state`` (estimated base orientation, ``q_model[3:7]``, and validity) and
``joints`` (measured DH angles ``q``) records -- seqlock reads, which never block their writers -- steps
:class:`GainMonitorComponent` (the pure :class:`bruce.analysis.monitor.GainMonitor`: both stance legs' horizontal
gain matrices and norms) and publishes one ``gains`` record stamped with the state's time. It runs in the stack's one
process loop (:mod:`bruce.threads.loop`: absolute deadlines, a missed period skipped, not caught up; its timing in
``loop_gains``) at the ``gains`` priority and CPU of ``config/runtime.toml``, below every control loop.

``valid = 0`` is published while an input is missing, never written, older than ``--max-age`` seconds, not yet
converged (``state.valid = 0``) or not finite.

Run: ``python -m bruce.threads.gain_monitor [--robot NAME] [--rate 50] [--duration S]``; watch it with
``bruce shm watch gains``.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from typing import Mapping

import numpy as np

from bruce.analysis.monitor import GainMonitor
from bruce.config import RobotConfig, load_robot, load_runtime
from bruce.enums import LEGS
from bruce.shm import Segment
from bruce.shm.errors import SegmentNotFound
from bruce.shm.schemas import GAINS, JOINTS, STATE
from bruce.threads.component import Component
from bruce.threads.loop import LoopHealth, RealtimeClock, parent_alive
from bruce.threads.rt import apply_realtime, freeze_gc, thaw_gc


class GainMonitorComponent(Component):
    """Component contract: inputs ``state`` and ``joints`` records, output one ``gains`` record (reused)."""

    name = "gains"
    inputs = ("state", "joints")
    outputs = ("gains",)
    trigger = None
    rate_hz = 50.0

    def __init__(self, robot: RobotConfig) -> None:
        self.monitor = GainMonitor(robot)
        self.rec = np.zeros((), GAINS.dtype)
        self._stand = np.tile(np.asarray(robot.joints.stand, float), 2)

    def warmup(self) -> None:
        self.monitor.compute(np.array([0.0, 0.0, 0.0, 1.0]), self._stand)

    def step(self, tick: int, t: float, inputs: Mapping[str, np.void | None]) -> dict[str, np.void]:
        """``inputs["state"]``/``["joints"]``: the latest records, or None when missing or stale."""
        rec = self.rec
        st, jt = inputs.get("state"), inputs.get("joints")
        ok = st is not None and jt is not None and bool(st["valid"])
        if ok:
            quat = st["q_model"][3:7]
            theta = jt["q"]
            ok = bool(np.isfinite(quat).all() and np.isfinite(theta).all())
        if ok:
            legs = self.monitor.compute(quat, theta)
            for i, leg in enumerate(LEGS):
                g = legs[leg]
                rec["G"][i] = g.G
                rec["norms"][i] = g.norms
                rec["c"][i] = g.c
                rec["singular"][i] = g.singular
            rec["t_ns"] = int(st["t_ns"])
        rec["valid"] = 1 if ok else 0
        return {"gains": rec[()]}


def _fresh(seg, max_age_ns: int, now_ns: int):
    """The segment's record if it was written within ``max_age_ns``, else None."""
    if seg is None:
        return None
    rec, seq, _t = seg.read()
    if seq == 0 or now_ns - seg.last_write_ns() > max_age_ns:
        return None
    return rec


def run(namespace: str | None = None, rate_hz: float = 50.0, duration: float | None = None,
        max_age: float = 0.25, robot: RobotConfig | None = None, ready_fd: int | None = None,
        parent: int | None = None, realtime: bool = True) -> int:
    """The monitor loop (returns 0 on a clean stop: SIGINT/SIGTERM, ``duration`` elapsed, or ``parent`` gone)."""
    robot = robot or load_robot()
    cfg = load_runtime()
    comp = GainMonitorComponent(robot)
    comp.warmup()
    stop = [False]

    def _stop(*_a) -> None:
        stop[0] = True

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    out = Segment.create("gains", GAINS, namespace=namespace)
    hyg = apply_realtime("gains", cfg) if realtime else None
    health = LoopHealth("gains", rate_hz, cfg, namespace, fifo=hyg is not None and hyg.policy == "fifo",
                        priority=hyg.priority if hyg else 0)
    if ready_fd is not None:      # started by the supervisor (bruce launch --gains)
        os.write(ready_fd, b"ready gains\n")
        os.close(ready_fd)
    inputs: dict[str, Segment | None] = {"state": None, "joints": None}
    schemas = {"state": STATE, "joints": JOINTS}
    max_age_ns = int(max_age * 1e9)
    clock = RealtimeClock(rate_hz)
    t_start = time.monotonic_ns()
    tick = 0
    freeze_gc(cfg)
    try:
        while not stop[0] and (parent is None or parent_alive(parent)):
            t0 = time.monotonic_ns()
            if duration is not None and t0 - t_start >= duration * 1e9:
                break
            for k, seg in inputs.items():
                if seg is None or seg.is_orphaned():
                    try:
                        inputs[k] = Segment.attach(k, schemas[k], namespace=namespace)
                    except SegmentNotFound:
                        inputs[k] = None
            recs = {k: _fresh(seg, max_age_ns, t0) for k, seg in inputs.items()}
            res = comp.step(tick, t0 * 1e-9, recs)["gains"]
            out.write(res, t_ns=int(res["t_ns"]) if res["valid"] else t0)
            health.account(t0, time.monotonic_ns(), tick, t0)
            tick += 1
            clock.wait()
    finally:
        thaw_gc()
        for seg in inputs.values():
            if seg is not None:
                seg.close()
        health.close()
        out.close(unlink=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bruce.threads.gain_monitor", description=__doc__)
    p.add_argument("--robot", default=None, help="blackboard namespace (default: the robot's name)")
    p.add_argument("--rate", type=float, default=50.0, help="publish rate [Hz] (default 50)")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds (default: run)")
    p.add_argument("--max-age", type=float, default=0.25, help="inputs older than this [s] give valid = 0")
    p.add_argument("--ready-fd", type=int, default=None, help="write 'ready' on this fd once publishing (supervisor)")
    p.add_argument("--parent", type=int, default=None, help="the supervisor's pid: exit when it is gone")
    a = p.parse_args(argv)
    if not (0 < a.rate <= 1000) or not (a.max_age > 0):
        p.error("--rate must be in (0, 1000] and --max-age > 0")
    return run(a.robot, a.rate, a.duration, a.max_age, ready_fd=a.ready_fd, parent=a.parent)


if __name__ == "__main__":
    sys.exit(main())
