"""The arms' Dynamixel servos (protocol 2.0) through the vendor's own library, ``dynamixel-sdk``.

Per cycle (100 Hz, ``[dynamixel] rate_hz``): one SYNC_WRITE of the goal positions, then one SYNC_READ of present
current, velocity and position (one contiguous block, addresses 126..135) from every servo. Joint angles:
``q = sign * (ticks * rad_per_tick - offset)`` (robot data: offsets pi on all six, elbow signs inverted).

What the library does not give, added here:

- **hard timeouts**: the library's ``PortHandler`` gives every transaction ``wire time + 2 x 16 ms (an FTDI's
  default latency timer) + 2 ms`` = ~34 ms; :class:`BoundedPortHandler` uses the configured latency timer (1 ms
  once ``latency_timer`` is set, as BRUCE-OP does at boot) and margin instead, so a silent servo costs one
  deadline, not a stalled arm loop. The library measures that deadline with ``time.time()`` and polls the port with
  ``timeout=0`` reads (it spins: :meth:`BoundedPortHandler.readPort` waits in ``select`` instead);
- **the error byte of every status**: ``GroupSyncRead`` drops it (and its ``readRx`` discards a reply of another
  ID while waiting, so one silent servo also loses the next one's reply), so the sync read is the library's own
  ``syncReadTx`` + ``rxPacket``, replies matched by ID, each servo's ERR byte kept; an alert bit (0x80) means a hardware
  error: the driver reads Hardware Error Status (70) and, for overload, overheating, electrical shock, encoder or
  input-voltage errors, switches the torque of every arm servo off and reports which servo and what (latched:
  the servo needs a REBOOT, :meth:`DynamixelArms.reboot`); Hardware Error Status and temperature are also read
  round-robin every ``status_every`` cycles;
- **misses**: a servo silent ``max_consecutive_misses`` cycles in a row is a fault (torque off, reported);
  ``fresh`` says which readings are new, old values are never reported as new;
- the library's ``port.is_using`` flag stays set if a call raises half-way; every call here clears it;
- an error status carries no data, but the library's ``readTxRx``/``readRx`` then return the packet's CRC bytes as
  data (and ``read4ByteTxRx`` raises IndexError): only the ERR byte of such a reply is used.
"""

from __future__ import annotations

import select
import time
from collections import Counter
from dataclasses import dataclass, fields

import dynamixel_sdk as sdk
import numpy as np

from bruce.config import RobotConfig, load_robot, load_toml
from bruce.errors import ConfigError
from bruce.hw import dynamixel_protocol as dp
from bruce.hw.backend import HardwareError
from bruce.model.arms import load_arms

T = dp.TABLE


@dataclass(frozen=True)
class DynamixelSettings:
    """``config/hardware.toml [dynamixel]`` (see the file for each key's meaning and source), and the joint limits
    of ``config/robot.toml [arms]`` (``lower_rad``/``upper_rad``, servo order: the one copy of the arm limits)."""

    port: str
    baud: int
    ids: tuple[int, ...]
    names: tuple[str, ...]
    rate_hz: float
    latency_timer_ms: float
    timeout_margin_s: float
    ping_attempts: int
    max_consecutive_misses: int
    status_every: int
    position_p_gain: int
    return_delay_time: int
    temperature_warn_c: float
    rad_per_tick: float
    rad_s_per_unit: float
    amp_per_unit: float
    goal_speed_rad_s: float
    offsets_rad: tuple[float, ...]
    signs: tuple[float, ...]
    lower_rad: tuple[float, ...]
    upper_rad: tuple[float, ...]


_FROM_ROBOT = ("lower_rad", "upper_rad")
"""Fields taken from ``config/robot.toml [arms]`` (the joint limits), not from hardware.toml."""


def load_dynamixel(path: str = "hardware", robot: RobotConfig | None = None) -> DynamixelSettings:
    """Parse the ``[dynamixel]`` section of ``config/hardware.toml`` (every key required) and take the joint limits
    from ``robot`` (default: ``config/robot.toml``) ``[arms]``, whose joint order is the servo order."""
    d = dict(load_toml(path).get("dynamixel", {}))
    names = {f.name for f in fields(DynamixelSettings)} - set(_FROM_ROBOT)
    if set(d) != names:
        missing, unknown = sorted(names - set(d)), sorted(set(d) - names)
        raise ConfigError(f"hardware.toml [dynamixel]: missing keys {missing}, unknown keys {unknown}")
    d = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
    arms = load_arms(robot if robot is not None else load_robot())
    if tuple(d["names"]) != tuple(j.name.rsplit("_", 1)[1] + "_" + j.name.rsplit("_", 1)[0] for j in arms.joints):
        raise ConfigError(f"hardware.toml [dynamixel] names {list(d['names'])}: not the joint order of robot.toml "
                          "[arms] (right arm first: shoulder pitch, shoulder roll, elbow)")
    d["lower_rad"], d["upper_rad"] = tuple(float(x) for x in arms.lower), tuple(float(x) for x in arms.upper)
    n = len(d["ids"])
    for k in ("names", "offsets_rad", "signs", "lower_rad", "upper_rad"):
        if len(d[k]) != n:
            raise ConfigError(f"hardware.toml [dynamixel] {k}: {len(d[k])} entries for {n} ids")
    return DynamixelSettings(**d)


class BoundedPortHandler(sdk.PortHandler):
    """The library's port with the deadline ``wire time + 2 x latency_timer + margin`` [ms] instead of its fixed
    2 x 16 ms + 2 ms."""

    def __init__(self, port_name: str, latency_timer_ms: float, margin_s: float) -> None:
        super().__init__(port_name)
        self.extra_ms = 2.0 * latency_timer_ms + margin_s * 1e3

    def setPacketTimeout(self, packet_length):  # noqa: N802 - the library's name
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.tx_time_per_byte * packet_length + self.extra_ms

    def readPort(self, length):  # noqa: N802 - the library's name
        """Wait in ``select`` for the first byte, up to the transaction's deadline, then read what is there. The
        library opens the port with ``timeout=0`` and calls this in a loop until the packet or the deadline: a spin
        that took a whole core for every reply wait (measured: 7.8 ms of CPU per 10 ms arm cycle against the
        emulator at load 11, and the HIL driver's BEAR start-up timed out beside it)."""
        if length > 0:
            left_ms = self.packet_timeout - (self.getCurrentTime() - self.packet_start_time)
            if left_ms > 0:
                select.select([self.ser.fileno()], [], [], left_ms * 1e-3)
        return self.ser.read(length)


@dataclass
class ArmMeasurement:
    """One cycle's readings, in joint space and servo order: ``q`` [rad], ``dq`` [rad/s], ``current`` [A]
    (sign as the joint); ``fresh[k]`` False when servo k did not answer this cycle (last good values kept)."""

    q: np.ndarray
    dq: np.ndarray
    current: np.ndarray
    fresh: np.ndarray
    t_ns: int
    faulted: bool
    fault_reason: str


class DynamixelArms:
    def __init__(self, settings: DynamixelSettings, port: str | None = None) -> None:
        self.s = settings
        self.ids = tuple(settings.ids)
        self.n = len(self.ids)
        self.port_name = port or settings.port
        self.sign = np.asarray(settings.signs, float)
        self.offset = np.asarray(settings.offsets_rad, float)
        self.lower = np.asarray(settings.lower_rad, float)
        self.upper = np.asarray(settings.upper_rad, float)
        self.ph = sdk.PacketHandler(2.0)
        self.port = BoundedPortHandler(self.port_name, settings.latency_timer_ms, settings.timeout_margin_s)
        self.counters: Counter = Counter()
        self.misses = {i: 0 for i in self.ids}
        self.err_seen: dict[int, int] = {i: 0 for i in self.ids}
        self.temperature: dict[int, int] = {}
        self.hw_errors: dict[int, list[str]] = {}
        self._q = np.zeros(self.n)
        self._dq = np.zeros(self.n)
        self._i = np.zeros(self.n)
        self.enabled = False
        self.fault = ""
        self._cycle = 0
        self._writer = sdk.GroupSyncWrite(self.port, self.ph, T["goal_position"].addr, 4)
        self._opened = False
        self.last_latency_ns = 0

    # ------------------------------------------------------------------ port and single calls
    def open(self) -> "DynamixelArms":
        try:
            ok = self.port.openPort() and self.port.setBaudRate(self.s.baud)
        except Exception as e:  # noqa: BLE001 - pyserial raises several types for a missing/busy port
            raise HardwareError(f"cannot open Dynamixel port {self.port_name}: {e}") from None
        if not ok:
            raise HardwareError(f"Dynamixel port {self.port_name}: baud {self.s.baud} not supported")
        self._opened = True
        return self

    def close(self) -> None:
        if self._opened:
            try:
                self.torque_off()
            finally:
                self.port.closePort()
                self._opened = False

    def _call(self, fn, *args):
        """One library call (``fn(port, *args)``); the port is never left marked busy."""
        try:
            return fn(self.port, *args)
        except Exception as e:  # noqa: BLE001 - a serial error mid-call must not leave is_using set
            self.counters["io_errors"] += 1
            self.port.is_using = False
            raise HardwareError(f"Dynamixel port {self.port_name}: {e}") from None

    def _count(self, res: int) -> None:
        if res == sdk.COMM_SUCCESS:
            self.counters["ok"] += 1
        elif res == sdk.COMM_RX_TIMEOUT:
            self.counters["timeouts"] += 1
        elif res == sdk.COMM_RX_CORRUPT:
            self.counters["corrupt"] += 1
        else:
            self.counters[f"comm_{-res}"] += 1

    def ping(self, ident: int, attempts: int = 1) -> tuple[int, int] | None:
        """``(model_number, err)`` of servo ``ident``, or None after ``attempts`` deadlines."""
        for _ in range(attempts):
            t0 = time.perf_counter_ns()
            model, res, err = self._call(self.ph.ping, ident)
            self._count(res)
            self.last_latency_ns = time.perf_counter_ns() - t0
            if res == sdk.COMM_SUCCESS:
                return model, err
        return None

    def read(self, ident: int, name: str) -> tuple[int, int] | None:
        """``(value, err)`` of one control-table item, or None."""
        it = T[name]
        data, res, err = self._call(self.ph.readTxRx, ident, it.addr, it.size)
        self._count(res)
        if res == sdk.COMM_SUCCESS and err & 0x7F:  # an error status has no data (the library hands over its CRC)
            self.counters[f"status_{dp.result_name(err)}"] += 1
            return None
        if res != sdk.COMM_SUCCESS or len(data) != it.size:
            return None
        return dp.from_bytes(it, bytes(data)), err

    def write(self, ident: int, name: str, value: int) -> int | None:
        """Write one item; the status ERR byte, or None without a status."""
        it = T[name]
        res, err = self._call(self.ph.writeTxRx, ident, it.addr, it.size, list(dp.to_bytes(it, value)))
        self._count(res)
        return err if res == sdk.COMM_SUCCESS else None

    def torque_off(self) -> None:
        """Torque off on every servo: one broadcast (no status) then one unicast each (bounded)."""
        it = T["torque_enable"]
        self._call(self.ph.write1ByteTxOnly, dp.BROADCAST_ID, it.addr, 0)
        for i in self.ids:
            self.write(i, "torque_enable", 0)
        self.enabled = False

    def reboot(self, ident: int) -> bool:
        """REBOOT one servo (clears its hardware error; torque off after it)."""
        res, _err = self._call(self.ph.reboot, ident)
        self._count(res)
        return res == sdk.COMM_SUCCESS

    # ------------------------------------------------------------------ start-up
    def start(self) -> dict[str, object]:
        """Open, ping every servo, refuse one with a hardware error, torque off, write and read back the
        configuration (EEPROM items only when they differ: flash wear)."""
        if not self._opened:
            self.open()
        models, missing = {}, []
        for i in self.ids:
            r = self.ping(i, self.s.ping_attempts)
            if r is None:
                missing.append(i)
            else:
                models[i] = r[0]
        if missing:
            raise HardwareError(f"Dynamixel servos {missing} do not answer on {self.port_name}")
        bad = {}
        for i in self.ids:
            # as many attempts as a ping gets: one dropped or late reply at start-up is not a broken servo
            r = None
            for _ in range(self.s.ping_attempts):
                r = self.read(i, "hardware_error_status")
                if r is not None:
                    break
            if r is None:
                raise HardwareError(f"Dynamixel {i}: hardware error status not readable")
            if r[0]:
                bad[i] = dp.hw_error_names(r[0])
        if bad:
            self.hw_errors = bad
            raise HardwareError(f"Dynamixel hardware errors {bad}: check the arm, then reboot the servos")
        self.torque_off()
        want = {"operating_mode": 3, "return_delay_time": self.s.return_delay_time,
                "position_p_gain": self.s.position_p_gain}
        for i in self.ids:
            for name, v in want.items():
                r = self._read_retry(i, name)
                if r is None or r[0] != v:
                    self.write(i, name, v)      # a lost status is no failure: the read-back decides
                    r = self._read_retry(i, name)
                if r is None or r[0] != v:
                    raise HardwareError(f"Dynamixel {i}: {name} reads {r and r[0]!r}, want {v}")
        self.fault = ""
        return {"ids": list(self.ids), "models": {str(i): m for i, m in models.items()}, "config_verified": True,
                "port": self.port_name}

    def _read_retry(self, ident: int, name: str) -> tuple[int, int] | None:
        """:meth:`read` up to ``ping_attempts`` times (start-up: one lost or corrupted reply is not a fault)."""
        for _ in range(max(1, self.s.ping_attempts)):
            r = self.read(ident, name)
            if r is not None:
                return r
        return None

    def enable(self) -> None:
        """Hold where the arms are (goal = present position), then torque on. Up to ``ping_attempts`` sync reads
        to hear every servo, and as many writes of each torque enable to get its status (a lost reply at start-up
        is not a broken servo; a refused enable is)."""
        held = np.zeros(self.n, bool)
        for _ in range(max(1, self.s.ping_attempts)):
            m = self.cycle(None)
            held |= m.fresh
            if held.all():
                break
        if not held.all():
            raise HardwareError("Dynamixel: cannot read every arm position before enabling")
        self._write_goals(self._q)
        for i in self.ids:
            err = None
            for _ in range(max(1, self.s.ping_attempts)):
                err = self.write(i, "torque_enable", 1)
                if err is not None:
                    break
            if err is None or err & 0x7F:
                self.torque_off()
                raise HardwareError(f"Dynamixel {i}: torque enable refused ({err!r})")
        self.enabled = True

    # ------------------------------------------------------------------ the cycle
    def to_ticks(self, q: np.ndarray) -> np.ndarray:
        q = np.clip(np.asarray(q, float), self.lower, self.upper)
        return np.rint((self.sign * q + self.offset) / self.s.rad_per_tick).astype(np.int64)

    def _write_goals(self, q: np.ndarray) -> None:
        w = self._writer
        for i, t in zip(self.ids, self.to_ticks(q)):
            data = list(dp.to_bytes(T["goal_position"], int(t)))
            if not w.changeParam(i, data):
                w.addParam(i, data)
        self._call(lambda _port: w.txPacket())

    def _sync_read(self) -> dict[int, tuple[bytes, int]]:
        """One SYNC_READ of the state block: ``{id: (data, err)}`` of the servos that answered. The statuses are
        taken with the library's ``rxPacket`` and matched by ID (its ``readRx`` discards a packet of another ID
        while waiting for the next one, so one silent servo would also lose its successor's reply); one deadline
        for the whole sync read."""
        addr, ln = dp.STATE_BLOCK
        res = self._call(self.ph.syncReadTx, addr, ln, list(self.ids), self.n, False)
        out: dict[int, tuple[bytes, int]] = {}
        if res != sdk.COMM_SUCCESS:
            self._count(res)
            return out
        for _ in range(2 * self.n):  # bounded: each call consumes a packet or ends at the deadline
            rx, res = self._call(self.ph.rxPacket, False)
            if res == sdk.COMM_RX_TIMEOUT:
                break
            if res != sdk.COMM_SUCCESS:
                self._count(res)
                continue
            ident, err = rx[4], rx[8]
            if ident not in self.misses or ident in out:
                self.counters["unexpected_id"] += 1
                continue
            if err & 0x7F:
                self.counters[f"status_{dp.result_name(err)}"] += 1
                continue
            data = bytes(rx[9: 9 + ln])
            if len(data) != ln:
                self.counters["bad_length"] += 1
                continue
            self.counters["ok"] += 1
            out[ident] = (data, err)
            if len(out) == self.n:
                break
        missed = self.n - len(out)
        if missed:
            self.counters["timeouts"] += missed
        self.port.is_using = False
        return out

    def cycle(self, q_goal: np.ndarray | None) -> ArmMeasurement:
        """Goals (joint space [rad], clamped into the limits; None: no write), then one sync read."""
        self._cycle += 1
        if q_goal is not None and self.enabled and not self.fault:
            self._write_goals(q_goal)
        got = self._sync_read()
        fresh = np.zeros(self.n, bool)
        alerts = []
        for k, i in enumerate(self.ids):
            if i not in got:
                self.misses[i] += 1
                continue
            data, err = got[i]
            self.misses[i] = 0
            fresh[k] = True
            cur, vel, pos = (int.from_bytes(data[0:2], "little", signed=True),
                             int.from_bytes(data[2:6], "little", signed=True),
                             int.from_bytes(data[6:10], "little", signed=True))
            self._q[k] = self.sign[k] * (pos * self.s.rad_per_tick - self.offset[k])
            self._dq[k] = self.sign[k] * vel * self.s.rad_s_per_unit
            self._i[k] = self.sign[k] * cur * self.s.amp_per_unit
            if err:
                self.err_seen[i] += 1
            if err & dp.ALERT:
                alerts.append(i)
        if self.s.status_every and self._cycle % self.s.status_every == 0:
            i = self.ids[(self._cycle // self.s.status_every) % self.n]
            r = self.read(i, "present_temperature")
            if r is not None:
                self.temperature[i] = r[0]
                if r[0] >= self.s.temperature_warn_c:
                    self.counters["hot"] += 1
            if i not in alerts:
                alerts.append(i)
        for i in alerts:
            r = self.read(i, "hardware_error_status")
            if r is not None and r[0]:
                self.hw_errors[i] = dp.hw_error_names(r[0])
        if self.hw_errors and not self.fault:
            self.fault = "hardware error: " + ", ".join(
                f"{self.s.names[self.ids.index(i)]} (id {i}) {'+'.join(v)}" for i, v in sorted(self.hw_errors.items()))
        silent = [self.s.names[k] for k, i in enumerate(self.ids) if self.misses[i] >= self.s.max_consecutive_misses]
        if silent and not self.fault:
            self.fault = f"silent: {silent}"
        if self.fault and self.enabled:
            self.torque_off()
            self.counters["torque_off_on_fault"] += 1
        return ArmMeasurement(self._q.copy(), self._dq.copy(), self._i.copy(), fresh, time.monotonic_ns(),
                              bool(self.fault), self.fault)

    def health(self) -> dict[str, object]:
        return {"bus": dict(self.counters), "misses": {str(i): v for i, v in self.misses.items()},
                "err_seen": {str(i): v for i, v in self.err_seen.items()},
                "temperature_c": {str(i): v for i, v in self.temperature.items()},
                "hardware_errors": {str(i): v for i, v in self.hw_errors.items()}, "fault": self.fault,
                "enabled": self.enabled}
