"""An emulated robot in its own process: the BEAR chain and IMU board emulators on pseudo-terminals, backed by
MuJoCo (hardware-in-the-loop) or by simple rotors, until SIGTERM/SIGINT.

The process writes ``{"bear": "/dev/pts/N", "imu": "/dev/pts/M", "pid": ...}`` to ``ports_file`` once the devices
are up; the hardware driver (``bruce.hw.process --ports-file F``) opens those ports exactly like the robot's USB
devices. With arm bodies (``robot.toml [arms] model = "bodies"``) and MuJoCo, the arms' Dynamixel chain backed by
MuJoCo's arms is there too (``"dynamixel"``, :meth:`bruce.hw.hil.MujocoHil.arm_chain`), for the arms process
(``python -m bruce.threads.arms --emulated --ports-file F``); SIGUSR1 (SIGUSR2) then injects an overload
(overheating) into its right elbow (id 13). Running the emulators in a separate process keeps their Python work out of the driver's interpreter, as
on the real robot.

    python -m bruce.hw.emulate --ports-file /tmp/bruce-ports.json [--no-hil] [--inject corrupt:0.005 ...]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import threading
import time
from pathlib import Path

from bruce.config import load_robot
from bruce.enums import UserMode
from bruce.hw import dynamixel_protocol as dp
from bruce.hw.bear_emulator import BearChainEmulator
from bruce.hw.dynamixel_driver import load_dynamixel
from bruce.hw.faults import Faults
from bruce.hw.imu_emulator import ImuBoardEmulator
from bruce.hw.rig import actuator_ids
from bruce.shm import Segment
from bruce.shm.errors import ShmError
from bruce.shm.schemas import USER


def _walking_from_user(ns: str):
    """A callable telling whether the operator commands walking (``user.walk`` in stand mode), attached lazily."""
    state = {"seg": None, "next": 0.0}

    def walking() -> bool:
        if state["seg"] is None:
            now = time.monotonic()
            if now < state["next"]:
                return False
            state["next"] = now + 0.5
            try:
                state["seg"] = Segment.attach("user", USER, namespace=ns)
            except ShmError:
                return False
        rec, seq, _ = state["seg"].read()
        return bool(seq and rec["walk"] and int(rec["mode"]) == int(UserMode.STAND))

    return walking


def run(ports_file: str, hil: bool = True, inject: tuple[str, ...] = (), duration: float | None = None,
        summary_file: str | None = None, seed: int = 0, ns: str | None = None,
        rt_priority: int | None = None) -> dict[str, object]:
    """``rt_priority``: the BEAR emulator's device thread SCHED_FIFO at that priority, answering from the last
    physics sample (see :class:`bruce.hw.bear_emulator.BearChainEmulator`): a real BEAR's turnaround, for vendor
    clients with millisecond timeouts."""
    robot = load_robot()
    faults = Faults.parse(list(inject), seed=seed)
    imu_faults = Faults.parse(list(inject), seed=seed + 1)
    physics, source, sim = None, None, None
    if hil:
        from bruce.hw.hil import MujocoHil

        sim = MujocoHil(robot)
        physics, source = sim, sim.imu_source
        if ns:
            sim.walking = _walking_from_user(ns)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    bear = BearChainEmulator(actuator_ids(robot), physics, faults, kt=robot.actuators.torque_constant,
                             enforce_limits=hil,  # free rotors (--no-hil) drift past the joint limits
                             rt_priority=rt_priority, reply_first=rt_priority is not None).start()
    imu = ImuBoardEmulator(source, imu_faults, nominal_cmd_period_s=1.0).start()
    ports = {"bear": bear.port, "imu": imu.port, "pid": os.getpid()}
    arm_chain, arm_faults = None, Faults.parse(list(inject), seed=seed + 2)
    if sim is not None and sim.sim.arms is not None:    # arm bodies: the Dynamixel chain behind MuJoCo's arms
        dxl = load_dynamixel(robot=robot)
        arm_chain = sim.arm_chain(dxl, arm_faults)
        arm_chain.start()
        ports["dynamixel"] = arm_chain.port
        target, chain = dxl.ids[min(2, len(dxl.ids) - 1)], arm_chain
        signal.signal(signal.SIGUSR1, lambda *_: chain.request_hw_error(target, dp.HwError.OVERLOAD))
        signal.signal(signal.SIGUSR2, lambda *_: chain.request_hw_error(target, dp.HwError.OVERHEATING))
    try:
        tmp = Path(ports_file).with_suffix(".tmp")
        tmp.write_text(json.dumps(ports))
        os.replace(tmp, ports_file)
        t_end = time.monotonic() + duration if duration else None
        while not stop.is_set() and (t_end is None or time.monotonic() < t_end):
            stop.wait(0.1)
        out: dict[str, object] = {"injected_bear": dict(faults.injected), "injected_imu": dict(imu_faults.injected),
                                  "bear_requests": bear.requests, "imu_frames": imu.frames_sent,
                                  "watchdog_trips": bear.watchdog_trips, "bear_rt_error": bear.rt_error,
                                  "errors": [repr(e) for e in (bear.error, imu.error,
                                                               arm_chain.error if arm_chain else None) if e]}
        if arm_chain is not None:
            out.update({"injected_dynamixel": dict(arm_faults.injected), "dynamixel_requests": arm_chain.requests})
        if sim is not None:
            p, R = sim.base()
            out.update({"sim_t": sim.sim.t, "p_wb": p.tolist(), "upright": float(R[2, 2]),
                        "dilated_s": sim.dilated_s, "metrics": sim.metrics.summary()})
        if summary_file:
            Path(summary_file).write_text(json.dumps(out))
        return out
    finally:
        try:
            os.unlink(ports_file)   # first: an arms process then takes the closed pty for the end (chain_ended)
        except OSError:
            pass
        bear.stop()
        imu.stop()
        if arm_chain is not None:
            arm_chain.stop()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bruce.hw.emulate", description=__doc__.splitlines()[0])
    ap.add_argument("--ports-file", required=True, help="where to write the JSON with the pty names")
    ap.add_argument("--no-hil", action="store_true", help="simple rotors instead of MuJoCo")
    ap.add_argument("--inject", action="append", default=[], metavar="KIND:RATE", help="fault injection")
    ap.add_argument("--duration", type=float, help="stop after this many seconds")
    ap.add_argument("--summary-file", help="write a JSON summary here at exit")
    ap.add_argument("--robot", help="namespace whose `user` segment says when the operator commands walking "
                    "(for the walking metrics)")
    a = ap.parse_args(argv)
    run(a.ports_file, hil=not a.no_hil, inject=tuple(a.inject), duration=a.duration, summary_file=a.summary_file,
        ns=a.robot)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
