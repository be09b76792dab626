"""Hardware driver timing: one full BEAR bus cycle for the 10 leg actuators against the emulator.

Cases (torque mode: bulk read of position, velocity, current; bulk write of goal_iq; 10 motors, R = 3, W = 1):

- ``bus_cycle``: host-side time of one cycle: the driver's own CPU time (thread CPU clock: encoding, syscalls,
  resynchronising parser, validation, decoding, counters), i.e. what the host adds on top of the wire;
- ``bus_cycle_roundtrip``: wall time of the same call, with the emulator in another process on a pty (includes
  the emulator's Python turnaround, which a real BEAR chain does not have);
- ``encode_decode``: encoding the request and parsing + validating 10 replies, no I/O;
- ``bus_timeout``: wall time of a ping, a 2-attempt read and a bulk cycle (1 + 2 retries) to a bus that never
  answers, and per attempt next to the timeout margin: the calls give up after their attempts, never block;
- ``pybear_style``: the BEAR emulator in its own process against :class:`PyBearStyleClient` (an independent packer
  with the vendor SDK PyBEAR's transaction rules and default timeouts: ping 2 ms, bulk 1 ms and 2 ms as BRUCE-OP
  sets it, 3 bulk attempts), quiet and beside two CPU hogs, with the emulator thread at normal priority and
  SCHED_FIFO: round trip p50/p99 of a ping and of the 10 x 3 bulk read, and the failures PyBEAR would report.
  PyBEAR itself is not on PyPI (the ``pybear`` there is an unrelated data-analytics package), hence the stand-in;
- ``dynamixel_cycle``: the arm driver (dynamixel-sdk underneath) against the Dynamixel emulator in its own
  process (SCHED_FIFO): wall time of one arm cycle (sync write of 6 goals + sync read of 6 x 10 bytes), and the
  per-transaction deadline of the bounded port next to the library's default.
"""

from __future__ import annotations

import multiprocessing as mp
import select
import time

import numpy as np
import serial

from bruce.bench.harness import percentiles_us, time_case
from bruce.config import load_robot
from bruce.hw import bear_protocol as bp
from bruce.hw.backend import ActuatorCommand
from bruce.hw.bear_driver import READ_FAST, WRITE_TORQUE, BearBus
from bruce.hw.dynamixel_emulator import DynamixelChainEmulator
from bruce.hw.emulator_process import EmulatorProcess
from bruce.hw.link import SerialLink
from bruce.hw.pty_device import PtyDevice
from bruce.hw.settings import load_hardware


def add_arguments(p) -> None:
    p.add_argument("--n", type=int, default=5000, help="timed cycles per case (default 5000)")
    p.add_argument("--rt-priority", type=int, default=20, metavar="P",
                   help="SCHED_FIFO priority of the emulator thread in the pybear_style case (default 20)")


class PyBearStyleClient:
    """A BEAR client written independently of :mod:`bruce.hw.bear_protocol` (struct only, from the byte layouts of
    hardware-protocols.md sections 2-3) that transacts as the vendor SDK PyBEAR does (reference section 8): flush
    the input before every send; ping gives up after ``ping_timeout_s``; a bulk read waits for the first 4 bytes,
    takes LEN, waits for ``M * (LEN + 4)`` bytes, cuts the stream into equal slices and checks each checksum, all
    within ``bulk_timeout_s`` of the send, at most ``bulk_attempts`` times; like PyBEAR it does not check the IDs
    of the slices (they are counted in ``id_mismatch``, the desync PyBEAR cannot see). Single reads resend after
    ``read_timeout_s`` (PyBEAR resends forever; here at most ``read_attempts``). ``guard_s`` bounds any wait."""

    def __init__(self, port: str, ping_timeout_s: float = 0.002, bulk_timeout_s: float = 0.001,
                 read_timeout_s: float = 0.001, bulk_attempts: int = 3, read_attempts: int = 50) -> None:
        self.ser = serial.Serial(port, 8_000_000, timeout=0)
        self._poll = select.poll()
        self._poll.register(self.ser.fd, select.POLLIN)
        self.sent_ns: list[int] = []  # CLOCK_MONOTONIC just before each write (to pair with the emulator's log)
        self.ping_timeout_s, self.bulk_timeout_s, self.read_timeout_s = ping_timeout_s, bulk_timeout_s, read_timeout_s
        self.bulk_attempts, self.read_attempts = bulk_attempts, read_attempts
        self.failures = {"ping_none": 0, "bulk_retry": 0, "bulk_none": 0, "bulk_corrupt": 0, "id_mismatch": 0,
                         "read_resend": 0}

    @staticmethod
    def packet(ident: int, inst: int, params: bytes = b"") -> bytes:
        body = bytes((ident, len(params) + 2, inst)) + params
        return b"\xff\xff" + body + bytes((255 - sum(body) % 256,))

    def close(self) -> None:
        self.ser.close()

    def _send(self, pkt: bytes) -> int:
        self.ser.reset_input_buffer()
        self.sent_ns.append(time.monotonic_ns())
        self.ser.write(pkt)
        return time.perf_counter_ns()

    def _wait(self, n: int, t0: int, timeout_s: float) -> bool:
        """Until ``n`` bytes are waiting or ``timeout_s`` after ``t0`` (sleeps in poll: PyBEAR spins on
        ``in_waiting``, which only burns the CPU the emulator needs on a 2-core machine)."""
        dl = t0 + int(timeout_s * 1e9)
        while self.ser.in_waiting < n:
            left = dl - time.perf_counter_ns()
            if left <= 0:
                return False
            self._poll.poll(max(left / 1e6, 0.001))
        return True

    def ping(self, ident: int) -> tuple[int, bytes] | None:
        """``(err, data)`` of the ping reply, or None (PyBEAR: None after 2 ms without a reply)."""
        t0 = self._send(self.packet(ident, 0x01))
        if not self._wait(4, t0, self.ping_timeout_s):
            self.failures["ping_none"] += 1
            return None
        head = self.ser.read(4)
        if not self._wait(head[3], t0, max(self.ping_timeout_s, 0.05)):
            self.failures["ping_none"] += 1
            return None
        rest = self.ser.read(head[3])
        return rest[0], rest[1:-1]

    def read(self, ident: int, addrs: bytes, cfg: bool = False) -> tuple[int, bytes] | None:
        """READ_STAT (0x02) or READ_CFG (0x04) of ``addrs``: ``(err, raw data)``, resending on a timeout."""
        pkt = self.packet(ident, 0x04 if cfg else 0x02, bytes(addrs))
        for _ in range(self.read_attempts):
            t0 = self._send(pkt)
            if self._wait(4 * len(addrs) + 6, t0, self.read_timeout_s):
                r = self.ser.read(4 * len(addrs) + 6)
                if r[:2] == b"\xff\xff" and 255 - sum(r[2:-1]) % 256 == r[-1]:
                    return r[4], r[5:-1]
            self.failures["read_resend"] += 1
        return None

    def write(self, ident: int, values: list[tuple[int, bytes]], cfg: bool = False) -> None:
        """WRITE_STAT (0x03) or WRITE_CFG (0x05): no reply is expected."""
        self._send(self.packet(ident, 0x05 if cfg else 0x03, b"".join(bytes((a,)) + v for a, v in values)))

    def bulk_packet(self, ids: list[int], read: bytes, write: bytes = b"", rows: list[bytes] = ()) -> bytes:
        p = bytes((len(ids), (len(read) << 4) | len(write))) + bytes(read) + bytes(write)
        for k, i in enumerate(ids):
            p += bytes((i,)) + (rows[k] if write else b"")
        return self.packet(0xFE, 0x12, p)

    def bulk(self, ids: list[int], pkt: bytes, nread: int) -> list[tuple[int, int, bytes]] | None:
        """``[(id, err, data), ...]`` in list order, or None after ``bulk_attempts`` (PyBEAR's bulk)."""
        m = len(ids)
        for attempt in range(self.bulk_attempts):
            if attempt:
                self.failures["bulk_retry"] += 1
            t0 = self._send(pkt)
            if not self._wait(4, t0, self.bulk_timeout_s):
                continue
            head = self.ser.read(4)
            ln = head[3]
            total = m * (ln + 4)
            if ln != 4 * nread + 2 or not self._wait(total - 4, t0, self.bulk_timeout_s):
                continue
            data = head + self.ser.read(total - 4)
            res = []
            for k in range(m):
                sl = data[k * (ln + 4): (k + 1) * (ln + 4)]
                if sl[:2] != b"\xff\xff" or 255 - sum(sl[2:-1]) % 256 != sl[-1]:
                    break
                if sl[2] != ids[k]:
                    self.failures["id_mismatch"] += 1
                res.append((sl[2], sl[4], sl[5:-1]))
            if len(res) == m:
                return res
            self.failures["bulk_corrupt"] += 1
        self.failures["bulk_none"] += 1
        return None


def run(args) -> dict:
    from bruce.hw.rig import actuator_ids, make_bear_backend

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
    out["pybear_style"] = pybear_style(ids, robot.actuators.torque_constant, min(n, 2000), args.rt_priority)
    out["dynamixel_cycle"] = dynamixel_cycle(min(n, 2000), args.rt_priority)
    return out


def _dxl_child(conn, ids, rt_priority) -> None:
    import gc


    gc.disable()
    emu = DynamixelChainEmulator(ids, rt_priority=rt_priority).start()
    conn.send(emu.port)
    try:
        conn.recv()
    except EOFError:
        pass
    emu.stop()


def dynamixel_cycle(n: int, rt_priority: int) -> dict:
    """Arm cycle wall time [us] against the emulated servos in a child process."""
    from bruce.hw.dynamixel_driver import DynamixelArms, load_dynamixel

    s = load_dynamixel()
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_dxl_child, args=(child, s.ids, rt_priority), daemon=True)
    proc.start()
    try:
        if not parent.poll(10.0):
            raise RuntimeError("Dynamixel emulator process did not start")
        arms = DynamixelArms(s, parent.recv())
        arms.start()
        arms.enable()
        goal = np.zeros(arms.n)
        wall = np.empty(n, dtype=np.int64)
        incomplete = 0
        for k in range(n):
            goal[:] = 0.3 * np.sin(2 * np.pi * k / 100)
            t0 = time.perf_counter_ns()
            m = arms.cycle(goal)
            wall[k] = time.perf_counter_ns() - t0
            incomplete += int(not m.fresh.all())
        health = arms.health()
        arms.close()
    finally:
        parent.send("stop")
        proc.join(5.0)
        if proc.is_alive():
            proc.terminate()
    wire_ms = 10.0 / s.baud * 1e3
    return {**percentiles_us(wall), "what": "arm cycle: sync write 6 goals + sync read 6 x 10 bytes, emulator in "
            "its own process (SCHED_FIFO); machine shared, as measured", "incomplete_cycles": incomplete,
            "faulted": health["fault"] or False, "bus": health["bus"],
            "deadline_sync_read_ms": {"bounded": wire_ms * 21 * len(s.ids) + 2 * s.latency_timer_ms
                                      + s.timeout_margin_s * 1e3,
                                      "library_default": wire_ms * 21 * len(s.ids) + 2 * 16.0 + 2.0}}


def _hog() -> None:
    while True:
        pass


def pybear_style(ids: tuple[int, ...], kt: float, n: int, rt_priority: int) -> dict:
    """Round trips [us] and PyBEAR-rule failures against the emulator process (see the module docstring)."""
    ids = list(ids)
    res: dict = {"what": "PyBEAR-style client (independent packer), emulator in its own process; the machine is "
                 "shared with other work, figures as measured", "n": n}
    ctx = mp.get_context("fork")
    for hogs in (0, 2):
        procs = [ctx.Process(target=_hog, daemon=True) for _ in range(hogs)]
        for pr in procs:
            pr.start()
        try:
            for prio in (None, rt_priority):
                emu = EmulatorProcess(tuple(ids), kt, rt_priority=prio)
                with emu as port:
                    case, windows = _pybear_round_trips(port, ids, n)
                rx, tx = np.asarray(emu.rx_log, np.int64), np.asarray(emu.tx_log, np.int64)
                for name, (t0, t1, sent) in windows.items():
                    w_rx, w_tx = rx[(rx >= t0) & (rx <= t1)], tx[(tx >= t0) & (tx <= t1)]
                    case[name]["emulator_turnaround"] = _firmware_turnaround(w_rx, w_tx)
                    case[name]["request_to_reply"] = _turnaround(sent, w_tx)
                if emu.rt_error:
                    case["rt_error"] = emu.rt_error
                res[f"{'two_hogs' if hogs else 'quiet'}_{'fifo' if prio else 'normal'}"] = case
        finally:
            for pr in procs:
                pr.terminate()
                pr.join(5.0)
    return res


def _firmware_turnaround(rx_ns: list[int], tx_ns: list[int]) -> dict:
    """The emulator's own turnaround [us]: from reading a request off the pty to writing its reply (each reply
    paired with the last read before it), the part a real BEAR's firmware takes."""
    rx, tx = np.asarray(rx_ns, np.int64), np.asarray(tx_ns, np.int64)
    k = np.searchsorted(rx, tx, side="right") - 1
    d = tx[k >= 0] - rx[k[k >= 0]]
    return {**percentiles_us(d), "max_us": float(d.max() / 1e3) if d.size else float("nan"),
            "what": "emulator: request read -> reply written"}


def _turnaround(sent_ns: list[int], tx_ns: list[int]) -> dict:
    """Emulator turnaround [us]: from the client's write of each request to the emulator's write of its reply
    (both CLOCK_MONOTONIC; the first reply written after the request; requests with no reply are left out)."""
    sent, tx = np.asarray(sent_ns, np.int64), np.asarray(tx_ns, np.int64)
    k = np.searchsorted(tx, sent)
    ok = k < tx.size
    nxt = np.append(sent[1:], np.iinfo(np.int64).max)
    ok &= np.where(ok, tx[np.minimum(k, tx.size - 1)] < nxt, False)  # the reply belongs to this request
    d = tx[k[ok]] - sent[ok]
    return {**percentiles_us(d), "max_us": float(d.max() / 1e3) if d.size else float("nan"),
            "unanswered": int((~ok).sum()),
            "what": "client about to write the request -> emulator reply written (includes the client being "
                    "descheduled between its timestamp and the write, the pty and the emulator's wake-up)"}


def _pybear_round_trips(port: str, ids: list[int], n: int) -> tuple[dict, dict]:
    """Each sub-case's figures, and its window ``(t0, t1, request send times)`` in CLOCK_MONOTONIC ns."""
    out: dict = {}
    windows: dict = {}
    read3 = bytes((0x09, 0x08, 0x07))  # present position, velocity, iq
    for name, timeout in (("bulk_1ms", 0.001), ("bulk_2ms", 0.002)):
        cl = PyBearStyleClient(port, bulk_timeout_s=timeout)
        pkt = cl.bulk_packet(ids, read3)
        for _ in range(100):
            cl.bulk(ids, pkt, 3)
        cl.failures = dict.fromkeys(cl.failures, 0)
        cl.sent_ns.clear()
        wall = np.empty(n, dtype=np.int64)
        w0 = time.monotonic_ns()
        for k in range(n):
            t0 = time.perf_counter_ns()
            cl.bulk(ids, pkt, 3)
            wall[k] = time.perf_counter_ns() - t0
        windows[name] = (w0, time.monotonic_ns(), list(cl.sent_ns))
        out[name] = {**percentiles_us(wall), **{k: v for k, v in cl.failures.items() if k.startswith(("bulk", "id"))}}
        cl.close()
    cl = PyBearStyleClient(port)
    wall = np.empty(n, dtype=np.int64)
    w0 = time.monotonic_ns()
    for k in range(n):
        t0 = time.perf_counter_ns()
        cl.ping(ids[k % len(ids)])
        wall[k] = time.perf_counter_ns() - t0
    windows["ping_2ms"] = (w0, time.monotonic_ns(), list(cl.sent_ns))
    out["ping_2ms"] = {**percentiles_us(wall), "ping_none": cl.failures["ping_none"]}
    cl.close()
    return out, windows


def _bus_timeout(n: int) -> dict:
    """Wall time [us] of calls to a silent bus (p50/p99 over ``n`` rounds) and each call's budget."""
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
