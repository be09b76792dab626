"""BEAR driver: bounded transactions on one RS-485 chain (:class:`BearBus`) and the actuator backend built on it
(:class:`BearBackend`).

Every transaction: flush stale input, send, then collect replies until all expected motors answered or the
deadline passes (wire time of request and replies + ``timeout_margin_s``); garbage is skipped by the
resynchronising parser; each reply is checked for checksum, length, ID, duplicates and ERR bit 7. Retries are
bounded (bulk: only the motors that did not answer are asked again). Nothing waits without a deadline.
"""

from __future__ import annotations

import time
from typing import Any
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from bruce.hw import bear_protocol as bp
from bruce.hw.backend import ActuatorCommand, ActuatorMeasurement, HardwareError, MotorCounters
from bruce.hw.link import LinkError, SerialLink
from bruce.hw.settings import BearSettings

S, C = bp.STAT, bp.CFG
READ_FAST = (S["present_position"], S["present_velocity"], S["present_iq"])
READ_STATUS = (S["torque_enable"], S["winding_temperature"], S["input_voltage"])
WRITE_TORQUE = (S["goal_iq"],)
WRITE_FORCE = (S["goal_iq"], S["goal_position"], S["goal_velocity"])
_ESTOP = int(bp.ErrBit.ESTOP)
_FAULTS = int(bp.FAULT_MASK & ~bp.ErrBit.ESTOP)  # faults other than E-STOP
_DAMPING = int(bp.TorqueEnable.DAMPING)
_DISABLED = int(bp.TorqueEnable.DISABLED)
_POS_RANGE = 8 * np.pi + 1.0  # rad: the BEAR's position register range [HP 4.1] plus slack
_POS_SLACK = 0.05  # rad allowed beyond the velocity-limit bound between two good readings
_ENABLE_READBACK_ATTEMPTS = 3  # bulk reads of torque_enable after enabling, for motors that did not reply


@dataclass
class BulkResult:
    values: dict[int, list[float | int]] = field(default_factory=dict)
    err: dict[int, int] = field(default_factory=dict)
    missing: list[int] = field(default_factory=list)


class BearBus:
    """Transactions on one chain. ``margin_s`` is added to the wire time of each transaction; ``retries`` bounds
    the re-asks of a bulk cycle. Counters: :attr:`counters` (bus) and :attr:`motors` (per ID)."""

    def __init__(self, link: SerialLink, margin_s: float = 0.002, retries: int = 1) -> None:
        self.link = link
        self.baud = link.baud
        self.margin_ns = int(margin_s * 1e9)
        self.retries = int(retries)
        self.parser = bp.FrameParser()
        self.counters: Counter = Counter()
        self.motors: dict[int, MotorCounters] = {}
        self.last_latency_ns = 0
        self._encoders: dict[tuple, bp.BulkEncoder] = {}

    def motor(self, ident: int) -> MotorCounters:
        m = self.motors.get(ident)
        if m is None:
            m = self.motors[ident] = MotorCounters()
        return m

    # ------------------------------------------------------------------ primitives
    def _deadline(self, tx: int, rx: int) -> int:
        return time.monotonic_ns() + int(bp.wire_time_s(tx + rx, self.baud) * 1e9) + self.margin_ns

    def _send(self, pkt: bytes) -> None:
        stale = self.link.flush_input()
        if stale:
            self.counters["stale_bytes"] += stale
        self.parser.reset()
        self.link.write(pkt)
        self.counters["tx_packets"] += 1

    def _collect(self, expected: set[int], n_regs: int | None, deadline: int) -> dict[int, bp.Frame]:
        """Replies from ``expected`` IDs until all arrived or ``deadline``; ``n_regs=None`` accepts any length."""
        got: dict[int, bp.Frame] = {}
        parser = self.parser
        g0, c0 = parser.garbage_bytes, parser.checksum_errors
        try:
            while len(got) < len(expected):
                data = self.link.read_until(deadline)
                if data:
                    for fr in parser.feed(data):
                        ident, code, payload = fr
                        if n_regs is None:
                            ok_len = len(payload) % 4 == 0
                        else:
                            ok_len = len(payload) == 4 * n_regs
                        if ok_len and ident in expected and ident not in got and code & 0x80:
                            got[ident] = fr
                        else:  # the reason, for the counters
                            n = len(payload) // 4 if n_regs is None else n_regs
                            self.counters[bp.classify_status(fr, n, expected, got) if ok_len else "bad_length"] += 1
                if time.monotonic_ns() >= deadline:
                    break
        finally:
            self.counters["garbage_bytes"] += parser.garbage_bytes - g0
            self.counters["checksum_errors"] += parser.checksum_errors - c0
        return got

    def _note_err(self, ident: int, err: int) -> None:
        m = self.motor(ident)
        if err != bp.ERR_OK:
            for name in bp.decode_err(err).names():
                m.err_bits[name] = m.err_bits.get(name, 0) + 1

    def _single(self, ident: int, pkt: bytes, n_regs: int | None, attempts: int) -> bp.Frame | None:
        rx = bp.reply_size(n_regs if n_regs is not None else 1)
        for a in range(max(1, attempts)):
            if a:
                self.counters["retries"] += 1
                self.motor(ident).retries += 1
            t0 = time.monotonic_ns()
            self._send(pkt)
            got = self._collect({ident}, n_regs, self._deadline(len(pkt), rx))
            if ident in got:
                self.last_latency_ns = time.monotonic_ns() - t0
                fr = got[ident]
                self._note_err(ident, fr.code)
                self.motor(ident).ok += 1
                return fr
            self.counters["timeouts"] += 1
            self.motor(ident).timeouts += 1
        return None

    # ------------------------------------------------------------------ instructions
    def ping(self, ident: int, attempts: int = 1) -> tuple[int, int | None] | None:
        """``(err, version or None)``, or None when the motor did not answer."""
        fr = self._single(ident, bp.encode_ping(ident), None, attempts)
        if fr is None:
            return None
        ver = int.from_bytes(fr.payload[:4], "little") if len(fr.payload) >= 4 else None
        return fr.code, ver

    def read(self, ident: int, regs: list[bp.Register] | tuple[bp.Register, ...],
             attempts: int = 2) -> tuple[list[float | int], int] | None:
        """``(values, err)`` of registers of one table, or None after ``attempts`` timeouts."""
        fr = self._single(ident, bp.encode_read(ident, list(regs)), len(regs), attempts)
        if fr is None:
            return None
        vals = bp.decode_values(regs, fr.payload)
        return (vals, fr.code) if vals is not None else None

    def write(self, ident: int, pairs: list[tuple[bp.Register, float | int]]) -> None:
        """WRITE_STAT / WRITE_CFG (no reply is expected: none is waited for)."""
        self._send(bp.encode_write(ident, pairs))

    def save_cfg(self, ident: int) -> None:
        self._send(bp.encode_save_cfg(ident))

    def bulk(self, ids: list[int] | tuple[int, ...], read: tuple[bp.Register, ...] | list[bp.Register],
             write: tuple[bp.Register, ...] | list[bp.Register] = (),
             values: list[list[float | int]] | None = None, flat: list[float | int] | None = None) -> BulkResult:
        """One BULK_COMM cycle with bounded retries of the motors that did not answer. Write values either as
        ``values`` (one row per motor) or ``flat`` (row-major; the precompiled fast path)."""
        res = BulkResult()
        w = len(write)
        if write and flat is None:
            flat = [x for row in values for x in row]
        pending = list(ids)
        t0 = time.monotonic_ns()
        unpack = bp.regs_struct(read).unpack if read else None
        for attempt in range(1 + self.retries):
            if attempt == 0:
                pkt = self._encoder(tuple(ids), tuple(read), tuple(write)).encode(flat if write else ())
            else:
                idx = {i: k for k, i in enumerate(ids)}
                rows = [flat[idx[i] * w: idx[i] * w + w] for i in pending] if write else ()
                pkt = bp.encode_bulk(pending, read, write, rows)
            self._send(pkt)
            if not read:
                return res
            got = self._collect(set(pending), len(read),
                                self._deadline(len(pkt), len(pending) * bp.reply_size(len(read))))
            for ident, fr in got.items():
                res.values[ident] = list(unpack(fr.payload))  # length checked by classify_status
                res.err[ident] = fr.code
                if fr.code != bp.ERR_OK:
                    self._note_err(ident, fr.code)
                m = self.motors.get(ident) or self.motor(ident)
                m.ok += 1
                m.consecutive_misses = 0
            pending = [i for i in pending if i not in got]
            if not pending:
                break
            if attempt < self.retries:
                self.counters["retries"] += 1
                for i in pending:
                    self.motor(i).retries += 1
        for i in pending:
            m = self.motor(i)
            m.timeouts += 1
            m.consecutive_misses += 1
        if pending:
            self.counters["timeouts"] += 1
        self.counters["cycles"] += 1
        self.last_latency_ns = time.monotonic_ns() - t0
        res.missing = pending
        return res

    def _encoder(self, ids: tuple[int, ...], read: tuple, write: tuple) -> bp.BulkEncoder:
        key = (ids, read, write)
        enc = self._encoders.get(key)
        if enc is None:
            enc = self._encoders[key] = bp.BulkEncoder(ids, read, write)
        return enc

    def health(self) -> dict[str, object]:
        return {"bus": dict(self.counters), "motors": {str(i): m.as_dict() for i, m in sorted(self.motors.items())}}


class BearBackend:
    """The 10 leg BEARs of one chain as an :class:`bruce.hw.backend.ActuatorBackend`.

    ``ids`` in actuator order; ``kt`` [N*m/A], ``iq_max`` (written to ``limit_i_max``) and ``iq_clamp`` (host-side
    clamp of every goal_iq) come from ``robot.actuators``; ``pos_lower``/``pos_upper`` are per-motor position limits
    [rad] written to the BEARs.
    """

    def __init__(self, bus: BearBus, ids: tuple[int, ...], kt: float, iq_max: float, iq_clamp: float,
                 pos_lower: np.ndarray, pos_upper: np.ndarray, settings: BearSettings,
                 names: tuple[str, ...] | None = None) -> None:
        if iq_clamp > iq_max:
            raise HardwareError(f"iq_clamp {iq_clamp} A exceeds iq_max {iq_max} A: the BEAR would refuse goals")
        self.bus = bus
        self.ids = tuple(ids)
        self.n = len(self.ids)
        self.names = names or tuple(f"bear{i}" for i in self.ids)
        self.kt = kt
        self.iq_max = iq_max
        self.iq_clamp = iq_clamp
        self.pos_lower = np.asarray(pos_lower, float)
        self.pos_upper = np.asarray(pos_upper, float)
        self.s = settings
        self.force = settings.mode == "force"
        self._write_regs = WRITE_FORCE if self.force else WRITE_TORQUE
        self._p = np.zeros(self.n)
        self._v = np.zeros(self.n)
        self._tau = np.zeros(self.n)
        self._err = np.zeros(self.n, dtype=np.int64)
        self.torque_enable = np.zeros(self.n, dtype=np.int64)
        self.temperature = np.full(self.n, np.nan)
        self.voltage = np.full(self.n, np.nan)
        self._cycle = 0
        self.damped = False
        self.enabled = False
        self._mc = [bus.motor(i) for i in self.ids]
        self._err_last = np.full(self.n, bp.ERR_OK, dtype=np.int64)  # previous ERR byte per motor
        self._err_confirmed = np.full(self.n, bp.ERR_OK, dtype=np.int64)  # bits seen in two consecutive replies
        self._te_last = np.full(self.n, -1, dtype=np.int64)
        self._te_confirmed = np.full(self.n, -1, dtype=np.int64)  # torque_enable read the same twice in a row
        self._last_p = [0.0] * self.n  # last plausible position per motor (Python floats: fast in the loop)
        self._last_t = [0] * self.n  # its monotonic time [ns] (0: none yet)

    # ------------------------------------------------------------------ configuration
    def config_values(self, k: int) -> list[tuple[bp.Register, float | int]]:
        """The configuration written to motor ``k`` (actuator order) at start-up."""
        s = self.s
        vals: list[tuple[bp.Register, float | int]] = [
            (C["mode"], int(bp.Mode.FORCE if self.force else bp.Mode.TORQUE)),
            (C["limit_i_max"], self.iq_max), (C["limit_velocity_max"], s.limit_velocity_max),
            (C["limit_acc_max"], s.limit_acc_max),
            (C["limit_position_min"], float(self.pos_lower[k])), (C["limit_position_max"], float(self.pos_upper[k])),
            (C["watchdog_timeout"], int(s.watchdog_us)),
        ]
        for loop, g in (("position", s.gains_position), ("velocity", s.gains_velocity), ("force", s.gains_force),
                        ("iq", s.gains_iq), ("id", s.gains_id)):
            for letter, v in zip("pid", g):
                vals.append((C[f"{letter}_gain_{loop}"], float(v)))
        return vals

    def _verify(self, ident: int, vals: list[tuple[bp.Register, float | int]]) -> list[str]:
        regs = [r for r, _ in vals]
        got = self.bus.read(ident, regs, attempts=3)
        if got is None:
            return ["no reply to the configuration read-back"]
        bad = []
        for (reg, want), have in zip(vals, got[0]):
            ok = have == int(want) if reg.kind == "u" else abs(float(have) - float(want)) <= 1e-3 * max(1.0, abs(want))
            if not ok:
                bad.append(f"{reg.name}={have!r} (want {want!r})")
        return bad

    def start(self) -> dict[str, object]:
        """Disable, ping all, clear errors, write and verify the configuration. Raises :class:`HardwareError`."""
        s = self.s
        self.disable()
        found: dict[int, tuple[int, int | None]] = {}
        for ident in self.ids:
            for a in range(s.ping_attempts):
                r = self.bus.ping(ident)
                if r is not None:
                    found[ident] = r
                    break
                time.sleep(s.ping_interval_s)
        missing = [i for i in self.ids if i not in found]
        if missing:
            raise HardwareError(f"BEAR IDs {missing} do not answer on {self.bus.link.port}")
        estop = [i for i, (e, _) in found.items() if e & bp.ErrBit.ESTOP]
        if estop:
            self.disable()
            estop = [i for i in estop if (r := self.bus.ping(i, attempts=2)) is None or r[0] & bp.ErrBit.ESTOP]
            if estop:
                raise HardwareError(f"BEAR IDs {estop} report E-STOP: release the E-STOP and retry")
        faulty = {i: bp.decode_err(e).names() for i, (e, _) in found.items() if e & (bp.FAULT_MASK & ~bp.ErrBit.ESTOP)}
        if faulty:
            raise HardwareError(f"BEAR faults at start: {faulty}")
        problems: dict[int, list[str]] = {}
        for k, ident in enumerate(self.ids):
            vals = self.config_values(k)
            bad = ["not attempted"]
            for _ in range(s.verify_attempts):
                self.bus.write(ident, vals)
                bad = self._verify(ident, vals)
                if not bad:
                    break
            if bad:
                problems[ident] = bad
        if problems:
            raise HardwareError(f"BEAR configuration not verified: {problems}")
        return {"ids": list(self.ids), "firmware": {str(i): v for i, (_, v) in found.items()},
                "err": {str(i): e for i, (e, _) in found.items()}, "mode": s.mode, "watchdog_us": s.watchdog_us,
                "config_verified": True}

    def enable(self) -> None:
        """Zero the goals (goal_position = present position), then enable every motor; verified by read-back."""
        res = self.bus.bulk(self.ids, READ_FAST)
        if res.missing:
            raise HardwareError(f"BEAR IDs {res.missing} silent before enabling")
        for ident in self.ids:
            p = res.values[ident][0]
            self.bus.write(ident, [(S["goal_iq"], 0.0), (S["goal_velocity"], 0.0), (S["goal_position"], p)])
        for ident in self.ids:
            self.bus.write(ident, [(S["torque_enable"], int(bp.TorqueEnable.ENABLED))])
        got: dict[int, Any] = {}
        for _ in range(_ENABLE_READBACK_ATTEMPTS):
            # a read that got no reply (a late bus, an emulator descheduled beside other load) is asked again; a
            # motor that replies "not enabled" is refused at once
            ask = [i for i in self.ids if got.get(i) is None]
            res = self.bus.bulk(ask, (S["torque_enable"],))
            got.update({i: res.values.get(i, [None])[0] for i in ask})
            if all(got[i] is not None for i in self.ids):
                break
        bad = {i: got[i] for i in self.ids if got[i] != 1}
        if bad:
            self.disable()
            raise HardwareError(f"BEAR enable not confirmed (torque_enable read back): {bad}")
        self.enabled = True
        self.damped = False
        self.torque_enable[:] = int(bp.TorqueEnable.ENABLED)
        self._te_last[:] = self._te_confirmed[:] = int(bp.TorqueEnable.ENABLED)

    # ------------------------------------------------------------------ real-time cycle
    def cycle(self, cmd: ActuatorCommand) -> ActuatorMeasurement:
        self._cycle += 1
        status = self.s.status_every > 0 and self._cycle % self.s.status_every == 0
        read = READ_FAST + READ_STATUS if status else READ_FAST
        iq = np.asarray(cmd.tau, float) / self.kt
        over = np.abs(iq) > self.iq_clamp
        if over.any():
            iq = np.clip(iq, -self.iq_clamp, self.iq_clamp)
            for k in np.flatnonzero(over):
                self._mc[k].clamped += 1
        if not np.isfinite(iq).all():
            iq = np.where(np.isfinite(iq), iq, 0.0)
        try:
            if self.damped or not self.enabled:
                res = self.bus.bulk(self.ids, read)
            else:
                if self.force:
                    flat = np.column_stack([iq, cmd.p, cmd.v]).ravel().tolist()
                else:
                    flat = iq.tolist()
                res = self.bus.bulk(self.ids, read, self._write_regs, flat=flat)
        except LinkError as e:
            self.bus.counters["link_errors"] += 1
            for ident in self.ids:
                self.bus.motor(ident).consecutive_misses += 1
            return self._measurement(np.zeros(self.n, bool), reason=str(e))
        fresh = np.zeros(self.n, bool)
        confirmed = self._err_confirmed
        values, errd = res.values, res.err
        p, v, tau, err, kt = self._p, self._v, self._tau, self._err, self.kt
        now = time.monotonic_ns()
        last_p, last_t = self._last_p, self._last_t
        vmax = self.s.limit_velocity_max
        vlim, ilim = 2.0 * vmax, 1.5 * self.iq_max
        for k, ident in enumerate(self.ids):
            vals = values.get(ident)
            if vals is None:
                continue
            pos, vel, iq = vals[0], vals[1], vals[2]
            # Plausibility behind the checksum: the 8-bit additive checksum misses two errors that cancel (one bit
            # set, the same bit cleared in another byte); values must be finite, in range, and the position
            # reachable from the last good reading at the velocity limit. (NaN fails every comparison.)
            t0 = last_t[k]
            if not (abs(pos) <= _POS_RANGE and abs(vel) <= vlim and abs(iq) <= ilim) or (
                    t0 and abs(pos - last_p[k]) > vmax * (now - t0) * 1e-9 + _POS_SLACK):
                self.bus.counters["implausible"] += 1
                self._mc[k].consecutive_misses += 1
                continue
            last_p[k], last_t[k] = pos, now
            fresh[k] = True
            p[k], v[k] = pos, vel
            tau[k] = kt * iq
            e = errd[ident]
            # an error/E-STOP bit counts once two consecutive replies of the motor carry it: a real condition
            # persists, while a checksum-cancelling corruption of the ERR byte is a one-off (counted)
            confirmed[k] = e & self._err_last[k] | 0x80
            if e != confirmed[k]:
                self.bus.counters["unconfirmed_err"] += 1
            self._err_last[k] = e
            err[k] = e
            if status:
                te = int(vals[3])
                self._te_confirmed[k] = te if te == self._te_last[k] else self._te_confirmed[k]
                self._te_last[k] = te
                self.torque_enable[k] = te
                self.temperature[k] = vals[4]
                self.voltage[k] = vals[5]
        return self._measurement(fresh)

    def _measurement(self, fresh: np.ndarray, reason: str = "") -> ActuatorMeasurement:
        errs = self._err_confirmed
        merged = int(np.bitwise_or.reduce(errs))
        estop = bool(merged & _ESTOP) or _DAMPING in self._te_confirmed
        faults = []
        if merged & _FAULTS:
            faults = [f"{self.names[k]}: {','.join(bp.decode_err(int(e)).names())}" for k, e in enumerate(errs)
                      if e & _FAULTS]
        limit = self.s.max_consecutive_misses
        if any(m.consecutive_misses >= limit for m in self._mc):
            silent = [self.names[k] for k, m in enumerate(self._mc) if m.consecutive_misses >= limit]
            faults.append(f"silent for {limit} cycles: {silent}")
        if reason:
            faults.append(reason)
        if self.enabled and not self.damped and _DISABLED in self._te_confirmed:
            off = [self.names[k] for k in np.flatnonzero(self._te_confirmed == _DISABLED)]
            faults.append(f"disabled unexpectedly: {off}")
        return ActuatorMeasurement(self._p.copy(), self._v.copy(), self._tau.copy(), fresh, errs.copy(),
                                   time.monotonic_ns(), estop=estop, faulted=bool(faults),
                                   fault_reason="; ".join(faults))

    # ------------------------------------------------------------------ safe states
    def _broadcast_enable(self, value: int, repeats: int = 3) -> None:
        for _ in range(repeats):
            try:
                self.bus.bulk(self.ids, (), (S["torque_enable"],), [[value]] * self.n)
            except (LinkError, OSError):
                self.bus.counters["link_errors"] += 1

    def damp(self) -> None:
        """Hardware damping (torque_enable = 3) on all motors, latched until :meth:`disable` + :meth:`enable`."""
        self.damped = True
        self._broadcast_enable(int(bp.TorqueEnable.DAMPING))

    def disable(self) -> None:
        self.enabled = False
        self._broadcast_enable(int(bp.TorqueEnable.DISABLED))

    def health(self) -> dict[str, object]:
        h = self.bus.health()
        h["damped"] = self.damped
        h["torque_enable"] = {str(i): int(t) for i, t in zip(self.ids, self.torque_enable)}
        return h

    def close(self) -> None:
        self.bus.link.close()
