"""Device checks behind ``bruce hw scan | ping | selftest | calibrate`` (real ports or the emulators).

Each function returns plain JSON-able data; ``ok`` is False (with ``errors``) rather than raising when a device
misbehaves, so the CLI can always print a report.
"""

from __future__ import annotations

import math
import time
import numpy as np

from bruce.config import RobotConfig
from bruce.hw import bear_protocol as bp
from bruce.hw.backend import ActuatorCommand, HardwareError
from bruce.hw.bear_driver import READ_FAST, BearBus
from bruce.hw.link import SerialLink
from bruce.hw.settings import HardwareSettings


def _pcts(ns: list[int]) -> dict[str, float]:
    if not ns:
        return {"p50_us": math.nan, "p99_us": math.nan, "n": 0}
    a = np.asarray(ns, float) / 1e3
    return {"p50_us": float(np.percentile(a, 50)), "p99_us": float(np.percentile(a, 99)), "n": int(a.size)}


def scan(bus: BearBus, ids: range) -> dict[str, object]:
    """Ping every ID in ``ids`` once; the ones that answer, with their error byte decoded."""
    found = {}
    for i in ids:
        r = bus.ping(i, attempts=2)
        if r is not None:
            found[str(i)] = {"err": r[0], "errors": bp.decode_err(r[0]).names(), "version": r[1]}
    return {"found": found, "scanned": [ids.start, ids.stop - 1]}


def ping(bus: BearBus, ids: tuple[int, ...], attempts: int = 3) -> dict[str, object]:
    out, missing, lat = {}, [], []
    for i in ids:
        r = bus.ping(i, attempts=attempts)
        if r is None:
            missing.append(i)
            continue
        lat.append(bus.last_latency_ns)
        out[str(i)] = {"err": r[0], "errors": bp.decode_err(r[0]).names(), "version": r[1],
                       "latency_us": bus.last_latency_ns / 1e3}
    return {"ok": not missing and all(v["err"] == bp.ERR_OK for v in out.values()), "motors": out,
            "missing": missing, "latency": _pcts(lat)}


def selftest(robot: RobotConfig, settings: HardwareSettings, emulated: bool, cycles: int = 500,
             with_imu: bool = True, backend: str | None = None) -> dict[str, object]:
    """Start every device as the driver does (config written and read back), then ``cycles`` bus cycles at zero
    torque with the actuators left disabled (latency p50/p99, error counters), then the IMU stream."""
    from bruce.hw.rig import EmulatedRig, open_devices

    report: dict[str, object] = {"emulated": emulated, "backend": backend or settings.bear.backend}
    errors: list[str] = []
    rig = None
    try:
        if emulated:
            rig = EmulatedRig(robot, settings, with_imu=with_imu, backend=backend).__enter__()
            drv = rig.driver
        else:
            drv = open_devices(robot, settings, with_imu=with_imu)
        act = drv.act
        try:
            report["actuators"] = act.start()
        except HardwareError as e:
            errors.append(str(e))
            report["ok"], report["errors"] = False, errors
            return report
        cmd = ActuatorCommand.zeros(act.n)
        lat, bad = [], 0
        for _ in range(cycles):
            t0 = time.perf_counter_ns()
            m = act.cycle(cmd)
            lat.append(time.perf_counter_ns() - t0)
            bad += int(not m.fresh.all())
        report["bus_cycle"] = _pcts(lat)
        report["incomplete_cycles"] = bad
        report["actuator_health"] = act.health()
        if bad > max(1, cycles // 100):
            errors.append(f"{bad} of {cycles} bus cycles incomplete")
        if m.faulted or m.estop:
            errors.append(f"actuators: {m.fault_reason or 'E-STOP'}")
        if drv.imu is not None:
            try:
                report["imu"] = drv.imu.start()
                seq0, t0 = drv.imu.sample.seq, time.monotonic()
                while time.monotonic() - t0 < 0.5:
                    drv.imu.poll()
                    time.sleep(0.001)
                rate = (drv.imu.sample.seq - seq0) / (time.monotonic() - t0)
                report["imu"]["rate_hz"] = rate
                report["imu"]["sample"] = {"acc": drv.imu.sample.acc, "gyro": drv.imu.sample.gyro,
                                           "contact": drv.imu.sample.contact}
                report["imu"]["health"] = drv.imu.health()
                if drv.imu.poll().stale:
                    errors.append("imu: stale")
            except HardwareError as e:
                errors.append(str(e))
        act.disable()  # never enabled by the selftest: leave the actuators disabled
        if rig is not None:
            errors += [f"emulator: {e!r}" for e in rig.emulator_errors()]
    finally:
        if rig is not None:
            rig.close()
    report["ok"] = not errors
    report["errors"] = errors
    return report


def wrap_pi(x: float) -> float:
    return (x + math.pi) % (2 * math.pi) - math.pi


def homing_offsets(bus: BearBus, ids: tuple[int, ...], nominal: np.ndarray, samples: int = 10
                   ) -> dict[str, object]:
    """Measure the offsets that make each motor read ``nominal`` in the jig: new = nominal + current - raw."""
    raw = np.zeros(len(ids))
    for _ in range(samples):
        for _attempt in range(5):
            res = bus.bulk(ids, READ_FAST)
            if not res.missing:
                break
        if res.missing:
            raise HardwareError(f"BEAR IDs {res.missing} silent during calibration")
        raw += np.array([res.values[i][0] for i in ids])
        time.sleep(0.01)
    raw /= samples
    cur = []
    for i in ids:
        r = bus.read(i, [bp.CFG["homing_offset"]], attempts=3)
        if r is None:
            raise HardwareError(f"BEAR {i}: homing_offset not readable")
        cur.append(float(r[0][0]))
    new = [wrap_pi(float(n + c - p)) for n, c, p in zip(nominal, cur, raw)]
    return {"ids": list(ids), "raw": raw.tolist(), "current": cur, "new": new}


def write_offsets(bus: BearBus, ids: tuple[int, ...], offsets: list[float]) -> list[str]:
    """Write, read back (0.01 rad), then SAVE_CFG each motor (motors must be disabled). Returns problems."""
    bad = []
    for i, off in zip(ids, offsets):
        bus.write(i, [(bp.STAT["torque_enable"], 0)])
        bus.write(i, [(bp.CFG["homing_offset"], off)])
        time.sleep(0.05)
        r = bus.read(i, [bp.CFG["homing_offset"]], attempts=3)
        if r is None or abs(float(r[0][0]) - off) > 0.01:
            bad.append(f"BEAR {i}: homing_offset read back {r and r[0][0]!r}, want {off:.4f}")
            continue
        bus.save_cfg(i)
    return bad


def open_bus(port: str, settings: HardwareSettings) -> BearBus:
    b = settings.bear
    return BearBus(SerialLink(port, b.baud), b.timeout_margin_s, b.retries)

