"""Hardware driver timing: one full BEAR bus cycle for the 10 leg actuators against the emulator.

Cases (torque mode: bulk read of position, velocity, current; bulk write of goal_iq; 10 motors, R = 3, W = 1):

- ``bus_cycle``: host-side time of one cycle: the driver's own CPU time (thread CPU clock: encoding, syscalls,
  resynchronising parser, validation, decoding, counters), i.e. what the host adds on top of the wire;
- ``bus_cycle_roundtrip``: wall time of the same call, with the emulator in another process on a pty (includes
  the emulator's Python turnaround, which a real BEAR chain does not have);
- ``encode_decode``: encoding the request and parsing + validating 10 replies, no I/O;
- ``bus_timeout``: wall time of a ping, a 2-attempt read and a bulk cycle (1 + 2 retries) to a bus that never
  answers, and per attempt next to the timeout margin: the calls give up after their attempts, never block.
"""

from __future__ import annotations

import time

import numpy as np


def add_arguments(p) -> None:
    p.add_argument("--n", type=int, default=5000, help="timed cycles per case (default 5000)")


def run(args) -> dict:
    from bruce.bench.harness import percentiles_us, time_case
    from bruce.config import load_robot
    from bruce.hw import bear_protocol as bp
    from bruce.hw.backend import ActuatorCommand
    from bruce.hw.bear_driver import READ_FAST, WRITE_TORQUE
    from bruce.hw.emulator_process import EmulatorProcess
    from bruce.hw.rig import actuator_ids, make_bear_backend
    from bruce.hw.settings import load_hardware

    n = int(args.n)
    robot = load_robot()
    hw = load_hardware().with_(bear={"timeout_margin_s": 0.05, "status_every": 0})
    ids = actuator_ids(robot)
    out: dict = {}

    # pure codec cost
    replies = b"".join(bp.encode_status_values(i, 0x80, READ_FAST, [0.1 * i, 0.0, 0.0]) for i in ids)
    rows = [[0.5]] * len(ids)

    def codec() -> None:
        bp.encode_bulk(ids, READ_FAST, WRITE_TORQUE, rows)
        parser = bp.FrameParser()
        seen: dict = {}
        for fr in parser.feed(replies):
            if bp.classify_status(fr, 3, ids, seen) == bp.REPLY_OK:
                seen[fr.ident] = bp.decode_values(READ_FAST, fr.payload)

    out["encode_decode"] = time_case(codec, n=n, warmup=200)

    with EmulatorProcess(ids, robot.actuators.torque_constant) as port:
        be = make_bear_backend(robot, hw, port=port)
        be.start()
        be.enable()
        cmd = ActuatorCommand.zeros(be.n)
        cmd.tau[:] = 0.1
        for _ in range(200):
            be.cycle(cmd)
        cpu = np.empty(n, dtype=np.int64)
        wall = np.empty(n, dtype=np.int64)
        incomplete = 0
        tt, pc = time.thread_time_ns, time.perf_counter_ns
        for k in range(n):
            c0, w0 = tt(), pc()
            m = be.cycle(cmd)
            wall[k] = pc() - w0
            cpu[k] = tt() - c0
            incomplete += int(not m.fresh.all())
        be.disable()
        be.close()
    out["bus_cycle"] = {**percentiles_us(cpu), "what": "host CPU time per cycle (thread clock)",
                        "incomplete_cycles": incomplete,
                        "wire_time_us": bp.wire_time_s(bp.bulk_len(10, 3, 1) + 4 + 10 * bp.reply_size(3)) * 1e6}
    out["bus_cycle_roundtrip"] = {**percentiles_us(wall), "what": "wall time incl. emulator process on a pty"}
    out["bus_timeout"] = _bus_timeout(max(5, n // 500))
    return out


def _bus_timeout(n: int) -> dict:
    """Wall time [us] of calls to a silent bus (p50/p99 over ``n`` rounds) and each call's budget."""
    from bruce.bench.harness import percentiles_us
    from bruce.hw import bear_protocol as bp
    from bruce.hw.bear_driver import READ_FAST, BearBus
    from bruce.hw.link import SerialLink
    from bruce.hw.pty_device import PtyDevice

    class Silent(PtyDevice):
        def on_bytes(self, data, t_ns):
            pass

    margin, retries = 0.02, 2
    ids = list(range(1, 11))
    calls = {"ping": (lambda bus: bus.ping(1), 1),
             "read_2_attempts": (lambda bus: bus.read(1, [bp.STAT["present_position"]], attempts=2), 2),
             "bulk_with_retries": (lambda bus: bus.bulk(ids, READ_FAST, (bp.STAT["goal_iq"],), [[0.0]] * 10),
                                   1 + retries)}
    res = {}
    with Silent() as dev:
        bus = BearBus(SerialLink(dev.port, 8_000_000), margin, retries)
        for name, (call, attempts) in calls.items():
            wall = np.empty(n, dtype=np.int64)
            for k in range(n):
                t0 = time.perf_counter_ns()
                call(bus)
                wall[k] = time.perf_counter_ns() - t0
            pct = percentiles_us(wall)
            res[name] = {**pct, "attempts": attempts, "per_attempt_p99_us": pct["p99_us"] / attempts,
                         "timeout_margin_us": margin * 1e6}
        bus.link.close()
    return res
