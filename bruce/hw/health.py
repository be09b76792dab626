"""The ``hw_health`` blackboard segment: per-device health and error counters of the hardware driver.

Written by the hardware driver process every ``health_every`` cycles; read by the supervisor, ``bruce shm show
hw_health`` and the launch summary (``hw_faults``). Actuator arrays are in actuator order (right leg first).
"""

from __future__ import annotations

import numpy as np

from bruce.shm.schemas import F, Schema

N_ACT = 10

HW_HEALTH = Schema("hw_health", 1, "driver", "Hardware driver state and per-device error counters.", (
    F("t_ns", "i8", unit="ns", doc="time of this report (monotonic)"),
    F("state", "u1", doc="driver state: 0 idle, 1 ramp, 2 hold, 3 run, 4 damped"),
    F("reason", "S64", doc="why the driver is damping (empty while running)"),
    F("cycles", "i8", doc="bus cycles since start"),
    F("overruns", "i8", doc="cycles that missed their period"),
    F("cycle_p50_us", "f4", unit="us", doc="bus cycle duration, median over the last window"),
    F("cycle_p99_us", "f4", unit="us", doc="bus cycle duration, 99th percentile over the last window"),
    F("stale_cycles", "i8", doc="cycles with a stale command (damped)"),
    F("damping_cycles", "i8", doc="cycles spent damping"),
    F("bus_timeouts", "i8", doc="bus cycles with at least one motor silent after the retries"),
    F("bus_retries", "i8", doc="bulk retries"),
    F("checksum_errors", "i8", doc="replies with a bad checksum"),
    F("garbage_bytes", "i8", doc="bytes skipped while resynchronising"),
    F("rejected_replies", "i8", doc="checksum-valid replies rejected: wrong length/ID, duplicate, ERR bit 7 clear"),
    F("motor_timeouts", "i8", N_ACT, doc="per actuator: cycles without a reply"),
    F("motor_retries", "i8", N_ACT, doc="per actuator: re-asks"),
    F("motor_errors", "i8", N_ACT, doc="per actuator: replies carrying any error/warning bit"),
    F("motor_last_err", "u1", N_ACT, doc="per actuator: last ERR byte (0x80 = ok, 0 = never heard)"),
    F("imu_frames", "i8", doc="valid IMU frames"),
    F("imu_bad_frames", "i8", doc="IMU frame candidates rejected"),
    F("imu_garbage_bytes", "i8", doc="IMU bytes skipped"),
    F("imu_stale_cycles", "i8", doc="cycles whose IMU sample was stale"),
    F("imu_age_ms", "f4", unit="ms", doc="age of the newest IMU sample"),
))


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
    return rec
