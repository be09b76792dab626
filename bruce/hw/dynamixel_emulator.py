"""A chain of Dynamixel X-series servos (protocol 2.0) emulated byte-exactly on a pseudo-terminal.

Each servo has a control table (:data:`bruce.hw.dynamixel_protocol.TABLE`, EEPROM defaults of an XM430-W210) and
answers as the protocol 2.0 manual describes:

- PING -> model number + firmware version; READ / WRITE of any address range (unknown or read-only addresses:
  result code 7 "access"; an EEPROM address while the torque is on: 7 too; a range past the table: 4 "data range");
- SYNC_READ: every listed servo that is present answers in list order; SYNC_WRITE: every listed servo takes its row;
  broadcast writes get no status packet; REBOOT clears the hardware error status and switches the torque off;
- ``status_return_level`` (68): 0 = only PING answers, 1 = PING and READ, 2 = every unicast instruction (default);
- ``return_delay_time`` (9, units of 2 us) is waited before a status packet (the emulated chain defaults to 0; real
  servos ship with 250 = 500 us and the driver writes the configured value);
- an instruction packet with a bad CRC addressed to a present servo is answered with result code 3 ("CRC");
  an unknown instruction with code 2;
- the hardware error status (70): :meth:`DynamixelChainEmulator.inject_hw_error` or a temperature above
  ``temperature_limit`` (:meth:`DynamixelChainEmulator.set_temperature`); a bit enabled in ``shutdown`` (63,
  default overload | electrical shock | overheating) switches the torque off, and from then on every status packet
  carries the alert bit (0x80) until REBOOT;
- position mode (operating mode 3): the servo moves toward the goal as a first-order lag whose rate follows the
  position P gain (800 -> 20 ms), at most ``velocity_limit``; present current is proportional to the position error
  (a stand-in: the real current depends on the load);
- or a :class:`ServoPhysics` moves the servos (``physics=``; hardware-in-the-loop: MuJoCo's arms behind the
  simulated servo model, :class:`bruce.hw.hil.HilArmPhysics`): every change of a servo's torque enable, goal,
  operating mode or hardware error is handed to it as ``drive(k, on, goal)``, and the present position, velocity and
  current come from its :meth:`ServoPhysics.state`, taken when instructions arrive (nothing runs between packets).

Faults (:class:`bruce.hw.faults.Faults`): ``drop`` (a status packet not sent), ``corrupt`` (bit flips in sent bytes),
``missing`` servos, ``dead`` chain, ``delay``.

As a process of its own (the arms process of ``bruce launch robot --emulated`` starts it, :mod:`bruce.hw.arm_process`):

    python -m bruce.hw.dynamixel_emulator --ports-file F --ids 11,12,13,14,15,16 [--inject drop:0.01 ...]

writes ``{"dynamixel": "/dev/pts/N", "pid": PID}`` to F once the chain answers; SIGUSR1 injects an overload into servo
``--fault-id`` (a stalled arm: the hardware error a real servo raises), SIGUSR2 an overheating; SIGTERM, or the end of
the process that started it, stops it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import struct
import threading
import time
from pathlib import Path
from typing import Protocol

import numpy as np

from bruce.hw import dynamixel_protocol as dp
from bruce.hw.faults import Faults
from bruce.hw.pty_device import PtyDevice

T = dp.TABLE
MODEL_XM430_W210 = 1030
FIRMWARE = 45
DEFAULT_SHUTDOWN = int(dp.HwError.OVERLOAD | dp.HwError.ELECTRICAL_SHOCK | dp.HwError.OVERHEATING)
TICKS_PER_REV = 4096
RAD_PER_TICK = 2 * math.pi / TICKS_PER_REV
RAD_S_PER_UNIT = 0.229 * 2 * math.pi / 60


class ServoPhysics(Protocol):
    """What moves the servos of a chain instead of the emulator's own first-order lag, in raw servo units and chain
    order ``k`` (the order of the chain's ``ids``)."""

    def drive(self, k: int, on: bool, goal_ticks: int) -> None:
        """Servo ``k``'s position loop: ``on`` (torque enabled in position mode) toward ``goal_ticks`` (the goal
        clamped into the position limits), or no drive."""
        ...

    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every servo's ``(present position [ticks, float], velocity [ticks/s], current [present-current
        units])``."""
        ...


class EmulatedServo:
    """One servo's control table and motion state (position in ticks, float); with :attr:`physics` set (by the
    chain) its motion is the physics' (:class:`ServoPhysics`)."""

    def __init__(self, ident: int, position_ticks: float, model: int) -> None:
        self.mem = bytearray(dp.TABLE_SIZE)
        self.valid = {a for it in T.values() for a in range(it.addr, it.addr + it.size)}
        self._set("model_number", model)
        self._set("firmware_version", FIRMWARE)
        self._set("id", ident)
        self._set("baud_rate", 1)
        self._set("return_delay_time", 0)
        self._set("operating_mode", 3)
        self._set("temperature_limit", 80)
        self._set("max_voltage_limit", 160)
        self._set("min_voltage_limit", 95)
        self._set("current_limit", 1193)
        self._set("velocity_limit", 200)
        self._set("max_position_limit", 4095)
        self._set("min_position_limit", 0)
        self._set("shutdown", DEFAULT_SHUTDOWN)
        self._set("status_return_level", 2)
        self._set("position_p_gain", 800)
        self._set("present_input_voltage", 120)
        self._set("present_temperature", 30)
        self.pos = float(position_ticks)
        self.vel = 0.0  # ticks/s
        self.physics: ServoPhysics | None = None
        self.k = 0                 # index in the chain (the physics' order)
        self.current = 0.0         # present-current units, from the physics
        self._set("goal_position", int(round(position_ticks)))
        self._publish()
        self.packets = 0

    @property
    def ident(self) -> int:
        return self.mem[T["id"].addr]

    def get(self, name: str) -> int:
        return dp.from_bytes(T[name], self.mem[T[name].addr:])

    def _set(self, name: str, value: int) -> None:
        it = T[name]
        self.mem[it.addr: it.addr + it.size] = dp.to_bytes(it, value)

    def _publish(self) -> None:
        self._set("present_position", int(round(self.pos)))
        self._set("present_velocity", int(round(self.vel * RAD_PER_TICK / RAD_S_PER_UNIT)))
        if self.physics is not None:
            cur = float(round(self.current))
        else:
            cur = 2.0 * (self.get("goal_position") - self.pos) if self.get("torque_enable") else 0.0
        self._set("present_current", int(max(-self.get("current_limit"), min(self.get("current_limit"), cur))))
        self._set("moving", int(abs(self.vel) > 1.0))

    def drive_physics(self) -> None:
        """Hand the position loop's state (torque, mode, goal within the position limits) to the physics."""
        if self.physics is not None:
            goal = min(max(self.get("goal_position"), self.get("min_position_limit")), self.get("max_position_limit"))
            self.physics.drive(self.k, bool(self.get("torque_enable")) and self.get("operating_mode") == 3, goal)

    def sense(self, pos_ticks: float, vel_ticks_s: float, current_units: float) -> None:
        """The physics' reading becomes the present position, velocity and current."""
        self.pos, self.vel, self.current = float(pos_ticks), float(vel_ticks_s), float(current_units)
        self._publish()

    def step(self, dt: float) -> None:
        """Advance the position loop by ``dt`` [s] (with a physics: nothing, the physics moves the servo)."""
        if self.physics is not None:
            return
        if self.get("torque_enable") and self.get("operating_mode") == 3:
            goal = min(max(self.get("goal_position"), self.get("min_position_limit")), self.get("max_position_limit"))
            tau = 0.02 * 800.0 / max(self.get("position_p_gain"), 1)
            vmax = self.get("velocity_limit") * RAD_S_PER_UNIT / RAD_PER_TICK
            v = max(-vmax, min(vmax, (goal - self.pos) / tau))
            self.pos += v * dt if abs(v * dt) < abs(goal - self.pos) else goal - self.pos
            self.vel = v
        else:
            self.vel = 0.0
        self._publish()

    @property
    def alert(self) -> bool:
        return self.get("hardware_error_status") != 0

    def raise_hw_error(self, bits: int) -> None:
        self._set("hardware_error_status", self.get("hardware_error_status") | bits)
        if bits & self.get("shutdown"):
            self._set("torque_enable", 0)
            self.drive_physics()

    def check_range(self, addr: int, n: int) -> int:
        """Result code for accessing ``n`` bytes at ``addr`` (0 when allowed for reading)."""
        if n <= 0 or addr + n > dp.TABLE_SIZE:
            return dp.Result.DATA_RANGE
        return dp.Result.OK

    def write(self, addr: int, data: bytes) -> int:
        """Write ``data`` at ``addr``; returns the result code (nothing is written on an error)."""
        r = self.check_range(addr, len(data))
        if r:
            return r
        for a in range(addr, addr + len(data)):
            if a not in self.valid:
                return dp.Result.ACCESS
        for it in T.values():
            if it.addr < addr + len(data) and addr < it.addr + it.size:
                if it.read_only or (it.eeprom and self.get("torque_enable")):
                    return dp.Result.ACCESS
        if addr <= T["torque_enable"].addr < addr + len(data) and data[T["torque_enable"].addr - addr] \
                and self.alert:
            return dp.Result.ACCESS  # a servo with a hardware error refuses the torque until rebooted
        self.mem[addr: addr + len(data)] = data
        self.drive_physics()
        if addr <= T["torque_enable"].addr < addr + len(data):
            self._publish()
        return dp.Result.OK


class DynamixelChainEmulator(PtyDevice):
    """``ids`` servos on one emulated RS-485 chain. ``positions_rad`` [rad, raw servo angle, 0..2 pi] start them
    (default the centre, 2048 ticks). ``physics``: what moves them (:class:`ServoPhysics`; default the emulator's
    own first-order lag); the servos start from its state, torque off."""

    idle_s = 0.002

    def __init__(self, ids: list[int] | tuple[int, ...], faults: Faults | None = None,
                 positions_rad: list[float] | None = None, model: int = MODEL_XM430_W210,
                 rt_priority: int | None = None, physics: ServoPhysics | None = None) -> None:
        super().__init__(rt_priority=rt_priority)
        pos = positions_rad if positions_rad is not None else [math.pi] * len(ids)
        self.servos = [EmulatedServo(i, p / RAD_PER_TICK, model) for i, p in zip(ids, pos)]
        self.faults = faults if faults is not None else Faults()
        self.parser = dp.PacketParser()
        self.requests = 0
        self._out = bytearray()
        self._t_ns = time.monotonic_ns()
        self.physics = physics
        self._pending_hw: list[tuple[int, int]] = []   # hardware errors asked for from a signal handler
        if physics is not None:
            self.idle_s = 0.05      # nothing moves between packets: the idle wake-up only applies pending errors
            for k, s in enumerate(self.servos):
                s.physics, s.k = physics, k
            self._sense()
            for s in self.servos:
                s._set("goal_position", int(round(s.pos)))
                s.drive_physics()

    # ------------------------------------------------------------------ control from tests
    def servo(self, ident: int) -> EmulatedServo:
        return next(s for s in self.servos if s.ident == ident)

    def inject_hw_error(self, ident: int, bits: int) -> None:
        with self._lock:
            self.servo(ident).raise_hw_error(bits)

    def request_hw_error(self, ident: int, bits: int) -> None:
        """:meth:`inject_hw_error` from a signal handler: applied by the device thread at its next wake-up (the
        handler may interrupt a thread that holds the physics' lock, which the device thread may be waiting for)."""
        self._pending_hw.append((ident, bits))

    def set_temperature(self, ident: int, celsius: int) -> None:
        with self._lock:
            s = self.servo(ident)
            s._set("present_temperature", celsius)
            if celsius > s.get("temperature_limit"):
                s.raise_hw_error(dp.HwError.OVERHEATING)

    # ------------------------------------------------------------------ the firmware
    def _sense(self) -> None:
        """Every servo's present state from the physics (one call for the chain)."""
        assert self.physics is not None
        pos, vel, cur = self.physics.state()
        for k, s in enumerate(self.servos):
            s.sense(pos[k], vel[k], cur[k])

    def _apply_pending(self) -> None:
        while self._pending_hw:
            ident, bits = self._pending_hw.pop(0)
            self.servo(ident).raise_hw_error(bits)

    def _advance(self, t_ns: int) -> None:
        self._apply_pending()
        if self.physics is not None:
            self._sense()
            return
        dt = min((t_ns - self._t_ns) * 1e-9, 0.05)
        self._t_ns = t_ns
        if dt > 0:
            for s in self.servos:
                s.step(dt)

    def on_idle(self, t_ns: int) -> None:
        if self.physics is not None:
            self._apply_pending()
            return
        self._advance(t_ns)

    def on_bytes(self, data: bytes, t_ns: int) -> None:
        items = self.parser.feed(data)
        if self.faults.dead:
            return
        self._advance(t_ns)
        for it in items:
            self.requests += 1
            if isinstance(it, dp.BadCrc):
                s = self._present(it.ident)
                if s is not None:
                    self._status(s, dp.Result.CRC)
            else:
                self._handle(it)
            if self._out:
                self.send(bytes(self._out))
                self._out.clear()

    def _present(self, ident: int) -> EmulatedServo | None:
        if ident in self.faults.missing:
            return None
        for s in self.servos:
            if s.ident == ident:
                return s
        return None

    def _status(self, s: EmulatedServo, result: int, data: bytes = b"", kind: str = "write") -> None:
        level = s.get("status_return_level")
        if (kind == "write" and level < 2) or (kind == "read" and level < 1):
            return
        f = self.faults
        if f.hit("drop"):
            return
        err = (dp.ALERT if s.alert else 0) | (result & 0x7F)
        pkt = dp.encode_status(s.ident, err, data if not result else b"")
        pkt = f.corrupt_bytes(pkt)
        delay = s.get("return_delay_time") * 2e-6
        if f.hit("delay"):
            delay += f.delay_s
        if delay:
            if self._out:
                self.send(bytes(self._out))
                self._out.clear()
            time.sleep(delay)
        self._out += pkt

    def _read(self, s: EmulatedServo, addr: int, n: int) -> None:
        r = s.check_range(addr, n)
        self._status(s, r, bytes(s.mem[addr: addr + n]) if not r else b"", kind="read")

    def _handle(self, pk: dp.Packet) -> None:
        inst, p = pk.inst, pk.params
        if pk.ident == dp.BROADCAST_ID:
            if inst == dp.Inst.PING:  # every servo answers, in ID order
                for s in sorted((x for x in self.servos if x.ident not in self.faults.missing), key=lambda x: x.ident):
                    self._status(s, 0, dp.u16(s.get("model_number")) + bytes((s.get("firmware_version"),)),
                                 kind="ping")
            elif inst == dp.Inst.SYNC_READ and len(p) >= 4:
                addr, n = struct.unpack_from("<HH", p)
                for ident in p[4:]:
                    s = self._present(ident)
                    if s is not None:
                        s.packets += 1
                        self._read(s, addr, n)
            elif inst == dp.Inst.SYNC_WRITE and len(p) >= 4:
                addr, n = struct.unpack_from("<HH", p)
                rows = p[4:]
                if n and len(rows) % (n + 1) == 0:
                    for k in range(0, len(rows), n + 1):
                        s = self._present(rows[k])
                        if s is not None:
                            s.packets += 1
                            s.write(addr, rows[k + 1: k + 1 + n])
            elif inst == dp.Inst.WRITE and len(p) > 2:
                addr = p[0] | (p[1] << 8)
                for s in self.servos:
                    if s.ident not in self.faults.missing:
                        s.write(addr, p[2:])
            return
        s = self._present(pk.ident)
        if s is None:
            return
        s.packets += 1
        if inst == dp.Inst.PING:
            self._status(s, 0, dp.u16(s.get("model_number")) + bytes((s.get("firmware_version"),)), kind="ping")
        elif inst == dp.Inst.READ:
            if len(p) != 4:
                self._status(s, dp.Result.DATA_LENGTH, kind="read")
                return
            addr, n = struct.unpack("<HH", p)
            self._read(s, addr, n)
        elif inst == dp.Inst.WRITE:
            if len(p) < 3:
                self._status(s, dp.Result.DATA_LENGTH)
                return
            self._status(s, s.write(p[0] | (p[1] << 8), p[2:]))
        elif inst == dp.Inst.REBOOT:
            self._status(s, 0)
            s._set("hardware_error_status", 0)
            s._set("torque_enable", 0)
            s.drive_physics()
            s._publish()
        else:
            self._status(s, dp.Result.INSTRUCTION)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bruce.hw.dynamixel_emulator", description=__doc__.splitlines()[0])
    ap.add_argument("--ports-file", required=True, help="where to write the JSON with the pty name")
    ap.add_argument("--ids", required=True, help="servo IDs, comma-separated (config/hardware.toml [dynamixel] ids)")
    ap.add_argument("--positions", help="start angles [rad, raw servo angle 0..2 pi], comma-separated (default pi)")
    ap.add_argument("--inject", action="append", default=[], metavar="KIND:RATE", help="fault injection")
    ap.add_argument("--fault-id", type=int, help="servo that SIGUSR1 (overload) / SIGUSR2 (overheating) hit "
                    "(default: the third ID, the right elbow)")
    a = ap.parse_args(argv)
    ids = [int(x) for x in a.ids.split(",")]
    pos = [float(x) for x in a.positions.split(",")] if a.positions else None
    emu = DynamixelChainEmulator(ids, Faults.parse(a.inject), positions_rad=pos).start()
    target = a.fault_id if a.fault_id is not None else ids[min(2, len(ids) - 1)]
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGUSR1, lambda *_: emu.inject_hw_error(target, dp.HwError.OVERLOAD))
    signal.signal(signal.SIGUSR2, lambda *_: emu.inject_hw_error(target, dp.HwError.OVERHEATING))
    try:
        tmp = Path(a.ports_file).with_suffix(".tmp")
        tmp.write_text(json.dumps({"dynamixel": emu.port, "pid": os.getpid()}))
        os.replace(tmp, a.ports_file)
        parent = os.getppid()
        while not stop.is_set() and os.getppid() == parent:   # a killed parent re-parents us: its chain goes too
            stop.wait(0.1)
    finally:
        emu.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
