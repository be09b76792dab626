"""The ``hw_health`` blackboard segment: per-device health and error counters of the hardware driver.

Written by the hardware driver process every ``health_every`` cycles; read by the supervisor, ``bruce shm show
hw_health`` and the launch summary (``hw_faults``). Actuator arrays are in actuator order (right leg first).
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np

from bruce.hw.settings import HealthSettings
from bruce.shm.schemas import HW_HEALTH  # declared with the other segments

N_ACT = 10


class PowerState(IntEnum):
    OK = 0
    DERATED = 1  # too hot or too low a bus voltage: torque limits scaled by derate_scale
    DAMPED = 2   # beyond the damping threshold: the driver latches hardware damping


class PowerGuard:
    """Over-temperature and under-voltage rules of the hardware driver, like the vendor stack's 1 Hz checks but
    acting: a winding temperature above ``temp_derate_c`` or a bus voltage below ``volt_derate_v`` scales the
    torque limit by ``derate_scale`` (released ``hysteresis_*`` below / above it); above ``temp_damp_c`` or below
    ``volt_damp_v`` asks for latched damping. Each threshold must hold for ``confirm_cycles`` consecutive cycles (one
    bad reading is not a fault). Readings that are NaN (not read yet) are ignored. ``bringup``: the torque limit
    is always scaled by ``bringup_torque_scale`` as well (a robot on a stand, first power-up).

    :attr:`scale` is the factor to apply to the torque limits now; :attr:`damp_reason` is set (one line) once the
    damping threshold was crossed."""

    def __init__(self, s: HealthSettings, bringup: bool = False) -> None:
        self.s = s
        self.bringup = bool(bringup)
        self.state = PowerState.OK
        self.reason = ""
        self.damp_reason = ""
        self.temp_max = float("nan")
        self.volt_min = float("nan")
        self._n_derate = self._n_damp = self._n_clear = 0

    @property
    def scale(self) -> float:
        k = self.s.bringup_torque_scale if self.bringup else 1.0
        return k * (self.s.derate_scale if self.state != PowerState.OK else 1.0)

    def update(self, temperature: np.ndarray, voltage_min: float) -> PowerState:
        """One cycle's readings [degC per actuator, V lowest bus voltage]; returns the state."""
        s = self.s
        t = np.asarray(temperature, float)
        hot = float(np.nanmax(t)) if np.isfinite(t).any() else float("nan")
        v = float(voltage_min)
        self.temp_max, self.volt_min = hot, v
        damp = (hot > s.temp_damp_c) or (v < s.volt_damp_v)            # NaN compares False: ignored
        derate = (hot > s.temp_derate_c) or (v < s.volt_derate_v)
        clear = not ((hot > s.temp_derate_c - s.hysteresis_c) or (v < s.volt_derate_v + s.hysteresis_v))
        self._n_damp = self._n_damp + 1 if damp else 0
        self._n_derate = self._n_derate + 1 if derate else 0
        self._n_clear = self._n_clear + 1 if clear else 0
        what = (f"winding {hot:.1f} degC" if hot > s.temp_derate_c else "") + \
            (f"{' and ' if hot > s.temp_derate_c else ''}bus {v:.2f} V" if v < s.volt_derate_v else "")
        if self.state != PowerState.DAMPED and self._n_damp >= s.confirm_cycles:
            self.state = PowerState.DAMPED
            self.damp_reason = self.reason = (f"{what}: beyond the damping threshold ({s.temp_damp_c:g} degC / "
                                              f"{s.volt_damp_v:g} V)")
        elif self.state == PowerState.OK and self._n_derate >= s.confirm_cycles:
            self.state = PowerState.DERATED
            self.reason = f"{what}: torque derated to {s.derate_scale:g}"
        elif self.state == PowerState.DERATED and self._n_clear >= s.confirm_cycles:
            self.state = PowerState.OK
            self.reason = ""
        return self.state


def health_record(driver, p50_us: float = float("nan"), p99_us: float = float("nan"), overruns: int = 0):
    """A ``hw_health`` record from :meth:`bruce.hw.driver.HardwareDriver.health`."""
    h = driver.health()
    act = h["actuators"]
    bus = act.get("bus", {})
    motors = act.get("motors", {})
    ids = [str(i) for i in getattr(driver.act, "ids", range(1, N_ACT + 1))]
    rec = HW_HEALTH.zeros()
    rec["t_ns"] = np.int64(__import__("time").monotonic_ns())
    rec["state"] = int(driver.state)
    rec["reason"] = driver.reason.encode()[:64]
    rec["cycles"] = h["cycles"]
    rec["overruns"] = overruns
    rec["cycle_p50_us"] = p50_us
    rec["cycle_p99_us"] = p99_us
    rec["stale_cycles"] = h["stale_cycles"]
    rec["damping_cycles"] = h["damping_cycles"]
    rec["bus_timeouts"] = bus.get("timeouts", 0)
    rec["bus_retries"] = bus.get("retries", 0)
    rec["checksum_errors"] = bus.get("checksum_errors", 0)
    rec["garbage_bytes"] = bus.get("garbage_bytes", 0)
    rec["rejected_replies"] = sum(bus.get(k, 0) for k in ("bad_length", "wrong_id", "duplicate", "invalid_err"))
    for k, i in enumerate(ids[:N_ACT]):
        m = motors.get(i, {})
        rec["motor_timeouts"][k] = m.get("timeouts", 0)
        rec["motor_retries"][k] = m.get("retries", 0)
        rec["motor_errors"][k] = sum(m.get("err_bits", {}).values())
    err = getattr(driver.act, "_err", None)
    if err is not None:
        rec["motor_last_err"][: len(err)] = np.asarray(err[:N_ACT], dtype=np.uint8)
    imu = h.get("imu")
    if imu:
        rec["imu_frames"] = imu["frames"]
        rec["imu_bad_frames"] = imu["bad_frames"]
        rec["imu_garbage_bytes"] = imu["garbage_bytes"]
        rec["imu_age_ms"] = (imu["age_s"] or float("nan")) * 1e3
    rec["imu_stale_cycles"] = h["imu_stale_cycles"]
    power = getattr(driver, "power", None)
    if power is not None:
        rec["torque_scale"] = power.scale
        rec["bringup"] = int(power.bringup)
        rec["power_state"] = int(power.state)
        rec["temp_max"] = power.temp_max
        rec["volt_min"] = power.volt_min
        rec["power_reason"] = power.reason.encode()[:64]
    return rec
