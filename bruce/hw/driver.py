"""The hardware driver: devices -> ``sense`` / ``joints`` records; ``command_joints`` -> actuators.

What a command means is decided by the one command interpretation every driver uses
(:mod:`bruce.control.joint_command`: modes, finite checks, torque limits, freshness as the receiver's clock minus
the blackboard's write time, never a stamp inside the record), in DH joint space, command modes of
:class:`bruce.shm.schemas.CommandMode`:

- ``TORQUE``: ``tau = tau_ff``; ``PD_TORQUE``: ``tau = tau_ff + kp (q_ref - q) + kd (dq_ref - dq)`` evaluated on the
  host every bus cycle with the newest measurement ("torque" actuator mode; in "force" mode the actuators run their
  own PD around ``q_ref``/``dq_ref`` with their configured gains and ``tau_ff`` is fed forward);
- ``DAMPING``, a stale command (older than ``command_deadline_s`` by the receiver's clock), none valid yet, or
  ``force_damping``: ``tau = -damping_kd dq`` computed on the host; stale for longer than ``stale_latch_s`` ->
  latched hardware damping.

State machine: ``IDLE`` -> :meth:`start` (configure, enable) -> ``RAMP`` (host PD from the measured pose to
``joints.stand`` over ``ramp_s``) -> ``HOLD`` (keep the standing pose until the first fresh valid command) -> ``RUN``.
Any actuator fault, an actuator silent for ``joint_deadline_s``, an E-STOP seen on the bus, ``user_estop`` or
:meth:`estop` -> ``DAMPED``: every reachable actuator is put in its own hardware damping, latched until restart.

:meth:`step` does no shared-memory I/O: it returns plain records (field names of the ``sense`` and ``joints``
schemas), so tests drive it directly; :class:`bruce.hw.driver_component.HardwareDriverComponent` is the driver
contract's component around it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from bruce.config import RobotConfig
from bruce.control.joint_command import Action, CommandInterpreter, CommandRules, JointCommand, Reason
from bruce.hw.backend import ActuatorBackend, ActuatorCommand, ActuatorMeasurement, HardwareError
from bruce.hw.health import PowerGuard, PowerState
from bruce.hw.imu_driver import ImuBoard
from bruce.hw.joint_map import JointMap
from bruce.hw.settings import HardwareSettings
from bruce.enums import CommandMode


class DriverState(IntEnum):
    IDLE = 0
    RAMP = 1
    HOLD = 2
    RUN = 3
    DAMPED = 4


@dataclass
class StepOutput:
    sense: dict[str, object]
    joints: dict[str, object]
    state: DriverState
    damping: bool
    reason: str = ""
    action: Action | None = None   # the command interpretation's decision of this cycle


@dataclass
class DriverCounters:
    cycles: int = 0
    run_cycles: int = 0
    stale_cycles: int = 0
    damping_cycles: int = 0
    imu_stale_cycles: int = 0
    overruns: int = 0
    extra: dict[str, int] = field(default_factory=dict)


class HardwareDriver:
    """Owns the actuator backend and the IMU board (either may be shared with an emulator in tests)."""

    def __init__(self, robot: RobotConfig, settings: HardwareSettings, actuators: ActuatorBackend,
                 imu: ImuBoard | None = None, joint_map: JointMap | None = None, bringup: bool = False) -> None:
        self.robot = robot
        # over-temperature / under-voltage (derate, then damp) and the bring-up torque scale (#19)
        self.power = PowerGuard(settings.health, bringup)
        self.s = settings.driver
        self.force = settings.bear.mode == "force"
        self.act = actuators
        self.imu = imu
        self.map = joint_map or JointMap()
        self.state = DriverState.IDLE
        self.reason = ""
        self.counters = DriverCounters()
        self.stand = np.concatenate([robot.joints.stand, robot.joints.stand])
        self.commands = CommandInterpreter(CommandRules.from_settings(self.s.command_deadline_s, self.s.damping_kd,
                                                                      robot.actuators.torque_max, robot.joints.lower,
                                                                      robot.joints.upper))
        self.action: Action = self.commands.decide(0)
        self._ramp_t0 = 0
        self._ramp_q0 = self.stand.copy()
        self._stale_since: int | None = None
        self._last_fresh = np.zeros(actuators.n, dtype=np.int64)
        self._meas: ActuatorMeasurement | None = None
        self.q = np.zeros(10)
        self.dq = np.zeros(10)
        self.tau = np.zeros(10)
        self.tau_cmd = np.zeros(10)
        self.report: dict[str, object] = {}

    # ------------------------------------------------------------------ lifecycle
    def start(self, skip_ramp: bool = False) -> dict[str, object]:
        """Configure and verify every device, enable the actuators, read the pose, begin the ramp to standing."""
        self.report["actuators"] = self.act.start()
        if self.imu is not None:
            self.report["imu"] = self.imu.start()
        now = time.monotonic_ns()
        seen = np.zeros(self.act.n, bool)
        for _ in range(5):  # not yet enabled: read-only cycles until every actuator reported its pose (bounded)
            meas = self.act.cycle(ActuatorCommand.zeros(self.act.n))
            seen |= meas.fresh
            if seen.all():
                break
        if not seen.all():
            raise HardwareError(f"actuators {[int(k) for k in np.flatnonzero(~seen)]} silent after configuration")
        meas.fresh = seen
        self._absorb(meas, now)
        self.act.enable()
        self._last_fresh[:] = time.monotonic_ns()
        self._ramp_q0 = self.q.copy()
        self._ramp_t0 = now
        self.state = DriverState.HOLD if skip_ramp else DriverState.RAMP
        return self.report

    def estop(self, reason: str = "e-stop requested") -> None:
        """Latched hardware damping on every actuator."""
        if self.state != DriverState.DAMPED:
            self.state = DriverState.DAMPED
            self.reason = reason
            self.act.damp()

    def stop(self) -> None:
        """End in damping (always), then idle the IMU board."""
        self.estop(self.reason or "stopped")
        if self.imu is not None:
            self.imu.stop()

    # ------------------------------------------------------------------ the cycle
    def _joint_torque(self, a: Action, now: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """Joint torque (and force-mode references q, dq) for this cycle from the interpreted action ``a``; the
        bool says "damping"."""
        q, dq = self.q, self.dq
        s = self.s
        if self.state in (DriverState.RAMP, DriverState.HOLD):
            if self.state == DriverState.RAMP:
                x = min(1.0, (now - self._ramp_t0) / max(s.ramp_s * 1e9, 1.0))
                x = x * x * (3.0 - 2.0 * x)  # smoothstep: zero velocity at both ends
                if x >= 1.0:
                    self.state = DriverState.HOLD
            else:
                x = 1.0
            q_ref = self._ramp_q0 + x * (self.stand - self._ramp_q0)
            if self.state == DriverState.HOLD and a.reason in (Reason.COMMANDED, Reason.DAMPING_MODE):
                self.state = DriverState.RUN
            else:
                return s.ramp_kp * (q_ref - q) - s.ramp_kd * dq, q_ref, np.zeros(10), False
        if self.state != DriverState.RUN:
            return np.zeros(10), q.copy(), np.zeros(10), True
        if a.reason == Reason.STALE:
            self.counters.stale_cycles += 1
            if self._stale_since is None:
                self._stale_since = now
            elif now - self._stale_since > s.stale_latch_s * 1e9:
                self.estop(f"command stale for more than {s.stale_latch_s} s")
        else:
            self._stale_since = None
        if a.damping:
            return a.torque(q, dq), q.copy(), np.zeros(10), True
        if a.mode == CommandMode.PD_TORQUE and self.force:   # the actuators run the PD: feed tau_ff forward
            return np.clip(a.tau_ff, -a.tau_max, a.tau_max), a.q_ref, a.dq_ref, False
        return a.torque(q, dq), (a.q_ref if a.mode == CommandMode.PD_TORQUE else q.copy()), \
            (a.dq_ref if a.mode == CommandMode.PD_TORQUE else np.zeros(10)), False

    def _absorb(self, meas: ActuatorMeasurement, now: int) -> None:
        self._meas = meas
        self.q, self.dq, self.tau = self.map.joints_from_actuators(meas.p, meas.v, meas.tau)
        self._last_fresh[meas.fresh] = now

    def step(self, cmd: JointCommand | np.void | None = None, written_ns: int | None = None,
             now_ns: int | None = None, user_estop: bool = False, force_damping: bool = False) -> StepOutput:
        """One bus cycle at ``now_ns`` (the receiver's clock, default ``time.monotonic_ns()``).

        ``cmd``: the current ``command_joints`` record (or a :class:`JointCommand`; None: nothing published yet or
        nothing new), ``written_ns`` the time the blackboard layer recorded at its write, on the same clock as
        ``now_ns`` (required with ``cmd``; the same record offered again is recognised by it). ``user_estop``
        latches hardware damping; ``force_damping`` (the supervisor's verdict) damps on the host while it holds."""
        now = time.monotonic_ns() if now_ns is None else int(now_ns)
        if self.state == DriverState.IDLE:
            raise HardwareError("HardwareDriver.step before start()")
        if cmd is not None:
            if written_ns is None:
                raise HardwareError("HardwareDriver.step: a command needs its blackboard write time (written_ns)")
            self.commands.receive(cmd, int(written_ns), now)
        if user_estop:
            self.estop("software e-stop (user)")
        self.action = a = self.commands.decide(now, force_damping)
        tau_j, q_ref, dq_ref, damping = self._joint_torque(a, now)
        tau_j = np.where(np.isfinite(tau_j), tau_j, 0.0)
        if self.power.scale < 1.0:  # bring-up mode or derated: the torque limit scaled down
            lim = self.power.scale * self.commands.rules.tau_max
            tau_j = np.clip(tau_j, -lim, lim)
        self.tau_cmd = tau_j
        if self.force and damping:
            q_ref, dq_ref = self.q.copy(), np.zeros(10)
        act = ActuatorCommand(self.map.actuator_torque(tau_j), self.map.actuator_pos(q_ref),
                              self.map.actuator_vel(dq_ref))
        meas = self.act.cycle(act)
        t_meas = time.monotonic_ns()
        self._absorb(meas, t_meas)
        self.counters.cycles += 1
        if self.state != DriverState.DAMPED:
            silent = (t_meas - self._last_fresh) > self.s.joint_deadline_s * 1e9
            if meas.estop:
                self.estop("E-STOP reported by the actuators")
            elif meas.faulted:
                self.estop(f"actuator fault: {meas.fault_reason}")
            elif silent.any():
                names = [getattr(self.act, "names", ())[k] if k < len(getattr(self.act, "names", ())) else str(k)
                         for k in map(int, np.flatnonzero(silent))]
                self.estop(f"actuators {names} silent for > {self.s.joint_deadline_s} s")
            else:
                volt = np.asarray(getattr(self.act, "voltage", np.full(10, np.nan)), float)
                vmin = float(np.nanmin(volt)) if np.isfinite(volt).any() else float("nan")
                if self.power.update(getattr(self.act, "temperature", np.full(10, np.nan)), vmin) \
                        == PowerState.DAMPED:
                    self.estop(f"power: {self.power.damp_reason}")
        damping = damping or self.state == DriverState.DAMPED
        if damping:
            self.counters.damping_cycles += 1
        elif self.state == DriverState.RUN:
            self.counters.run_cycles += 1
        return StepOutput(self._sense(t_meas), self._joints(meas, t_meas), self.state, damping, self.reason, a)

    def _sense(self, t: int) -> dict[str, object]:
        if self.imu is None:
            return {"t_ns": t, "t_sample_ns": 0, "accel": np.zeros(3), "gyro": np.zeros(3),
                    "contacts": np.zeros(4, np.uint8), "imu_fresh": 0}
        seq0 = self.imu.sample.seq
        smp = self.imu.poll(t)
        if smp.stale:
            self.counters.imu_stale_cycles += 1
        return {"t_ns": t, "t_sample_ns": smp.t_ns, "accel": smp.acc.copy(), "gyro": smp.gyro.copy(),
                "contacts": smp.contact.astype(np.uint8), "imu_fresh": int(smp.seq > seq0 and not smp.stale)}

    def _joints(self, meas: ActuatorMeasurement, t: int) -> dict[str, object]:
        fault = (meas.err.astype(np.int64) & 0x7F) | np.where(meas.fresh, 0, 0x100)
        temp = getattr(self.act, "temperature", np.full(10, np.nan))
        volt = getattr(self.act, "voltage", np.full(10, np.nan))
        vmin = float(np.nanmin(volt)) if np.isfinite(volt).any() else float("nan")
        return {"t_ns": t, "t_sample_ns": meas.t_ns, "q": self.q, "dq": self.dq, "tau": self.tau,
                "q_act": meas.p, "dq_act": meas.v, "tau_act": meas.tau, "temperature": np.asarray(temp, np.float32),
                "voltage": vmin, "fault": fault.astype(np.uint16)}

    def health(self) -> dict[str, object]:
        c = self.counters
        out: dict[str, object] = {"state": self.state.name.lower(), "reason": self.reason, "cycles": c.cycles,
                                  "run_cycles": c.run_cycles, "stale_cycles": c.stale_cycles, "damping_cycles": c.damping_cycles,
                                  "imu_stale_cycles": c.imu_stale_cycles, "commands": self.commands.counters.as_dict(),
                                  "actuators": self.act.health()}
        if self.imu is not None:
            out["imu"] = self.imu.health()
        return out
