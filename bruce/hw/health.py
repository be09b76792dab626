"""The ``hw_health`` blackboard segment: per-device health and error counters of the hardware driver.

Written by the hardware driver process every ``health_every`` cycles; read by the supervisor, ``bruce shm show
hw_health`` and the launch summary (``hw_faults``). Actuator arrays are in actuator order (right leg first).
"""

from __future__ import annotations

import numpy as np

from bruce.shm.schemas import HW_HEALTH  # declared with the other segments

N_ACT = 10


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
