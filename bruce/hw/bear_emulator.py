"""A chain of BEAR actuators emulated byte-exactly on a pseudo-terminal.

Each emulated BEAR has the configuration and status register tables of hardware-protocols.md section 4, answers
PING / READ_* / BULK_COMM with status packets and executes WRITE_* / SAVE_CFG silently. Behaviour modelled:

- ``torque_enable``: 0 disabled, 1 enabled, 3 damping (E-STOP); writing 3 enters damping and sets ERR bit 3;
  leaving damping needs the E-STOP line released and a write of 0; 1 is refused while in damping;
- modes 0 torque (goal_iq), 1 velocity, 2 position, 3 direct force (goal_iq + Pf (goal_pos - p) + Df (goal_vel - v));
  a goal_iq above ``limit_i_max`` is not executed (the previous goal stays);
- the watchdog (config ``watchdog_timeout`` in us, mode 0 while enabled): no packet for this motor within the
  timeout -> damping + ERR bit 3;
- the external E-STOP line (:meth:`BearChainEmulator.set_estop`);
- ID changes: a WRITE_CFG of ``id`` takes effect at once (the next packet must use the new ID, as PyBEAR's ID
  tool assumes; the manual's range 0..0xFC is enforced, a value outside it is ignored); two motors given one ID
  both answer and their replies collide on the wire (emulated as one garbled packet);
- position and velocity limits (config ``limit_position_min/max``, ``limit_velocity_max``): in modes 0-2 a
  present position more than ``limit_tolerance_rad`` outside the limits sets ERR bit 4 (JOINT_LIMIT) and the motor
  goes to damping; position-mode goals are clamped into the limits and velocity-mode goals to the speed limit;
  mode 3 does not enforce them (manual). Writing 0 to ``torque_enable`` clears the bit once the motor is back inside;
  ``enforce_limits=False`` turns the JOINT_LIMIT reaction off (free rotors without gravity or ground drift past
  any limit: that emulation is not a robot);
- injectable faults (:class:`bruce.hw.faults.Faults`): corrupt reply bytes, dropped / delayed replies, wrong IDs,
  garbage before a reply, missing motors, forced error bits, a dead bus.

Turnaround: replies are built from the register tables without allocation-heavy work and all the replies to
one request go out in one write, so the first byte leaves tens of microseconds after the request arrived (run the
emulator in its own process, :mod:`bruce.hw.emulator_process`, optionally SCHED_FIFO: in the client's process
the interpreter lock, not the emulator, sets the turnaround). ``turnaround_s`` adds a fixed firmware delay.
``reply_first=True`` answers reads from the state of the previous physics exchange and advances the physics after
the reply has left, as a real BEAR answers from its latest sample while its control loop runs on: the turnaround
then excludes the physics (for wall-clock physics only; a lockstep owner wants the state after the exchange).
docs/hardware.md lists what of this is verified against vendor code and what is assumed.

The motors are moved by a physics backend (:mod:`bruce.hw.physics`, in encoder coordinates): torque = Kt * iq,
``present_position = encoder + homing_offset``.
"""

from __future__ import annotations

import struct
import time
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from bruce.hw import bear_protocol as bp
from bruce.hw.faults import Faults
from bruce.hw.physics import MotorDrive, PhysicsBackend, RigidRotors
from bruce.hw.pty_device import PtyDevice

CFG_DEFAULTS = {  # reference section 4.1 (manual defaults); registers not listed default to 0
    "id": 1, "mode": 0, "baudrate": 8, "p_gain_id": 0.001, "i_gain_id": 0.0001, "p_gain_iq": 0.001,
    "i_gain_iq": 0.0001, "p_gain_velocity": 0.2, "i_gain_velocity": 0.001, "p_gain_position": 0.01,
    "i_gain_position": 2e-5, "limit_acc_max": 5.0, "limit_i_max": 5.0, "limit_velocity_max": 100.0,
    "limit_position_min": -8 * np.pi, "limit_position_max": 8 * np.pi, "min_voltage": 6.0, "max_voltage": 40.0,
    "watchdog_timeout": 0, "temp_limit_low": 80.0, "temp_limit_high": 100.0,
}
FIRMWARE_VERSION = 0x0002_0B02
_CFG_ADDR = {n: r.addr for n, r in bp.CFG.items()}
_STAT_ADDR = {n: r.addr for n, r in bp.STAT.items()}
_HOMING = bp.CFG["homing_offset"].addr
_PRESENT_POSITION = bp.STAT["present_position"].addr
_PRESENT_VELOCITY = bp.STAT["present_velocity"].addr
_PRESENT_IQ = bp.STAT["present_iq"].addr
_TORQUE_ENABLE = bp.STAT["torque_enable"].addr
_MODE = bp.CFG["mode"].addr
_LIMIT_POS_MIN = bp.CFG["limit_position_min"].addr
_LIMIT_POS_MAX = bp.CFG["limit_position_max"].addr
_LIMIT_VEL_MAX = bp.CFG["limit_velocity_max"].addr


@lru_cache(maxsize=512)
def _packer(table: str, addrs: bytes) -> tuple[struct.Struct, tuple[bool, ...]] | None:
    """The struct packing the registers ``addrs`` of ``table`` and which of them are uint32 (None: an unknown
    address)."""
    regs = bp.CFG_BY_ADDR if table == "cfg" else bp.STAT_BY_ADDR
    if any(a not in regs for a in addrs):
        return None
    kinds = [regs[a].kind for a in addrs]
    return struct.Struct("<" + "".join("I" if k == "u" else "f" for k in kinds)), tuple(k == "u" for k in kinds)


def _f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


@dataclass
class EmulatedBear:
    """Register state of one BEAR (values stored as they would round-trip through the wire)."""

    ident: int
    slot: int = 0  # position in the chain = index into the physics backend's arrays
    cfg: dict[int, float | int] = field(default_factory=dict)
    stat: dict[int, float | int] = field(default_factory=dict)
    err: int = bp.ERR_OK
    last_rx_ns: int = 0
    saves: int = 0
    saves_while_enabled: int = 0
    packets: int = 0

    def __post_init__(self) -> None:
        for r in bp.CFG.values():
            self.cfg[r.addr] = CFG_DEFAULTS.get(r.name, 0)
        self.cfg[bp.CFG["id"].addr] = self.ident
        for r in bp.STAT.values():
            self.stat[r.addr] = 0 if r.kind == "u" else 0.0
        self.stat[bp.STAT["input_voltage"].addr] = _f32(16.0)
        for name in ("winding_temperature", "powerstage_temperature", "ic_temperature"):
            self.stat[bp.STAT[name].addr] = _f32(30.0)

    def c(self, name: str):
        return self.cfg[_CFG_ADDR[name]]

    def s(self, name: str):
        return self.stat[_STAT_ADDR[name]]

    @property
    def torque_enable(self) -> int:
        return int(self.s("torque_enable"))


class BearChainEmulator(PtyDevice):
    """``ids`` BEARs on one emulated RS-485 chain. ``physics`` moves them (default :class:`RigidRotors`);
    ``kt`` [N*m/A] converts iq to torque; ``damping`` [A per rad/s] is the firmware's damping-mode gain."""

    idle_s = 0.002
    # How far past a position limit a motor may be before the JOINT_LIMIT reaction (assumed: the firmware's band is
    # not published; a motor held at its limit by a PD must not trip on its own overshoot)
    limit_tolerance_rad = 0.05

    def __init__(self, ids: list[int] | tuple[int, ...], physics: PhysicsBackend | None = None,
                 faults: Faults | None = None, kt: float = 0.35, damping: float = 2.0,
                 turnaround_s: float = 0.0, rt_priority: int | None = None, reply_first: bool = False,
                 enforce_limits: bool = True) -> None:
        super().__init__(rt_priority=rt_priority)
        self.reply_first = reply_first
        self.enforce_limits = enforce_limits
        self.ids = tuple(ids)
        self.index = {i: k for k, i in enumerate(self.ids)}
        self.chain = [EmulatedBear(i, slot=k) for k, i in enumerate(self.ids)]  # in chain order, fixed
        self.motors: dict[int, EmulatedBear] = {}  # ID now -> motor (first in chain order if shared)
        self.shared_ids: set[int] = set()
        self._rekey()
        self.physics = physics if physics is not None else RigidRotors(len(self.ids))
        self.faults = faults if faults is not None else Faults()
        self.kt = kt
        self.damping = damping
        self.turnaround_s = turnaround_s
        self.estop_line = False
        self.parser = bp.FrameParser()
        self.requests = 0
        self.watchdog_trips = 0
        self.limit_trips = 0
        self.collisions = 0
        self._out = bytearray()
        self._state = None
        self._refresh(time.monotonic_ns())

    # ------------------------------------------------------------------ control from tests / HIL
    def set_estop(self, active: bool) -> None:
        """The external E-STOP line (True = released to high/floating = E-STOP)."""
        with self._lock:
            self.estop_line = active
            if active:
                for m in self.chain:
                    m.err |= bp.ErrBit.ESTOP
                    if m.torque_enable == bp.TorqueEnable.ENABLED:
                        m.stat[bp.STAT["torque_enable"].addr] = int(bp.TorqueEnable.DAMPING)

    def motor(self, ident: int) -> EmulatedBear:
        """The motor that answers to ``ident`` now (after an ID change, its new ID)."""
        return self.motors[ident]

    def _rekey(self) -> None:
        """Rebuild the ID -> motor map after an ID change (first in chain order wins the map entry; IDs held by
        more than one motor are remembered: their replies collide)."""
        self.motors = {}
        seen: dict[int, int] = {}
        for m in self.chain:
            seen[m.ident] = seen.get(m.ident, 0) + 1
            self.motors.setdefault(m.ident, m)
        self.shared_ids = {i for i, n in seen.items() if n > 1}

    def positions(self) -> np.ndarray:
        with self._lock:
            return self._state.p.copy()

    # ------------------------------------------------------------------ the firmware
    def _drive(self) -> MotorDrive:
        n = len(self.ids)
        d = MotorDrive.off(n)
        kt = self.kt
        for k, m in enumerate(self.chain):
            te = m.torque_enable
            d.tau_max[k] = kt * float(m.c("limit_i_max"))
            if te == bp.TorqueEnable.DAMPING:
                d.kd[k] = kt * self.damping
                d.tau_max[k] = max(d.tau_max[k], kt * 5.0)
                continue
            if te != bp.TorqueEnable.ENABLED:
                continue
            mode = int(m.c("mode"))
            if mode == bp.Mode.TORQUE:
                d.tau_ff[k] = kt * float(m.s("goal_iq"))
            elif mode == bp.Mode.VELOCITY:
                vmax = float(m.c("limit_velocity_max"))
                d.v_ref[k] = min(max(float(m.s("goal_velocity")), -vmax), vmax)
                d.kd[k] = kt * float(m.c("p_gain_velocity"))
            elif mode == bp.Mode.POSITION:
                goal = min(max(float(m.s("goal_position")), float(m.c("limit_position_min"))),
                           float(m.c("limit_position_max")))
                d.p_ref[k] = goal - float(m.c("homing_offset"))
                d.kp[k] = kt * float(m.c("p_gain_position"))
                d.kd[k] = kt * float(m.c("d_gain_position"))
            elif mode == bp.Mode.FORCE:
                d.tau_ff[k] = kt * float(m.s("goal_iq"))
                d.p_ref[k] = float(m.s("goal_position")) - float(m.c("homing_offset"))
                d.v_ref[k] = float(m.s("goal_velocity"))
                d.kp[k] = kt * float(m.c("p_gain_force"))
                d.kd[k] = kt * float(m.c("d_gain_force"))
        return d

    def _refresh(self, t_ns: int) -> None:
        st = self.physics.exchange(t_ns, self._drive())
        self._state = st
        p_f = (st.p + np.array([float(m.cfg[_HOMING]) for m in self.chain])).astype(np.float32).tolist()
        v_f = st.v.astype(np.float32).tolist()
        i_f = (st.tau / self.kt).astype(np.float32).tolist()
        limits_hit = False
        for k, m in enumerate(self.chain):
            stat = m.stat
            stat[_PRESENT_POSITION], stat[_PRESENT_VELOCITY], stat[_PRESENT_IQ] = p_f[k], v_f[k], i_f[k]
            if self.enforce_limits and self._out_of_limits(m) and m.torque_enable == bp.TorqueEnable.ENABLED \
                    and int(m.cfg[_MODE]) != bp.Mode.FORCE:
                m.err |= bp.ErrBit.JOINT_LIMIT
                stat[_TORQUE_ENABLE] = int(bp.TorqueEnable.DAMPING)
                self.limit_trips += 1
                limits_hit = True
        if limits_hit:  # the damping drive holds from now on
            self.physics.exchange(t_ns, self._drive())

    def _out_of_limits(self, m: EmulatedBear) -> bool:
        p, tol = m.stat[_PRESENT_POSITION], self.limit_tolerance_rad
        return p < m.cfg[_LIMIT_POS_MIN] - tol or p > m.cfg[_LIMIT_POS_MAX] + tol

    def on_idle(self, t_ns: int) -> None:
        for m in self.chain:
            wd = int(m.c("watchdog_timeout"))
            if (wd > 0 and m.torque_enable == bp.TorqueEnable.ENABLED and int(m.c("mode")) == bp.Mode.TORQUE
                    and t_ns - m.last_rx_ns > wd * 1000):
                m.stat[bp.STAT["torque_enable"].addr] = int(bp.TorqueEnable.DAMPING)
                m.err |= bp.ErrBit.ESTOP
                self.watchdog_trips += 1

    def on_bytes(self, data: bytes, t_ns: int) -> None:
        frames = self.parser.feed(data)
        if self.faults.dead:
            return
        for fr in frames:
            self.requests += 1
            self._handle(fr, t_ns)
            self._flush()

    def _flush(self) -> None:
        if self._out:
            self.send(bytes(self._out))
            self._out.clear()

    def _write_reg(self, m: EmulatedBear, table: str, addr: int, raw: bytes) -> None:
        regs = bp.CFG_BY_ADDR if table == "cfg" else bp.STAT_BY_ADDR
        reg = regs.get(addr)
        if reg is None:
            m.err |= bp.ErrBit.COMMUNICATION
            return
        val = bp.unpack_value(reg, raw)
        if table == "cfg":
            if reg.name == "id":
                if 0 <= val <= bp.MAX_UNICAST_ID and val != m.ident:
                    m.ident = int(val)
                    m.cfg[addr] = int(val)
                    self._rekey()
                return
            m.cfg[addr] = val
            return
        if reg.name == "torque_enable":
            te = m.torque_enable
            if val == bp.TorqueEnable.DAMPING:
                m.stat[addr] = int(bp.TorqueEnable.DAMPING)
                m.err |= bp.ErrBit.ESTOP
            elif val == bp.TorqueEnable.DISABLED:
                if not self.estop_line:
                    m.err &= ~bp.ErrBit.ESTOP
                    m.stat[addr] = 0
                if not self._out_of_limits(m):
                    m.err &= ~bp.ErrBit.JOINT_LIMIT
                elif te == bp.TorqueEnable.ENABLED:
                    m.stat[addr] = int(bp.TorqueEnable.DAMPING)
            elif val == bp.TorqueEnable.ENABLED:
                if te == bp.TorqueEnable.DISABLED and not (m.err & bp.FAULT_MASK) and not self.estop_line:
                    m.stat[addr] = 1
            return
        if reg.name == "goal_iq" and abs(val) > float(m.c("limit_i_max")):
            return  # the BEAR refuses (does not saturate) a goal above its limit
        if reg.kind == "f" and not np.isfinite(val):
            return
        m.stat[addr] = val

    def _status(self, m: EmulatedBear, data: bytes) -> bytes:
        err = (m.err | self.faults.error_bits.get(m.ident, 0) | 0x80) & 0xFF
        m.err &= ~bp.ErrBit.COMMUNICATION  # a warning applies to one exchange
        return bp.encode_status(m.ident, err, data)

    def _reply(self, m: EmulatedBear, data: bytes) -> None:
        f = self.faults
        if f.hit("drop"):
            return
        pkt = self._status(m, data)
        if f.hit("wrong_id"):
            bad = bytearray(pkt)
            bad[2] = (m.ident % 250) + 100  # an ID nobody has, with a valid checksum
            bad[-1] = bp.checksum(bad[2:-1])
            pkt = bytes(bad)
        if f.hit("garbage"):
            pkt = f.garbage_bytes() + pkt
        pkt = f.corrupt_bytes(pkt)
        if f.hit("delay"):
            self._flush()
            time.sleep(f.delay_s)
        if self.turnaround_s and not self._out:
            time.sleep(self.turnaround_s)
        self._out += pkt

    def _values(self, m: EmulatedBear, table: str, addrs: bytes) -> bytes:
        packer = _packer(table, bytes(addrs))
        tab = m.cfg if table == "cfg" else m.stat
        if packer is None:  # an unknown address among them: zeros for it, and the Communication warning
            m.err |= bp.ErrBit.COMMUNICATION
            regs = bp.CFG_BY_ADDR if table == "cfg" else bp.STAT_BY_ADDR
            return b"".join(bp.pack_value(regs[a], tab[a]) if a in regs else b"\0\0\0\0" for a in addrs)
        st, ints = packer
        return st.pack(*[int(round(tab[a])) if u else tab[a] for a, u in zip(addrs, ints)])

    def _answer(self, ms: list[EmulatedBear], fn) -> None:
        """Run ``fn(m)`` for every motor that answers to one ID. Several motors given the same ID all act on the
        packet and reply in the same slot: on the RS-485 pair the dominant 0 bits win, so the host reads the
        bytewise AND of their packets (a checksum error unless they happen to be identical)."""
        if len(ms) == 1:
            fn(ms[0])
            return
        replies = []
        for m in ms:
            n0 = len(self._out)
            fn(m)
            replies.append(bytes(self._out[n0:]))
            del self._out[n0:]
        n = max(len(r) for r in replies)
        if n:
            self.collisions += 1
            out = bytearray(b"\xff" * n)
            for r in replies:
                for k, x in enumerate(r):
                    out[k] &= x
            self._out += out

    def _answering(self, ident: int) -> list[EmulatedBear]:
        if ident in self.faults.missing:
            return []
        if ident in self.shared_ids:
            return [m for m in self.chain if m.ident == ident]
        m = self.motors.get(ident)
        return [m] if m is not None else []

    def _handle(self, fr: bp.Frame, t_ns: int) -> None:
        code, p = fr.code, fr.payload
        if fr.ident == bp.BROADCAST_ID and code == bp.Inst.BULK_COMM:
            self._bulk(p, t_ns)
            return
        ms = self._answering(fr.ident)
        if ms:
            self._answer(ms, lambda m: self._unicast(m, code, p, t_ns))

    def _unicast(self, m: EmulatedBear, code: int, p: bytes, t_ns: int) -> None:
        m.last_rx_ns = t_ns
        m.packets += 1
        if code == bp.Inst.PING:
            self._reply(m, struct.pack("<I", FIRMWARE_VERSION))
        elif code in (bp.Inst.READ_STAT, bp.Inst.READ_CFG):
            if code == bp.Inst.READ_STAT and not self.reply_first:
                self._refresh(t_ns)
            self._reply(m, self._values(m, "stat" if code == bp.Inst.READ_STAT else "cfg", p))
            if code == bp.Inst.READ_STAT and self.reply_first:
                self._flush()
                self._refresh(t_ns)
        elif code in (bp.Inst.WRITE_STAT, bp.Inst.WRITE_CFG):
            if len(p) % 5:
                m.err |= bp.ErrBit.COMMUNICATION
                return
            for k in range(0, len(p), 5):
                self._write_reg(m, "stat" if code == bp.Inst.WRITE_STAT else "cfg", p[k], p[k + 1: k + 5])
            self._refresh(t_ns)
        elif code == bp.Inst.SAVE_CFG:
            m.saves += 1
            if m.torque_enable == bp.TorqueEnable.ENABLED:
                m.saves_while_enabled += 1
        else:
            m.err |= bp.ErrBit.COMMUNICATION

    def _bulk(self, p: bytes, t_ns: int) -> None:
        if len(p) < 2:
            return
        mcount, rw = p[0], p[1]
        r, w = rw >> 4, rw & 0x0F
        if len(p) != 2 + r + w + mcount * (1 + 4 * w):
            return  # malformed bulk: ignored by everyone
        raddr, waddr = p[2: 2 + r], p[2 + r: 2 + r + w]
        off = 2 + r + w
        listed: list[list[EmulatedBear]] = []
        done: set[int] = set()
        for _ in range(mcount):
            ident = p[off]
            vals = p[off + 1: off + 1 + 4 * w]
            off += 1 + 4 * w
            ms = [m for m in self._answering(ident) if m.slot not in done]  # an ID listed twice answers once
            for m in ms:
                done.add(m.slot)
                m.last_rx_ns = t_ns
                m.packets += 1
                for k, a in enumerate(waddr):
                    self._write_reg(m, "stat", a, vals[4 * k: 4 * k + 4])
            if ms:
                listed.append(ms)
        if not self.reply_first:
            self._refresh(t_ns)
        if r:
            for ms in listed:
                self._answer(ms, lambda m: self._reply(m, self._values(m, "stat", raddr)))
        if self.reply_first:
            self._flush()
            self._refresh(t_ns)
